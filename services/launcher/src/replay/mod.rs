//! `minslip replay LOG`: re-runs the foot-estimator, solver and trajectory logic offline on
//! the recorded inputs and checks that their outputs are byte-identical to the recorded ones
//! (stamps aside: they are measurements, not outputs), reporting the first difference.
//! [`live`]: the same inputs re-injected into a live group. [`log`]: `minslip log`.
//!
//! Each stage is replayed from its own recorded inputs with the node runtime's own
//! [`stage_output`], so a difference points at one stage. What a live stage saw beside its
//! input is in its outputs: the command in force (`command_id`), and the receive time (the
//! recorded receive stamp).

mod csv;
pub mod live;
pub mod log;
pub mod mcap;

use crate::cli::ReplayArgs;
use anyhow::{Result, bail};
use minslip_foot_estimator::{Estimator, WithMap};
use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::leg_targets::LegTargets;
use minslip_messages::sensor_sample::SensorSample;
use minslip_messages::setpoints::Setpoints;
use minslip_messages::terrain_map::TerrainMap;
use minslip_messages::{LoopSample, Stamps, Topic};
use minslip_msza_solver::{Solver, WithMaps};
use minslip_node::{StageLogic, stage_output};
use minslip_record::{Log, bytes_of, read};
use minslip_rig::Rig;
use minslip_trajectory::Generator;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// How many recorded outputs a replay names one by one when it could not compare them.
pub const NAMED: usize = 10;

/// A recorded output that could not be compared, and why.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Unchecked {
    /// Its tick.
    pub seq: u64,
    /// Why: `no-input` (the input of its tick is not in the log), `no-map` (the terrain map it
    /// was computed with is not in the log).
    pub reason: &'static str,
}

/// One stage's replay.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct StageReplay {
    /// Stage.
    pub stage: &'static str,
    /// Outputs compared.
    pub compared: u64,
    /// Byte-identical ones.
    pub identical: u64,
    /// Recorded inputs without a recorded output (the run ended, or the output was lost).
    pub unmatched: u64,
    /// Recorded outputs that could not be compared: a replay with any is partial.
    pub unchecked: u64,
    /// The first [`NAMED`] of them, by tick.
    pub unchecked_first: Vec<Unchecked>,
    /// The first differing sample: (seq, first differing byte offset).
    pub first_difference: Option<(u64, usize)>,
}

impl StageReplay {
    fn uncheck(&mut self, seq: u64, reason: &'static str) {
        self.unchecked += 1;
        if self.unchecked_first.len() < NAMED {
            self.unchecked_first.push(Unchecked { seq, reason });
        }
    }
}

/// A replay's verdict (JSON `verdict`).
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// Every recorded output was compared and is identical, the log undamaged.
    Identical,
    /// Some compared output differs (exit 4).
    Differ,
    /// What was compared is identical, but outputs went unchecked or the log is damaged
    /// (exit 5: a partial replay is never "identical").
    Partial,
    /// Outputs differ, but the log was written by another minslip version, whose stages may
    /// compute otherwise: identity is promised only within one version (exit 5).
    VersionMismatch,
}

/// Where a replay's rig came from (JSON `rig_from`).
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum RigFrom {
    /// The checked rig the run ran, edits included (the log header's snapshot).
    Snapshot,
    /// The rig text the log recorded, parsed again (a log of another version, or one
    /// written before snapshots).
    RigText,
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
    /// True only when every recorded output was compared and is identical and nothing of the
    /// log was skipped.
    pub identical: bool,
    /// What the replay found.
    pub verdict: Verdict,
    /// The minslip version that wrote the log.
    pub recorded_by: String,
    /// Where the rig came from.
    pub rig_from: RigFrom,
    /// What the reader skipped (damaged chunks or records, with their offsets).
    pub damage: Vec<minslip_record::Damage>,
}

/// The samples of `T` by tick.
fn by_seq<T: LoopSample>(log: &Log) -> BTreeMap<u64, T> {
    log.samples::<T>()
        .into_iter()
        .map(|x| (x.env().seq, x))
        .collect()
}

/// The output without what the runtime measured: the stamps, and the flags (which say, for
/// one, which output was its stage's first).
fn without_stamps<T: LoopSample>(mut v: T) -> T {
    v.env_mut().stamps = Stamps::default();
    v.env_mut().flags = 0;
    v
}

/// The first byte at which `a` and `b` differ.
pub fn first_diff(a: &[u8], b: &[u8]) -> Option<usize> {
    a.iter()
        .zip(b)
        .position(|(x, y)| x != y)
        .or((a.len() != b.len()).then(|| a.len().min(b.len())))
}

/// Whether `got` and `want` are the same bytes once their stamps are set aside.
pub fn same_output<T: LoopSample>(got: T, want: T) -> Option<usize> {
    first_diff(
        bytes_of(&without_stamps(got)),
        bytes_of(&without_stamps(want)),
    )
}

