//! Foot estimator -> solver: the stance it estimated from (the sensor sample's), terrain
//! slopes at the feet and the non-slipping foot: everything the solver plans with,
//! computed once, in one sample (the solver reads no other input of the tick).

use super::prelude::*;

pub use crate::codes::{map_fallback, origin};

topic!(
    FootEstimate,
    "foot_estimate",
    older = [SIZE_WITHOUT_COS_SIN, SIZE_WITHOUT_DRIVE],
    upgraded = FootEstimate::upgraded_from
);

/// Slopes and the predicted non-slip foot for one sensor sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("minslip::FootEstimate")]
pub struct FootEstimate {
    /// Tick (of the sensor sample it was computed from) and stamps.
    pub env: Envelope,
    /// Legs in use.
    pub n_legs: u32,
    /// 1 if computed from a valid sample.
    pub valid: u8,
    /// 1 if the strategy used its fall-back.
    pub fallback: u8,
    /// 1 if the sensor sample it was computed from was valid (ingest's checks).
    pub sample_valid: u8,
    /// Padding.
    pub _pad: u8,
    /// Foot presumed not to slip.
    pub non_slip_foot: u32,
    /// Padding.
    pub _pad2: u32,
    /// The stance it was computed from (the sensor sample's): leg lengths, m.
    pub length_m: [f64; MAX_LEGS],
    /// Filtered normal forces, N.
    pub normal_force_n: [f64; MAX_LEGS],
    /// Ground contact (0/1).
    pub contact: [u8; MAX_LEGS],
    /// Body pitch, rad.
    pub pitch_rad: f64,
    /// Body roll, rad.
    pub roll_rad: f64,
    /// Pitch-plane slope theta_F per foot, rad.
    pub pitch_slope_rad: [f64; MAX_LEGS],
    /// Roll-plane slope gamma_F per foot, rad.
    pub roll_slope_rad: [f64; MAX_LEGS],
    /// Where each foot's pitch slope came from ([`origin`] codes).
    pub pitch_slope_origin: [u8; MAX_LEGS],
    /// Where each foot's roll slope came from ([`origin`] codes).
    pub roll_slope_origin: [u8; MAX_LEGS],
    /// The attitude command in force when it was computed (0: none).
    pub command_id: u64,
    /// The terrain map the estimate saw, by its publish time (0: none): what a replay feeds
    /// back.
    pub map_published_ns: u64,
    /// Its age in ticks, from the sample whose pose its scan used.
    pub map_age_ticks: u64,
    /// Per foot, why the map gave no plane ([`map_fallback`] codes).
    pub map_fallback: [u8; MAX_LEGS],
    /// Per foot, the pitch-plane slope of the map's plane, rad (NaN: none), whether or not
    /// the plan used it (`*_slope_origin` says what it used).
    pub map_pitch_slope_rad: [f32; MAX_LEGS],
    /// Per foot, the roll-plane slope of the map's plane, rad (NaN: none).
    pub map_roll_slope_rad: [f32; MAX_LEGS],
    /// Per foot, the known cells the map's plane fit used (0: no fit).
    pub map_cells: [u16; MAX_LEGS],
    /// Per foot, the fit's RMS residual, m.
    pub map_residual_m: [f32; MAX_LEGS],
    /// Per foot, the pitch-plane slope as the solver plans with it: (cos, sin) of
    /// `pitch_slope_rad`, worked out once, by the estimator (the solver takes no trigonometric
    /// function of it).
    pub pitch_slope_cos_sin: [[f64; 2]; MAX_LEGS],
    /// Per foot, the roll-plane slope likewise: (cos, sin) of `roll_slope_rad`.
    pub roll_slope_cos_sin: [[f64; 2]; MAX_LEGS],
    /// The stance's drive and body position (the sensor sample's): the frame drive's
    /// position, m (0 without a drive).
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

/// The size of a foot estimate before it carried its slopes as (cos, sin), bytes: what logs
/// written before hold (the (cos, sin) are worked out from the angles when read).
pub const SIZE_WITHOUT_COS_SIN: usize = std::mem::offset_of!(FootEstimate, pitch_slope_cos_sin);

/// The size of a foot estimate before it carried the drive and the body position, bytes.
pub const SIZE_WITHOUT_DRIVE: usize = std::mem::offset_of!(FootEstimate, drive_m);

impl FootEstimate {
    /// Fills what a foot estimate of an earlier layout (`len` bytes) lacks: the (cos, sin)
    /// of its slope angles when it was written before it carried them.
    fn upgraded_from(&mut self, len: usize) {
        if len > SIZE_WITHOUT_COS_SIN {
            return;
        }
        for i in 0..MAX_LEGS {
            let (ps, pc) = self.pitch_slope_rad[i].sin_cos();
            let (rs, rc) = self.roll_slope_rad[i].sin_cos();
            self.pitch_slope_cos_sin[i] = [pc, ps];
            self.roll_slope_cos_sin[i] = [rc, rs];
        }
    }
}
