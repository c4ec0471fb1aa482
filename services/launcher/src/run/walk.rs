//! The run report's `walk`: a live traverse's steps (a command with `steps > 0` on a frame
//! walker) as the solver's gait planner did them and leveled them, joined by step number
//! with what the emulator saw the walker do (the true slip, force, margin and pose the
//! sensors do not give; null with hardware). The keys are those of `minslip traverse`'s rows
//! where they mean the same.

use crate::traverse::{StopRow, with_leg_name};
use minslip_node::walk_stats::{PlannedStep, StepTruth, WalkStats};
use minslip_rig::{FrameName, Rig};
use serde::Serialize;

/// One step of the live walk.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LiveStep {
    /// Step number, from 0.
    pub step: u32,
    /// The frame that stepped.
    pub frame: FrameName,
    /// Stride taken, m.
    pub stride_m: f64,
    /// Stride the gait asked for, m.
    pub stride_planned_m: f64,
    /// Whether the planner's checks shortened it.
    pub shortened: bool,
    /// The common leg change the step started with, m.
    pub raise_m: f64,
    /// The stability margin the planner predicted for the standing frame, m.
    pub margin_planned_m: f64,
    /// The attitude leveled to (pitch, roll), deg.
    pub target_deg: [f64; 2],
    /// The measured (IMU) attitude's error from it after the last leveling, deg.
    pub attitude_error_deg: f64,
    /// The true attitude's error from it at the step's end, deg (null with hardware).
    pub true_attitude_error_deg: Option<f64>,
    /// Levelings run (first plan and re-plans).
    pub levelings: u32,
    /// Whether the measured error is within `solver.replan_tolerance_deg`.
    pub within_goal: bool,
    /// Body advance from the start by the leg odometry, m.
    pub distance_m: f64,
    /// Each foot's true slip over the step (along its path), m (empty with hardware).
    pub slip_m: Vec<f64>,
    /// The step's slip, all feet, m.
    pub slip_step_m: Option<f64>,
    /// Peak internal force over the step, N.
    pub internal_force_n_max: Option<f64>,
    /// Smallest true stability margin over the step, m.
    pub margin_min_m: Option<f64>,
    /// Ticks from the step's start to its last leveling.
    pub ticks: u64,
    /// The leg odometry's distance from the true body position at the step's end, m.
    pub odometry_error_m: Option<f64>,
    /// The same in the ground plane, m.
    pub odometry_error_xy_m: Option<f64>,
}

/// The live walk.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct WalkReport {
    /// Steps the command asked for.
    pub steps_asked: u32,
    /// Steps done.
    pub steps_done: u32,
    /// Body advance by the leg odometry, m.
    pub distance_m: f64,
    /// True body advance (the emulator's), m (null with hardware).
    pub true_distance_m: Option<f64>,
    /// Slip of all feet over the walk, m.
    pub slip_total_m: Option<f64>,
    /// Measured attitude error after the levelings: largest, deg.
    pub attitude_error_deg_max: f64,
    /// Steps whose leveling did not reach the goal tolerance.
    pub steps_outside_goal: Vec<u32>,
    /// Steps the planner shortened.
    pub steps_shortened: u32,
    /// Smallest true stability margin, m.
    pub margin_min_m: Option<f64>,
    /// Largest leg-odometry error after a step, m.
    pub odometry_error_m_max: Option<f64>,
    /// Steps done but not kept (a walk longer than the services keep).
    pub steps_unrecorded: u64,
    /// Where it stopped early, if it did.
    pub stopped: Option<StopRow>,
    /// The tip-over that put the walker in safe hold, if one did.
    pub tip_over: Option<String>,
    /// Every step.
    pub steps: Vec<LiveStep>,
}

fn step(rig: &Rig, p: &PlannedStep, t: Option<&StepTruth>) -> LiveStep {
    let b0 = rig.walker.initial.body_position_m;
    let along = |b: [f64; 3]| (b[0] - b0.x).hypot(b[1] - b0.y);
    let (tp, tr) = (p.target_pitch_rad, p.target_roll_rad);
    LiveStep {
        step: p.index,
        frame: p.frame,
        stride_m: p.stride_m,
        stride_planned_m: p.stride_planned_m,
        shortened: p.shortened,
        raise_m: p.raise_m,
        margin_planned_m: p.margin_planned_m,
        target_deg: [tp.to_degrees(), tr.to_degrees()],
        attitude_error_deg: p.attitude_error_deg,
        true_attitude_error_deg: t.map(|t| (t.pitch_rad - tp).hypot(t.roll_rad - tr).to_degrees()),
        levelings: p.levelings,
        within_goal: p.within_goal,
        distance_m: along(p.body_m),
        slip_m: t.map_or_else(Vec::new, |t| t.slip_m.clone()),
        slip_step_m: t.map(|t| t.slip_m.iter().sum()),
        internal_force_n_max: t.map(|t| t.internal_force_n_max),
        margin_min_m: t.map(|t| t.margin_min_m),
        ticks: p.ticks[1].saturating_sub(p.ticks[0]),
        odometry_error_m: t.map(|t| {
            let d: [f64; 3] = std::array::from_fn(|k| p.body_m[k] - t.body_m[k]);
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        }),
        odometry_error_xy_m: t
            .map(|t| (p.body_m[0] - t.body_m[0]).hypot(p.body_m[1] - t.body_m[1])),
    }
}

