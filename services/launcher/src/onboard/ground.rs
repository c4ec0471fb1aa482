//! `minslip zenoh-bridge` (onboard: the group's topics to zenoh, attitude commands back) and
//! `minslip ground` (a ground-station peer: watches the walker and commands it). The bridge
//! attaches to a running group as `minslip top` does; the loop itself stays on iceoryx2.

use crate::cli::{GroundArgs, ZenohBridgeArgs};
use crate::on_transport;
use anyhow::{Context, Result, anyhow, bail};
use minslip_node::stop_flag;
use minslip_transport::{Connect, Monotonic};
use minslip_zenoh_bridge::{self as zb, CommandMsg, LoopMsg, ZenohConfig};
use serde::Serialize;
use std::io::Write;
use std::time::{Duration, Instant};
use zenoh::Wait;

fn stop_after(d: Option<f64>) -> Result<std::sync::Arc<std::sync::atomic::AtomicBool>> {
    let stop = stop_flag();
    if let Some(d) = d {
        if !(d.is_finite() && d > 0.0) {
            bail!("--duration-s {d}: must be a positive number of seconds");
        }
        let s = stop.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs_f64(d));
            s.store(true, std::sync::atomic::Ordering::SeqCst);
        });
    }
    Ok(stop)
}

/// `minslip zenoh-bridge`.
pub fn bridge_main(a: &ZenohBridgeArgs) -> Result<u8> {
    let stop = stop_after(a.duration_s)?;
    let cpus = a
        .cpus
        .split(',')
        .filter(|c| !c.trim().is_empty())
        .map(|c| c.trim().parse::<usize>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|_| anyhow!("--cpus '{}': expected CPU numbers like 0 or 0,2", a.cpus))?;
    // Before zenoh starts its threads: they inherit the affinity, SCHED_OTHER.
    if !cpus.is_empty() {
        for w in minslip_node::apply_placement(&cpus, None, false).warnings {
            let _ = writeln!(std::io::stderr(), "minslip zenoh-bridge: warning: {w}");
        }
    }
    // The group may be starting: look for it for up to 10 s.
    let t0 = Instant::now();
    let group = loop {
        match crate::onboard::top::resolve_group(a.group.as_deref()) {
            Ok(g) => break g,
            Err(e) if t0.elapsed() > Duration::from_secs(10) => return Err(e),
            Err(_) => std::thread::sleep(Duration::from_millis(100)),
        }
    };
    let session = zb::open(&ZenohConfig {
        listen: a.listen.clone(),
        connect: a.connect.clone(),
        multicast: a.multicast,
    })
    .context("opening the zenoh session")?;
    let refused = |e: &zb::CommandError| {
        let _ = writeln!(
            std::io::stderr(),
            "minslip zenoh-bridge: command refused: {e}"
        );
    };
    let _ = writeln!(
        std::io::stderr(),
        "minslip zenoh-bridge: group {group} as walker '{}' on zenoh",
        a.walker
    );
    let kind = crate::onboard::top::group_transport(a.transport.as_deref())?;
    let st = on_transport!(kind, bridge_on(&group, &session, &a.walker, &stop, refused))?;
    let _ = session.close().wait();
    let mut out = std::io::stdout().lock();
    crate::output::write_json(&mut out, &st)?;
    Ok(0)
}

fn bridge_on<T: Connect>(
    group: &str,
    session: &zenoh::Session,
    walker: &str,
    stop: &std::sync::atomic::AtomicBool,
    refused: impl FnMut(&zb::CommandError),
) -> Result<zb::BridgeStats> {
    let t = T::connect("minslip-zenoh-bridge", group)
        .with_context(|| format!("attaching to group {group}"))?;
    Ok(zb::run(&t, &Monotonic, session, walker, stop, refused)?)
}

