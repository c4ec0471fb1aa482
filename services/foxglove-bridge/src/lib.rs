//! minslip in Foxglove, the visualisation most robotics teams use: a run's log as an MCAP
//! file ([`export`]), and a live Foxglove WebSocket view of a running group ([`live`]), both
//! through Foxglove's own SDK (`foxglove`: its MCAP writer, its WebSocket server, its
//! well-known schemas), on the same channels ([`channels`]).
//!
//! | channel | schema | what |
//! |---|---|---|
//! | `/minslip/<topic>` for each recorded topic | [`msgs`] (JSON, described JSON Schemas `minslip.<Topic>`) | every sample: `raw_frame`, `sensor_sample`, `foot_estimate`, `leg_targets`, `setpoints`, `attitude_command`, `fault` |
//! | `/minslip/loop_status`, `/minslip/status/<service>` | [`msgs`] | live only: the actuator side's window, each service's heartbeats |
//! | `/tf` | `foxglove.FrameTransform` | world -> body (the emulator's true pose, else the estimate), every 20 ms of sample time |
//! | `/minslip/scene` | `foxglove.SceneUpdate` | body, legs, feet, terrain planes, each foot's true slip as an arrow, the non-slipping foot, every 20 ms |
//! | `/minslip/terrain_map` | `foxglove.Grid` | the live map at its world height |
//! | `/minslip/events` | `foxglove.Log` | every deadline-miss event, commands, faults (by node), supervision events |
//!
//! Log times are the samples' own clocks (the tick's due time; a command's issue time)
//! mapped to dates through the log's wall-clock anchor. The live view reads the group as the
//! zenoh bridge does: side subscribers, no listener, on CPUs the loop does not use.
#![warn(missing_docs)]

pub mod channels;
pub mod export;
pub mod live;
pub mod msgs;
pub mod scene;

/// Why an export or the live view failed.
#[derive(Debug, thiserror::Error)]
pub enum FoxgloveError {
    /// Foxglove's SDK.
    #[error("foxglove: {0}")]
    Sdk(String),
    /// The group's transport.
    #[error("{0}")]
    Transport(String),
}

impl From<foxglove::FoxgloveError> for FoxgloveError {
    fn from(e: foxglove::FoxgloveError) -> Self {
        Self::Sdk(e.to_string())
    }
}

impl From<minslip_transport::TransportError> for FoxgloveError {
    fn from(e: minslip_transport::TransportError) -> Self {
        Self::Transport(e.to_string())
    }
}
