//! Sensor ingest -> foot estimator and solver: validated, converted, filtered readings.

use super::prelude::*;

/// Short name.
pub const NAME: &str = "sensor_sample";
/// Service name.
pub const SERVICE: &str = "minslip/sensor_sample";

/// Why ingest marked a sample invalid (bit flags in [`SensorSample::reject`]).
pub mod reject {
    /// A value is NaN or infinite.
    pub const NOT_FINITE: u32 = 1;
    /// A value is outside its physical range.
    pub const OUT_OF_RANGE: u32 = 2;
    /// Frames were lost before this one.
    pub const SEQUENCE_GAP: u32 = 4;
    /// The frame is older than the age limit.
    pub const TOO_OLD: u32 = 8;
    /// The leg count does not match the rig.
    pub const LEG_COUNT: u32 = 16;
    /// The frame's tick repeats or goes back (a duplicate or a reordered frame).
    pub const OUT_OF_ORDER: u32 = 32;

    /// Every flag with its name, for reports and CSV.
    pub const NAMES: [(u32, &str); 6] = [
        (NOT_FINITE, "not_finite"),
        (OUT_OF_RANGE, "out_of_range"),
        (SEQUENCE_GAP, "sequence_gap"),
        (TOO_OLD, "too_old"),
        (LEG_COUNT, "leg_count"),
        (OUT_OF_ORDER, "out_of_order"),
    ];

    /// The names of the reasons set in `mask`, in bit order.
    pub fn names(mask: u32) -> impl Iterator<Item = &'static str> {
        NAMES
            .iter()
            .filter(move |(f, _)| mask & f != 0)
            .map(|(_, n)| *n)
    }
}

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
}

impl Topic for SensorSample {
    const ID: TopicId = TopicId::SensorSample;
}