/// What `minslip ground` saw (`--json`; keys documented in README.md).
#[derive(Debug, Clone, Serialize, Default)]
pub struct GroundReport {
    /// Walker name.
    pub walker: String,
    /// Heartbeats received.
    pub status: u64,
    /// Loop statuses received.
    pub loop_status: u64,
    /// Foot estimates received.
    pub foot_estimate: u64,
    /// Commands sent.
    pub commands_sent: u64,
    /// Whether the walker's loop status showed a ground command in force.
    pub acknowledged: bool,
    /// The last loop status.
    pub last: Option<LoopMsg>,
}

/// `minslip ground`.
pub fn ground_main(a: &GroundArgs) -> Result<u8> {
    let command = match (a.pitch_deg, a.roll_deg) {
        (Some(p), Some(r)) => Some(
            CommandMsg::parse(format!("{{\"pitch_deg\": {p}, \"roll_deg\": {r}}}").as_bytes())
                .map_err(|e| anyhow!("--pitch-deg/--roll-deg: {e}"))?,
        ),
        (None, None) => None,
        _ => bail!("--pitch-deg and --roll-deg go together"),
    };
    if !(a.watch_s.is_finite() && a.watch_s > 0.0) {
        bail!(
            "--watch-s {}: must be a positive number of seconds",
            a.watch_s
        );
    }
    let session = zb::open(&ZenohConfig {
        listen: a.listen.clone(),
        connect: a.connect.clone(),
        multicast: a.multicast,
    })
    .context("opening the zenoh session")?;
    let sub = session
        .declare_subscriber(zb::key(&a.walker, "**"))
        .wait()
        .map_err(|e| anyhow!("zenoh subscriber: {e}"))?;
    let cmd_key = zb::key(&a.walker, "command/attitude");
    let mut r = GroundReport {
        walker: a.walker.clone(),
        ..Default::default()
    };
    let end = Instant::now() + Duration::from_secs_f64(a.watch_s);
    let mut next_send = Instant::now();
    while Instant::now() < end {
        let Some(s) = sub
            .recv_timeout(Duration::from_millis(50))
            .map_err(|e| anyhow!("zenoh: {e}"))?
        else {
            continue;
        };
        let k = s.key_expr().as_str().to_string();
        let body = s.payload().to_bytes();
        if k.ends_with("/loop") {
            r.loop_status += 1;
            let m: LoopMsg = serde_json::from_slice(&body).context("loop status payload")?;
            // In force now (the walker's solver shows a ground command): a later command from
            // the scenario may supersede it, and then it is sent again.
            r.acknowledged = m.ground_command_id >= zb::GROUND_COMMAND_BASE;
            r.last = Some(m);
            // The walker is heard: command it (again each second while it does not show the
            // command in force).
            if let Some(c) = &command
                && !r.acknowledged
                && Instant::now() >= next_send
            {
                session
                    .put(&cmd_key, serde_json::to_vec(c)?)
                    .wait()
                    .map_err(|e| anyhow!("zenoh put: {e}"))?;
                r.commands_sent += 1;
                next_send = Instant::now() + Duration::from_secs(1);
            }
        } else if k.contains("/status/") {
            r.status += 1;
        } else if k.ends_with("/foot_estimate") {
            r.foot_estimate += 1;
        }
    }
    let _ = session.close().wait();
    let mut out = std::io::stdout().lock();
    if a.json {
        crate::output::write_json(&mut out, &r)?;
    } else {
        writeln!(
            out,
            "minslip ground: walker '{}': {} heartbeats, {} loop statuses, {} foot estimates; {} command(s) sent{}",
            r.walker,
            r.status,
            r.loop_status,
            r.foot_estimate,
            r.commands_sent,
            if r.acknowledged { ", in force" } else { "" }
        )?;
        if let Some(l) = &r.last {
            writeln!(
                out,
                "  pitch {:.3} deg, roll {:.3} deg; ticks {}, deadline misses {}; e2e p50 {:.1} us, p99 {:.1} us",
                l.pitch_deg, l.roll_deg, l.ticks, l.deadline_misses, l.e2e_p50_us, l.e2e_p99_us
            )?;
        }
    }
    Ok(if command.is_some() && !r.acknowledged {
        1
    } else {
        0
    })
}
