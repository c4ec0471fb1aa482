//! Actuator side (emulator or hardware bridge) -> sensor ingest: the hardware's raw
//! readings.

use super::prelude::*;

topic!(
    RawFrame,
    "raw_frame",
    older = [
        std::mem::offset_of!(RawFrame, drive_m),
        std::mem::offset_of!(RawFrame, truth_valid)
    ]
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
    /// 1 when the `truth_*` fields hold the emulated walker's true state (the emulator's
    /// frames); 0 from hardware, which knows only what its sensors read. No stage of the loop
    /// reads them: they are for the views and the report (what really happened).
    pub truth_valid: u8,
    /// Padding.
    pub _pad3: [u8; 3],
    /// Periods the actuator side's tick slept through before this one (its timer's
    /// overruns: each a deadline miss, no setpoints applied in it); 0 on time.
    pub overran_periods: u32,
    /// The body reference point's true world position, m (the rig's world frame).
    pub truth_body_position_m: [f64; 3],
    /// The body's true pitch, rad.
    pub truth_pitch_rad: f64,
    /// The body's true roll, rad.
    pub truth_roll_rad: f64,
    /// Each foot's true world position, m.
    pub truth_foot_m: [[f64; 3]; MAX_LEGS],
    /// Each planted foot's net slip since slip counting began (the run's start, or its
    /// touchdown), world, m: the report's `slip_m` is its length. Zero in the air.
    pub truth_slip_m: [[f64; 3]; MAX_LEGS],
    /// Whether each foot truly stands on the ground (it has a stick anchor), 0/1; the contact
    /// switch can read otherwise (a lightly loaded foot).
    pub truth_contact: [u8; MAX_LEGS],
}
