//! Trajectory -> actuator side: this tick's actuator setpoints.

use super::prelude::*;

topic!(Setpoints, "setpoints");

/// Actuator setpoints for one tick.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("minslip::Setpoints")]
pub struct Setpoints {
    /// The tick these setpoints answer, and the stamps of the whole loop.
    pub env: Envelope,
    /// Legs in use.
    pub n_legs: u32,
    /// 1 to move; 0 means hold the current lengths.
    pub valid: u8,
    /// Padding.
    pub _pad: [u8; 3],
    /// Setpoints, m.
    pub length_m: [f64; MAX_LEGS],
}
