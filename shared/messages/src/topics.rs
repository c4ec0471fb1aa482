//! One module per topic: its sample type, its short name and its service name.

use crate::{Envelope, Hop, ServiceCode, Topic, TopicId};
use iceoryx2::prelude::ZeroCopySend;

use crate::MAX_LEGS;

pub mod raw_frame {
    //! Actuator side (emulator or hardware bridge) -> sensor ingest: the hardware's raw
    //! readings.
    use super::*;

    /// Short name.
    pub const NAME: &str = "raw_frame";
    /// Service name.
    pub const SERVICE: &str = "minslip/raw_frame";

    /// Raw sensor frame as the hardware reports it.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("minslip::RawFrame")]
    pub struct RawFrame {
        /// Tick and stamps.
        pub env: Envelope,
        /// Legs in use.
        pub n_legs: u32,
        /// 1 when the actuators held their setpoints this tick (deadline miss or stale input).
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
        const ID: TopicId = TopicId::RawFrame;
    }
}

pub mod sensor_sample {
    //! Sensor ingest -> foot estimator and solver: validated, converted, filtered readings.
    use super::*;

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
}

pub mod foot_estimate {
    //! Foot estimator -> solver: the stance it estimated from (the sensor sample's), terrain
    //! slopes at the feet and the non-slipping foot: everything the solver plans with,
    //! computed once, in one sample (the solver reads no other input of the tick).
    use super::*;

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
        /// The rig's terrain map.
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
    }

    impl Topic for FootEstimate {
        const ID: TopicId = TopicId::FootEstimate;
    }
}

pub mod leg_targets {
    //! Solver -> trajectory: the current maneuver's start and target lengths, every tick.
    use super::*;

    /// Short name.
    pub const NAME: &str = "leg_targets";
    /// Service name.
    pub const SERVICE: &str = "minslip/leg_targets";

    /// The maneuver in force.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("minslip::LegTargets")]
    pub struct LegTargets {
        /// Tick and stamps.
        pub env: Envelope,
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

        /// Every refusal with its name (0: none).
        pub const NAMES: [(u32, &str); 6] = [
            (0, "none"),
            (NO_SAMPLE, "no_sample"),
            (INVALID_SAMPLE, "invalid_sample"),
            (INVALID_ESTIMATE, "invalid_estimate"),
            (STALE, "stale"),
            (NO_COMMAND, "no_command"),
        ];

        /// The name of a refusal code.
        pub fn name(code: u32) -> &'static str {
            NAMES
                .iter()
                .find(|(c, _)| *c == code)
                .map_or("unknown", |(_, n)| n)
        }
    }

    impl Topic for LegTargets {
        const ID: TopicId = TopicId::LegTargets;
    }
}

pub mod setpoints {
    //! Trajectory -> actuator side: this tick's actuator setpoints.
    use super::*;

    /// Short name.
    pub const NAME: &str = "setpoints";
    /// Service name.
    pub const SERVICE: &str = "minslip/setpoints";

    /// Actuator setpoints for one tick.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
    #[type_name("minslip::Setpoints")]
    pub struct Setpoints {
        /// The tick these setpoints answer, and the stamps of the whole loop.
        pub env: Envelope,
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
        const ID: TopicId = TopicId::Setpoints;
    }
}

pub mod attitude_command {
    //! Launcher (scenario), ground station (zenoh bridge) or replay -> solver: the absolute
    //! attitude to hold.
    use super::*;

    /// Short name.
    pub const NAME: &str = "attitude_command";
    /// Service name.
    pub const SERVICE: &str = "minslip/attitude_command";

    /// Who issued a command ([`AttitudeCommand::source`]).
    pub mod source {
        /// The run's scenario (the launcher).
        pub const SCENARIO: u32 = 1;
        /// A ground station, through the zenoh bridge.
        pub const GROUND: u32 = 2;
        /// A live replay re-injecting a recorded command.
        pub const REPLAY: u32 = 3;

        /// The name of a source code.
        pub fn name(code: u32) -> &'static str {
            match code {
                SCENARIO => "scenario",
                GROUND => "ground",
                REPLAY => "replay",
                _ => "unknown",
            }
        }
    }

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
        /// Who issued it ([`source`] code).
        pub source: u32,
        /// Padding.
        pub _pad: u32,
    }

    impl Topic for AttitudeCommand {
        const ID: TopicId = TopicId::AttitudeCommand;
    }
}

pub mod status {
    //! Every service -> launcher (and monitors): heartbeat and state.
    use super::*;

    /// Short name.
    pub const NAME: &str = "status";
    /// Service name.
    pub const SERVICE: &str = "minslip/status";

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

        /// The name of a state code.
        pub fn name(code: u32) -> &'static str {
            match code {
                READY => "ready",
                RUNNING => "running",
                STOPPED => "stopped",
                FAILED => "failed",
                _ => "unknown",
            }
        }
    }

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

    impl Topic for Status {
        const ID: TopicId = TopicId::Status;
    }
}

pub mod loop_status {
    //! The actuator side (emulator or hardware bridge) -> monitors (`minslip top`, the zenoh
    //! bridge): the loop's figures over the last window, published every
    //! [`LoopStatus::PERIOD_NS`]; no one in the loop reads it.
    use super::*;

    /// Short name.
    pub const NAME: &str = "loop_status";
    /// Service name.
    pub const SERVICE: &str = "minslip/loop_status";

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
    }

    impl LoopStatus {
        /// How often it is published, ns.
        pub const PERIOD_NS: u64 = 500_000_000;
    }

    impl Topic for LoopStatus {
        const ID: TopicId = TopicId::LoopStatus;
    }
}

pub mod control {
    //! Launcher -> services: start the loop (the emulator arms its tick timer).
    use super::*;

    /// Short name.
    pub const NAME: &str = "control";
    /// Service name.
    pub const SERVICE: &str = "minslip/control";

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
        const ID: TopicId = TopicId::Control;
    }
}

pub mod fault {
    //! Launcher (scenario) -> services: injected faults, for testing the group's reactions.
    use super::*;

    /// Short name.
    pub const NAME: &str = "fault";
    /// Service name.
    pub const SERVICE: &str = "minslip/fault";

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
        /// Service `target` (a [`crate::ServiceCode`]) delays its next `count` samples by
        /// `value` us.
        pub const DELAY: u32 = 5;

        /// The name of a kind code.
        pub fn name(code: u32) -> &'static str {
            match code {
                STALL_ACTUATOR => "stall-actuator",
                UNSTALL => "unstall-actuator",
                DROP_FRAMES => "drop-frames",
                NAN_FIELD => "nan",
                DELAY => "delay",
                _ => "unknown",
            }
        }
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
        /// Leg, field or service code, by kind.
        pub target: u32,
        /// Samples or frames affected.
        pub count: u32,
        /// Padding.
        pub _pad: u32,
        /// Kind-specific value (delay in us).
        pub value: f64,
    }

    impl Topic for Fault {
        const ID: TopicId = TopicId::Fault;
    }
}