/// Replays one stage: for every recorded input (by tick) with a recorded output, `prepare`
/// sets up what the live stage saw beside the input (the command in force, the terrain map),
/// then the runtime's `stage_output` computes the output afresh at the recorded receive time.
/// A recorded output without its input, or whose `prepare` cannot be done (the map it names
/// is not in the log: lost to damage), is unchecked, and named; never a difference, never
/// identical.
fn replay_stage<I: LoopSample, O: LoopSample, L: StageLogic<I, O>>(
    logic: &mut L,
    inputs: &BTreeMap<u64, I>,
    outputs: &BTreeMap<u64, O>,
    mut prepare: impl FnMut(&mut L, &O) -> bool,
) -> StageReplay {
    let mut st = StageReplay {
        stage: O::NAME,
        compared: 0,
        identical: 0,
        unmatched: 0,
        unchecked: 0,
        unchecked_first: Vec::new(),
        first_difference: None,
    };
    for seq in outputs.keys().filter(|s| !inputs.contains_key(s)) {
        st.uncheck(*seq, "no-input");
    }
    for (seq, input) in inputs {
        let Some(want) = outputs.get(seq) else {
            st.unmatched += 1;
            continue;
        };
        if !prepare(logic, want) {
            st.uncheck(*seq, "no-map");
            continue;
        }
        let recv = want.env().stamps.received(I::HOP);
        let got = stage_output::<I, O, L>(logic, input, recv);
        st.compared += 1;
        match same_output(got, *want) {
            None => st.identical += 1,
            Some(off) => {
                if st.first_difference.is_none() {
                    st.first_difference = Some((*seq, off));
                }
            }
        }
    }
    st
}

/// The rig a log was recorded with: the run's own snapshot when this version wrote the log,
/// else its rig text parsed again (another version's snapshot does not decode here, nor does
/// one of this version string whose rig layout has changed since: [`foreign`] says so).
pub fn rig_of(log: &Log, path: &Path) -> Result<(Rig, RigFrom)> {
    let h = &log.header;
    if let Some(s) = h
        .rig_snapshot
        .as_deref()
        .filter(|_| h.minslip == minslip_rig::snapshot::MINSLIP_VERSION)
    {
        let at = Path::new(&format!("<log {}>", path.display())).join("rig.snapshot");
        match Rig::from_snapshot(s, &at) {
            Ok(rig) => return Ok((rig, RigFrom::Snapshot)),
            Err(minslip_rig::snapshot::SnapshotError::Decode { .. }) => {}
            Err(e) => return Err(e.into()),
        }
    }
    let rig = Rig::parse_recorded(
        &h.rig_text,
        &Path::new(&format!("<log {}>", path.display())).join(format!("{}.toml", h.rig)),
        &h.rig_files,
    )?;
    Ok((rig, RigFrom::RigText))
}

/// Whether another minslip version wrote the log: another version string, samples in a
/// layout older than this one's (read as today's), or a rig snapshot this one cannot decode
/// (`rig_from`: it fell back to the rig text).
pub fn foreign(log: &Log, rig_from: RigFrom) -> bool {
    log.header.minslip != minslip_rig::snapshot::MINSLIP_VERSION
        || log.upgraded > 0
        || (log.header.rig_snapshot.is_some() && rig_from == RigFrom::RigText)
}

