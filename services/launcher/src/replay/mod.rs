//! `minslip replay LOG`: re-runs the foot-estimator, solver and trajectory logic offline on
//! the recorded inputs and checks that their outputs are byte-identical to the recorded ones
//! (stamps aside: they are measurements, not outputs), reporting the first difference.
//! [`live`]: the same inputs re-injected into a live group. [`log`]: `minslip log`.
//!
//! Each stage is replayed from its own recorded inputs with the node runtime's own
//! [`stage_output`], so a difference points at one stage. What a live stage saw beside its
//! input is in its outputs: the command in force (`command_id`), and the receive time (the
//! recorded receive stamp).
//!
//! The log is streamed, record by record, in bounded memory whatever its length: a stage
//! takes a tick once the log has gone [`WINDOW`] ticks past it (a tick's input, output,
//! command and map are recorded within milliseconds of each other), the maps are kept until
//! no estimate still to be taken can name them (at most [`MAX_MAPS`]), the commands by id (at
//! most [`MAX_COMMANDS`]).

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
use minslip_record::{Header, LogReader, Record, bytes_of, from_bytes, from_bytes_boxed};
use minslip_rig::Rig;
use minslip_trajectory::Generator;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// How many recorded outputs a replay names one by one when it could not compare them.
pub const NAMED: usize = 10;

/// Ticks a streaming replay stays behind the newest tick read before it takes one (4 s at
/// 1 kHz; the recorder writes a tick's samples within its 256-sample subscriber buffers).
pub const WINDOW: u64 = 4096;

/// Terrain maps a replay keeps at most (0.5 MB each).
pub const MAX_MAPS: usize = 64;

/// Commands a replay keeps at most, by id (the newest ids).
pub const MAX_COMMANDS: usize = 65_536;

/// A recorded output that could not be compared, and why.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Unchecked {
    /// Its tick.
    pub seq: u64,
    /// Why: `no-input` (the input of its tick is not in the log), `no-map` (the terrain map it
    /// was computed with is not in the log), `late` (recorded more than [`WINDOW`] ticks after
    /// the log had passed its tick).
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
    /// The replay's peak resident memory, MB (`VmHWM`; null where the kernel does not say):
    /// bounded whatever the log's length (see the module doc).
    pub peak_rss_mb: Option<f64>,
}

/// This process's peak resident set, MB, from `/proc/self/status`.
pub fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = s
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb / 1e3)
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

/// One stage's replay over a streamed log: its recorded inputs and outputs by tick until it
/// takes them, in tick order.
struct StageStream<I, O> {
    st: StageReplay,
    inputs: BTreeMap<u64, I>,
    outputs: BTreeMap<u64, O>,
    /// Every tick up to this one has been taken.
    taken: Option<u64>,
}

impl<I: LoopSample, O: LoopSample> StageStream<I, O> {
    fn new() -> Self {
        Self {
            st: StageReplay {
                stage: O::NAME,
                compared: 0,
                identical: 0,
                unmatched: 0,
                unchecked: 0,
                unchecked_first: Vec::new(),
                first_difference: None,
            },
            inputs: BTreeMap::new(),
            outputs: BTreeMap::new(),
            taken: None,
        }
    }

    fn is_taken(&self, seq: u64) -> bool {
        self.taken.is_some_and(|t| seq <= t)
    }

    fn input(&mut self, x: I) {
        let seq = x.env().seq;
        if self.is_taken(seq) {
            self.st.unmatched += 1;
        } else {
            self.inputs.insert(seq, x);
        }
    }

    fn output(&mut self, x: O) {
        let seq = x.env().seq;
        if self.is_taken(seq) {
            self.st.uncheck(seq, "late");
        } else {
            self.outputs.insert(seq, x);
        }
    }

