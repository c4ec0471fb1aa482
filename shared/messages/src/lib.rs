//! The IPC contract of minslip: the fixed-size samples the five services exchange.
//!
//! # Wire rules
//!
//! - Every payload is `#[repr(C)]`, `Copy`, [`ZeroCopySend`], with a stable
//!   `#[type_name]`, and holds only primitives and fixed arrays: it is written in place in
//!   shared memory and read in place by the subscribers, never serialized.
//! - Per-leg data sits in arrays of [`MAX_LEGS`]; `n_legs` says how many entries are used.
//!   Booleans travel as `u8` (0 or 1).
//! - Units are in the field names (`_m`, `_rad`, `_n`, `_ns`); times are CLOCK_MONOTONIC
//!   nanoseconds.
//! - Every loop sample carries the sequence number of the tick it belongs to (`seq`, the
//!   emulator's tick count) and the [`Stamps`] of every hop so far, so the receiver of the last
//!   hop knows every hop's latency and the end-to-end latency.
//! - One module per topic, holding its type and its service name ([`Topic::SERVICE`]); each
//!   topic is a publish-subscribe service paired with an event service of the same name.
#![warn(missing_docs)]

use iceoryx2::prelude::ZeroCopySend;

/// Most legs a sample carries.
pub const MAX_LEGS: usize = 16;

/// A sample type with its service name.
pub trait Topic: Copy + Default + core::fmt::Debug + ZeroCopySend + Send + 'static {
    /// iceoryx2 service name (also the event service's).
    const SERVICE: &'static str;
    /// Short name, as used in reports and logs.
    const NAME: &'static str;
}

/// Per-hop CLOCK_MONOTONIC timestamps of one tick's journey round the loop, ns (0: not yet).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("minslip::Stamps")]
pub struct Stamps {
    /// When the tick was due (the timer's absolute expiry): the loop's origin.
    pub tick_ns: u64,
    /// Emulator published the raw frame.
    pub emulator_pub_ns: u64,
    /// Ingest received it.
    pub ingest_recv_ns: u64,
    /// Ingest published the sensor sample.
    pub ingest_pub_ns: u64,
    /// Foot estimator received it.
    pub estimator_recv_ns: u64,
    /// Foot estimator published the estimate.
    pub estimator_pub_ns: u64,
    /// Solver received the estimate.
    pub solver_recv_ns: u64,
    /// Solver published the leg targets.
    pub solver_pub_ns: u64,
    /// Trajectory received them.
    pub trajectory_recv_ns: u64,
    /// Trajectory published the setpoints.
    pub trajectory_pub_ns: u64,
}

/// The stages of the chain that receive one loop sample and publish the next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Sensor ingest.
    Ingest,
    /// Foot estimator.
    Estimator,
    /// Solver.
    Solver,
    /// Trajectory.
    Trajectory,
}

impl Stamps {
    /// The stage's receive stamp.
    pub fn recv_mut(&mut self, s: Stage) -> &mut u64 {
        match s {
            Stage::Ingest => &mut self.ingest_recv_ns,
            Stage::Estimator => &mut self.estimator_recv_ns,
            Stage::Solver => &mut self.solver_recv_ns,
            Stage::Trajectory => &mut self.trajectory_recv_ns,
        }
    }

    /// The stage's publish stamp.
    pub fn pub_mut(&mut self, s: Stage) -> &mut u64 {
        match s {
            Stage::Ingest => &mut self.ingest_pub_ns,
            Stage::Estimator => &mut self.estimator_pub_ns,
            Stage::Solver => &mut self.solver_pub_ns,
            Stage::Trajectory => &mut self.trajectory_pub_ns,
        }
    }
}

/// A sample that travels round the loop: it has its tick's `seq` and the hops' stamps.
pub trait LoopSample {
    /// Tick number.
    fn seq(&self) -> u64;
    /// Stamps so far.
    fn stamps_mut(&mut self) -> &mut Stamps;
}

macro_rules! loop_sample {
    ($($t:ty),*) => {$(
        impl LoopSample for $t {
            fn seq(&self) -> u64 {
                self.seq
            }
            fn stamps_mut(&mut self) -> &mut Stamps {
                &mut self.stamps
            }
        }
    )*};
}

loop_sample!(
    raw_frame::RawFrame,
    sensor_sample::SensorSample,
    foot_estimate::FootEstimate,
    leg_targets::LegTargets,
    setpoints::Setpoints
);

