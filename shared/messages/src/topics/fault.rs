//! Launcher (scenario) -> services: injected faults, for testing the group's reactions.

use super::prelude::*;

/// Short name.
pub const NAME: &str = "fault";
/// Service name.
pub const SERVICE: &str = "minslip/fault";

/// Fault kinds.
pub mod kind {
    /// Actuator `target` stops moving (until [`UNSTALL`]).
    pub const STALL_ACTUATOR: u32 = 1;
    /// Actuator `target` moves again.
    pub const UNSTALL: u32 = 2;
    /// The emulator drops its next `count` frames.
    pub const DROP_FRAMES: u32 = 3;
    /// The emulator puts NaN in field `target` (0 length, 1 force, 2 pitch) of `count` frames.
    pub const NAN_FIELD: u32 = 4;
    /// Service `target` (a [`crate::ServiceCode`]) delays its next `count` samples by
    /// `value` us.
    pub const DELAY: u32 = 5;

    /// The name of a kind code.
    pub fn name(code: u32) -> &'static str {
        match code {
            STALL_ACTUATOR => "stall-actuator",
            UNSTALL => "unstall-actuator",
            DROP_FRAMES => "drop-frames",
            NAN_FIELD => "nan",
            DELAY => "delay",
            _ => "unknown",
        }
    }
}

/// One injected fault.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("minslip::Fault")]
pub struct Fault {
    /// Increases with every fault (0: none).
    pub fault_id: u64,
    /// [`kind`] value.
    pub kind: u32,
    /// Leg, field or service code, by kind.
    pub target: u32,
    /// Samples or frames affected.
    pub count: u32,
    /// Padding.
    pub _pad: u32,
    /// Kind-specific value (delay in us).
    pub value: f64,
}

impl Topic for Fault {
    const ID: TopicId = TopicId::Fault;
}
