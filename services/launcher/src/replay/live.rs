//! `minslip replay LOG --live`: the recorded raw frames (and commands and terrain maps)
//! re-injected into a live group of the four chain services, at the recorded pace divided by
//! `--speed`, in the actuator side's and the mapper's place; the setpoints the group answers with are compared with the
//! recorded ones. The group is started and watched by the same supervisor as `run`'s. The log
//! is streamed, [`super::WINDOW`] ticks ahead of the frame being injected: memory is bounded
//! whatever its length.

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
use minslip_messages::{ServiceId, Stamps, Topic};
use minslip_outfile::Rules;
use minslip_record::{LogReader, Record, from_bytes, from_bytes_boxed};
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

/// The log read ahead of the injection: its raw frames by tick, the recorded setpoints by
/// tick, the commands by issue time (each once) and the maps by publish time, up to
/// [`super::WINDOW`] ticks past the next frame.
struct Ahead {
    reader: LogReader<std::io::BufReader<std::fs::File>>,
    frames: BTreeMap<u64, RawFrame>,
    setpoints: BTreeMap<u64, Setpoints>,
    commands: BTreeMap<(u64, u64), AttitudeCommand>,
    seen_commands: std::collections::BTreeSet<u64>,
    maps: BTreeMap<u64, Box<TerrainMap>>,
    done: bool,
}

impl Ahead {
    fn new(reader: LogReader<std::io::BufReader<std::fs::File>>) -> Self {
        Self {
            reader,
            frames: BTreeMap::new(),
            setpoints: BTreeMap::new(),
            commands: BTreeMap::new(),
            seen_commands: std::collections::BTreeSet::new(),
            maps: BTreeMap::new(),
            done: false,
        }
    }

    /// Reads on until the frames reach [`super::WINDOW`] ticks past the next one, or the end.
    fn fill(&mut self) {
        while !self.done {
            let ahead = match (self.frames.first_key_value(), self.frames.last_key_value()) {
                (Some((a, _)), Some((b, _))) => b - a,
                _ => 0,
            };
            if ahead >= super::WINDOW {
                return;
            }
            match self.reader.next_record() {
                Some(r) => self.take(&r),
                None => self.done = true,
            }
        }
    }

    fn take(&mut self, r: &Record) {
        if r.topic == RawFrame::ID.tag() {
            if let Some(f) = from_bytes::<RawFrame>(&r.payload) {
                self.frames.insert(f.env.seq, f);
            }
        } else if r.topic == Setpoints::ID.tag() {
            if let Some(s) = from_bytes::<Setpoints>(&r.payload) {
                self.setpoints.insert(s.env.seq, s);
            }
        } else if r.topic == AttitudeCommand::ID.tag() {
            if let Some(c) = from_bytes::<AttitudeCommand>(&r.payload)
                && self.seen_commands.insert(c.command_id)
            {
                self.commands.insert((c.issued_ns, c.command_id), c);
                while self.seen_commands.len() > super::MAX_COMMANDS {
                    self.seen_commands.pop_first();
                }
            }
        } else if r.topic == TerrainMap::ID.tag()
            && let Some(m) = from_bytes_boxed::<TerrainMap>(&r.payload)
        {
            self.maps.insert(m.published_ns, m);
        }
    }

    /// Lets go of the recorded setpoints of ticks before `seq` (their answers are in).
    fn forget_before(&mut self, seq: u64) {
        while self
            .setpoints
            .first_key_value()
            .is_some_and(|(&k, _)| k < seq)
        {
            self.setpoints.pop_first();
        }
    }
}

/// Re-injects the log at `path` into a live group; see the module doc.
pub fn live(path: &Path, speed: f64, report_dir: &Path, rules: &Rules) -> Result<LiveReport> {
    if !(speed.is_finite() && speed > 0.0 && speed <= 100.0) {
        bail!("--speed {speed}: must be a finite factor in (0, 100]");
    }
    let (header, reader) = LogReader::open(path)?;
    std::fs::create_dir_all(report_dir.join("logs"))
        .with_context(|| format!("creating {}", report_dir.display()))?;
    let (rig, _) = rig_of(&header, path)?;
    let mut ahead = Ahead::new(reader);
    ahead.fill();
    let first_tick = ahead
        .frames
        .values()
        .next()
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
        let check = |sp: &Setpoints, rep: &mut LiveReport, recorded: &BTreeMap<u64, Setpoints>| {
            rep.setpoints += 1;
            if let Some(want) = recorded.get(&sp.env.seq) {
                if same_output(*sp, *want).is_none() {
                    rep.identical += 1;
                } else if rep.first_difference.is_none() {
                    rep.first_difference = Some(sp.env.seq);
                }
            }
        };
        while let Some((_, f)) = ahead.frames.pop_first() {
            let due = at(f.env.stamps.tick_ns);
            while let Some(e) = ahead.commands.first_entry() {
                if at(e.key().0) > due {
                    break;
                }
                let mut c = e.remove();
                c.source = source::REPLAY;
                cmd_pub.publish(&c)?;
            }
            // Each map when it was published, as it was (its publish time is its name).
            while let Some(e) = ahead.maps.first_entry() {
                if at(*e.key()) > due {
                    break;
                }
                let m = e.remove();
                map_pub.publish_in_place(|x| *x = *m)?;
            }
            let now = monotonic_ns();
            if due > now {
                std::thread::sleep(Duration::from_nanos(due - now));
            }
            frames_pub.publish_with(|x| {
                *x = f;
                x.env.stamps = Stamps {
                    tick_ns: due,
                    emulator_pub_ns: monotonic_ns(),
                    ..Stamps::default()
                };
            })?;
            rep.frames += 1;
            while let Some(sp) = sp_sub.try_recv()? {
                check(&sp, &mut rep, &ahead.setpoints);
            }
            ahead.forget_before(f.env.seq.saturating_sub(super::WINDOW));
            ahead.fill();
        }
        std::thread::sleep(Duration::from_millis(50));
        while let Some(sp) = sp_sub.try_recv()? {
            check(&sp, &mut rep, &ahead.setpoints);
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
