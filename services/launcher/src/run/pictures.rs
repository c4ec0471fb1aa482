//! The run's pictures of what the walker did, drawn from its recording in one streaming pass
//! that also checks the log reads back whole: `attitude.svg` (the body's pitch and roll
//! against time, with the command in force and its goal tolerance) and `slip.svg` (each
//! planted foot's net slip since the run's start against time, with the non-slipping foot of
//! every plan marked). Both are drawn from the emulator's truth in the raw frames
//! (`truth_*`); from hardware, which has no truth, the attitude is the measured one (said in
//! the title) and there is no slip picture.
//!
//! Time is each sample's own clock from the log's first tick (the CSV's and the MCAP's
//! timeline); a command's is when it was recorded. Memory is bounded whatever the run's
//! length: a trace keeps at most [`MAX_POINTS`] points, halving its resolution when full, and
//! always ends with the run's last sample.

use anyhow::Result;
use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::leg_targets::LegTargets;
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::{MAX_LEGS, Topic};
use minslip_outfile::Rules;
use minslip_record::{LogReader, Record, from_bytes, from_bytes_boxed};
use plotters::prelude::*;
use std::path::Path;

/// Points a trace keeps at most.
pub const MAX_POINTS: usize = 4096;

/// Changes of the command, and plans, kept at most (a walk replans every step).
pub const MAX_EVENTS: usize = 4096;

/// The attitude picture's file in the report directory.
pub const ATTITUDE_SVG: &str = "attitude.svg";

/// The slip picture's file in the report directory.
pub const SLIP_SVG: &str = "slip.svg";

/// One sample of the body and the feet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Seconds from the log's first tick.
    pub t_s: f64,
    /// Pitch, deg.
    pub pitch_deg: f64,
    /// Roll, deg.
    pub roll_deg: f64,
    /// Each foot's net slip since the run's start, mm (NaN while it is in the air).
    pub slip_mm: [f64; MAX_LEGS],
}

/// What the pictures draw, gathered from a log's records.
#[derive(Debug, Clone, Default)]
pub struct Traces {
    /// Legs.
    pub n_legs: usize,
    /// Every raw frame carried the emulator's truth.
    pub truth: bool,
    /// The body and feet, at most [`MAX_POINTS`], the last sample last.
    pub points: Vec<Point>,
    /// Each new command: (t_s, pitch_deg, roll_deg).
    pub commands: Vec<(f64, f64, f64)>,
    /// Each new plan: (t_s, its non-slipping foot).
    pub plans: Vec<(f64, usize)>,
    /// Events not kept past [`MAX_EVENTS`].
    pub events_left_out: u64,
    t0: Option<u64>,
    stride: u64,
    seen: u64,
    /// The last sample, when it is not the last point.
    last: Option<Point>,
    last_command: Option<u64>,
    last_plan: Option<u64>,
}

impl Traces {
    /// Empty traces of `n_legs` legs.
    pub fn new(n_legs: usize) -> Self {
        Self {
            n_legs: n_legs.min(MAX_LEGS),
            truth: true,
            points: Vec::with_capacity(MAX_POINTS + 1),
            stride: 1,
            ..Self::default()
        }
    }

    fn t_s(&self, ns: u64) -> f64 {
        self.t0
            .map_or(0.0, |t0| (i128::from(ns) - i128::from(t0)) as f64 / 1e9)
    }

