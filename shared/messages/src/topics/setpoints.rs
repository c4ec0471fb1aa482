//! Trajectory -> actuator side: this tick's actuator setpoints.

use super::prelude::*;

pub use crate::codes::walk;

topic!(
    Setpoints,
    "setpoints",
    older = [std::mem::offset_of!(Setpoints, walk)]
);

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
    /// Where the walk is ([`walk`] code; 0: not walking). The leg targets'.
    pub walk: u8,
    /// 1 when `drive_m` is a setpoint (a walker with a frame drive).
    pub has_drive: u8,
    /// Padding.
    pub _pad_walk: [u8; 2],
    /// The leg targets' step in progress, from 0 (the steps done, once the walk is over).
    pub step: u32,
    /// The frame drive's setpoint, m.
    pub drive_m: f64,
}
