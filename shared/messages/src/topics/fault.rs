//! Launcher (scenario) -> services: injected faults, for testing the group's reactions.

use super::prelude::*;

pub use crate::codes::kind;

topic!(Fault, "fault");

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
