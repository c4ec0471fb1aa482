//! Every service -> launcher (and monitors): heartbeat and state.

use super::prelude::*;

pub use crate::codes::state;

topic!(Status, "status");

/// Counters a heartbeat carries at most (`Status::counters`).
pub const COUNTER_SLOTS: usize = 32;

/// Heartbeat of one service.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("minslip::Status")]
pub struct Status {
    /// Which service.
    pub service: ServiceCode,
    /// [`state`] value.
    pub state: u32,
    /// Process id.
    pub pid: u32,
    /// How many of `counters` hold the service's counters.
    pub n_counters: u32,
    /// Heartbeat counter.
    pub heartbeat: u64,
    /// When sent, ns.
    pub now_ns: u64,
    /// Samples processed (the actuator side: ticks checked).
    pub processed: u64,
    /// Last tick seen.
    pub last_seq: u64,
    /// The actuator side: ticks on time so far (others: 0).
    pub on_time: u64,
    /// The actuator side: deadline misses so far (others: 0).
    pub deadline_misses: u64,
    /// The service's counters so far, in the order of its counters' names
    /// (`minslip_node::counters`): what it counted survives it, should it die before it can
    /// write its statistics.
    pub counters: [u64; COUNTER_SLOTS],
}