    /// Takes every tick up to `through`, in order: for a recorded input with a recorded
    /// output, `prepare` sets up what the live stage saw beside the input (the command in
    /// force, the terrain map), then the runtime's `stage_output` computes the output afresh at
    /// the recorded receive time. A recorded output without its input, or whose `prepare`
    /// cannot be done (the map it names is not in the log: lost to damage), is unchecked, and
    /// named; never a difference, never identical. The last output taken is the result.
    fn take<L: StageLogic<I, O>>(
        &mut self,
        logic: &mut L,
        through: u64,
        mut prepare: impl FnMut(&mut L, &O) -> bool,
    ) -> Option<O> {
        let mut last = None;
        loop {
            let next = [self.inputs.keys().next(), self.outputs.keys().next()]
                .into_iter()
                .flatten()
                .min()
                .copied();
            let Some(seq) = next.filter(|&s| s <= through) else {
                return last;
            };
            self.taken = Some(seq);
            let input = self.inputs.remove(&seq);
            let Some(want) = self.outputs.remove(&seq) else {
                self.st.unmatched += 1;
                continue;
            };
            last = Some(want);
            let Some(input) = input else {
                self.st.uncheck(seq, "no-input");
                continue;
            };
            if !prepare(logic, &want) {
                self.st.uncheck(seq, "no-map");
                continue;
            }
            let recv = want.env().stamps.received(I::HOP);
            let got = stage_output::<I, O, L>(logic, &input, recv);
            self.st.compared += 1;
            match same_output(got, want) {
                None => self.st.identical += 1,
                Some(off) => {
                    if self.st.first_difference.is_none() {
                        self.st.first_difference = Some((seq, off));
                    }
                }
            }
        }
    }
}

/// A streaming replay's state: the three stages, their logic, and the side inputs they need.
struct Replayer {
    est: Estimator,
    solver: Solver,
    generator: Generator,
    e: StageStream<SensorSample, FootEstimate>,
    s: StageStream<FootEstimate, LegTargets>,
    t: StageStream<LegTargets, Setpoints>,
    commands: BTreeMap<u64, AttitudeCommand>,
    maps: BTreeMap<u64, Box<TerrainMap>>,
    /// The newest tick read.
    newest: u64,
    /// Records read, and those of each loop topic.
    records: u64,
    counts: [u64; 4],
    /// The map the last estimate taken named: a later one names it or a newer one (the
    /// estimator uses the newest map it has), so older ones can go.
    map_used: u64,
}

impl Replayer {
    fn new(rig: &Rig) -> Self {
        Self {
            est: Estimator::new(rig),
            solver: Solver::new(rig),
            generator: Generator::new(rig),
            e: StageStream::new(),
            s: StageStream::new(),
            t: StageStream::new(),
            commands: BTreeMap::new(),
            maps: BTreeMap::new(),
            newest: 0,
            records: 0,
            counts: [0; 4],
            map_used: 0,
        }
    }

    /// Takes one record of the log.
    fn offer(&mut self, r: &Record) {
        self.records += 1;
        let tag = r.topic;
        let seen = |seq: u64, k: usize, newest: &mut u64, counts: &mut [u64; 4]| {
            *newest = (*newest).max(seq);
            counts[k] += 1;
        };
        if tag == SensorSample::ID.tag() {
            if let Some(x) = from_bytes::<SensorSample>(&r.payload) {
                seen(x.env.seq, 0, &mut self.newest, &mut self.counts);
                self.e.input(x);
            }
        } else if tag == FootEstimate::ID.tag() {
            if let Some(x) = from_bytes::<FootEstimate>(&r.payload) {
                seen(x.env.seq, 1, &mut self.newest, &mut self.counts);
                self.e.output(x);
                self.s.input(x);
            }
        } else if tag == LegTargets::ID.tag() {
            if let Some(x) = from_bytes::<LegTargets>(&r.payload) {
                seen(x.env.seq, 2, &mut self.newest, &mut self.counts);
                self.s.output(x);
                self.t.input(x);
            }
        } else if tag == Setpoints::ID.tag() {
            if let Some(x) = from_bytes::<Setpoints>(&r.payload) {
                seen(x.env.seq, 3, &mut self.newest, &mut self.counts);
                self.t.output(x);
            }
        } else if tag == AttitudeCommand::ID.tag() {
            if let Some(c) = from_bytes::<AttitudeCommand>(&r.payload) {
                self.commands.insert(c.command_id, c);
                while self.commands.len() > MAX_COMMANDS {
                    self.commands.pop_first();
                }
            }
        } else if tag == TerrainMap::ID.tag()
            && let Some(m) = from_bytes_boxed::<TerrainMap>(&r.payload)
        {
            self.maps.insert(m.published_ns, m);
        }
    }