impl WalkReport {
    /// The walk of `solver`'s statistics with the emulator's steps `truth` (empty with
    /// hardware) and its tip-over; `None` when no command walked.
    pub fn of(
        rig: &Rig,
        solver: Option<&WalkStats>,
        truth: &[StepTruth],
        tip_over: Option<&str>,
    ) -> Option<Self> {
        let w = solver.filter(|w| w.steps_asked > 0)?;
        let emulated = !truth.is_empty() || tip_over.is_some();
        let steps: Vec<LiveStep> = w
            .steps
            .iter()
            .map(|p| step(rig, p, truth.iter().find(|t| t.index == p.index)))
            .collect();
        let b0 = rig.walker.initial.body_position_m;
        let max = |f: fn(&LiveStep) -> Option<f64>| -> Option<f64> {
            steps.iter().filter_map(f).reduce(f64::max)
        };
        Some(Self {
            steps_asked: w.steps_asked,
            steps_done: w.steps.len() as u32 + w.steps_unrecorded as u32,
            distance_m: steps.last().map_or(0.0, |s| s.distance_m),
            true_distance_m: truth
                .iter()
                .max_by_key(|t| t.index)
                .map(|t| (t.body_m[0] - b0.x).hypot(t.body_m[1] - b0.y)),
            slip_total_m: emulated.then(|| truth.iter().flat_map(|t| &t.slip_m).sum()),
            attitude_error_deg_max: steps
                .iter()
                .map(|s| s.attitude_error_deg)
                .fold(0.0, f64::max),
            steps_outside_goal: steps
                .iter()
                .filter(|s| !s.within_goal)
                .map(|s| s.step)
                .collect(),
            steps_shortened: steps.iter().filter(|s| s.shortened).count() as u32,
            margin_min_m: truth.iter().map(|t| t.margin_min_m).reduce(f64::min),
            odometry_error_m_max: max(|s| s.odometry_error_m),
            steps_unrecorded: w.steps_unrecorded,
            stopped: w.stopped.as_ref().map(|s| StopRow {
                step: s.step,
                phase: s.phase.map_or_else(
                    || "plan".to_string(),
                    |p| minslip_names::Named::name(p).to_string(),
                ),
                reason: with_leg_name(&s.reason, s.leg, rig),
            }),
            tip_over: tip_over.map(str::to_string),
            steps,
        })
    }
}

fn opt(v: Option<f64>, scale: f64, prec: usize) -> String {
    v.map_or_else(|| "-".to_string(), |v| format!("{:.prec$}", v * scale))
}

impl WalkReport {
    /// Why the walk asked for was not done, if it was not: it stopped, tipped over, or the
    /// run ended first.
    pub fn unfinished(&self) -> Option<String> {
        if let Some(t) = &self.tip_over {
            return Some(format!("the walker tipped over: {t}"));
        }
        if let Some(s) = &self.stopped {
            return Some(format!(
                "stopped in step {} ({}): {}",
                s.step, s.phase, s.reason
            ));
        }
        (self.steps_done < self.steps_asked).then(|| {
            format!(
                "the run ended after {} of {} steps (a longer --duration-s gives the walk time)",
                self.steps_done, self.steps_asked
            )
        })
    }

    /// The walk's lines in the run's summary: the totals, then one row per step.
    pub fn summary(&self, w: &mut impl std::io::Write) -> std::io::Result<()> {
        writeln!(
            w,
            "walk: {} of {} steps, {:.3} m by odometry (true {} m); slip {} mm in all; attitude error after leveling at most {:.3} deg ({} steps outside the goal); smallest margin {} m",
            self.steps_done,
            self.steps_asked,
            self.distance_m,
            opt(self.true_distance_m, 1.0, 3),
            opt(self.slip_total_m, 1e3, 2),
            self.attitude_error_deg_max,
            self.steps_outside_goal.len(),
            opt(self.margin_min_m, 1.0, 3),
        )?;
        writeln!(
            w,
            "    # frame    stride_m  error_deg  true_deg  slip_mm  force_n  margin_m  odom_mm  ticks"
        )?;
        for s in &self.steps {
            writeln!(
                w,
                "  {:>3} {:<7} {:>9.3}{} {:>9.3} {:>9} {:>8} {:>8} {:>9} {:>8} {:>6}",
                s.step,
                minslip_names::Named::name(s.frame),
                s.stride_m,
                if s.shortened { "*" } else { " " },
                s.attitude_error_deg,
                opt(s.true_attitude_error_deg, 1.0, 3),
                opt(s.slip_step_m, 1e3, 2),
                opt(s.internal_force_n_max, 1.0, 0),
                opt(s.margin_min_m, 1.0, 3),
                opt(s.odometry_error_m, 1e3, 2),
                s.ticks,
            )?;
        }
        if let Some(stop) = &self.stopped {
            writeln!(
                w,
                "  stopped in step {} ({}): {}",
                stop.step, stop.phase, stop.reason
            )?;
        }
        if let Some(t) = &self.tip_over {
            writeln!(w, "  TIPPED OVER: {t}")?;
        }
        Ok(())
    }
}
