//! What every service reports when it stops: one typed, versioned record per process
//! (`<report-dir>/<service>.stats`, bincode), read back by the launcher. The contract between
//! the processes is these types, never string-keyed maps: a counter is a field.
//!
//! The run report's `counters` object is made from these structs by serde (field names become
//! keys), so the JSON keys are the field names below.

use crate::ctx::{Placement, ServiceCtx};
use hdrhistogram::Histogram;
use hdrhistogram::serialization::{Deserializer, Serializer, V2Serializer};
use minslip_messages::ServiceId;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

pub use crate::map_stats::{EstimatorStats, MapperCounters, MapperStats};

/// Version of the statistics record; a reader refuses any other.
pub const STATS_VERSION: u32 = 3;

/// Largest statistics file read, bytes.
pub const MAX_STATS_BYTES: u64 = 64 << 20;

/// A latency histogram of nanoseconds: 1 ns to 10 s at 3 significant digits, allocated once
/// at start-up (recording never allocates).
pub fn new_histogram() -> Result<Histogram<u64>, hdrhistogram::CreationError> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3)
}

/// `N` empty latency histograms (start-up only: they allocate).
pub fn new_histograms<const N: usize>() -> Result<[Histogram<u64>; N], hdrhistogram::CreationError>
{
    let mut v = Vec::with_capacity(N);
    for _ in 0..N {
        v.push(new_histogram()?);
    }
    // N elements were pushed: the conversion cannot fail; map it to the crate's error anyway.
    v.try_into()
        .map_err(|_| hdrhistogram::CreationError::HighLessThanTwiceLow)
}

/// A histogram as it travels in a statistics file: HdrHistogram's V2 encoding.
#[derive(Debug, Clone, PartialEq)]
pub struct Hist(pub Histogram<u64>);

impl Serialize for Hist {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut buf = Vec::new();
        V2Serializer::new()
            .serialize(&self.0, &mut buf)
            .map_err(serde::ser::Error::custom)?;
        s.serialize_bytes(&buf)
    }
}

impl<'de> Deserialize<'de> for Hist {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let bytes: Vec<u8> = serde::de::Deserialize::deserialize(d)?;
        Deserializer::new()
            .deserialize(&mut bytes.as_slice())
            .map(Hist)
            .map_err(serde::de::Error::custom)
    }
}

impl From<&Histogram<u64>> for Hist {
    fn from(h: &Histogram<u64>) -> Self {
        Hist(h.clone())
    }
}

/// Heap allocations of the loop thread after start-up (`alloc`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Allocs {
    /// Allocations counted; `None`: the process did not count (no counting allocator).
    pub after_start: Option<u64>,
    /// Loop iterations over which they were counted (ticks, or samples handled).
    pub iterations: u64,
}

impl Allocs {
    /// This thread's count so far, for a loop that ran `iterations` in all (the count started
    /// again after the first [`crate::alloc::WARMUP`], see [`Allocs::warm`]).
    pub fn now(iterations: u64) -> Self {
        Self {
            after_start: crate::alloc::counted(),
            iterations: iterations.saturating_sub(crate::alloc::WARMUP),
        }
    }

    /// Call once per loop iteration with the iterations so far: at the end of the warm-up,
    /// the count starts again from zero.
    pub fn warm(iterations: u64) {
        if iterations == crate::alloc::WARMUP {
            crate::alloc::start_counting();
        }
    }

    /// Allocations per iteration, if counted (not when the loop never got past its warm-up:
    /// start-up allocations are not per iteration).
    pub fn per_iteration(&self) -> Option<f64> {
        let n = self.after_start?;
        (self.iterations > 0).then(|| n as f64 / self.iterations as f64)
    }
}

/// Sensor ingest's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct IngestCounters {
    /// Frames received.
    pub frames: u64,
    /// Samples delayed by an injected fault.
    pub delayed_by_fault: u64,
    /// Frames lost in transport (sequence gaps).
    pub lost_samples: u64,
    /// Frames refused: NaN or infinite values.
    pub rejected_not_finite: u64,
    /// Frames refused: out of physical range.
    pub rejected_out_of_range: u64,
    /// Frames refused: older than the age limit.
    pub rejected_too_old: u64,
    /// Frames refused: wrong leg count.
    pub rejected_leg_count: u64,
    /// Frames refused: a tick already seen (duplicate) or older than the last (reordered).
    pub rejected_out_of_order: u64,
    /// Forward jumps of the tick larger than any plausible gap (a restarted actuator side).
    pub tick_jumps: u64,
}

/// The foot estimator's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EstimatorCounters {
    /// Samples received.
    pub samples: u64,
    /// Samples delayed by an injected fault.
    pub delayed_by_fault: u64,
    /// Estimates that failed (no contact, bad sample).
    pub estimate_failures: u64,
    /// Terrain maps taken (the newest, when one came).
    pub maps_received: u64,
    /// Foot planes fitted from the live map (used with `solver.slopes = "terrain-map"`).
    pub map_slopes: u64,
    /// Feet the map gave no plane for (with `terrain-map`: fell back to `foot-line`): no map
    /// yet.
    pub map_fallback_no_map: u64,
    /// ... the map was older than `mapper.max_age_ms`.
    pub map_fallback_stale: u64,
    /// ... the foot lay outside the map.
    pub map_fallback_outside: u64,
    /// ... too few known cells around the foot.
    pub map_fallback_too_few_cells: u64,
}

