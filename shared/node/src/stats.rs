//! What every service reports when it stops: one typed, versioned record per process
//! (`<report-dir>/<service>.stats`, bincode), read back by the launcher. The contract between
//! the processes is these types, never string-keyed maps: a counter is a field.
//!
//! The run report's `counters` object is made from these structs by serde (field names become
//! keys), so the JSON keys are the field names below.

use crate::counters::Counted;
use crate::ctx::{Placement, ServiceCtx};
use minslip_messages::ServiceId;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

pub use crate::hist::{Allocs, Hist, new_histogram, new_histograms};
pub use crate::map_stats::{EstimatorStats, MapperStats};

/// Version of the statistics record; a reader refuses any other.
pub const STATS_VERSION: u32 = 7;

/// Largest statistics file read, bytes.
pub const MAX_STATS_BYTES: u64 = 64 << 20;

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

/// The solver's statistics (its counters are the service's [`ServiceStats::counters`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SolverStats {
    /// Predicted slip per foot, summed over the commands' plans (and steps), m.
    pub predicted_slip_m: Vec<f64>,
    /// Predicted slip of the re-plans, summed, m.
    pub replan_predicted_slip_m: Vec<f64>,
    /// The command in force at the end.
    pub command: CommandInForce,
    /// Whether its maneuver (steps and re-plans included) was over at the end: the legs
    /// arrived, or gave up arriving, and nothing more was planned.
    pub settled: bool,
    /// The walk of a frame walker (`None`: the command in force asked for no steps).
    pub walk: Option<crate::walk_stats::WalkStats>,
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
        /// Raw frames published (what a recording of `raw_frame` holds when nothing is lost).
        frames,
    }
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
    /// Per chain stage, its receive stamp to its publish stamp in the samples the chain was
    /// measured on, `ServiceId::CHAIN` order (the hops and these tile the chain).
    pub recv_to_pub: [Hist; 4],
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

/// The actuator side's statistics (its counters, the loop's [`LoopCounters`] then the
/// backend's own, are the service's [`ServiceStats::counters`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActuatorStats {
    /// Histograms.
    pub histograms: LoopHistograms,
    /// The last tick index (ticks run from 0 at the loop's START, across restarts).
    pub last_tick: u64,
    /// Final body pitch, rad (NaN: never heard).
    pub final_pitch_rad: f64,
    /// Final body roll, rad.
    pub final_roll_rad: f64,
    /// The body reference point's true world position at the end, m (emulated walkers only).
    pub final_body_position_m: Option<[f64; 3]>,
    /// Peak internal force, N (emulated walkers only).
    pub internal_force_n_max: Option<f64>,
    /// Each foot at the end.
    pub feet: Vec<FootEnd>,
    /// Emulated time, s.
    pub duration_s: f64,
    /// In a run with probe windows, the figures of each kind of window.
    pub windows: Option<crate::windows::WindowStats>,
    /// A frame walker's steps as the emulator saw them (empty: no walk).
    pub walk: Vec<crate::walk_stats::StepTruth>,
    /// The tip-over that put the walker in safe hold for the rest of the run, in words.
    pub tip_over: Option<String>,
}

/// What a service reports beyond the common part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Detail {
    /// The emulator, the hardware bridge, or the emulated controllers.
    Actuator(Box<ActuatorStats>),
    /// A stage whose figures are its counters alone (sensor ingest, the trajectory).
    Stage,
    /// Foot estimator.
    Estimator(Box<EstimatorStats>),
    /// Solver.
    Solver(SolverStats),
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
    /// A chain stage's time per sample in its parts ([`crate::stage::StagePart`] order).
    pub parts: Option<[Hist; crate::stage::StagePart::COUNT]>,
    /// Free-text notes (last errors, fall-backs).
    pub notes: Vec<String>,
    /// Its counters (its logic's own type, by name).
    pub counters: Counted,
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
    /// The statistics could not be encoded.
    #[error("{path}: encoding the statistics: {cause}")]
    Encode {
        /// File.
        path: PathBuf,
        /// Cause.
        cause: bincode::error::EncodeError,
    },
    /// The file is not statistics this minslip reads (cut, damaged, another layout).
    #[error("{path}: not minslip statistics: {cause}")]
    Decode {
        /// File.
        path: PathBuf,
        /// Cause.
        cause: bincode::error::DecodeError,
    },
    /// Statistics of another version.
    #[error("{path}: statistics version {found} (this minslip reads {STATS_VERSION})")]
    Version {
        /// File.
        path: PathBuf,
        /// The file's version.
        found: u32,
    },
    /// The file could not be written.
    #[error(transparent)]
    Write(#[from] minslip_outfile::OutFileError),
}

