//! Solver -> trajectory: the current maneuver's start and target lengths, every tick.

use super::prelude::*;

/// Short name.
pub const NAME: &str = "leg_targets";
/// Service name.
pub const SERVICE: &str = "minslip/leg_targets";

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
}

/// Why the solver refused a tick.
pub mod refusal {
    /// No sensor sample of the estimate's tick.
    pub const NO_SAMPLE: u32 = 1;
    /// The sample was invalid.
    pub const INVALID_SAMPLE: u32 = 2;
    /// The estimate was invalid.
    pub const INVALID_ESTIMATE: u32 = 3;
    /// Inputs older than the age limit.
    pub const STALE: u32 = 4;
    /// No attitude command yet.
    pub const NO_COMMAND: u32 = 5;

    /// Every refusal with its name (0: none).
    pub const NAMES: [(u32, &str); 6] = [
        (0, "none"),
        (NO_SAMPLE, "no_sample"),
        (INVALID_SAMPLE, "invalid_sample"),
        (INVALID_ESTIMATE, "invalid_estimate"),
        (STALE, "stale"),
        (NO_COMMAND, "no_command"),
    ];

    /// The name of a refusal code.
    pub fn name(code: u32) -> &'static str {
        NAMES
            .iter()
            .find(|(c, _)| *c == code)
            .map_or("unknown", |(_, n)| n)
    }
}

impl Topic for LegTargets {
    const ID: TopicId = TopicId::LegTargets;
}