/// The hops of the loop, in order: (topic name, sender's publish stamp, receiver's stamp).
pub const HOPS: [&str; 5] = [
    "raw_frame",
    "sensor_sample",
    "foot_estimate",
    "leg_targets",
    "setpoints",
];

impl Stamps {
    /// Latency of each hop in ns, given the emulator's receive time of the setpoints; `None`
    /// where a stamp is missing or out of order.
    pub fn hops(&self, emulator_recv_ns: u64) -> [Option<u64>; 5] {
        let d = |from: u64, to: u64| {
            if from > 0 && to >= from {
                Some(to - from)
            } else {
                None
            }
        };
        [
            d(self.emulator_pub_ns, self.ingest_recv_ns),
            d(self.ingest_pub_ns, self.estimator_recv_ns),
            d(self.estimator_pub_ns, self.solver_recv_ns),
            d(self.solver_pub_ns, self.trajectory_recv_ns),
            d(self.trajectory_pub_ns, emulator_recv_ns),
        ]
    }
}

pub mod raw_frame {
    //! Emulator (or hardware bridge) -> sensor ingest: the hardware's raw readings.
    use super::*;

    /// Raw sensor frame as the hardware reports it.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("minslip::RawFrame")]
    pub struct RawFrame {
        /// Tick number.
        pub seq: u64,
        /// Stamps so far.
        pub stamps: Stamps,
        /// Legs in use.
        pub n_legs: u32,
        /// 1 when the emulator held its setpoints this tick (deadline miss or stale input).
        pub held: u8,
        /// Padding.
        pub _pad: [u8; 3],
        /// Encoder leg lengths, m.
        pub length_m: [f64; MAX_LEGS],
        /// Load-cell normal forces, N.
        pub normal_force_n: [f64; MAX_LEGS],
        /// Contact switches (0/1).
        pub contact: [u8; MAX_LEGS],
        /// IMU pitch, rad.
        pub pitch_rad: f64,
        /// IMU roll, rad.
        pub roll_rad: f64,
    }

    impl Topic for RawFrame {
        const SERVICE: &'static str = "minslip/raw_frame";
        const NAME: &'static str = "raw_frame";
    }
}

pub mod sensor_sample {
    //! Sensor ingest -> foot estimator and solver: validated, converted, filtered readings.
    use super::*;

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
    }

    /// A validated sensor sample.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("minslip::SensorSample")]
    pub struct SensorSample {
        /// Tick number.
        pub seq: u64,
        /// Stamps so far.
        pub stamps: Stamps,
        /// Legs in use.
        pub n_legs: u32,
        /// 1 if every check passed; else see `reject`.
        pub valid: u8,
        /// Padding.
        pub _pad: [u8; 3],
        /// Reasons for rejection, [`reject`] flags.
        pub reject: u32,
        /// Frames lost before this one (sequence gap).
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
        const SERVICE: &'static str = "minslip/sensor_sample";
        const NAME: &'static str = "sensor_sample";
    }
}

pub mod foot_estimate {
    //! Foot estimator -> solver: terrain slopes at the feet and the non-slipping foot.
    use super::*;

    /// Slopes and the predicted non-slip foot for one sensor sample.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("minslip::FootEstimate")]
    pub struct FootEstimate {
        /// Tick number (of the sensor sample it was computed from).
        pub seq: u64,
        /// Stamps so far.
        pub stamps: Stamps,
        /// Legs in use.
        pub n_legs: u32,
        /// 1 if computed from a valid sample.
        pub valid: u8,
        /// 1 if the strategy used its fall-back.
        pub fallback: u8,
        /// Padding.
        pub _pad: [u8; 2],
        /// Foot presumed not to slip.
        pub non_slip_foot: u32,
        /// Padding.
        pub _pad2: u32,
        /// Pitch-plane slope theta_F per foot, rad.
        pub pitch_slope_rad: [f64; MAX_LEGS],
        /// Roll-plane slope gamma_F per foot, rad.
        pub roll_slope_rad: [f64; MAX_LEGS],
        /// The attitude command in force when it was computed (0: none).
        pub command_id: u64,
    }

    impl Topic for FootEstimate {
        const SERVICE: &'static str = "minslip/foot_estimate";
        const NAME: &'static str = "foot_estimate";
    }
}

pub mod leg_targets {
    //! Solver -> trajectory: the current maneuver's start and target lengths, every tick.
    use super::*;

