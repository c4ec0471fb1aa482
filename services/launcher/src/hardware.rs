//! `minslip emulate-hardware`: the walker physics behind the hardware bridge's UDP protocol,
//! standing in for the walker's controllers (see `minslip_actuator_emulator::controller`).
//! It serves until Ctrl-C/SIGTERM or `--duration-s`, then reports what the walker did and
//! what the controllers measured.

use crate::cli::EmulateHardwareArgs;
use crate::output::Percentiles;
use anyhow::{Context, Result, bail};
use minslip_messages::ServiceId;
use minslip_node::{ServiceCtx, ServiceStats, stop_flag};
use minslip_rig::Rig;
use minslip_transport::Monotonic;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::net::SocketAddr;
use std::sync::atomic::Ordering;

/// One foot as the emulated walker ends.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct HardwareFoot {
    /// Leg index.
    pub index: usize,
    /// Leg name.
    pub name: String,
    /// Final leg length, m.
    pub length_m: f64,
    /// Net slip, m.
    pub slip_m: f64,
    /// Slip along the path, m.
    pub slip_path_m: f64,
}

/// The JSON report of `minslip emulate-hardware` (keys documented in README.md).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct HardwareReport {
    /// Rig name.
    pub rig: String,
    /// Where it listened.
    pub listen: String,
    /// Final body pitch, deg.
    pub final_pitch_deg: f64,
    /// Final body roll, deg.
    pub final_roll_deg: f64,
    /// Per foot.
    pub feet: Vec<HardwareFoot>,
    /// Peak internal force, N.
    pub internal_force_n_max: f64,
    /// The controllers' end to end: tick due -> its setpoints received over UDP.
    pub e2e_us: Percentiles,
    /// Timer wake-up lateness.
    pub jitter_us: Percentiles,
    /// Deadline accounting and wire counters.
    pub counters: BTreeMap<String, u64>,
}

impl HardwareReport {
    /// From the controllers' statistics.
    pub fn of(rig: &Rig, listen: SocketAddr, st: &ServiceStats) -> Self {
        let a = st.actuator();
        let h = |f: fn(&minslip_node::stats::LoopHistograms) -> &hdrhistogram::Histogram<u64>| {
            a.map(|a| Percentiles::of(f(&a.histograms)))
                .unwrap_or_default()
        };
        Self {
            rig: rig.name.clone(),
            listen: listen.to_string(),
            final_pitch_deg: a.map_or(f64::NAN, |a| a.final_pitch_rad.to_degrees()),
            final_roll_deg: a.map_or(f64::NAN, |a| a.final_roll_rad.to_degrees()),
            feet: (0..rig.legs())
                .map(|i| {
                    let f = a.and_then(|a| a.feet.get(i)).copied().unwrap_or_default();
                    HardwareFoot {
                        index: i,
                        name: rig.walker.geometry.name(i).to_string(),
                        length_m: f.length_m,
                        slip_m: f.slip_m.unwrap_or(f64::NAN),
                        slip_path_m: f.slip_path_m.unwrap_or(f64::NAN),
                    }
                })
                .collect(),
            internal_force_n_max: a.and_then(|a| a.internal_force_n_max).unwrap_or(f64::NAN),
            e2e_us: h(|x| &x.e2e.0),
            jitter_us: h(|x| &x.jitter.0),
            counters: st.counters(),
        }
    }
}

/// `minslip emulate-hardware`.
pub fn main(a: &EmulateHardwareArgs) -> Result<u8> {
    let rig = Rig::load(&a.rig)?;
    let listen: SocketAddr = a.listen.parse().with_context(|| {
        format!(
            "--listen '{}': expected an IP address and port, e.g. 127.0.0.1:47100",
            a.listen
        )
    })?;
    if let Some(d) = a.duration_s
        && !(d.is_finite() && d > 0.0)
    {
        bail!("--duration-s {d}: must be a positive number of seconds");
    }
    let rules = minslip_outfile::Rules::force(a.force).input(&a.rig);
    if let Some(p) = &a.report {
        // Refused before the walker is served, not after.
        rules.check(p)?;
    }
    let stop = stop_flag();
    if let Some(d) = a.duration_s {
        let s = stop.clone();
        std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_secs_f64(d));
            s.store(true, Ordering::SeqCst);
        });
    }
    let ctx = ServiceCtx {
        stop: stop.clone(),
        autostart: true,
        ..ServiceCtx::new(ServiceId::ActuatorEmulator)
    };
    let mut bound = listen;
    let st = minslip_actuator_emulator::controller::serve(&rig, listen, &Monotonic, &ctx, |b| {
        bound = b;
        // The address first, on stderr: scripts (and tests) that asked for port 0 read it.
        let _ = writeln!(
            std::io::stderr(),
            "minslip emulate-hardware: listening on {b}"
        );
    })
    .with_context(|| format!("emulate-hardware on {listen}"))?;
    let r = HardwareReport::of(&rig, bound, &st);
    let text = serde_json::to_string_pretty(&r)? + "\n";
    if let Some(p) = &a.report {
        rules.write(p, text.as_bytes())?;
    }
    let mut out = std::io::stdout().lock();
    if a.json {
        out.write_all(text.as_bytes())?;
    } else {
        let c = |k: &str| r.counters.get(k).copied().unwrap_or(0);
        writeln!(
            out,
            "minslip emulate-hardware: rig {} on {}: {} frames sent, {} setpoint frames in ({} lost, {} refused)",
            r.rig,
            r.listen,
            c("frames_sent"),
            c("setpoint_frames"),
            c("setpoint_frames_lost"),
            refused(&r.counters)
        )?;
        writeln!(
            out,
            "  ticks {} (on time {}, deadline misses {}, held {}, safe hold {})",
            c("ticks"),
            c("on_time"),
            c("deadline_misses"),
            c("held_ticks"),
            c("safe_hold_ticks")
        )?;
        writeln!(
            out,
            "  final pitch {:.3} deg, roll {:.3} deg; e2e p50 {:.1} us, p99 {:.1} us, max {:.1} us",
            r.final_pitch_deg, r.final_roll_deg, r.e2e_us.p50, r.e2e_us.p99, r.e2e_us.max
        )?;
    }
    Ok(0)
}

/// Datagrams refused, all reasons.
pub fn refused(c: &BTreeMap<String, u64>) -> u64 {
    c.iter()
        .filter(|(k, _)| k.starts_with("refused_"))
        .map(|(_, v)| v)
        .sum()
}
