//! `minslip replay LOG`: re-runs the foot-estimator, solver and trajectory logic offline on
//! the recorded inputs and checks that their outputs are byte-identical to the recorded ones
//! (stamps aside: they are measurements, not outputs), reporting the first difference.
//! `minslip log LOG`: a summary of a log, and a topic exported to CSV.
//!
//! Each stage is replayed from its own recorded inputs, so a difference points at one stage.
//! What the live services saw beside their main input is in their outputs: the command in force
//! (`command_id`) and, for the solver, whether its tick's sample was there (`refusal`); time is
//! the recorded receive stamp.

use crate::cli::{LogArgs, ReplayArgs};
use crate::record::{Log, TOPICS, bytes_of, read};
use anyhow::{Context, Result, bail};
use minslip_foot_estimator::Estimator;
use minslip_messages::Stamps;
use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::leg_targets::{LegTargets, refusal};
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::sensor_sample::SensorSample;
use minslip_messages::setpoints::Setpoints;
use minslip_msza_solver::Solver;
use minslip_rig::Rig;
use minslip_trajectory::Generator;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// One stage's replay.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct StageReplay {
    /// Stage.
    pub stage: &'static str,
    /// Outputs compared.
    pub compared: u64,
    /// Byte-identical ones.
    pub identical: u64,
    /// Recorded inputs without a recorded output (or the reverse), skipped.
    pub unmatched: u64,
    /// The first differing sample: (seq, first differing byte offset).
    pub first_difference: Option<(u64, usize)>,
}

/// The replay report.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ReplayReport {
    /// Log file.
    pub log: String,
    /// Rig.
    pub rig: String,
    /// Per stage.
    pub stages: Vec<StageReplay>,
    /// True when every compared output was identical.
    pub identical: bool,
}

fn by_seq<T: Copy>(v: Vec<T>, seq: impl Fn(&T) -> u64) -> BTreeMap<u64, T> {
    v.into_iter().map(|x| (seq(&x), x)).collect()
}

fn zero_stamps<T: Copy>(mut v: T, stamps: impl Fn(&mut T) -> &mut Stamps) -> T {
    *stamps(&mut v) = Stamps::default();
    v
}

fn first_diff(a: &[u8], b: &[u8]) -> Option<usize> {
    a.iter()
        .zip(b)
        .position(|(x, y)| x != y)
        .or(if a.len() == b.len() {
            None
        } else {
            Some(a.len().min(b.len()))
        })
}

fn compare<T: Copy>(
    st: &mut StageReplay,
    seq: u64,
    got: T,
    want: T,
    stamps: impl Fn(&mut T) -> &mut Stamps + Copy,
) {
    st.compared += 1;
    let (g, w) = (zero_stamps(got, stamps), zero_stamps(want, stamps));
    match first_diff(bytes_of(&g), bytes_of(&w)) {
        None => st.identical += 1,
        Some(off) => {
            if st.first_difference.is_none() {
                st.first_difference = Some((seq, off));
            }
        }
    }
}

/// Replays one stage: for every recorded input (by tick) with a recorded output, `run`
/// computes the output afresh (given the tick, the input and the recorded output, whose
/// metadata says what else the live stage saw) and it is compared with the recorded one.
fn replay_stage<I, O: Copy + Default>(
    stage: &'static str,
    inputs: &BTreeMap<u64, I>,
    outputs: &BTreeMap<u64, O>,
    stamps: fn(&mut O) -> &mut Stamps,
    mut run: impl FnMut(u64, &I, &O, &mut O),
) -> StageReplay {
    let mut st = StageReplay {
        stage,
        compared: 0,
        identical: 0,
        unmatched: 0,
        first_difference: None,
    };
    for (seq, input) in inputs {
        let Some(want) = outputs.get(seq) else {
            st.unmatched += 1;
            continue;
        };
        let mut got = O::default();
        run(*seq, input, want, &mut got);
        compare(&mut st, *seq, got, *want, stamps);
    }
    st
}

