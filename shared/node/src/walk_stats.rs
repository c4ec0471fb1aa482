//! A live walk's statistics: what the solver's gait planner did at each step
//! ([`WalkStats`], in the solver's record) and what the emulator saw the walker do
//! ([`StepTruth`], in the actuator side's), joined by step index in the run report.

use minslip_gait::Phase;
use minslip_rig::FrameName;
use serde::{Deserialize, Serialize};

/// Steps a service keeps the figures of (preallocated at start; later steps are counted in
/// `steps_unrecorded`, not kept).
pub const STEPS_KEPT: usize = 4096;

/// One step as the solver planned and leveled it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlannedStep {
    /// Step number, from 0.
    pub index: u32,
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
    /// The margin the planner predicted for the standing frame, m.
    pub margin_planned_m: f64,
    /// The attitude the step leveled to, rad.
    pub target_pitch_rad: f64,
    /// Its roll, rad.
    pub target_roll_rad: f64,
    /// Levelings run (the first plan and its re-plans).
    pub levelings: u32,
    /// The measured attitude's error from the target after the last leveling, deg.
    pub attitude_error_deg: f64,
    /// Whether that is within the rig's goal tolerance (`solver.replan_tolerance_deg`).
    pub within_goal: bool,
    /// The tick the step began and the tick it was leveled.
    pub ticks: [u64; 2],
    /// The body's position estimate (the sample's odometry) when leveled, m.
    pub body_m: [f64; 3],
}

/// Where and why a walk stopped before its last step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WalkStop {
    /// The step it was in (0-based).
    pub step: u32,
    /// The phase (`None`: planning the step).
    pub phase: Option<Phase>,
    /// The leg it is about, if one.
    pub leg: Option<usize>,
    /// Why, in words.
    pub reason: String,
    /// The tick.
    pub tick: u64,
}

/// The solver's walk.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WalkStats {
    /// Steps the command in force asked for.
    pub steps_asked: u32,
    /// The steps done, in order.
    pub steps: Vec<PlannedStep>,
    /// Steps done but not kept (beyond [`STEPS_KEPT`]).
    pub steps_unrecorded: u64,
    /// Where it stopped early, if it did.
    pub stopped: Option<WalkStop>,
}

/// One step as the emulator saw it (the truth the sensors do not give).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepTruth {
    /// Step number, from 0 (the setpoints' `step`).
    pub index: u32,
    /// Ticks from its first setpoints to the next step's (or the walk's end).
    pub ticks: u64,
    /// Each foot's slip along its path over the step, m.
    pub slip_m: Vec<f64>,
    /// Peak internal (sum of tangential) force over the step, N.
    pub internal_force_n_max: f64,
    /// Smallest stability margin of the feet in contact over the step, m.
    pub margin_min_m: f64,
    /// True pitch at the step's end, rad.
    pub pitch_rad: f64,
    /// True roll at the step's end, rad.
    pub roll_rad: f64,
    /// True body position at the step's end, m.
    pub body_m: [f64; 3],
    /// The frame drive at the step's end, m.
    pub drive_m: f64,
}
