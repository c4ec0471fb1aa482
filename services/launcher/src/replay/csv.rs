//! One topic of a recorded log as CSV (`minslip log LOG --topic T --csv FILE`).
//!
//! Every topic has its tick (`seq`, where it has one), `tick_ns`, `recorded_ns` and `t_s`:
//! seconds on the sample's own clock (a tick's due time; a command's issue time; a map's
//! publish time; a fault, which has none, when it was recorded), from the first tick of the
//! log, so every topic's `t_s` is on the timeline of the MCAP's log times; `recorded_ns` is
//! the recorder's receive time. Angles in radians with degrees beside them; codes with their
//! names beside them. The columns a topic had before are first, in their old order. Written
//! through the `csv` crate (RFC 4180: a leg name with a comma or a quote is quoted). The log
//! is streamed from its file, in bounded memory whatever its length.

use anyhow::{Result, bail};
use minslip_messages::attitude_command::{self, AttitudeCommand};
use minslip_messages::fault::{self, Fault};
use minslip_messages::foot_estimate::{FootEstimate, map_fallback, origin};
use minslip_messages::leg_targets::{LegTargets, refusal};
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::sensor_sample::{SensorSample, reject};
use minslip_messages::setpoints::Setpoints;
use minslip_messages::terrain_map::TerrainMap;
use minslip_messages::{ServiceCode, Topic, TopicId};
use minslip_record::{Damage, Header, LogReader, Record, from_bytes, from_bytes_boxed};
use std::io::Write;

/// The CSV writer every topic writes through.
type Out<W> = csv::Writer<W>;

/// Writes one CSV row, a cell at a time (quoted where RFC 4180 asks).
struct Row<'a, W: Write> {
    w: &'a mut Out<W>,
    cell: String,
}

impl<'a, W: Write> Row<'a, W> {
    fn new(w: &'a mut Out<W>) -> Self {
        Self {
            w,
            cell: String::new(),
        }
    }
    fn cell(&mut self, v: impl std::fmt::Display) -> csv::Result<&mut Self> {
        use std::fmt::Write as _;
        self.cell.clear();
        let _ = write!(self.cell, "{v}");
        self.w.write_field(&self.cell)?;
        Ok(self)
    }
    fn cells<T: std::fmt::Display>(
        &mut self,
        v: impl IntoIterator<Item = T>,
    ) -> csv::Result<&mut Self> {
        for x in v {
            self.cell(x)?;
        }
        Ok(self)
    }
    fn end(&mut self) -> csv::Result<()> {
        self.w.write_record(None::<&[u8]>)
    }
}

/// Column names `name0..name{n-1}`.
fn cols(name: &str, n: usize) -> impl Iterator<Item = String> + '_ {
    (0..n).map(move |i| format!("{name}{i}"))
}

fn deg(v: &[f64]) -> impl Iterator<Item = f64> + '_ {
    v.iter().map(|x| x.to_degrees())
}

fn names_of(flags: u32) -> String {
    let v: Vec<&str> = reject::names(flags).collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join("+")
    }
}

/// What a CSV export needs beside the records: legs, leg names, the time origin.
struct Ctx {
    n: usize,
    legs: Vec<String>,
    /// The log's first tick (its first raw frame's due time), else its first record's time.
    t0: u64,
}

impl Ctx {
    /// Seconds from the time origin to `ns` (a sample's own clock), negative before it.
    fn t_s(&self, ns: u64) -> f64 {
        (i128::from(ns) - i128::from(self.t0)) as f64 / 1e9
    }
    fn leg(&self, i: u32) -> &str {
        self.legs.get(i as usize).map_or("?", String::as_str)
    }
}

/// A log being streamed from its file.
type Log = LogReader<std::io::BufReader<std::fs::File>>;

/// The records of topic `T`, read on from `log`.
fn records<T: minslip_messages::Topic>(log: &mut Log) -> impl Iterator<Item = Record> + '_ {
    std::iter::from_fn(move || log.next_record()).filter(|r| r.topic == T::ID.tag())
}

/// `(sample, recorded_ns)` of every record of `T`, read on from `log`.
fn rows<T: minslip_messages::Topic>(log: &mut Log) -> impl Iterator<Item = (T, u64)> + '_ {
    records::<T>(log).filter_map(|r| Some((from_bytes::<T>(&r.payload)?, r.recorded_ns)))
}

/// The columns raw frames and sensor samples share.
struct Line<'a> {
    env: &'a minslip_messages::Envelope,
    p: f64,
    r: f64,
    l: &'a [f64],
    f: &'a [f64],
    ct: &'a [u8],
    rec: u64,
}

