//! Foot estimator -> solver: the stance it estimated from (the sensor sample's), terrain
//! slopes at the feet and the non-slipping foot: everything the solver plans with,
//! computed once, in one sample (the solver reads no other input of the tick).

use super::prelude::*;

/// Short name.
pub const NAME: &str = "foot_estimate";
/// Service name.
pub const SERVICE: &str = "minslip/foot_estimate";

/// Where a foot's slope came from ([`FootEstimate::pitch_slope_origin`], ...).
pub mod origin {
    /// Relative foot elevations (Eq 9 / 31).
    pub const FOOT_POSITIONS: u8 = 1;
    /// The line to the non-slipping foot.
    pub const FOOT_LINE: u8 = 2;
    /// A terrain map: the live map (with the terrain mapper), else the rig's terrain.
    pub const TERRAIN_MAP: u8 = 3;
    /// A least-squares plane through the contact feet.
    pub const LEAST_SQUARES: u8 = 4;
    /// Level (no estimate possible).
    pub const LEVEL: u8 = 5;

    /// Every origin with its name.
    pub const NAMES: [(u8, &str); 5] = [
        (FOOT_POSITIONS, "foot-positions"),
        (FOOT_LINE, "foot-line"),
        (TERRAIN_MAP, "terrain-map"),
        (LEAST_SQUARES, "least-squares"),
        (LEVEL, "level"),
    ];

    /// The name of a code ("unknown" for any other).
    pub fn name(code: u8) -> &'static str {
        NAMES
            .iter()
            .find(|(c, _)| *c == code)
            .map_or("unknown", |(_, n)| n)
    }
}

/// Why the live terrain map gave no plane for a foot ([`FootEstimate::map_fallback`]); with
/// `solver.slopes = "terrain-map"` that foot's slope came from `foot-line` instead.
pub mod map_fallback {
    /// The map gave a plane (or the group runs no mapper).
    pub const NONE: u8 = 0;
    /// No map yet (the mapper has not published, or is not running).
    pub const NO_MAP: u8 = 1;
    /// The newest map is older than `mapper.max_age_ms`.
    pub const STALE: u8 = 2;
    /// The foot lies outside the map.
    pub const OUTSIDE: u8 = 3;
    /// Too few known cells around the foot.
    pub const TOO_FEW_CELLS: u8 = 4;

    /// Every reason with its name.
    pub const NAMES: [(u8, &str); 4] = [
        (NO_MAP, "no_map"),
        (STALE, "stale"),
        (OUTSIDE, "outside"),
        (TOO_FEW_CELLS, "too_few_cells"),
    ];

    /// The name of a code ("none" for [`NONE`] and any unknown code).
    pub fn name(code: u8) -> &'static str {
        NAMES
            .iter()
            .find(|(c, _)| *c == code)
            .map_or("none", |(_, n)| n)
    }
}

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
}

impl Topic for FootEstimate {
    const ID: TopicId = TopicId::FootEstimate;
}
