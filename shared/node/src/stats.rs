//! What every service reports when it stops: one typed, versioned record per process
//! (`<report-dir>/<service>.stats`, bincode), read back by the launcher. The contract between
//! the processes is these types, never string-keyed maps: a counter is a field.
//!
//! The run report's `counters` object is made from these structs by serde (field names become
//! keys), so the JSON keys are the field names below.

use crate::ctx::{Placement, ServiceCtx};
use minslip_messages::ServiceId;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

pub use crate::hist::{Allocs, Hist, new_histogram, new_histograms};
pub use crate::map_stats::{EstimatorStats, MapperCounters, MapperStats};

/// Version of the statistics record; a reader refuses any other.
pub const STATS_VERSION: u32 = 4;

/// Largest statistics file read, bytes.
pub const MAX_STATS_BYTES: u64 = 64 << 20;

crate::counters! {
    /// Sensor ingest's counters.
    pub struct IngestCounters {
        /// Frames received.
        frames,
        /// Samples delayed by an injected fault.
        delayed_by_fault,
        /// Frames lost in transport (sequence gaps).
        lost_samples,
        /// Frames refused: NaN or infinite values.
        rejected_not_finite,
        /// Frames refused: out of physical range.
        rejected_out_of_range,
        /// Frames refused: older than the age limit.
        rejected_too_old,
        /// Frames refused: wrong leg count.
        rejected_leg_count,
        /// Frames refused: a tick already seen (duplicate) or older than the last (reordered).
        rejected_out_of_order,
        /// Forward jumps of the tick larger than any plausible gap (a restarted actuator side).
        tick_jumps,
    }
}

crate::counters! {
    /// The foot estimator's counters.
    pub struct EstimatorCounters {
        /// Samples received.
        samples,
        /// Samples delayed by an injected fault.
        delayed_by_fault,
        /// Estimates that failed (no contact, bad sample).
        estimate_failures,
        /// Terrain maps taken (the newest, when one came).
        maps_received,
        /// Foot planes fitted from the live map (used with `solver.slopes = "terrain-map"`).
        map_slopes,
        /// Feet the map gave no plane for (with `terrain-map`: fell back to `foot-line`): no map
        /// yet.
        map_fallback_no_map,
        /// ... the map was older than `mapper.max_age_ms`.
        map_fallback_stale,
        /// ... the foot lay outside the map.
        map_fallback_outside,
        /// ... too few known cells around the foot.
        map_fallback_too_few_cells,
        /// Commands refused: dated more than 50 ms after the estimator's clock.
        future_commands,
    }
}

crate::counters! {
    /// The solver's counters.
    pub struct SolverCounters {
        /// Estimates received.
        estimates,
        /// Samples delayed by an injected fault.
        delayed_by_fault,
        /// Maneuvers planned (steps and re-plans included).
        plans,
        /// Re-plans for residual error.
        replans,
        /// Commands that could not be planned.
        infeasible,
        /// Commands refused: dated more than 50 ms after the solver's clock.
        future_commands,
        /// Refused ticks: invalid sample.
        refused_invalid_sample,
        /// Refused ticks: invalid estimate.
        refused_invalid_estimate,
        /// Refused ticks: inputs older than the age limit.
        refused_stale,
        /// Refused ticks: no command yet.
        refused_no_command,
    }
}

/// The command in force at the solver when it stopped (the run report's target).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CommandInForce {
    /// Its id (0: none).
    pub command_id: u64,
    /// Who issued it (`attitude_command::source` code).
    pub source: u32,
    /// Target pitch, rad.
    pub pitch_rad: f64,
    /// Target roll, rad.
    pub roll_rad: f64,
}

/// The solver's statistics.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SolverStats {
    /// Counters.
    pub counters: SolverCounters,
    /// Predicted slip per foot, summed over the commands' plans (and steps), m.
    pub predicted_slip_m: Vec<f64>,
    /// Predicted slip of the re-plans, summed, m.
    pub replan_predicted_slip_m: Vec<f64>,
    /// The command in force at the end.
    pub command: CommandInForce,
    /// Whether its maneuver (steps and re-plans included) was over at the end: the legs
    /// arrived, or gave up arriving, and nothing more was planned.
    pub settled: bool,
}

crate::counters! {
    /// The trajectory's counters.
    pub struct TrajectoryCounters {
        /// Leg targets received.
        targets,
        /// Samples delayed by an injected fault.
        delayed_by_fault,
        /// Plans started.
        trajectories,
        /// Ticks answered with hold.
        holds,
        /// Trajectories that could not be built.
        failures,
    }
}