impl Line<'_> {
    /// Its cells into row `row` (the caller adds its own and ends it).
    fn write<W: Write>(&self, row: &mut Row<'_, W>, c: &Ctx) -> csv::Result<()> {
        let n = c.n;
        row.cells([self.env.seq, self.env.stamps.tick_ns])?
            .cells([self.p, self.r])?
            .cells(&self.l[..n])?
            .cells(&self.f[..n])?
            .cell(c.t_s(self.env.stamps.tick_ns))?
            .cell(self.rec)?
            .cells([self.p.to_degrees(), self.r.to_degrees()])?
            .cells(&self.ct[..n])?;
        Ok(())
    }
}

/// The columns a raw frame and a sensor sample share (their fields have the same names).
macro_rules! reading {
    ($x:expr, $rec:expr) => {
        Line {
            env: &$x.env,
            p: $x.pitch_rad,
            r: $x.roll_rad,
            l: &$x.length_m,
            f: &$x.normal_force_n,
            ct: &$x.contact,
            rec: $rec,
        }
    };
}

fn frames(log: &mut Log, c: &Ctx, w: &mut Out<impl Write>, raw: bool) -> csv::Result<()> {
    let n = c.n;
    let mut h = Row::new(w);
    h.cells(["seq", "tick_ns", "pitch_rad", "roll_rad"])?
        .cells(cols("length_m", n))?
        .cells(cols("normal_force_n", n))?
        .cells(["t_s", "recorded_ns", "pitch_deg", "roll_deg"])?
        .cells(cols("contact", n))?;
    if raw {
        h.cell("held")?;
    } else {
        h.cells(["valid", "reject", "reject_names", "lost"])?;
    }
    h.end()?;
    if raw {
        for (x, rec) in rows::<RawFrame>(log) {
            let mut row = Row::new(w);
            reading!(x, rec).write(&mut row, c)?;
            row.cell(x.held)?.end()?;
        }
    } else {
        for (x, rec) in rows::<SensorSample>(log) {
            let mut row = Row::new(w);
            reading!(x, rec).write(&mut row, c)?;
            row.cells([u64::from(x.valid), u64::from(x.reject)])?
                .cell(names_of(x.reject))?
                .cell(x.lost)?
                .end()?;
        }
    }
    Ok(())
}

fn estimates(log: &mut Log, c: &Ctx, w: &mut Out<impl Write>) -> csv::Result<()> {
    let n = c.n;
    Row::new(w)
        .cells(["seq", "valid", "non_slip_foot", "command_id"])?
        .cells(cols("pitch_slope_rad", n))?
        .cells(cols("roll_slope_rad", n))?
        .cells([
            "tick_ns",
            "t_s",
            "recorded_ns",
            "non_slip_foot_name",
            "sample_valid",
            "fallback",
        ])?
        .cells(cols("pitch_slope_deg", n))?
        .cells(cols("roll_slope_deg", n))?
        .cells(cols("pitch_slope_origin", n))?
        .cells(cols("roll_slope_origin", n))?
        .cells(["map_published_ns", "map_age_ticks"])?
        .cells(cols("map_fallback", n))?
        .cells(cols("map_pitch_slope_deg", n))?
        .cells(cols("map_roll_slope_deg", n))?
        .cells(cols("map_cells", n))?
        .cells(cols("map_residual_m", n))?
        .end()?;
    let deg32 = |v: &[f32]| {
        v.iter()
            .map(|x| f64::from(*x).to_degrees())
            .collect::<Vec<_>>()
    };
    for (e, rec) in rows::<FootEstimate>(log) {
        Row::new(w)
            .cells([
                e.env.seq,
                u64::from(e.valid),
                u64::from(e.non_slip_foot),
                e.command_id,
            ])?
            .cells(&e.pitch_slope_rad[..n])?
            .cells(&e.roll_slope_rad[..n])?
            .cell(e.env.stamps.tick_ns)?
            .cell(c.t_s(e.env.stamps.tick_ns))?
            .cell(rec)?
            .cell(c.leg(e.non_slip_foot))?
            .cells([e.sample_valid, e.fallback])?
            .cells(deg(&e.pitch_slope_rad[..n]))?
            .cells(deg(&e.roll_slope_rad[..n]))?
            .cells(e.pitch_slope_origin[..n].iter().map(|o| origin::name(*o)))?
            .cells(e.roll_slope_origin[..n].iter().map(|o| origin::name(*o)))?
            .cells([e.map_published_ns, e.map_age_ticks])?
            .cells(e.map_fallback[..n].iter().map(|c| map_fallback::name(*c)))?
            .cells(deg32(&e.map_pitch_slope_rad[..n]))?
            .cells(deg32(&e.map_roll_slope_rad[..n]))?
            .cells(&e.map_cells[..n])?
            .cells(&e.map_residual_m[..n])?
            .end()?;
    }
    Ok(())
}