    /// Takes one record of the log.
    pub fn offer(&mut self, r: &Record) {
        if r.topic == RawFrame::ID.tag() {
            if let Some(f) = from_bytes_boxed::<RawFrame>(&r.payload) {
                self.frame(&f);
            }
        } else if r.topic == AttitudeCommand::ID.tag() {
            if let Some(c) = from_bytes::<AttitudeCommand>(&r.payload)
                && self.last_command != Some(c.command_id)
            {
                self.last_command = Some(c.command_id);
                let at = self.t_s(r.recorded_ns);
                self.event(|s| {
                    s.commands
                        .push((at, c.pitch_rad.to_degrees(), c.roll_rad.to_degrees()))
                });
            }
        } else if r.topic == LegTargets::ID.tag()
            && let Some(p) = from_bytes_boxed::<LegTargets>(&r.payload)
            && p.valid != 0
            && self.last_plan != Some(p.plan_id)
        {
            self.last_plan = Some(p.plan_id);
            let at = self.t_s(p.env.stamps.tick_ns);
            let foot = p.non_slip_foot as usize;
            if foot < self.n_legs {
                self.event(|s| s.plans.push((at, foot)));
            }
        }
    }

    fn event(&mut self, push: impl FnOnce(&mut Self)) {
        if self.commands.len() + self.plans.len() < MAX_EVENTS {
            push(self);
        } else {
            self.events_left_out += 1;
        }
    }

    fn frame(&mut self, f: &RawFrame) {
        let tick = f.env.stamps.tick_ns;
        self.t0.get_or_insert(tick);
        let truth = f.truth_valid != 0;
        self.truth &= truth;
        let (p, r) = if truth {
            (f.truth_pitch_rad, f.truth_roll_rad)
        } else {
            (f.pitch_rad, f.roll_rad)
        };
        let mut slip_mm = [f64::NAN; MAX_LEGS];
        for (i, s) in slip_mm.iter_mut().enumerate().take(self.n_legs) {
            if truth && f.truth_contact[i] != 0 {
                let d = f.truth_slip_m[i];
                *s = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() * 1e3;
            }
        }
        let pt = Point {
            t_s: self.t_s(tick),
            pitch_deg: p.to_degrees(),
            roll_deg: r.to_degrees(),
            slip_mm,
        };
        if self.seen.is_multiple_of(self.stride) {
            if self.points.len() == MAX_POINTS {
                // Full: every other point goes, and from now on every other sample.
                let mut k = 0;
                self.points.retain(|_| {
                    k += 1;
                    k % 2 == 1
                });
                self.stride *= 2;
            }
            if self.seen.is_multiple_of(self.stride) {
                self.points.push(pt);
                self.seen += 1;
                self.last = None;
                return;
            }
        }
        self.seen += 1;
        self.last = Some(pt);
    }

    /// Ends the traces: the last sample is the last point.
    pub fn finish(mut self) -> Self {
        if let Some(l) = self.last.take() {
            if self.points.len() == MAX_POINTS {
                self.points.pop();
            }
            self.points.push(l);
        }
        self
    }

    /// The command in force at `t_s` (the last one recorded before it).
    fn command_at(&self, t_s: f64) -> Option<(f64, f64)> {
        self.commands
            .iter()
            .take_while(|c| c.0 <= t_s)
            .last()
            .map(|c| (c.1, c.2))
    }
}

/// What one pass over a log found: the traces, and whether it read back whole.
#[derive(Debug)]
pub struct Pass {
    /// The traces.
    pub traces: Traces,
    /// Records read.
    pub records: u64,
    /// What was damaged or torn, if anything (none: the log reads back whole).
    pub damage: Vec<String>,
}

/// Reads `log` once, record by record (bounded memory), into [`Traces`] of `n_legs` legs.
pub fn read(log: &Path, n_legs: usize) -> Result<Pass, minslip_record::LogError> {
    let (_, mut reader) = LogReader::open(log)?;
    let mut traces = Traces::new(n_legs);
    let mut records = 0;
    while let Some(r) = reader.next_record() {
        traces.offer(&r);
        records += 1;
    }
    let mut damage: Vec<String> = reader
        .damage
        .iter()
        .map(|d| format!("at byte {}: {}", d.offset, d.what))
        .collect();
    if reader.torn_bytes > 0 {
        damage.push(format!("{} bytes torn at the end", reader.torn_bytes));
    }
    Ok(Pass {
        traces: traces.finish(),
        records,
        damage,
    })
}

