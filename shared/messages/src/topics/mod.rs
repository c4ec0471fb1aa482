//! One module per topic: its sample type, its short name and its service name.

/// What every topic module uses.
mod prelude {
    pub(super) use crate::{Envelope, Hop, MAX_LEGS, ServiceCode, Topic, TopicId};
    pub(super) use iceoryx2_bb_derive_macros::ZeroCopySend;
    pub(super) use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
}

pub mod attitude_command;
pub mod control;
pub mod fault;
pub mod foot_estimate;
pub mod leg_targets;
pub mod loop_status;
pub mod raw_frame;
pub mod sensor_sample;
pub mod setpoints;
pub mod status;
pub mod terrain_map;