    /// Takes every tick up to `through` in each stage, then lets go of the maps no estimate
    /// still to be taken can name.
    fn take(&mut self, through: u64) {
        let (commands, maps) = (&self.commands, &self.maps);
        let mut est = WithMap {
            est: &mut self.est,
            map: None,
        };
        let last = self.e.take(&mut est, through, |est, want| {
            if let Some(c) = commands.get(&want.command_id) {
                est.est.set_target(c);
            }
            est.map = maps.get(&want.map_published_ns).map(|m| &**m);
            want.map_published_ns == 0 || est.map.is_some()
        });
        if let Some(m) = last.map(|e| e.map_published_ns).filter(|&m| m != 0) {
            self.map_used = m;
        }
        // The solver takes the same estimates, as its inputs, up to the same tick.
        let mut solver = WithMaps {
            solver: &mut self.solver,
            maps,
        };
        let _ = self.s.take(&mut solver, through, |s, want| {
            if want.command_id != s.solver.command().command_id
                && let Some(c) = commands.get(&want.command_id)
            {
                s.solver.set_command(c);
            }
            true
        });
        let _ = self.t.take(&mut self.generator, through, |_, _| true);
        while self
            .maps
            .first_key_value()
            .is_some_and(|(&k, _)| k < self.map_used)
            || self.maps.len() > MAX_MAPS
        {
            self.maps.pop_first();
        }
    }
}

/// The rig a log was recorded with: the run's own snapshot when this version wrote the log,
/// else its rig text parsed again (another version's snapshot does not decode here, nor does
/// one of this version string whose rig layout has changed since: [`foreign`] says so).
pub fn rig_of(h: &Header, path: &Path) -> Result<(Rig, RigFrom)> {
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
pub fn foreign(h: &Header, upgraded: u64, rig_from: RigFrom) -> bool {
    h.minslip != minslip_rig::snapshot::MINSLIP_VERSION
        || upgraded > 0
        || (h.rig_snapshot.is_some() && rig_from == RigFrom::RigText)
}

/// Replays a log offline, streaming it (see the module doc).
pub fn replay(path: &Path) -> Result<ReplayReport> {
    let (header, mut reader) = LogReader::open(path)?;
    let (rig, rig_from) = rig_of(&header, path)?;
    let mut r = Replayer::new(&rig);
    // Taken in steps of a few hundred ticks, not after every record.
    let mut next_take = WINDOW;
    while let Some(rec) = reader.next_record() {
        r.offer(&rec);
        if r.newest >= next_take {
            r.take(r.newest - WINDOW);
            next_take = r.newest + 256;
        }
    }
    r.take(u64::MAX);
    let names = [
        SensorSample::NAME,
        FootEstimate::NAME,
        LegTargets::NAME,
        Setpoints::NAME,
    ];
    for (name, n) in names.iter().zip(r.counts) {
        if n == 0 {
            bail!(
                "{}: nothing to replay: the log has no {name} samples ({} records in all)",
                path.display(),
                r.records
            );
        }
    }
    let mut stages = vec![r.e.st, r.s.st, r.t.st];
    for s in &mut stages {
        s.unchecked_first.sort_by_key(|u| u.seq);
    }
    let damage = reader.damage;
    let verdict = if stages.iter().any(|s| s.identical < s.compared) {
        if foreign(&header, reader.upgraded, rig_from) {
            Verdict::VersionMismatch
        } else {
            Verdict::Differ
        }
    } else if stages.iter().any(|s| s.unchecked > 0 || s.compared == 0) || !damage.is_empty() {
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
        recorded_by: header.minslip.clone(),
        rig_from,
        damage,
        peak_rss_mb: peak_rss_mb(),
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
