//! Foot estimator -> solver: the stance it estimated from (the sensor sample's), terrain
//! slopes at the feet and the non-slipping foot: everything the solver plans with,
//! computed once, in one sample (the solver reads no other input of the tick).

use super::prelude::*;

pub use crate::codes::{map_fallback, origin};

topic!(FootEstimate, "foot_estimate");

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
}

/// The size of a foot estimate before it carried its slopes as (cos, sin), bytes: what logs
/// written before hold (read by [`FootEstimate::from_older`]).
pub const SIZE_WITHOUT_COS_SIN: usize = std::mem::offset_of!(FootEstimate, pitch_slope_cos_sin);

impl FootEstimate {
    /// A foot estimate from the bytes of one written before it carried its slopes as (cos,
    /// sin) ([`SIZE_WITHOUT_COS_SIN`] of them): its fields as written, the (cos, sin) worked
    /// out from the angles. `None` for any other length.
    pub fn from_older(b: &[u8]) -> Option<Self> {
        if b.len() != SIZE_WITHOUT_COS_SIN {
            return None;
        }
        let mut e = Self::default();
        // SAFETY: the older layout is this one's prefix (the new fields were appended), the
        // destination is a valid FootEstimate at least `b.len()` bytes long, and every bit
        // pattern of its integer and float fields is valid.
        unsafe {
            std::ptr::copy_nonoverlapping(b.as_ptr(), (&raw mut e).cast::<u8>(), b.len());
        }
        for i in 0..MAX_LEGS {
            let (ps, pc) = e.pitch_slope_rad[i].sin_cos();
            let (rs, rc) = e.roll_slope_rad[i].sin_cos();
            e.pitch_slope_cos_sin[i] = [pc, ps];
            e.roll_slope_cos_sin[i] = [rc, rs];
        }
        Some(e)
    }
}
