//! The rig file as written: serde structs that mirror the TOML, every table
//! `deny_unknown_fields` (but `[processes]`, whose service tables are checked by name).
//! Coordinates are read as lists and checked for their length, since serde's fixed arrays
//! ignore extra values. Named values are their enums already (serde by their one name,
//! `minslip_names`). [`crate::Rig`] checks everything into domain types; the typed builder
//! ([`crate::builder`]) edits these and writes them back as rig text.

use crate::deploy::{Backend, Restart, Sched, TransportKind};
use crate::walker::PlanarMode;
use minslip_math::{Method, SlopeSource, Strategy};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRig {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub body: RawBody,
    pub legs: Vec<RawLeg>,
    #[serde(default)]
    pub initial: RawInitial,
    pub terrain: RawTerrain,
    #[serde(default)]
    pub contact: RawContact,
    #[serde(default)]
    pub actuators: RawActuators,
    #[serde(default)]
    pub sensors: RawSensors,
    #[serde(default)]
    pub solver: RawSolver,
    #[serde(default)]
    pub emulator: RawEmulator,
    #[serde(default, rename = "loop")]
    pub control_loop: RawLoop,
    #[serde(default)]
    pub processes: RawProcesses,
    #[serde(default)]
    pub supervision: RawSupervision,
    #[serde(default)]
    pub hardware: RawHardware,
    #[serde(default)]
    pub mapper: crate::mapper::RawMapper,
    pub frame_drive: Option<crate::frames::RawFrameDrive>,
    pub gait: Option<crate::frames::RawGait>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct RawHardware {
    pub backend: Backend,
    pub controller: Option<String>,
    pub bind: String,
    pub link_timeout_ms: f64,
    pub hello_interval_ms: f64,
}

impl Default for RawHardware {
    fn default() -> Self {
        Self {
            backend: Backend::Emulator,
            controller: None,
            bind: "0.0.0.0:0".into(),
            link_timeout_ms: 20.0,
            hello_interval_ms: 100.0,
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct RawSupervision {
    pub restart: Restart,
    pub max_restarts: u32,
    pub backoff_ms: f64,
    pub heartbeat_timeout_ticks: u32,
}

impl Default for RawSupervision {
    fn default() -> Self {
        Self {
            restart: Restart::OnFailure,
            max_restarts: 3,
            backoff_ms: 100.0,
            heartbeat_timeout_ticks: 200,
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawBody {
    pub mass_kg: f64,
    #[serde(default = "d_xyz")]
    pub cog_m: Vec<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawLeg {
    pub name: String,
    /// Checked for exactly two values (serde's fixed arrays ignore extra ones).
    pub hip_m: Vec<f64>,
    /// Likewise.
    pub stroke_m: Vec<f64>,
    pub initial_length_m: Option<f64>,
    pub mu: Option<f64>,
    pub v_max_mps: Option<f64>,
    pub frame: Option<crate::frames::FrameName>,
}

fn d_xyz() -> Vec<f64> {
    vec![0.0, 0.0, 0.0]
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct RawInitial {
    pub pitch_deg: f64,
    pub roll_deg: f64,
    pub body_height_m: Option<f64>,
    pub body_xy_m: Vec<f64>,
}

impl Default for RawInitial {
    fn default() -> Self {
        Self {
            pitch_deg: 0.0,
            roll_deg: 0.0,
            body_height_m: None,
            body_xy_m: vec![0.0, 0.0],
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", tag = "kind")]
pub(crate) enum RawTerrain {
    Plane(RawPlane),
    PerFoot { feet: Vec<RawPlane> },
    HeightMap(RawHeightMap),
    Generated(RawGenerated),
}

/// `kind = "generated"`: the generator, its seed, and its parameters by key (every other key
/// of the table; each checked against the generator's own, `minslip_math::generate`).
#[derive(Debug, Clone, Deserialize, Serialize)]
pub(crate) struct RawGenerated {
    pub generator: minslip_math::generate::GeneratorKind,
    #[serde(default)]
    pub seed: u64,
    #[serde(flatten)]
    pub params: std::collections::BTreeMap<String, f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawPlane {
    #[serde(default = "d_xyz")]
    pub point_m: Vec<f64>,
    #[serde(default)]
    pub pitch_slope_deg: f64,
    #[serde(default)]
    pub roll_slope_deg: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawHeightMap {
    pub origin_m: Vec<f64>,
    pub spacing_m: Vec<f64>,
    pub nx: usize,
    pub ny: usize,
    pub heights_m: Option<Vec<f64>>,
    pub csv: Option<String>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct RawContact {
    pub normal_stiffness_n_per_m: f64,
    pub tangential_stiffness_n_per_m: f64,
    pub mu: f64,
    pub contact_threshold_n: f64,
    pub slip_regularization: f64,
}

impl Default for RawContact {
    fn default() -> Self {
        Self {
            normal_stiffness_n_per_m: 2.0e6,
            tangential_stiffness_n_per_m: 1.0e6,
            mu: 0.6,
            contact_threshold_n: 1.0,
            slip_regularization: 1e-3,
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct RawActuators {
    pub v_max_mps: f64,
    pub accel_mps2: Option<f64>,
    pub lag_s: f64,
}

impl Default for RawActuators {
    fn default() -> Self {
        Self {
            v_max_mps: 0.05,
            accel_mps2: None,
            lag_s: 0.0,
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct RawSensors {
    pub seed: u64,
    pub length_noise_m: f64,
    pub length_quantum_m: f64,
    pub force_noise_n: f64,
    pub force_quantum_n: f64,
    pub attitude_noise_deg: f64,
    pub attitude_quantum_deg: f64,
}

impl Default for RawSensors {
    fn default() -> Self {
        Self {
            seed: 1,
            length_noise_m: 0.0,
            length_quantum_m: 0.0,
            force_noise_n: 0.0,
            force_quantum_n: 0.0,
            attitude_noise_deg: 0.0,
            attitude_quantum_deg: 0.0,
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct RawSolver {
    pub method: Method,
    pub strategy: Strategy,
    pub slopes: SlopeSource,
    pub nominal_length_m: Option<f64>,
    pub degenerate_tol_m: f64,
    pub traction_mu: f64,
    pub traction_slope_coeff: f64,
    pub max_slip_m: Option<f64>,
    pub replan_tolerance_deg: f64,
}

impl Default for RawSolver {
    fn default() -> Self {
        Self {
            method: Method::Msza,
            strategy: Strategy::MaxForceTrimmed,
            slopes: SlopeSource::FootPositions,
            nominal_length_m: None,
            degenerate_tol_m: 0.01,
            traction_mu: 0.6,
            traction_slope_coeff: 1.0,
            max_slip_m: None,
            replan_tolerance_deg: 0.2,
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct RawEmulator {
    pub planar: Option<PlanarMode>,
    pub max_iterations: u32,
    pub force_tolerance: f64,
}

impl Default for RawEmulator {
    fn default() -> Self {
        Self {
            planar: None,
            max_iterations: 40,
            force_tolerance: 1e-10,
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct RawLoop {
    pub rate_hz: f64,
    pub deadline_us: Option<f64>,
    pub tick_spin_us: f64,
    pub transport: TransportKind,
    pub max_sample_age_us: f64,
    pub force_filter_hz: f64,
}

impl Default for RawLoop {
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            deadline_us: None,
            // Covers the timer's wake-up lateness at p99 on the project's VM at 4 % of a core
            // (rigs/README.md has the measurements).
            tick_spin_us: 100.0,
            transport: TransportKind::Iceoryx2,
            max_sample_age_us: 5000.0,
            force_filter_hz: 50.0,
        }
    }
}

/// `[processes]`: `sched`, `lock_memory`, `lock_pages` and one table per service, named as the service
/// (`[processes.msza-solver]`); the names are checked against `ServiceId` (not by serde, so
/// the list of services is spelled in one place).
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
pub(crate) struct RawProcesses {
    #[serde(default)]
    pub sched: Option<Sched>,
    pub lock_memory: Option<bool>,
    pub lock_pages: Option<crate::deploy::LockPages>,
    #[serde(flatten)]
    pub services: std::collections::BTreeMap<String, toml::Value>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawProcess {
    pub cpus: Option<Vec<usize>>,
    pub priority: Option<i32>,
}