crate::counters! {
    /// The actuator side's loop accounting, for the emulator and the hardware bridge alike.
    pub struct LoopCounters {
        /// Ticks whose deadline was checked; each is on time or a deadline miss.
        ticks,
        /// Ticks whose setpoints arrived before the deadline.
        on_time,
        /// Ticks whose setpoints did not arrive before the deadline.
        deadline_misses,
        /// Ticks the actuators held for want of timely setpoints.
        held_ticks,
        /// Ticks the setpoints themselves said hold.
        hold_commanded,
        /// Setpoints that arrived after their deadline (or for an older tick).
        late_setpoints,
        /// Setpoints refused: a length not finite, or the wrong leg count.
        refused_setpoints,
        /// Samples lost in transport (sequence gaps not explained otherwise).
        lost_samples,
        /// Duplicate sequence numbers from the peer.
        duplicates,
        /// Sequence numbers that went back.
        reordered,
        /// Sequence jumps larger than any plausible gap.
        sequence_jumps,
        /// Wake-ups with at least one deadline miss (a stall of N periods counts once).
        miss_events,
        /// Of the misses, timer periods that passed without a wake-up (the tick overran).
        overruns,
        /// Of the misses, ticks that woke more than half the deadline late (the platform left the
        /// chain less than half its time).
        late_wake_misses,
        /// Ticks in safe hold (from the second deadline miss in a row).
        safe_hold_ticks,
    }
}

crate::counters! {
    /// What only the emulator counts.
    pub struct EmulatorCounters {
        /// Sequence gaps in the setpoints received (not counting `outage_gaps`).
        setpoint_gaps,
        /// Ticks without setpoints because a stage on the way was restarting (the gap before a
        /// sample marked restarted): never produced, not lost.
        outage_gaps,
        /// Frames swallowed by the dropped-frame fault.
        dropped_frames,
        /// Physics ticks that failed (the pose is kept).
        physics_failures,
        /// Ticks in safe hold in which a leg still moved (must stay 0: no motion on stale data).
        moved_on_stale,
        /// Ticks an actuator was stalled by an injected fault.
        stalled_ticks,
        /// Faults refused: aimed at a leg the walker does not have, or of an unknown kind.
        refused_faults,
    }
}

crate::counters! {
    /// What only the hardware bridge counts.
    pub struct BridgeCounters {
        /// Sensor frames received and published.
        frames,
        /// Setpoint frames sent.
        setpoint_frames,
        /// Hellos sent.
        hellos,
        /// Times the link went down (no frame for the link timeout).
        link_losses,
        /// Datagrams refused (bad magic, version, kind, length, checksum, or a NaN).
        refused,
        /// Well-formed frames refused: wrong leg count, or not a sensor frame.
        unexpected,
        /// Of those, sensor frames of another leg count than the rig's (controllers of another
        /// walker).
        wrong_legs,
        /// Sends that failed.
        send_errors,
    }
}

/// What the actuator emulator's heartbeats count: the loop's counters, then its own.
pub type EmulatorBeat = (LoopCounters, EmulatorCounters);

/// What the hardware bridge's heartbeats count: the loop's counters, then its own.
pub type BridgeBeat = (LoopCounters, BridgeCounters);

/// The names and the gauges of the counters `service`'s heartbeats carry, in slot order.
pub fn beat_counters(service: ServiceId) -> (Vec<&'static str>, Vec<&'static str>) {
    use crate::counters::Counters;
    fn of<C: Counters>() -> (Vec<&'static str>, Vec<&'static str>) {
        (C::names(), C::gauges())
    }
    match service {
        ServiceId::ActuatorEmulator => of::<EmulatorBeat>(),
        ServiceId::HardwareBridge => of::<BridgeBeat>(),
        ServiceId::SensorIngest => of::<IngestCounters>(),
        ServiceId::FootEstimator => of::<EstimatorCounters>(),
        ServiceId::MszaSolver => of::<SolverCounters>(),
        ServiceId::Trajectory => of::<TrajectoryCounters>(),
        ServiceId::TerrainMapper => of::<crate::map_stats::MapperCounters>(),
    }
}