/// The solver's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SolverCounters {
    /// Estimates received.
    pub estimates: u64,
    /// Samples delayed by an injected fault.
    pub delayed_by_fault: u64,
    /// Maneuvers planned (steps and re-plans included).
    pub plans: u64,
    /// Re-plans for residual error.
    pub replans: u64,
    /// Commands that could not be planned.
    pub infeasible: u64,
    /// Refused ticks: invalid sample.
    pub refused_invalid_sample: u64,
    /// Refused ticks: invalid estimate.
    pub refused_invalid_estimate: u64,
    /// Refused ticks: inputs older than the age limit.
    pub refused_stale: u64,
    /// Refused ticks: no command yet.
    pub refused_no_command: u64,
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

/// The trajectory's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryCounters {
    /// Leg targets received.
    pub targets: u64,
    /// Samples delayed by an injected fault.
    pub delayed_by_fault: u64,
    /// Plans started.
    pub trajectories: u64,
    /// Ticks answered with hold.
    pub holds: u64,
    /// Trajectories that could not be built.
    pub failures: u64,
}

/// The actuator side's loop accounting, for the emulator and the hardware bridge alike.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LoopCounters {
    /// Ticks whose deadline was checked; each is on time or a deadline miss.
    pub ticks: u64,
    /// Ticks whose setpoints arrived before the deadline.
    pub on_time: u64,
    /// Ticks whose setpoints did not arrive before the deadline.
    pub deadline_misses: u64,
    /// Ticks the actuators held for want of timely setpoints.
    pub held_ticks: u64,
    /// Ticks the setpoints themselves said hold.
    pub hold_commanded: u64,
    /// Setpoints that arrived after their deadline (or for an older tick).
    pub late_setpoints: u64,
    /// Setpoints refused: a length not finite, or the wrong leg count.
    pub refused_setpoints: u64,
    /// Samples lost in transport (sequence gaps not explained otherwise).
    pub lost_samples: u64,
    /// Duplicate sequence numbers from the peer.
    pub duplicates: u64,
    /// Sequence numbers that went back.
    pub reordered: u64,
    /// Sequence jumps larger than any plausible gap.
    pub sequence_jumps: u64,
    /// Wake-ups with at least one deadline miss (a stall of N periods counts once).
    pub miss_events: u64,
    /// Of the misses, timer periods that passed without a wake-up (the tick overran).
    pub overruns: u64,
    /// Of the misses, ticks that woke more than half the deadline late (the platform left the
    /// chain less than half its time).
    pub late_wake_misses: u64,
    /// Ticks in safe hold (from the second deadline miss in a row).
    pub safe_hold_ticks: u64,
}

/// What only the emulator counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EmulatorCounters {
    /// Sequence gaps in the setpoints received (not counting `outage_gaps`).
    pub setpoint_gaps: u64,
    /// Ticks without setpoints because a stage on the way was restarting (the gap before a
    /// sample marked restarted): never produced, not lost.
    pub outage_gaps: u64,
    /// Frames swallowed by the dropped-frame fault.
    pub dropped_frames: u64,
    /// Physics ticks that failed (the pose is kept).
    pub physics_failures: u64,
    /// Ticks in safe hold in which a leg still moved (must stay 0: no motion on stale data).
    pub moved_on_stale: u64,
    /// Ticks an actuator was stalled by an injected fault.
    pub stalled_ticks: u64,
    /// Faults refused: aimed at a leg the walker does not have, or of an unknown kind.
    pub refused_faults: u64,
}

/// What only the hardware bridge counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct BridgeCounters {
    /// Sensor frames received and published.
    pub frames: u64,
    /// Setpoint frames sent.
    pub setpoint_frames: u64,
    /// Hellos sent.
    pub hellos: u64,
    /// Times the link went down (no frame for the link timeout).
    pub link_losses: u64,
    /// Datagrams refused (bad magic, version, kind, length, checksum, or a NaN).
    pub refused: u64,
    /// Well-formed frames refused: wrong leg count, or not a sensor frame.
    pub unexpected: u64,
    /// Of those, sensor frames of another leg count than the rig's (controllers of another
    /// walker).
    pub wrong_legs: u64,
    /// Sends that failed.
    pub send_errors: u64,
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
}

impl ServiceStats {
    /// The statistics of `ctx`'s service, this process, with the placement in force and the
    /// loop thread's allocations `allocs` (taken when its loop ended: building these
    /// statistics allocates).
    pub fn new(ctx: &ServiceCtx, allocs: Allocs, detail: Detail) -> Self {
        Self {
            version: STATS_VERSION,
            service: ctx.service.name().to_string(),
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

    /// Writes to `<dir>/<service>.stats` atomically (a temporary file, then a rename; the
    /// temporary file is removed if anything fails).
    pub fn write(&self, dir: &Path) -> Result<PathBuf, StatsError> {
        let path = dir.join(format!("{}.stats", self.service));
        let bytes =
            bincode::serde::encode_to_vec(self, bincode::config::standard()).map_err(|e| {
                StatsError::Format {
                    path: path.clone(),
                    reason: e.to_string(),
                }
            })?;
        let tmp = path.with_extension("stats.tmp");
        if let Err(cause) = std::fs::write(&tmp, bytes) {
            let _ = std::fs::remove_file(&tmp);
            return Err(StatsError::Io { path: tmp, cause });
        }
        std::fs::rename(&tmp, &path).map_err(|cause| {
            let _ = std::fs::remove_file(&tmp);
            StatsError::Io {
                path: path.clone(),
                cause,
            }
        })?;
        Ok(path)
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
