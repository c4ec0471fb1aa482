//! Every enumeration that travels on the wire, in one place: each is a module of integer codes
//! with their names (declared with the crate's `codes!` macro), re-exported by the topic that carries it (for instance
//! `foot_estimate::origin`). A reader checks a code where it reads it: `name()` gives
//! `"unknown"` (or the table's default) for a code it does not list.

// attitude_command
codes! {
    /// Who issued a command ([`crate::attitude_command::AttitudeCommand::source`]).
    pub mod source: u32, other = "unknown" {
        /// The run's scenario (the launcher).
        SCENARIO = 1 => "scenario",
        /// A ground station, through the zenoh bridge.
        GROUND = 2 => "ground",
        /// A live replay re-injecting a recorded command.
        REPLAY = 3 => "replay",
        /// A Foxglove client, through the live view (`--foxglove-commands`).
        FOXGLOVE = 4 => "foxglove",
    }
}

// control
codes! {
    /// Commands.
    pub mod command: u32, other = "unknown" {
        /// Start ticking at `at_ns`.
        START = 1 => "start",
    }
}

// fault
codes! {
    /// Fault kinds.
    pub mod kind: u32, other = "unknown" {
        /// Actuator `target` stops moving (until [`UNSTALL`]).
        STALL_ACTUATOR = 1 => "stall-actuator",
        /// Actuator `target` moves again.
        UNSTALL = 2 => "unstall-actuator",
        /// The emulator drops its next `count` frames.
        DROP_FRAMES = 3 => "drop-frames",
        /// The emulator puts NaN in field `target` (0 length, 1 force, 2 pitch) of `count` frames.
        NAN_FIELD = 4 => "nan",
        /// Service `target` (a [`crate::ServiceCode`]) delays its next `count` samples by
        /// `value` us.
        DELAY = 5 => "delay",
    }
}

// foot_estimate
codes! {
    /// Where a foot's slope came from ([`crate::foot_estimate::FootEstimate::pitch_slope_origin`], ...).
    pub mod origin: u8, other = "unknown" {
        /// Relative foot elevations (Eq 9 / 31).
        FOOT_POSITIONS = 1 => "foot-positions",
        /// The line to the non-slipping foot.
        FOOT_LINE = 2 => "foot-line",
        /// A terrain map: the live map (with the terrain mapper), else the rig's terrain.
        TERRAIN_MAP = 3 => "terrain-map",
        /// A least-squares plane through the contact feet.
        LEAST_SQUARES = 4 => "least-squares",
        /// Level (no estimate possible).
        LEVEL = 5 => "level",
    }
}

// foot_estimate
codes! {
    /// Why the live terrain map gave no plane for a foot ([`crate::foot_estimate::FootEstimate::map_fallback`]); with
    /// `solver.slopes = "terrain-map"` that foot's slope came from `foot-line` instead.
    pub mod map_fallback: u8, other = "none" {
        /// The map gave a plane (or the group runs no mapper).
        NONE = 0 => "none",
        /// No map yet (the mapper has not published, or is not running).
        NO_MAP = 1 => "no_map",
        /// The newest map is older than `mapper.max_age_ms`.
        STALE = 2 => "stale",
        /// The foot lies outside the map.
        OUTSIDE = 3 => "outside",
        /// Too few known cells around the foot.
        TOO_FEW_CELLS = 4 => "too_few_cells",
    }
}

// leg_targets
codes! {
    /// Why the solver refused a tick.
    pub mod refusal: u32, other = "unknown" {
        /// It did not refuse.
        NONE = 0 => "none",
        /// No sensor sample of the estimate's tick.
        NO_SAMPLE = 1 => "no_sample",
        /// The sample was invalid.
        INVALID_SAMPLE = 2 => "invalid_sample",
        /// The estimate was invalid.
        INVALID_ESTIMATE = 3 => "invalid_estimate",
        /// Inputs older than the age limit.
        STALE = 4 => "stale",
        /// No attitude command yet.
        NO_COMMAND = 5 => "no_command",
    }
}

codes! {
    /// Where a frame walker's walk is ([`crate::leg_targets::LegTargets::walk`]): the gait
    /// planner's phases (`minslip_gait::Phase`, by the same names), then the walk's end.
    pub mod walk: u8, other = "unknown" {
        /// Not walking (a standing command, or no frames).
        NONE = 0 => "none",
        /// The stepping frame's legs retract.
        LIFT = 1 => "lift",
        /// The drive moves the stepping frame.
        SLIDE = 2 => "slide",
        /// The stepping frame's legs extend to contact.
        LOWER = 3 => "lower",
        /// A common leg change.
        ALTITUDE = 4 => "altitude",
        /// Every foot down; the body levels.
        LEVEL = 5 => "level",
        /// Every step asked for is done.
        DONE = 6 => "done",
        /// The walk stopped before its last step (the solver's statistics say why).
        STOPPED = 7 => "stopped",
    }
}

// sensor_sample
codes! {
    /// Why ingest marked a sample invalid (bit flags in [`crate::sensor_sample::SensorSample::reject`]).
    pub mod reject: u32, other = "unknown" {
        /// A value is NaN or infinite.
        NOT_FINITE = 1 => "not_finite",
        /// A value is outside its physical range.
        OUT_OF_RANGE = 2 => "out_of_range",
        /// Frames were lost before this one.
        SEQUENCE_GAP = 4 => "sequence_gap",
        /// The frame is older than the age limit.
        TOO_OLD = 8 => "too_old",
        /// The leg count does not match the rig.
        LEG_COUNT = 16 => "leg_count",
        /// The frame's tick repeats or goes back (a duplicate or a reordered frame).
        OUT_OF_ORDER = 32 => "out_of_order",
        ;
        /// The names of the reasons set in `mask`, in bit order.
        pub fn names(mask: u32) -> impl Iterator<Item = &'static str> {
            NAMES
                .iter()
                .filter(move |(f, _)| mask & f != 0)
                .map(|(_, n)| *n)
        }
    }
}

// status
codes! {
    /// Service states.
    pub mod state: u32, other = "unknown" {
        /// Ports created, waiting for the loop.
        READY = 1 => "ready",
        /// Processing.
        RUNNING = 2 => "running",
        /// Shutting down; statistics written.
        STOPPED = 3 => "stopped",
        /// Failed.
        FAILED = 4 => "failed",
    }
}