/// Replays a log offline.
pub fn replay(path: &Path) -> Result<ReplayReport> {
    let log: Log = read(path)?;
    let rig = Rig::parse(
        &log.header.rig_text,
        Path::new(&format!("<log>/{}.toml", log.header.rig)),
    )?;
    let commands: BTreeMap<u64, AttitudeCommand> = log
        .samples::<AttitudeCommand>(5)
        .into_iter()
        .map(|c| (c.command_id, c))
        .collect();
    let samples = by_seq(log.samples::<SensorSample>(1), |s| s.seq);
    let estimates = by_seq(log.samples::<FootEstimate>(2), |e| e.seq);
    let targets = by_seq(log.samples::<LegTargets>(3), |l| l.seq);
    let setpoints = by_seq(log.samples::<Setpoints>(4), |s| s.seq);

    let mut est = Estimator::new(&rig);
    let st_e = replay_stage(
        "foot-estimator",
        &samples,
        &estimates,
        |x: &mut FootEstimate| &mut x.stamps,
        |_, s, want, got| {
            if let Some(c) = commands.get(&want.command_id) {
                est.set_target(c);
            }
            est.on_sample(s, want.stamps.estimator_recv_ns, got);
        },
    );
    let mut solver = Solver::new(&rig);
    let st_s = replay_stage(
        "msza-solver",
        &estimates,
        &targets,
        |x: &mut LegTargets| &mut x.stamps,
        |seq, e, want, got| {
            if want.refusal != refusal::NO_SAMPLE
                && let Some(s) = samples.get(&seq)
            {
                solver.on_sample(s);
            }
            if want.command_id != solver.command().command_id
                && let Some(c) = commands.get(&want.command_id)
            {
                solver.on_command(c);
            }
            solver.on_estimate(e, want.stamps.solver_recv_ns, got);
        },
    );
    let mut generator = Generator::new(&rig);
    let st_t = replay_stage(
        "trajectory",
        &targets,
        &setpoints,
        |x: &mut Setpoints| &mut x.stamps,
        |_, l, want, got| {
            generator.on_targets(l, want.stamps.trajectory_recv_ns, got);
        },
    );
    let stages = vec![st_e, st_s, st_t];
    let identical = stages
        .iter()
        .all(|s| s.compared > 0 && s.identical == s.compared);
    Ok(ReplayReport {
        log: path.display().to_string(),
        rig: rig.name,
        stages,
        identical,
    })
}

/// `minslip replay`.
pub fn main(a: &ReplayArgs) -> Result<u8> {
    if a.live {
        let dir = a
            .report_dir
            .clone()
            .unwrap_or_else(|| a.log.with_extension("live"));
        let r = live(&a.log, a.speed, &dir)?;
        let mut out = std::io::stdout().lock();
        if a.json {
            crate::report::write_json(&mut out, &r)?;
        } else {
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
        }
        return Ok(0);
    }
    let r = replay(&a.log)?;
    let mut out = std::io::stdout().lock();
    if a.json {
        crate::report::write_json(&mut out, &r)?;
    } else {
        writeln!(out, "replay of {} (rig {})", r.log, r.rig)?;
        for s in &r.stages {
            let diff = s.first_difference.map_or_else(
                || "none".to_string(),
                |(seq, off)| format!("tick {seq}, byte {off}"),
            );
            writeln!(
                out,
                "  {:<15} compared {:>7}  identical {:>7}  unmatched {:>4}  first difference: {diff}",
                s.stage, s.compared, s.identical, s.unmatched
            )?;
        }
        writeln!(
            out,
            "{}",
            if r.identical {
                "outputs byte-identical"
            } else {
                "OUTPUTS DIFFER"
            }
        )?;
    }
    Ok(if r.identical { 0 } else { 4 })
}