    /// The maneuver in force.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("minslip::LegTargets")]
    pub struct LegTargets {
        /// Tick number.
        pub seq: u64,
        /// Stamps so far.
        pub stamps: Stamps,
        /// Legs in use.
        pub n_legs: u32,
        /// 1 when the solver has valid inputs and a plan; 0 means hold.
        pub valid: u8,
        /// Padding.
        pub _pad: [u8; 3],
        /// Changes whenever a new maneuver is planned (0: none yet).
        pub plan_id: u64,
        /// Non-slip foot of the plan.
        pub non_slip_foot: u32,
        /// Padding.
        pub _pad2: u32,
        /// Target attitude pitch, rad.
        pub target_pitch_rad: f64,
        /// Target attitude roll, rad.
        pub target_roll_rad: f64,
        /// Lengths at the plan's start, m.
        pub start_m: [f64; MAX_LEGS],
        /// Commanded lengths, m.
        pub target_m: [f64; MAX_LEGS],
        /// Predicted slip per foot, m.
        pub predicted_slip_m: [f64; MAX_LEGS],
        /// The attitude command in force at this tick (0: none).
        pub command_id: u64,
        /// Why the solver refused this tick ([`refusal`] value, 0: it did not).
        pub refusal: u32,
        /// Padding.
        pub _pad3: u32,
    }

    /// Why the solver refused a tick.
    pub mod refusal {
        /// No sensor sample of the estimate's tick.
        pub const NO_SAMPLE: u32 = 1;
        /// The sample was invalid.
        pub const INVALID_SAMPLE: u32 = 2;
        /// The estimate was invalid.
        pub const INVALID_ESTIMATE: u32 = 3;
        /// Inputs older than the age limit.
        pub const STALE: u32 = 4;
        /// No attitude command yet.
        pub const NO_COMMAND: u32 = 5;
    }

    impl Topic for LegTargets {
        const SERVICE: &'static str = "minslip/leg_targets";
        const NAME: &'static str = "leg_targets";
    }
}

pub mod setpoints {
    //! Trajectory -> emulator (or hardware bridge): this tick's actuator setpoints.
    use super::*;

    /// Actuator setpoints for one tick.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("minslip::Setpoints")]
    pub struct Setpoints {
        /// Tick number these setpoints answer.
        pub seq: u64,
        /// Stamps of the whole loop.
        pub stamps: Stamps,
        /// Legs in use.
        pub n_legs: u32,
        /// 1 to move; 0 means hold the current lengths.
        pub valid: u8,
        /// Padding.
        pub _pad: [u8; 3],
        /// Setpoints, m.
        pub length_m: [f64; MAX_LEGS],
    }

    impl Topic for Setpoints {
        const SERVICE: &'static str = "minslip/setpoints";
        const NAME: &'static str = "setpoints";
    }
}

pub mod attitude_command {
    //! Launcher (scenario) -> solver: the absolute attitude to hold.
    use super::*;

    /// An absolute attitude command.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("minslip::AttitudeCommand")]
    pub struct AttitudeCommand {
        /// Increases with every new command (0: none).
        pub command_id: u64,
        /// When it was issued, ns.
        pub issued_ns: u64,
        /// Target pitch, rad.
        pub pitch_rad: f64,
        /// Target roll, rad.
        pub roll_rad: f64,
    }

    impl Topic for AttitudeCommand {
        const SERVICE: &'static str = "minslip/attitude_command";
        const NAME: &'static str = "attitude_command";
    }
}

pub mod status {
    //! Every service -> launcher (and monitors): heartbeat and state.
    use super::*;

    /// Service states.
    pub mod state {
        /// Ports created, waiting for the loop.
        pub const READY: u32 = 1;
        /// Processing.
        pub const RUNNING: u32 = 2;
        /// Shutting down; statistics written.
        pub const STOPPED: u32 = 3;
        /// Failed.
        pub const FAILED: u32 = 4;
    }

    /// Heartbeat of one service.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("minslip::Status")]
    pub struct Status {
        /// Index of the service in the launcher's list.
        pub service: u32,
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
        /// Samples processed.
        pub processed: u64,
        /// Last tick seen.
        pub last_seq: u64,
    }

    impl Topic for Status {
        const SERVICE: &'static str = "minslip/status";
        const NAME: &'static str = "status";
    }
}

pub mod loop_status {
    //! The actuator side (emulator or hardware bridge) -> monitors (`minslip top`, the zenoh
    //! bridge): the loop's figures over the last window, published every
    //! [`LoopStatus::PERIOD_NS`]; no one in the loop reads it.
    use super::*;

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