/// The y range of `vals` with a margin, at least `min_span` wide.
fn span(vals: impl Iterator<Item = f64>, min_span: f64) -> (f64, f64) {
    let (lo, hi) = vals
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (-min_span / 2.0, min_span / 2.0);
    }
    let mid = (lo + hi) / 2.0;
    let half = ((hi - lo) / 2.0 * 1.15).max(min_span / 2.0);
    (mid - half, mid + half)
}

/// One angle of the attitude picture: its name, colour, value in a point and in a command
/// `(pitch_deg, roll_deg)`.
type Axis = (
    &'static str,
    RGBColor,
    fn(&Point) -> f64,
    fn(&(f64, f64)) -> f64,
);

/// Draws `attitude.svg`: pitch and roll against time, each with the command in force and the
/// band of `tolerance_deg` around it.
pub fn attitude(
    path: &Path,
    title: &str,
    tr: &Traces,
    tolerance_deg: f64,
    rules: &Rules,
) -> Result<()> {
    let t_max = tr.points.last().map_or(1.0, |p| p.t_s).max(1e-3);
    let vals = tr
        .points
        .iter()
        .flat_map(|p| [p.pitch_deg, p.roll_deg])
        .chain(
            tr.commands
                .iter()
                .flat_map(|c| [c.1 - tolerance_deg, c.1 + tolerance_deg, c.2, c.2]),
        )
        .chain(tr.commands.iter().map(|c| c.2 + tolerance_deg))
        .chain(tr.commands.iter().map(|c| c.2 - tolerance_deg));
    let (lo, hi) = span(vals, 4.0 * tolerance_deg.max(0.05));
    let source = if tr.truth {
        "the emulator's true attitude"
    } else {
        "the measured attitude"
    };
    crate::output::svg_file(path, (1000, 640), rules, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(format!("{title}: {source}"), ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_max, lo..hi)?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc("angle (deg)")
            .draw()?;
        let end = tr.points.last();
        let axes: [Axis; 2] = [
            ("pitch", RGBColor(31, 119, 180), |p| p.pitch_deg, |c| c.0),
            ("roll", RGBColor(255, 127, 14), |p| p.roll_deg, |c| c.1),
        ];
        for (name, color, of, cmd) in axes {
            let label = match end {
                Some(p) => format!("{name}: {:.3} deg at the end", of(p)),
                None => name.to_string(),
            };
            chart
                .draw_series(LineSeries::new(
                    tr.points.iter().map(|p| (p.t_s, of(p))),
                    color.stroke_width(2),
                ))?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            if tr.commands.is_empty() {
                continue;
            }
            // The command in force as a step line, and its tolerance band.
            let steps: Vec<(f64, f64)> = tr
                .commands
                .iter()
                .enumerate()
                .flat_map(|(k, c)| {
                    let until = tr.commands.get(k + 1).map_or(t_max, |n| n.0);
                    let v = cmd(&(c.1, c.2));
                    [(c.0.max(0.0), v), (until.max(0.0), v)]
                })
                .collect();
            let last = tr.command_at(t_max).map_or(String::new(), |c| {
                format!(": {:.3} deg at the end", cmd(&c))
            });
            chart
                .draw_series(DashedLineSeries::new(
                    steps.iter().copied(),
                    6,
                    4,
                    color.stroke_width(1),
                ))?
                .label(format!("{name} commanded{last}"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(1))
                });
            let band = color.mix(0.12);
            let mut first = true;
            for w in steps.chunks(2) {
                let (a, b) = (w[0], w[1]);
                let s = chart.draw_series(std::iter::once(Rectangle::new(
                    [(a.0, a.1 - tolerance_deg), (b.0, b.1 + tolerance_deg)],
                    band.filled(),
                )))?;
                if std::mem::take(&mut first) {
                    s.label(format!(
                        "{name} goal tolerance (+/- {tolerance_deg:.2} deg)"
                    ))
                    .legend(move |(x, y)| {
                        Rectangle::new([(x, y - 4), (x + 20, y + 4)], band.filled())
                    });
                }
            }
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    })
}