/// Per-topic counts of a log.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TopicSummary {
    /// Topic.
    pub topic: &'static str,
    /// Samples.
    pub samples: u64,
    /// Lowest and highest tick (loop topics).
    pub seq_range: Option<(u64, u64)>,
    /// Ticks missing between them.
    pub gaps: u64,
}

fn seqs(log: &Log, tag: u8) -> Vec<u64> {
    let mut v: Vec<u64> = match tag {
        0 => log.samples::<RawFrame>(0).iter().map(|x| x.seq).collect(),
        1 => log
            .samples::<SensorSample>(1)
            .iter()
            .map(|x| x.seq)
            .collect(),
        2 => log
            .samples::<FootEstimate>(2)
            .iter()
            .map(|x| x.seq)
            .collect(),
        3 => log.samples::<LegTargets>(3).iter().map(|x| x.seq).collect(),
        4 => log.samples::<Setpoints>(4).iter().map(|x| x.seq).collect(),
        _ => Vec::new(),
    };
    v.sort_unstable();
    v.dedup();
    v
}

/// Summary of a log.
pub fn summary(log: &Log) -> Vec<TopicSummary> {
    TOPICS
        .iter()
        .enumerate()
        .map(|(tag, topic)| {
            let s = seqs(log, tag as u8);
            let range = s.first().zip(s.last()).map(|(a, b)| (*a, *b));
            let gaps = range.map_or(0, |(a, b)| (b - a + 1).saturating_sub(s.len() as u64));
            TopicSummary {
                topic,
                samples: log.records.iter().filter(|r| r.topic == tag as u8).count() as u64,
                seq_range: range,
                gaps,
            }
        })
        .collect()
}

/// A CSV row of a frame or sample: seq, tick, pitch, roll, lengths, forces.
type FrameRow = (u64, u64, f64, f64, Vec<f64>, Vec<f64>);

fn csv(log: &Log, topic: &str, w: &mut impl Write) -> Result<()> {
    let n = (log.header.rig_text.matches("[[legs]]").count()).max(1);
    let cols = |w: &mut dyn Write, name: &str| -> std::io::Result<()> {
        for i in 0..n {
            write!(w, ",{name}{i}")?;
        }
        Ok(())
    };
    let vals = |w: &mut dyn Write, v: &[f64]| -> std::io::Result<()> {
        for x in &v[..n.min(v.len())] {
            write!(w, ",{x}")?;
        }
        Ok(())
    };
    match topic {
        "raw_frame" | "sensor_sample" => {
            write!(w, "seq,tick_ns,pitch_rad,roll_rad")?;
            cols(w, "length_m")?;
            cols(w, "normal_force_n")?;
            writeln!(w)?;
            let rows: Vec<FrameRow> = if topic == "raw_frame" {
                log.samples::<RawFrame>(0)
                    .iter()
                    .map(|f| {
                        (
                            f.seq,
                            f.stamps.tick_ns,
                            f.pitch_rad,
                            f.roll_rad,
                            f.length_m.to_vec(),
                            f.normal_force_n.to_vec(),
                        )
                    })
                    .collect()
            } else {
                log.samples::<SensorSample>(1)
                    .iter()
                    .map(|f| {
                        (
                            f.seq,
                            f.stamps.tick_ns,
                            f.pitch_rad,
                            f.roll_rad,
                            f.length_m.to_vec(),
                            f.normal_force_n.to_vec(),
                        )
                    })
                    .collect()
            };
            for (seq, tick, p, r, l, f) in rows {
                write!(w, "{seq},{tick},{p},{r}")?;
                vals(w, &l)?;
                vals(w, &f)?;
                writeln!(w)?;
            }
        }
        "foot_estimate" => {
            write!(w, "seq,valid,non_slip_foot,command_id")?;
            cols(w, "pitch_slope_rad")?;
            cols(w, "roll_slope_rad")?;
            writeln!(w)?;
            for e in log.samples::<FootEstimate>(2) {
                write!(
                    w,
                    "{},{},{},{}",
                    e.seq, e.valid, e.non_slip_foot, e.command_id
                )?;
                vals(w, &e.pitch_slope_rad)?;
                vals(w, &e.roll_slope_rad)?;
                writeln!(w)?;
            }
        }
        "leg_targets" => {
            write!(w, "seq,valid,plan_id,command_id,refusal,non_slip_foot")?;
            cols(w, "target_m")?;
            writeln!(w)?;
            for l in log.samples::<LegTargets>(3) {
                write!(
                    w,
                    "{},{},{},{},{},{}",
                    l.seq, l.valid, l.plan_id, l.command_id, l.refusal, l.non_slip_foot
                )?;
                vals(w, &l.target_m)?;
                writeln!(w)?;
            }
        }
        "setpoints" => {
            write!(w, "seq,valid,tick_ns")?;
            cols(w, "length_m")?;
            writeln!(w)?;
            for s in log.samples::<Setpoints>(4) {
                write!(w, "{},{},{}", s.seq, s.valid, s.stamps.tick_ns)?;
                vals(w, &s.length_m)?;
                writeln!(w)?;
            }
        }
        "attitude_command" => {
            writeln!(w, "command_id,issued_ns,pitch_rad,roll_rad")?;
            for c in log.samples::<AttitudeCommand>(5) {
                writeln!(
                    w,
                    "{},{},{},{}",
                    c.command_id, c.issued_ns, c.pitch_rad, c.roll_rad
                )?;
            }
        }
        other => bail!(
            "--topic '{other}': expected one of raw_frame, sensor_sample, foot_estimate, leg_targets, setpoints, attitude_command"
        ),
    }
    Ok(())
}