    /// Names of [`LoopStatus::hop_ns`]: the five loop hops, then the UDP round trip (hardware
    /// bridge only).
    pub const HOP_NAMES: [&str; 6] = [
        "raw_frame",
        "sensor_sample",
        "foot_estimate",
        "leg_targets",
        "setpoints",
        "udp",
    ];

    /// The loop's state and recent latency.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("minslip::LoopStatus")]
    pub struct LoopStatus {
        /// Publisher's index in the group (0: the actuator side).
        pub service: u32,
        /// Legs in use.
        pub n_legs: u32,
        /// What the actuator side is: 0 the emulator, 1 the hardware bridge.
        pub backend: u32,
        /// Padding.
        pub _pad: u32,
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
        /// Per hop over the window, [`HOP_NAMES`] order.
        pub hop_ns: [Quantiles; 6],
        /// Body pitch, rad.
        pub pitch_rad: f64,
        /// Body roll, rad.
        pub roll_rad: f64,
        /// Leg lengths, m.
        pub length_m: [f64; MAX_LEGS],
    }

    impl LoopStatus {
        /// How often it is published, ns.
        pub const PERIOD_NS: u64 = 500_000_000;
    }

    impl Topic for LoopStatus {
        const SERVICE: &'static str = "minslip/loop_status";
        const NAME: &'static str = "loop_status";
    }
}

pub mod control {
    //! Launcher -> services: start the loop (the emulator arms its tick timer).
    use super::*;

    /// Commands.
    pub mod command {
        /// Start ticking at `at_ns`.
        pub const START: u32 = 1;
    }

    /// A run-control message.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("minslip::Control")]
    pub struct Control {
        /// [`command`] value.
        pub command: u32,
        /// Padding.
        pub _pad: u32,
        /// When to act, CLOCK_MONOTONIC ns.
        pub at_ns: u64,
    }

    impl Topic for Control {
        const SERVICE: &'static str = "minslip/control";
        const NAME: &'static str = "control";
    }
}

pub mod fault {
    //! Launcher (scenario) -> services: injected faults, for testing the group's reactions.
    use super::*;

    /// Fault kinds.
    pub mod kind {
        /// Actuator `target` stops moving (until [`UNSTALL`]).
        pub const STALL_ACTUATOR: u32 = 1;
        /// Actuator `target` moves again.
        pub const UNSTALL: u32 = 2;
        /// The emulator drops its next `count` frames.
        pub const DROP_FRAMES: u32 = 3;
        /// The emulator puts NaN in field `target` (0 length, 1 force, 2 pitch) of `count` frames.
        pub const NAN_FIELD: u32 = 4;
        /// Service `target` (launcher index) delays its next `count` samples by `value` us.
        pub const DELAY: u32 = 5;
    }

    /// One injected fault.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("minslip::Fault")]
    pub struct Fault {
        /// Increases with every fault (0: none).
        pub fault_id: u64,
        /// [`kind`] value.
        pub kind: u32,
        /// Leg, field or service index, by kind.
        pub target: u32,
        /// Samples or frames affected.
        pub count: u32,
        /// Padding.
        pub _pad: u32,
        /// Kind-specific value (delay in us).
        pub value: f64,
    }

    impl Topic for Fault {
        const SERVICE: &'static str = "minslip/fault";
        const NAME: &'static str = "fault";
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hops_from_stamps() {
        let s = Stamps {
            tick_ns: 100,
            emulator_pub_ns: 110,
            ingest_recv_ns: 130,
            ingest_pub_ns: 135,
            estimator_recv_ns: 150,
            estimator_pub_ns: 152,
            solver_recv_ns: 170,
            solver_pub_ns: 175,
            trajectory_recv_ns: 190,
            trajectory_pub_ns: 191,
        };
        assert_eq!(
            s.hops(211),
            [Some(20), Some(15), Some(18), Some(15), Some(20)]
        );
        let mut broken = s;
        broken.ingest_recv_ns = 0;
        assert_eq!(broken.hops(211)[0], None);
    }

    #[test]
    fn samples_are_fixed_size_and_aligned() {
        assert_eq!(core::mem::size_of::<Stamps>(), 80);
        assert_eq!(core::mem::align_of::<raw_frame::RawFrame>(), 8);
        assert_eq!(core::mem::size_of::<setpoints::Setpoints>() % 8, 0);
    }
}
