//! The actuator side (emulator or hardware bridge) -> monitors (`minslip top`, the zenoh
//! bridge): the loop's figures over the last window, published every
//! [`LoopStatus::PERIOD_NS`]; no one in the loop reads it.

use super::prelude::*;

topic!(LoopStatus, "loop_status");

/// Latency percentiles over a window, ns (all 0: no samples).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("minslip::Quantiles")]
pub struct Quantiles {
    /// Samples in the window.
    pub count: u64,
    /// Median, ns.
    pub p50_ns: u64,
    /// 99th percentile, ns.
    pub p99_ns: u64,
    /// 99.9th percentile, ns.
    pub p999_ns: u64,
    /// Largest, ns.
    pub max_ns: u64,
}

/// The loop's state and recent latency.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("minslip::LoopStatus")]
pub struct LoopStatus {
    /// The publisher (the actuator side: emulator or hardware bridge).
    pub service: ServiceCode,
    /// Legs in use.
    pub n_legs: u32,
    /// When published, ns.
    pub now_ns: u64,
    /// Length of the window the percentiles cover, ns.
    pub window_ns: u64,
    /// Ticks so far (cumulative, like the counters below).
    pub ticks: u64,
    /// Ticks on time.
    pub on_time: u64,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// Held ticks.
    pub held_ticks: u64,
    /// Lost samples (sequence gaps).
    pub lost_samples: u64,
    /// End to end over the window.
    pub e2e_ns: Quantiles,
    /// Per hop over the window, [`Hop::ALL`] order.
    pub hop_ns: [Quantiles; Hop::COUNT],
    /// Body pitch, rad.
    pub pitch_rad: f64,
    /// Body roll, rad.
    pub roll_rad: f64,
    /// Leg lengths, m.
    pub length_m: [f64; MAX_LEGS],
    /// The attitude command in force at the solver, as the last leg targets showed it.
    pub command_id: u64,
    /// The frame drive's position, m (0 without a drive).
    pub drive_m: f64,
    /// 1 when the walker has a frame drive.
    pub has_drive: u8,
    /// The walk's phase the last applied setpoints named (`codes::walk`).
    pub walk: u8,
    /// Padding.
    pub _pad_walk: [u8; 2],
    /// The step they named (0-based; the steps done once the walk is over).
    pub step: u32,
}

impl LoopStatus {
    /// How often it is published, ns.
    pub const PERIOD_NS: u64 = 500_000_000;
}