/// `minslip log`.
pub fn log_main(a: &LogArgs) -> Result<u8> {
    let log = read(&a.log)?;
    let mut out = std::io::stdout().lock();
    if let Some(topic) = &a.topic {
        match &a.csv {
            Some(p) => {
                let mut f = std::io::BufWriter::new(
                    std::fs::File::create(p).with_context(|| format!("{}", p.display()))?,
                );
                csv(&log, topic, &mut f)?;
                f.flush()?;
            }
            None => csv(&log, topic, &mut out)?,
        }
        return Ok(0);
    }
    let h = &log.header;
    writeln!(
        out,
        "{}: minslip log v{} (minslip {}), rig {}, scenario {}, transport {}",
        a.log.display(),
        h.version,
        h.minslip,
        h.rig,
        h.scenario,
        h.transport
    )?;
    for (svc, cpus, sched, prio) in &h.placement {
        writeln!(out, "  {svc:<18} cpus {cpus:?} {sched} {prio}")?;
    }
    writeln!(
        out,
        "{} records{}",
        log.records.len(),
        if log.torn_bytes > 0 {
            format!(", {} bytes of a torn last record ignored", log.torn_bytes)
        } else {
            String::new()
        }
    )?;
    for s in summary(&log) {
        let range = s
            .seq_range
            .map_or_else(|| "-".to_string(), |(a, b)| format!("ticks {a}..{b}"));
        writeln!(
            out,
            "  {:<17} {:>8} samples  {range}  gaps {}",
            s.topic, s.samples, s.gaps
        )?;
    }
    Ok(0)
}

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