/// What the emulated controllers (`emulate-hardware`) count on the wire.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct WireCounters {
    /// Sensor frames sent.
    pub frames_sent: u64,
    /// Setpoint frames received (well-formed).
    pub setpoint_frames: u64,
    /// Hellos received.
    pub hellos: u64,
    /// Setpoint frames lost on the way (sequence gaps).
    pub setpoint_frames_lost: u64,
    /// Setpoint frames that repeated one already received.
    pub setpoint_duplicates: u64,
    /// Setpoint frames older than the last one.
    pub setpoint_reordered: u64,
    /// Setpoint frame counters that jumped.
    pub setpoint_jumps: u64,
    /// Well-formed frames with the wrong leg count.
    pub wrong_legs: u64,
    /// Sends that failed (peer unreachable).
    pub send_errors: u64,
    /// Datagrams refused, per reason, in `DecodeError::NAMES` order.
    pub refused: [u64; minslip_hwproto::DecodeError::COUNT],
}

/// The actuator side's histograms, ns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopHistograms {
    /// End to end: tick due -> its setpoints at the actuator side.
    pub e2e: Hist,
    /// The chain alone: the raw frame's publish (or arrival) -> its setpoints.
    pub chain: Hist,
    /// Per chain hop, `Hop::CHAIN` order.
    pub hops: [Hist; 5],
    /// Timer wake-up lateness (the bridge: frame arrival jitter).
    pub jitter: Hist,
    /// The UDP round trip (hardware backend).
    pub udp: Option<Hist>,
    /// One physics tick (emulator).
    pub physics: Option<Hist>,
}

/// One foot at the end of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct FootEnd {
    /// Leg length, m.
    pub length_m: f64,
    /// Net slip, m (emulated walkers only).
    pub slip_m: Option<f64>,
    /// Slip along the path, m (emulated walkers only).
    pub slip_path_m: Option<f64>,
}

/// The actuator side's statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActuatorStats {
    /// The loop's accounting.
    pub counters: LoopCounters,
    /// The emulator's own counters.
    pub emulator: Option<EmulatorCounters>,
    /// The bridge's own counters.
    pub bridge: Option<BridgeCounters>,
    /// The emulated controllers' wire counters.
    pub wire: Option<WireCounters>,
    /// Histograms.
    pub histograms: LoopHistograms,
    /// The last tick index (ticks run from 0 at the loop's START, across restarts).
    pub last_tick: u64,
    /// Final body pitch, rad (NaN: never heard).
    pub final_pitch_rad: f64,
    /// Final body roll, rad.
    pub final_roll_rad: f64,
    /// Peak internal force, N (emulated walkers only).
    pub internal_force_n_max: Option<f64>,
    /// Each foot at the end.
    pub feet: Vec<FootEnd>,
    /// Emulated time, s.
    pub duration_s: f64,
}

/// What a service reports beyond the common part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Detail {
    /// The emulator, the hardware bridge, or the emulated controllers.
    Actuator(Box<ActuatorStats>),
    /// Sensor ingest.
    Ingest(IngestCounters),
    /// Foot estimator.
    Estimator(Box<EstimatorStats>),
    /// Solver.
    Solver(SolverStats),
    /// Trajectory.
    Trajectory(TrajectoryCounters),
    /// Terrain mapper.
    Mapper(Box<MapperStats>),
}

/// Everything one service reports at stop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServiceStats {
    /// [`STATS_VERSION`].
    pub version: u32,
    /// Service name ([`ServiceId::name`]).
    pub service: String,
    /// The group it ran in ([`ServiceCtx::group`]).
    pub group: String,
    /// Process id.
    pub pid: u32,
    /// Placement it ran with.
    pub placement: Placement,
    /// Heap allocations of the loop thread after start-up.
    pub allocs: Allocs,
    /// Processing time per sample (receive -> publish), ns.
    pub busy: Option<Hist>,
    /// Free-text notes (last errors, fall-backs).
    pub notes: Vec<String>,
    /// The service's own figures.
    pub detail: Detail,
}

/// Why statistics could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum StatsError {
    /// File IO.
    #[error("{path}: {cause}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        cause: std::io::Error,
    },
    /// Encoding, decoding or the version.
    #[error("{path}: {reason}")]
    Format {
        /// File.
        path: PathBuf,
        /// Cause.
        reason: String,
    },
    /// The file could not be written.
    #[error(transparent)]
    Write(#[from] minslip_outfile::OutFileError),
}

impl ServiceStats {
    /// The statistics of `ctx`'s service, this process, with the placement in force and the
    /// loop thread's allocations `allocs` (taken when its loop ended: building these
    /// statistics allocates).
    pub fn new(ctx: &ServiceCtx, allocs: Allocs, detail: Detail) -> Self {
        Self {
            version: STATS_VERSION,
            service: ctx.service.name().to_string(),
            group: ctx.group.clone(),
            pid: std::process::id(),
            placement: ctx.placement(),
            allocs,
            busy: None,
            notes: Vec::new(),
            detail,
        }
    }

