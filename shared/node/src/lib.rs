//! minslip's node runtime: what every service process of the group shares, so that a
//! service crate holds only its logic and a small `run()`.
//!
//! - [`ctx`]: which service a process is, its stop flag, its placement (CPUs and memory at
//!   start, SCHED_FIFO when its loop starts);
//! - [`heartbeat`]: the `status` beat every 10 ms, with the service's counters;
//! - [`counters`]: counters declared with `counters!`, carried by the heartbeat, merged over
//!   a service's incarnations;
//! - [`command`]: the one rule by which a stage takes an attitude command;
//! - [`faults`]: injected faults as they reach a service;
//! - [`stage`]: the stage loop of the four chain services (the runtime writes each sample's
//!   envelope: its tick and stamps);
//! - [`accounting`]: the actuator side's loop accounting, one implementation for the
//!   emulator, the hardware bridge and the emulated controllers;
//! - [`hlog`]: the status windows as an HdrHistogram interval log, written off the loop;
//! - [`stats`]: the typed, versioned statistics each process writes at stop ([`hist`]: their
//!   histograms and allocation accounting);
//! - [`windows`]: probe-on and probe-off windows, and the actuator side's figures split by
//!   them;
//! - [`alloc`]: the counting allocator that shows the loop allocates nothing;
//! - [`convert`]: message arrays to the math crate's types, at the edge.
//!
//! The transport (how samples move) is `minslip-transport`'s; this crate is about how a
//! process runs.
#![warn(missing_docs)]

pub mod accounting;
pub mod actuator;
pub mod alloc;
pub mod command;
pub mod convert;
pub mod counters;
pub mod ctx;
pub mod faults;
pub mod ground;
pub mod heartbeat;
pub mod hist;
pub mod hlog;
pub mod map_stats;
pub mod stage;
pub mod stats;
pub mod walk_stats;
pub mod windows;

pub use accounting::{LoopAccounting, LoopWindow};
pub use actuator::{ActuatorLogic, ActuatorSide, FrameEnvelope};
pub use counters::Counters;
pub use ctx::{Placement, ServiceCtx, apply_placement, stop_flag};
pub use heartbeat::{HEARTBEAT_NS, Heartbeat, Progress};
pub use stage::{
    ServiceError, ServiceResult, StageCounts, StageLogic, StageStats, WAIT, run_stage, stage_output,
};
pub use stats::{Detail, ServiceStats, new_histogram, new_histograms};
