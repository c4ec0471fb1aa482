//! Launcher (scenario), ground station (zenoh bridge) or replay -> solver: the absolute
//! attitude to hold.

use super::prelude::*;

pub use crate::codes::source;

topic!(AttitudeCommand, "attitude_command");

/// An absolute attitude command.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("minslip::AttitudeCommand")]
pub struct AttitudeCommand {
    /// Increases with every new command (0: none).
    pub command_id: u64,
    /// When it was issued, ns.
    pub issued_ns: u64,
    /// Target pitch, rad.
    pub pitch_rad: f64,
    /// Target roll, rad.
    pub roll_rad: f64,
    /// Who issued it ([`source`] code).
    pub source: u32,
    /// Steps to walk under this command (a frame walker; 0: stand). After each step the
    /// body levels to the rig's `gait.body`; the attitude above is held before and after.
    pub steps: u32,
}
