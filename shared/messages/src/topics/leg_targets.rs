//! Solver -> trajectory: the current maneuver's start and target lengths, every tick.

use super::prelude::*;

pub use crate::codes::{refusal, walk};

topic!(
    LegTargets,
    "leg_targets",
    older = [std::mem::offset_of!(LegTargets, walk)]
);

/// The maneuver in force.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("minslip::LegTargets")]
pub struct LegTargets {
    /// Tick and stamps.
    pub env: Envelope,
    /// Legs in use.
    pub n_legs: u32,
    /// 1 when the solver has valid inputs and a plan; 0 means hold.
    pub valid: u8,
    /// Padding.
    pub _pad: [u8; 3],
    /// Changes whenever a new maneuver is planned (0: none yet).
    pub plan_id: u64,
    /// Non-slip foot of the plan.
    pub non_slip_foot: u32,
    /// Padding.
    pub _pad2: u32,
    /// Target attitude pitch, rad.
    pub target_pitch_rad: f64,
    /// Target attitude roll, rad.
    pub target_roll_rad: f64,
    /// Lengths at the plan's start, m.
    pub start_m: [f64; MAX_LEGS],
    /// Commanded lengths, m.
    pub target_m: [f64; MAX_LEGS],
    /// Predicted slip per foot, m.
    pub predicted_slip_m: [f64; MAX_LEGS],
    /// The attitude command in force at this tick (0: none).
    pub command_id: u64,
    /// Why the solver refused this tick ([`refusal`] value, 0: it did not).
    pub refusal: u32,
    /// Padding.
    pub _pad3: u32,
    /// Where the walk is ([`walk`] code; 0: not walking). In the lift, slide, lower and
    /// altitude phases the lengths are this tick's setpoints (the gait planner moves the
    /// legs at their speed), passed on as they are.
    pub walk: u8,
    /// 1 when `drive_m` is a setpoint (a walker with a frame drive).
    pub has_drive: u8,
    /// Padding.
    pub _pad_walk: [u8; 2],
    /// The step in progress, from 0 (the steps done, once the walk is over).
    pub step: u32,
    /// The frame drive's setpoint, m.
    pub drive_m: f64,
}
