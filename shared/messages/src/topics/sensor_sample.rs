//! Sensor ingest -> foot estimator and solver: validated, converted, filtered readings.

use super::prelude::*;

pub use crate::codes::reject;

topic!(
    SensorSample,
    "sensor_sample",
    older = [std::mem::offset_of!(SensorSample, drive_m)]
);

/// A validated sensor sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("minslip::SensorSample")]
pub struct SensorSample {
    /// Tick and stamps.
    pub env: Envelope,
    /// Legs in use.
    pub n_legs: u32,
    /// 1 if every check passed; else see `reject`.
    pub valid: u8,
    /// Padding.
    pub _pad: [u8; 3],
    /// Reasons for rejection, [`reject`] flags.
    pub reject: u32,
    /// Frames lost before this one (sequence gap, saturated).
    pub lost: u32,
    /// Leg lengths, m.
    pub length_m: [f64; MAX_LEGS],
    /// Filtered normal forces, N.
    pub normal_force_n: [f64; MAX_LEGS],
    /// Ground contact (0/1).
    pub contact: [u8; MAX_LEGS],
    /// Pitch, rad.
    pub pitch_rad: f64,
    /// Roll, rad.
    pub roll_rad: f64,
    /// The frame drive's position, m (0 without a drive).
    pub drive_m: f64,
    /// 1 when the walker has a frame drive (`drive_m` is a reading).
    pub has_drive: u8,
    /// 1 when `body_position_m` is ingest's estimate (0, in a log written before it was:
    /// the rig's initial position).
    pub position_valid: u8,
    /// Padding.
    pub _pad_walk: [u8; 6],
    /// The body's position estimate, world frame, m: leg odometry from the planted feet,
    /// the leg lengths, the attitude and the drive (`minslip_gait::Odometry`), from the rig's
    /// initial position; every stage places the feet with it.
    pub body_position_m: [f64; 3],
}
