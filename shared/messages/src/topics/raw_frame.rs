//! Actuator side (emulator or hardware bridge) -> sensor ingest: the hardware's raw
//! readings.

use super::prelude::*;

topic!(
    RawFrame,
    "raw_frame",
    older = [std::mem::offset_of!(RawFrame, drive_m)]
);

/// Raw sensor frame as the hardware reports it.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("minslip::RawFrame")]
pub struct RawFrame {
    /// Tick and stamps.
    pub env: Envelope,
    /// Legs in use.
    pub n_legs: u32,
    /// 1 when the actuators held their setpoints this tick (deadline miss or stale input).
    pub held: u8,
    /// Padding.
    pub _pad: [u8; 3],
    /// Encoder leg lengths, m.
    pub length_m: [f64; MAX_LEGS],
    /// Load-cell normal forces, N.
    pub normal_force_n: [f64; MAX_LEGS],
    /// Contact switches (0/1).
    pub contact: [u8; MAX_LEGS],
    /// IMU pitch, rad.
    pub pitch_rad: f64,
    /// IMU roll, rad.
    pub roll_rad: f64,
    /// The frame drive's encoder, m (0 without a drive).
    pub drive_m: f64,
    /// 1 when the walker has a frame drive (`drive_m` is a reading).
    pub has_drive: u8,
    /// Padding.
    pub _pad2: [u8; 7],
}
