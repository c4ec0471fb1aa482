//! `minslip replay LOG --live`: the recorded raw frames (and commands and terrain maps)
//! re-injected into a live group of the four chain services, at the recorded pace divided by
//! `--speed`, in the actuator side's and the mapper's place; the setpoints the group answers with are compared with the
//! recorded ones. The group is started and watched by the same supervisor as `run`'s.

use super::{rig_of, same_output};
use crate::cli::ReplayArgs;
use crate::group::Supervisor;
use crate::group::spawn::Spawner;
use anyhow::{Context, Result, bail};
use minslip_messages::attitude_command::{AttitudeCommand, source};
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::setpoints::Setpoints;
use minslip_messages::status::Status;
use minslip_messages::terrain_map::TerrainMap;
use minslip_messages::{ServiceId, Stamps};
use minslip_outfile::Rules;
use minslip_record::read;
use minslip_rig::TransportKind;
use minslip_transport::clock::monotonic_ns;
use minslip_transport::iox::{Iox, LoopIpc};
use minslip_transport::{Publish, Subscribe, Transport, cleanup};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// What a live re-injection did.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LiveReport {
    /// Log file.
    pub log: String,
    /// Speed factor.
    pub speed: f64,
    /// Raw frames re-injected.
    pub frames: u64,
    /// Setpoints the live group answered with.
    pub setpoints: u64,
    /// Of those, byte-identical (stamps aside) to the recorded ones of the same tick.
    pub identical: u64,
    /// First tick whose setpoints differed.
    pub first_difference: Option<u64>,
    /// Seconds the injection took.
    pub duration_s: f64,
}

/// Re-injects the log at `path` into a live group; see the module doc.
pub fn live(path: &Path, speed: f64, report_dir: &Path, rules: &Rules) -> Result<LiveReport> {
    if !(speed.is_finite() && speed > 0.0 && speed <= 100.0) {
        bail!("--speed {speed}: must be a finite factor in (0, 100]");
    }
    let log = read(path)?;
    std::fs::create_dir_all(report_dir.join("logs"))
        .with_context(|| format!("creating {}", report_dir.display()))?;
    let (rig, _) = rig_of(&log.header, path)?;
    let mut frames = log.samples::<RawFrame>();
    frames.sort_by_key(|f| f.env.seq);
    let recorded: BTreeMap<u64, Setpoints> = log
        .samples::<Setpoints>()
        .into_iter()
        .map(|s| (s.env.seq, s))
        .collect();
    let mut maps = log.boxed_samples::<TerrainMap>();
    maps.sort_by_key(|m| m.published_ns);
    let mut commands = log.samples::<AttitudeCommand>();
    commands.sort_by_key(|c| c.command_id);
    commands.dedup_by_key(|c| c.command_id);
    let first_tick = frames
        .first()
        .map(|f| f.env.stamps.tick_ns)
        .context("the log has no raw frames")?;
    let prefix = cleanup::run_prefix(crate::run::PREFIX_TAG, std::process::id(), monotonic_ns());
    let spawner = Spawner::new(
        &rig,
        &prefix,
        TransportKind::Iceoryx2,
        report_dir,
        &ServiceId::CHAIN,
        rules,
    )?;
    let result = (|| -> Result<LiveReport> {
        let t = Iox::<LoopIpc>::new("minslip-replay", &prefix)?;
        let mut status = t.subscriber::<Status>()?;
        let mut frames_pub = t.publisher::<RawFrame>()?;
        let mut cmd_pub = t.publisher::<AttitudeCommand>()?;
        let mut map_pub = t.publisher::<TerrainMap>()?;
        let mut sp_sub = t.side_subscriber::<Setpoints>()?;
        let mut sup = Supervisor::start(
            spawner.clone(),
            &ServiceId::CHAIN,
            rig.deploy.supervision,
            |_| 10_000_000_000,
        )?;
        sup.wait_ready(&mut status, &AtomicBool::new(false))?;
        let mut rep = LiveReport {
            log: path.display().to_string(),
            speed,
            frames: 0,
            setpoints: 0,
            identical: 0,
            first_difference: None,
            duration_s: 0.0,
        };
        let start = monotonic_ns() + 20_000_000;
        let at = |ns: u64| start + ((ns.saturating_sub(first_tick)) as f64 / speed) as u64;
        let (mut next_cmd, mut next_map) = (0, 0);
        let check = |sp: &Setpoints, rep: &mut LiveReport| {
            rep.setpoints += 1;
            if let Some(want) = recorded.get(&sp.env.seq) {
                if same_output(*sp, *want).is_none() {
                    rep.identical += 1;
                } else if rep.first_difference.is_none() {
                    rep.first_difference = Some(sp.env.seq);
                }
            }
        };
        for f in &frames {
            let due = at(f.env.stamps.tick_ns);
            while next_cmd < commands.len() && at(commands[next_cmd].issued_ns) <= due {
                let mut c = commands[next_cmd];
                c.source = source::REPLAY;
                cmd_pub.publish(&c)?;
                next_cmd += 1;
            }
            // Each map when it was published, as it was (its publish time is its name).
            while next_map < maps.len() && at(maps[next_map].published_ns) <= due {
                map_pub.publish_in_place(|m| *m = *maps[next_map])?;
                next_map += 1;
            }
            let now = monotonic_ns();
            if due > now {
                std::thread::sleep(Duration::from_nanos(due - now));
            }
            frames_pub.publish_with(|x| {
                *x = *f;
                x.env.stamps = Stamps {
                    tick_ns: due,
                    emulator_pub_ns: monotonic_ns(),
                    ..Stamps::default()
                };
            })?;
            rep.frames += 1;
            while let Some(sp) = sp_sub.try_recv()? {
                check(&sp, &mut rep);
            }
        }
        std::thread::sleep(Duration::from_millis(50));
        while let Some(sp) = sp_sub.try_recv()? {
            check(&sp, &mut rep);
        }
        rep.duration_s = monotonic_ns().saturating_sub(start) as f64 / 1e9;
        sup.stop();
        Ok(rep)
    })();
    let _ = cleanup::remove_dead_nodes(&prefix);
    cleanup::remove_shm_files(&prefix);
    result
}

/// `minslip replay --live`.
pub fn main(a: &ReplayArgs) -> Result<u8> {
    let dir = a
        .report_dir
        .clone()
        .unwrap_or_else(|| a.log.with_extension("live"));
    let r = live(&a.log, a.speed, &dir, &Rules::force(a.force).input(&a.log))?;
    crate::output::emit(a.json, &r, |out, r| {
        writeln!(
            out,
            "live replay of {} at {}x: {} frames injected in {:.2} s, {} setpoints answered, {} identical to the recording (first difference: {})",
            r.log,
            r.speed,
            r.frames,
            r.duration_s,
            r.setpoints,
            r.identical,
            r.first_difference
                .map_or_else(|| "none".to_string(), |s| format!("tick {s}"))
        )?;
        Ok(())
    })?;
    Ok(0)
}