/// One row per map: its header and the range of its known heights (not its 131072 cells).
fn maps(log: &mut Log, c: &Ctx, w: &mut Out<impl Write>) -> csv::Result<()> {
    Row::new(w)
        .cells([
            "seq",
            "published_ns",
            "t_s",
            "recorded_ns",
            "scans",
            "nx",
            "ny",
        ])?
        .cells([
            "cell_m",
            "origin_x_m",
            "origin_y_m",
            "known_cells",
            "rays",
            "hits",
        ])?
        .cells(["height_min_m", "height_max_m", "variance_median_m2"])?
        .end()?;
    let mut var = Vec::new();
    for r in records::<TerrainMap>(log) {
        let Some(m) = from_bytes_boxed::<TerrainMap>(&r.payload) else {
            continue;
        };
        let cells = m.cells();
        let known = || m.height_m[..cells].iter().filter(|h| h.is_finite());
        let lo = known().fold(f32::INFINITY, |a, b| a.min(*b));
        let hi = known().fold(f32::NEG_INFINITY, |a, b| a.max(*b));
        var.clear();
        var.extend(m.variance_m2[..cells].iter().filter(|v| v.is_finite()));
        var.sort_by(f32::total_cmp);
        let med = var.get(var.len() / 2).copied().unwrap_or(f32::NAN);
        Row::new(w)
            .cells([m.seq, m.published_ns])?
            .cell(c.t_s(m.published_ns))?
            .cells([r.recorded_ns, m.scans, u64::from(m.nx), u64::from(m.ny)])?
            .cells([m.cell_m, m.origin_x_m, m.origin_y_m])?
            .cells([m.known_cells, m.rays, m.hits])?
            .cells([lo, hi, med])?
            .end()?;
    }
    Ok(())
}

fn targets(log: &mut Log, c: &Ctx, w: &mut Out<impl Write>) -> csv::Result<()> {
    let n = c.n;
    Row::new(w)
        .cells([
            "seq",
            "valid",
            "plan_id",
            "command_id",
            "refusal",
            "non_slip_foot",
        ])?
        .cells(cols("target_m", n))?
        .cells([
            "tick_ns",
            "t_s",
            "recorded_ns",
            "refusal_name",
            "non_slip_foot_name",
        ])?
        .cells([
            "target_pitch_rad",
            "target_pitch_deg",
            "target_roll_rad",
            "target_roll_deg",
        ])?
        .cells(cols("start_m", n))?
        .cells(cols("predicted_slip_m", n))?
        .end()?;
    for (l, rec) in rows::<LegTargets>(log) {
        Row::new(w)
            .cells([l.env.seq, u64::from(l.valid), l.plan_id, l.command_id])?
            .cells([l.refusal, l.non_slip_foot])?
            .cells(&l.target_m[..n])?
            .cell(l.env.stamps.tick_ns)?
            .cell(c.t_s(l.env.stamps.tick_ns))?
            .cell(rec)?
            .cell(refusal::name(l.refusal))?
            .cell(c.leg(l.non_slip_foot))?
            .cells([l.target_pitch_rad, l.target_pitch_rad.to_degrees()])?
            .cells([l.target_roll_rad, l.target_roll_rad.to_degrees()])?
            .cells(&l.start_m[..n])?
            .cells(&l.predicted_slip_m[..n])?
            .end()?;
    }
    Ok(())
}

fn setpoints(log: &mut Log, c: &Ctx, w: &mut Out<impl Write>) -> csv::Result<()> {
    let n = c.n;
    Row::new(w)
        .cells(["seq", "valid", "tick_ns"])?
        .cells(cols("length_m", n))?
        .cells(["t_s", "recorded_ns"])?
        .end()?;
    for (s, rec) in rows::<Setpoints>(log) {
        Row::new(w)
            .cells([s.env.seq, u64::from(s.valid), s.env.stamps.tick_ns])?
            .cells(&s.length_m[..n])?
            .cell(c.t_s(s.env.stamps.tick_ns))?
            .cell(rec)?
            .end()?;
    }
    Ok(())
}