/// Replays a log offline.
pub fn replay(path: &Path) -> Result<ReplayReport> {
    let log = read(path)?;
    let (rig, rig_from) = rig_of(&log, path)?;
    let commands: BTreeMap<u64, AttitudeCommand> = log
        .samples::<AttitudeCommand>()
        .into_iter()
        .map(|c| (c.command_id, c))
        .collect();
    let samples = by_seq::<SensorSample>(&log);
    let estimates = by_seq::<FootEstimate>(&log);
    let targets = by_seq::<LegTargets>(&log);
    let setpoints = by_seq::<Setpoints>(&log);
    for (name, n) in [
        (SensorSample::NAME, samples.len()),
        (FootEstimate::NAME, estimates.len()),
        (LegTargets::NAME, targets.len()),
        (Setpoints::NAME, setpoints.len()),
    ] {
        if n == 0 {
            bail!(
                "{}: nothing to replay: the log has no {name} samples ({} records in all)",
                path.display(),
                log.records.len()
            );
        }
    }
    // The maps the estimator saw (and the solver checked a walk's steps on), by the publish
    // time the estimates name them by.
    let maps: BTreeMap<u64, Box<TerrainMap>> = log
        .boxed_samples::<TerrainMap>()
        .into_iter()
        .map(|m| (m.published_ns, m))
        .collect();
    let mut est = WithMap {
        est: Estimator::new(&rig),
        map: None,
    };
    let st_e = replay_stage(&mut est, &samples, &estimates, |est, want| {
        if let Some(c) = commands.get(&want.command_id) {
            est.est.set_target(c);
        }
        est.map = maps.get(&want.map_published_ns).map(|m| &**m);
        want.map_published_ns == 0 || est.map.is_some()
    });
    let mut solver = WithMaps {
        solver: Solver::new(&rig),
        maps: &maps,
    };
    let st_s = replay_stage(&mut solver, &estimates, &targets, |s, want| {
        if want.command_id != s.solver.command().command_id
            && let Some(c) = commands.get(&want.command_id)
        {
            s.solver.set_command(c);
        }
        true
    });
    let mut generator = Generator::new(&rig);
    let st_t = replay_stage(&mut generator, &targets, &setpoints, |_, _| true);
    let mut stages = vec![st_e, st_s, st_t];
    for s in &mut stages {
        s.unchecked_first.sort_by_key(|u| u.seq);
    }
    let verdict = if stages.iter().any(|s| s.identical < s.compared) {
        if foreign(&log, rig_from) {
            Verdict::VersionMismatch
        } else {
            Verdict::Differ
        }
    } else if stages.iter().any(|s| s.unchecked > 0 || s.compared == 0) || !log.damage.is_empty() {
        Verdict::Partial
    } else {
        Verdict::Identical
    };
    Ok(ReplayReport {
        log: path.display().to_string(),
        rig: rig.name,
        stages,
        identical: verdict == Verdict::Identical,
        verdict,
        recorded_by: log.header.minslip.clone(),
        rig_from,
        damage: log.damage,
    })
}

/// `minslip replay`.
pub fn main(a: &ReplayArgs) -> Result<u8> {
    if a.live {
        return live::main(a);
    }
    let r = replay(&a.log)?;
    crate::output::emit(a.json, &r, print_replay)?;
    Ok(match r.verdict {
        Verdict::Identical => 0,
        Verdict::Differ => crate::EXIT_DIFFER,
        Verdict::Partial | Verdict::VersionMismatch => crate::EXIT_GOAL,
    })
}

/// `minslip replay`'s human view.
fn print_replay(out: &mut impl Write, r: &ReplayReport) -> std::io::Result<()> {
    writeln!(
        out,
        "replay of {} (rig {}, written by minslip {}, rig from its {})",
        r.log,
        r.rig,
        r.recorded_by,
        match r.rig_from {
            RigFrom::Snapshot => "snapshot",
            RigFrom::RigText => "rig text",
        }
    )?;
    for s in &r.stages {
        let diff = s.first_difference.map_or_else(
            || "none".to_string(),
            |(seq, off)| format!("tick {seq}, byte {off}"),
        );
        writeln!(
            out,
            "  {:<15} compared {:>7}  identical {:>7}  unmatched {:>4}  unchecked {:>5}  first difference: {diff}",
            s.stage, s.compared, s.identical, s.unmatched, s.unchecked
        )?;
        if s.unchecked > 0 {
            let named: Vec<String> = s
                .unchecked_first
                .iter()
                .map(|u| format!("tick {} ({})", u.seq, u.reason))
                .collect();
            writeln!(
                out,
                "    not compared: {}{}",
                named.join(", "),
                if s.unchecked as usize > named.len() {
                    format!(" and {} more", s.unchecked as usize - named.len())
                } else {
                    String::new()
                }
            )?;
        }
    }
    for d in &r.damage {
        writeln!(out, "  {}", log::damage_line(d))?;
    }
    let unchecked: u64 = r.stages.iter().map(|s| s.unchecked).sum();
    match r.verdict {
        Verdict::Identical => writeln!(out, "outputs byte-identical")?,
        Verdict::Differ => writeln!(out, "OUTPUTS DIFFER")?,
        Verdict::VersionMismatch if r.recorded_by == minslip_rig::snapshot::MINSLIP_VERSION => {
            writeln!(
                out,
                "VERSION MISMATCH: outputs differ from a log an earlier build of minslip {} wrote, its samples or its rig in an older layout (identity holds within one build)",
                r.recorded_by
            )?
        }
        Verdict::VersionMismatch => writeln!(
            out,
            "VERSION MISMATCH: outputs differ from a log minslip {} wrote; this is {} (identity holds within one version)",
            r.recorded_by,
            minslip_rig::snapshot::MINSLIP_VERSION
        )?,
        Verdict::Partial => writeln!(
            out,
            "PARTIAL REPLAY: {unchecked} recorded outputs not compared{}; those compared are identical",
            if r.damage.is_empty() {
                String::new()
            } else {
                format!(", damaged parts of the log skipped: {}", r.damage.len())
            }
        )?,
    }
    Ok(())
}
