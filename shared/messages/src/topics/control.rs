//! Launcher -> services: start the loop (the emulator arms its tick timer).

use super::prelude::*;

/// Short name.
pub const NAME: &str = "control";
/// Service name.
pub const SERVICE: &str = "minslip/control";

/// Commands.
pub mod command {
    /// Start ticking at `at_ns`.
    pub const START: u32 = 1;
}

/// A run-control message.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("minslip::Control")]
pub struct Control {
    /// [`command`] value.
    pub command: u32,
    /// Padding.
    pub _pad: u32,
    /// When to act, CLOCK_MONOTONIC ns.
    pub at_ns: u64,
}

impl Topic for Control {
    const ID: TopicId = TopicId::Control;
}