/// The legend, at `at`.
fn legend<'a, X: plotters::coord::ranged1d::Ranged, Y: plotters::coord::ranged1d::Ranged>(
    chart: &mut ChartContext<'a, SVGBackend<'a>, Cartesian2d<X, Y>>,
    at: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(at)
        .draw()?;
    Ok(())
}

/// Draws `slip.svg`: each foot's net slip against time (gaps while it is in the air), the
/// non-slipping foot of every plan marked on its curve; `names` are the legs' names.
pub fn slip(path: &Path, title: &str, tr: &Traces, names: &[String], rules: &Rules) -> Result<()> {
    let n = tr.n_legs;
    let t_max = tr.points.last().map_or(1.0, |p| p.t_s).max(1e-3);
    let y_max = tr
        .points
        .iter()
        .flat_map(|p| p.slip_mm[..n].iter().copied())
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max)
        .max(0.01)
        // Room above the curves for the legend.
        * 1.7;
    crate::output::svg_file(path, (1000, 640), rules, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!("{title}: each foot's net slip (emulator truth)"),
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_max, 0.0..y_max)?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc("net slip since the start (mm)")
            .draw()?;
        let end = tr.points.last();
        for i in 0..n {
            let color = Palette99::pick(i).to_rgba();
            let name = names.get(i).map_or("?", String::as_str);
            let plans = tr.plans.iter().filter(|p| p.1 == i).count();
            let mut label = match end.map(|p| p.slip_mm[i]) {
                Some(v) if v.is_finite() => format!("{name}: {v:.3} mm at the end"),
                _ => format!("{name}: in the air at the end"),
            };
            if plans > 0 {
                label.push_str(&format!(
                    ", non-slipping in {plans} of {} plans",
                    tr.plans.len()
                ));
            }
            // One line per stretch on the ground.
            let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
            for p in &tr.points {
                let v = p.slip_mm[i];
                if v.is_finite() {
                    if let Some(r) = runs.last_mut() {
                        r.push((p.t_s, v));
                    }
                } else if runs.last().is_some_and(|r| !r.is_empty()) {
                    runs.push(Vec::new());
                }
            }
            for (k, r) in runs.into_iter().filter(|r| !r.is_empty()).enumerate() {
                let s = chart.draw_series(LineSeries::new(r, color.stroke_width(2)))?;
                if k == 0 {
                    s.label(label.clone()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                    });
                }
            }
        }
        // The non-slipping foot of each plan: a ring on its curve when the plan began.
        let marks: Vec<(f64, f64)> = tr
            .plans
            .iter()
            .filter_map(|&(t, foot)| {
                let p = tr.points.iter().find(|p| p.t_s >= t).or(tr.points.last())?;
                let v = p.slip_mm[foot];
                v.is_finite().then_some((t, v))
            })
            .collect();
        if !marks.is_empty() {
            chart
                .draw_series(
                    marks
                        .iter()
                        .map(|&c| Circle::new(c, 6, BLACK.stroke_width(2))),
                )?
                .label("the plan's non-slipping foot, as each plan began")
                .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.stroke_width(2)));
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(k: u64, pitch: f64, slip: f64, contact: bool) -> Record {
        let mut f = Box::<RawFrame>::default();
        f.env.seq = k;
        f.env.stamps.tick_ns = 1_000_000_000 + k * 1_000_000;
        f.n_legs = 2;
        f.truth_valid = 1;
        f.truth_pitch_rad = pitch.to_radians();
        f.truth_slip_m[0] = [slip * 0.6, slip * 0.8, 0.0];
        f.truth_contact = [1; MAX_LEGS];
        f.truth_contact[1] = u8::from(contact);
        Record {
            topic: RawFrame::ID.tag(),
            recorded_ns: f.env.stamps.tick_ns + 5,
            payload: minslip_record::bytes_of(&*f).to_vec(),
        }
    }

    /// The traces hold what the frames say: the true pitch, each foot's net slip (its
    /// vector's length, in mm), no slip in the air, time from the first tick.
    #[test]
    fn the_traces_are_the_truth_of_the_frames() {
        let mut t = Traces::new(2);
        t.offer(&frame(0, 0.5, 0.0, true));
        t.offer(&frame(10, 1.5, 0.002, false));
        let t = t.finish();
        assert!(t.truth);
        assert_eq!(t.points.len(), 2);
        let p = t.points[1];
        assert!((p.t_s - 0.010).abs() < 1e-12);
        assert!((p.pitch_deg - 1.5).abs() < 1e-12);
        assert!((p.slip_mm[0] - 2.0).abs() < 1e-9);
        assert!(p.slip_mm[1].is_nan());
    }

    /// A long run keeps at most MAX_POINTS points, evenly spaced, and ends on its last frame.
    #[test]
    fn a_long_run_is_bounded_and_ends_on_its_last_sample() {
        let mut t = Traces::new(2);
        let n = 3 * MAX_POINTS as u64 + 7;
        for k in 0..n {
            t.offer(&frame(k, k as f64 * 1e-3, 0.0, true));
        }
        let t = t.finish();
        assert!(t.points.len() <= MAX_POINTS, "{}", t.points.len());
        assert!(t.points.len() >= MAX_POINTS / 4, "{}", t.points.len());
        let last = t.points[t.points.len() - 1];
        assert!((last.pitch_deg - (n - 1) as f64 * 1e-3).abs() < 1e-12);
        let gaps: Vec<f64> = t.points.windows(2).map(|w| w[1].t_s - w[0].t_s).collect();
        let step = gaps[0];
        assert!(
            gaps[..gaps.len() - 1]
                .iter()
                .all(|g| (g - step).abs() < 1e-9)
        );
    }

    /// A command is one event however often it is re-sent; a plan is one event per plan.
    #[test]
    fn commands_and_plans_are_counted_once() {
        let mut t = Traces::new(2);
        t.offer(&frame(0, 0.0, 0.0, true));
        let cmd = |id: u64, pitch_deg: f64, at_ms: u64| {
            let c = AttitudeCommand {
                command_id: id,
                pitch_rad: pitch_deg.to_radians(),
                ..AttitudeCommand::default()
            };
            Record {
                topic: AttitudeCommand::ID.tag(),
                recorded_ns: 1_000_000_000 + at_ms * 1_000_000,
                payload: minslip_record::bytes_of(&c).to_vec(),
            }
        };
        for at in [100, 150, 200] {
            t.offer(&cmd(1, 2.0, at));
        }
        t.offer(&cmd(2, -1.0, 800));
        let plan = |id: u64, foot: u32| {
            let mut p = Box::<LegTargets>::default();
            p.valid = 1;
            p.plan_id = id;
            p.non_slip_foot = foot;
            p.env.stamps.tick_ns = 1_000_000_000 + id * 100_000_000;
            Record {
                topic: LegTargets::ID.tag(),
                recorded_ns: 0,
                payload: minslip_record::bytes_of(&*p).to_vec(),
            }
        };
        for (id, foot) in [(1, 1), (1, 1), (2, 0)] {
            t.offer(&plan(id, foot));
        }
        assert_eq!(t.commands.len(), 2);
        assert!((t.commands[0].0 - 0.1).abs() < 1e-12);
        assert!((t.commands[1].1 + 1.0).abs() < 1e-12);
        assert_eq!(
            t.command_at(0.5),
            Some((2.0f64.to_radians().to_degrees(), 0.0))
        );
        assert_eq!(t.plans, vec![(0.1, 1), (0.2, 0)]);
    }
}
