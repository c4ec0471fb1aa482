//! Launcher (scenario), ground station (zenoh bridge) or replay -> solver: the absolute
//! attitude to hold.

use super::prelude::*;

/// Short name.
pub const NAME: &str = "attitude_command";
/// Service name.
pub const SERVICE: &str = "minslip/attitude_command";

/// Who issued a command ([`AttitudeCommand::source`]).
pub mod source {
    /// The run's scenario (the launcher).
    pub const SCENARIO: u32 = 1;
    /// A ground station, through the zenoh bridge.
    pub const GROUND: u32 = 2;
    /// A live replay re-injecting a recorded command.
    pub const REPLAY: u32 = 3;

    /// The name of a source code.
    pub fn name(code: u32) -> &'static str {
        match code {
            SCENARIO => "scenario",
            GROUND => "ground",
            REPLAY => "replay",
            _ => "unknown",
        }
    }
}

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
    /// Padding.
    pub _pad: u32,
}

impl Topic for AttitudeCommand {
    const ID: TopicId = TopicId::AttitudeCommand;
}
