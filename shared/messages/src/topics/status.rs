//! Every service -> launcher (and monitors): heartbeat and state.

use super::prelude::*;

pub use crate::codes::state;

topic!(Status, "status");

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
    /// Padding.
    pub _pad: u32,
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
}