fn commands(log: &mut Log, c: &Ctx, w: &mut Out<impl Write>) -> csv::Result<()> {
    Row::new(w)
        .cells(["command_id", "issued_ns", "pitch_rad", "roll_rad"])?
        .cells([
            "t_s",
            "recorded_ns",
            "pitch_deg",
            "roll_deg",
            "source",
            "source_name",
        ])?
        .end()?;
    for (x, rec) in rows::<AttitudeCommand>(log) {
        Row::new(w)
            .cells([x.command_id, x.issued_ns])?
            .cells([x.pitch_rad, x.roll_rad])?
            .cell(c.t_s(x.issued_ns))?
            .cell(rec)?
            .cells([x.pitch_rad.to_degrees(), x.roll_rad.to_degrees()])?
            .cell(x.source)?
            .cell(attitude_command::source::name(x.source))?
            .end()?;
    }
    Ok(())
}

fn faults(log: &mut Log, c: &Ctx, w: &mut Out<impl Write>) -> csv::Result<()> {
    Row::new(w)
        .cells([
            "fault_id",
            "t_s",
            "recorded_ns",
            "kind",
            "kind_name",
            "target",
            "target_name",
            "count",
            "value",
        ])?
        .end()?;
    for (f, rec) in rows::<Fault>(log) {
        let target = match f.kind {
            fault::kind::DELAY => ServiceCode(f.target)
                .id()
                .map_or_else(|| "?".to_string(), |s| s.name().to_string()),
            fault::kind::STALL_ACTUATOR | fault::kind::UNSTALL => c.leg(f.target).to_string(),
            fault::kind::NAN_FIELD => ["length", "force", "pitch"]
                .get(f.target as usize)
                .map_or("?", |s| s)
                .to_string(),
            _ => String::new(),
        };
        Row::new(w)
            .cell(f.fault_id)?
            .cell(c.t_s(rec))?
            .cell(rec)?
            .cell(f.kind)?
            .cell(fault::kind::name(f.kind))?
            .cell(f.target)?
            .cell(target)?
            .cell(f.count)?
            .cell(f.value)?
            .end()?;
    }
    Ok(())
}

/// The log's first tick (its first raw frame's due time), else its first record's time: the
/// origin of `t_s`. Found by reading `path` from its start, up to the first raw frame.
fn first_tick(path: &std::path::Path) -> Result<u64> {
    let (_, mut log) = LogReader::open(path)?;
    let mut first_record = None;
    while let Some(r) = log.next_record() {
        first_record.get_or_insert(r.recorded_ns);
        if r.topic == RawFrame::ID.tag()
            && let Some(f) = from_bytes::<RawFrame>(&r.payload)
            && f.env.stamps.tick_ns > 0
        {
            return Ok(f.env.stamps.tick_ns);
        }
    }
    Ok(first_record.unwrap_or(0))
}

/// Writes topic `topic` of the log `path` (its `header`) as CSV into `w`, streaming it; what
/// the reader skipped, to be said.
pub fn csv(
    path: &std::path::Path,
    header: &Header,
    topic: &str,
    w: impl Write,
) -> Result<Vec<Damage>> {
    let id = TopicId::parse(topic).filter(|t| TopicId::RECORDED.contains(t));
    let Some(id) = id else {
        let names: Vec<&str> = TopicId::RECORDED.iter().map(|t| t.name()).collect();
        bail!("--topic '{topic}': expected one of {}", names.join(", "));
    };
    let rig = super::rig_of(header, std::path::Path::new("log"))
        .ok()
        .map(|(r, _)| r);
    let legs: Vec<String> = rig.as_ref().map_or_else(Vec::new, |r| {
        (0..r.legs())
            .map(|i| r.walker.geometry.name(i).to_string())
            .collect()
    });
    let c = Ctx {
        n: legs.len().clamp(1, minslip_messages::MAX_LEGS),
        legs,
        t0: first_tick(path)?,
    };
    let (_, mut log) = LogReader::open(path)?;
    let log = &mut log;
    let mut out = csv::WriterBuilder::new().from_writer(w);
    let w = &mut out;
    match id {
        TopicId::RawFrame => frames(log, &c, w, true),
        TopicId::SensorSample => frames(log, &c, w, false),
        TopicId::FootEstimate => estimates(log, &c, w),
        TopicId::LegTargets => targets(log, &c, w),
        TopicId::Setpoints => setpoints(log, &c, w),
        TopicId::AttitudeCommand => commands(log, &c, w),
        TopicId::Fault => faults(log, &c, w),
        _ => maps(log, &c, w),
    }?;
    out.flush()?;
    // Read to its end, so everything it skipped is known.
    while log.next_record().is_some() {}
    Ok(std::mem::take(&mut log.damage))
}