    /// The service these are of.
    pub fn service_id(&self) -> Option<ServiceId> {
        ServiceId::parse(&self.service)
    }

    /// The actuator side's figures, if these are its.
    pub fn actuator(&self) -> Option<&ActuatorStats> {
        match &self.detail {
            Detail::Actuator(a) => Some(a),
            _ => None,
        }
    }

    /// The estimator's figures, if these are its.
    pub fn estimator(&self) -> Option<&EstimatorStats> {
        match &self.detail {
            Detail::Estimator(e) => Some(e),
            _ => None,
        }
    }

    /// The mapper's figures, if these are its.
    pub fn mapper(&self) -> Option<&MapperStats> {
        match &self.detail {
            Detail::Mapper(m) => Some(m),
            _ => None,
        }
    }

    /// The solver's figures, if these are its.
    pub fn solver(&self) -> Option<&SolverStats> {
        match &self.detail {
            Detail::Solver(s) => Some(s),
            _ => None,
        }
    }

    /// Every counter by its field name (the run report's `counters.<service>`); a per-reason
    /// array becomes one counter per reason (`refused_<reason>`).
    pub fn counters(&self) -> BTreeMap<String, u64> {
        let mut out = BTreeMap::new();
        let mut add = |v: Result<serde_json::Value, serde_json::Error>| {
            if let Ok(serde_json::Value::Object(m)) = v {
                out.extend(m.into_iter().filter_map(|(k, v)| Some((k, v.as_u64()?))));
            }
        };
        match &self.detail {
            Detail::Actuator(a) => {
                add(serde_json::to_value(a.counters));
                if let Some(e) = &a.emulator {
                    add(serde_json::to_value(e));
                }
                if let Some(b) = &a.bridge {
                    add(serde_json::to_value(b));
                }
                if let Some(w) = &a.wire {
                    add(serde_json::to_value(w));
                    for (name, n) in minslip_hwproto::DecodeError::NAMES.iter().zip(w.refused) {
                        out.insert(format!("refused_{name}"), n);
                    }
                }
            }
            Detail::Ingest(c) => add(serde_json::to_value(c)),
            Detail::Estimator(e) => add(serde_json::to_value(e.counters)),
            Detail::Mapper(m) => add(serde_json::to_value(m.counters)),
            Detail::Solver(s) => add(serde_json::to_value(s.counters)),
            Detail::Trajectory(c) => add(serde_json::to_value(c)),
        }
        out
    }

    /// File name of a service's statistics in the run directory.
    pub fn path(dir: &Path, service: ServiceId) -> PathBuf {
        dir.join(format!("{}.stats", service.name()))
    }

    /// Writes to `<dir>/<service>.stats` whole or not at all (beside it, then renamed into
    /// place over the previous incarnation's).
    pub fn write(&self, dir: &Path) -> Result<PathBuf, StatsError> {
        let path = dir.join(format!("{}.stats", self.service));
        let bytes =
            bincode::serde::encode_to_vec(self, bincode::config::standard()).map_err(|e| {
                StatsError::Format {
                    path: path.clone(),
                    reason: e.to_string(),
                }
            })?;
        Ok(minslip_outfile::Rules::force(true).write(&path, &bytes)?)
    }

    /// Reads `<dir>/<service>.stats` (bounded; the version must be [`STATS_VERSION`]).
    pub fn read(dir: &Path, service: ServiceId) -> Result<Self, StatsError> {
        let path = Self::path(dir, service);
        let io = |cause| StatsError::Io {
            path: path.clone(),
            cause,
        };
        let mut bytes = Vec::new();
        std::fs::File::open(&path)
            .map_err(io)?
            .take(MAX_STATS_BYTES)
            .read_to_end(&mut bytes)
            .map_err(io)?;
        let fmt = |reason: String| StatsError::Format {
            path: path.clone(),
            reason,
        };
        let (s, _): (Self, usize) =
            bincode::serde::decode_from_slice(&bytes, bincode::config::standard())
                .map_err(|e| fmt(e.to_string()))?;
        if s.version != STATS_VERSION {
            return Err(fmt(format!(
                "statistics version {} (this minslip reads {STATS_VERSION})",
                s.version
            )));
        }
        Ok(s)
    }
}