/// Re-injects the recorded raw frames (and commands) into a live group of the four chain
/// services, at the recorded pace divided by `speed`, in place of the emulator, and compares
/// the setpoints the group answers with to the recorded ones. Timing-dependent decisions
/// (stale samples) may differ from the recording: the report counts what is identical.
pub fn live(path: &Path, speed: f64, report_dir: &Path) -> Result<LiveReport> {
    use crate::run::{Group, RunOptions, spawn_service};
    use minslip_messages::status::Status;
    use minslip_rig::{SERVICES, Transport as TransportKind};
    use minslip_transport::clock::monotonic_ns;
    use minslip_transport::iox::Iox;
    use minslip_transport::{Publish, Subscribe, Transport, cleanup};
    use std::time::{Duration, Instant};
    if !(speed.is_finite() && speed > 0.0 && speed <= 100.0) {
        bail!("--speed {speed}: must be a finite factor in (0, 100]");
    }
    let log = read(path)?;
    std::fs::create_dir_all(report_dir.join("logs"))
        .with_context(|| format!("creating {}", report_dir.display()))?;
    let rig_file = report_dir.join("rig.toml");
    std::fs::write(&rig_file, &log.header.rig_text)?;
    let rig = Rig::load(&rig_file)?;
    let mut frames = log.samples::<RawFrame>(0);
    frames.sort_by_key(|f| f.seq);
    let recorded: BTreeMap<u64, Setpoints> = by_seq(log.samples::<Setpoints>(4), |s| s.seq);
    let mut commands = log.samples::<AttitudeCommand>(5);
    commands.sort_by_key(|c| c.command_id);
    commands.dedup_by_key(|c| c.command_id);
    let first_tick = frames
        .first()
        .map(|f| f.stamps.tick_ns)
        .context("the log has no raw frames")?;
    let opts = RunOptions {
        rig,
        scenario: minslip_rig::scenario::Scenario::level(),
        duration_s: 1.0,
        report_dir: report_dir.to_path_buf(),
        transport: TransportKind::Iceoryx2,
        record: false,
        floor: false,
    };
    let prefix = cleanup::run_prefix(crate::run::PREFIX_TAG, std::process::id(), monotonic_ns());
    let result = (|| -> Result<LiveReport> {
        let t = Iox::<iceoryx2::prelude::ipc::Service>::new("minslip-replay", &prefix)?;
        let mut status = t.subscriber::<Status>()?;
        let mut frames_pub = t.publisher::<RawFrame>()?;
        let mut cmd_pub = t.publisher::<AttitudeCommand>()?;
        let mut sp_sub = t.side_subscriber::<Setpoints>()?;
        let exe = std::env::current_exe()?;
        let mut group = Group {
            children: Vec::new(),
        };
        for name in &SERVICES[1..] {
            let logf = report_dir.join("logs").join(format!("{name}.log"));
            group
                .children
                .push((name, spawn_service(&exe, name, &opts, &prefix, &logf)?));
        }
        let mut ready = [false; 5];
        ready[0] = true;
        let t0 = Instant::now();
        while !ready.iter().all(|r| *r) {
            if t0.elapsed() > crate::run::READY_TIMEOUT {
                bail!("services not ready for the live replay");
            }
            status.wait(Duration::from_millis(10))?;
            while let Some(s) = status.try_recv()? {
                if (s.service as usize) < 5 {
                    ready[s.service as usize] = true;
                }
            }
        }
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
        let mut next_cmd = 0;
        let check = |sp: &Setpoints, rep: &mut LiveReport| {
            rep.setpoints += 1;
            if let Some(want) = recorded.get(&sp.seq) {
                let (g, w) = (
                    zero_stamps(*sp, |x: &mut Setpoints| &mut x.stamps),
                    zero_stamps(*want, |x: &mut Setpoints| &mut x.stamps),
                );
                if bytes_of(&g) == bytes_of(&w) {
                    rep.identical += 1;
                } else if rep.first_difference.is_none() {
                    rep.first_difference = Some(sp.seq);
                }
            }
        };
        for f in &frames {
            let due = at(f.stamps.tick_ns);
            while next_cmd < commands.len() && at(commands[next_cmd].issued_ns) <= due {
                cmd_pub.publish(&commands[next_cmd])?;
                next_cmd += 1;
            }
            let now = monotonic_ns();
            if due > now {
                std::thread::sleep(Duration::from_nanos(due - now));
            }
            frames_pub.publish_with(|x| {
                *x = *f;
                x.stamps = Stamps {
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
        group.stop();
        Ok(rep)
    })();
    let _ = cleanup::remove_dead_nodes(&prefix);
    cleanup::remove_shm_files(&prefix);
    result
}
