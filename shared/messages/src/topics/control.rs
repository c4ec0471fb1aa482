//! Launcher -> services: start the loop (the emulator arms its tick timer).

use super::prelude::*;

pub use crate::codes::command;

topic!(Control, "control");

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