impl ServiceStats {
    /// The statistics of `ctx`'s service, this process, with the placement in force and the
    /// loop thread's allocations `allocs` (taken when its loop ended: building these
    /// statistics allocates).
    pub fn new(ctx: &ServiceCtx, allocs: Allocs, counters: Counted, detail: Detail) -> Self {
        Self {
            version: STATS_VERSION,
            service: ctx.service.name().to_string(),
            group: ctx.group.clone(),
            pid: std::process::id(),
            placement: ctx.placement(),
            allocs,
            busy: None,
            parts: None,
            notes: Vec::new(),
            counters,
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

    /// Every counter by its field name (the run report's `counters.<service>`).
    pub fn counters(&self) -> BTreeMap<String, u64> {
        self.counters.map()
    }

    /// The actuator side's loop accounting, if these are its statistics.
    pub fn loop_counters(&self) -> Option<LoopCounters> {
        self.actuator()?;
        self.counters.typed()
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
            bincode::serde::encode_to_vec(self, bincode::config::standard()).map_err(|cause| {
                StatsError::Encode {
                    path: path.clone(),
                    cause,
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
        // The version leads the record: read it alone first, so another version's layout is
        // named as such, not as damage.
        let version =
            bincode::serde::decode_from_slice::<u32, _>(&bytes, bincode::config::standard())
                .map(|(v, _)| v)
                .map_err(|cause| StatsError::Decode {
                    path: path.clone(),
                    cause,
                })?;
        if version != STATS_VERSION {
            return Err(StatsError::Version {
                path,
                found: version,
            });
        }
        let (s, _): (Self, usize) =
            bincode::serde::decode_from_slice(&bytes, bincode::config::standard()).map_err(
                |cause| StatsError::Decode {
                    path: path.clone(),
                    cause,
                },
            )?;
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn another_version_is_named_as_such_and_damage_as_damage() {
        let dir = std::env::temp_dir().join(format!("minslip-stats-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let path = ServiceStats::path(&dir, ServiceId::Trajectory);
        // Version 4 leads the record: refused as a version, whatever follows.
        let mut old = bincode::serde::encode_to_vec(4u32, bincode::config::standard())
            .unwrap_or_else(|e| panic!("{e}"));
        old.extend_from_slice(b"rest of an older layout");
        std::fs::write(&path, &old).unwrap_or_else(|e| panic!("{e}"));
        let e = ServiceStats::read(&dir, ServiceId::Trajectory).err();
        assert!(
            matches!(&e, Some(StatsError::Version { found: 4, .. })),
            "{e:?}"
        );
        assert!(e.is_some_and(|e| {
            e.to_string().contains(&format!(
                "statistics version 4 (this minslip reads {STATS_VERSION})"
            ))
        }));
        // This version, cut short: damage, with bincode's own error kept.
        let mut cut = bincode::serde::encode_to_vec(STATS_VERSION, bincode::config::standard())
            .unwrap_or_else(|e| panic!("{e}"));
        cut.push(3);
        std::fs::write(&path, &cut).unwrap_or_else(|e| panic!("{e}"));
        let e = ServiceStats::read(&dir, ServiceId::Trajectory).err();
        assert!(matches!(e, Some(StatsError::Decode { .. })), "{e:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
