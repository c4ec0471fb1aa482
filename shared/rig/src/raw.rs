//! The rig file as written: serde structs that mirror the TOML, every table
//! `deny_unknown_fields` (but `[processes]`, whose service tables are checked by name).
//! Coordinates are read as lists and checked for their length, since serde's fixed arrays
//! ignore extra values. [`crate::Rig`] checks everything into domain types.

use serde::Deserialize;

#[derive(Debug, Deserialize)]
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
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawHardware {
    #[serde(default = "d_backend")]
    pub backend: String,
    pub controller: Option<String>,
    #[serde(default = "d_bind")]
    pub bind: String,
    #[serde(default = "d_link_timeout")]
    pub link_timeout_ms: f64,
    #[serde(default = "d_hello")]
    pub hello_interval_ms: f64,
}
fn d_backend() -> String {
    "emulator".into()
}
fn d_bind() -> String {
    "0.0.0.0:0".into()
}
fn d_link_timeout() -> f64 {
    20.0
}
fn d_hello() -> f64 {
    100.0
}
impl Default for RawHardware {
    fn default() -> Self {
        Self {
            backend: d_backend(),
            controller: None,
            bind: d_bind(),
            link_timeout_ms: d_link_timeout(),
            hello_interval_ms: d_hello(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSupervision {
    #[serde(default = "d_restart")]
    pub restart: String,
    #[serde(default = "d_max_restarts")]
    pub max_restarts: u32,
    #[serde(default = "d_backoff")]
    pub backoff_ms: f64,
    #[serde(default = "d_hb_timeout")]
    pub heartbeat_timeout_ticks: u32,
}
fn d_restart() -> String {
    "on-failure".into()
}
fn d_max_restarts() -> u32 {
    3
}
fn d_backoff() -> f64 {
    100.0
}
fn d_hb_timeout() -> u32 {
    200
}
impl Default for RawSupervision {
    fn default() -> Self {
        Self {
            restart: d_restart(),
            max_restarts: d_max_restarts(),
            backoff_ms: d_backoff(),
            heartbeat_timeout_ticks: d_hb_timeout(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawBody {
    pub mass_kg: f64,
    #[serde(default = "d_xyz")]
    pub cog_m: Vec<f64>,
}

#[derive(Debug, Deserialize)]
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
}

fn d_xyz() -> Vec<f64> {
    vec![0.0, 0.0, 0.0]
}

fn d_xy() -> Vec<f64> {
    vec![0.0, 0.0]
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawInitial {
    #[serde(default)]
    pub pitch_deg: f64,
    #[serde(default)]
    pub roll_deg: f64,
    pub body_height_m: Option<f64>,
    #[serde(default = "d_xy")]
    pub body_xy_m: Vec<f64>,
}

impl Default for RawInitial {
    fn default() -> Self {
        Self {
            pitch_deg: 0.0,
            roll_deg: 0.0,
            body_height_m: None,
            body_xy_m: d_xy(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", tag = "kind")]
pub(crate) enum RawTerrain {
    Plane(RawPlane),
    PerFoot { feet: Vec<RawPlane> },
    HeightMap(RawHeightMap),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawPlane {
    #[serde(default = "d_xyz")]
    pub point_m: Vec<f64>,
    #[serde(default)]
    pub pitch_slope_deg: f64,
    #[serde(default)]
    pub roll_slope_deg: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawHeightMap {
    pub origin_m: Vec<f64>,
    pub spacing_m: Vec<f64>,
    pub nx: usize,
    pub ny: usize,
    pub heights_m: Option<Vec<f64>>,
    pub csv: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawContact {
    #[serde(default = "d_kn")]
    pub normal_stiffness_n_per_m: f64,
    #[serde(default = "d_kt")]
    pub tangential_stiffness_n_per_m: f64,
    #[serde(default = "d_mu")]
    pub mu: f64,
    #[serde(default = "d_thr")]
    pub contact_threshold_n: f64,
    #[serde(default = "d_beta")]
    pub slip_regularization: f64,
}
fn d_beta() -> f64 {
    1e-3
}
fn d_kn() -> f64 {
    2.0e6
}
fn d_kt() -> f64 {
    1.0e6
}
fn d_mu() -> f64 {
    0.6
}
fn d_thr() -> f64 {
    1.0
}
impl Default for RawContact {
    fn default() -> Self {
        Self {
            normal_stiffness_n_per_m: d_kn(),
            tangential_stiffness_n_per_m: d_kt(),
            mu: d_mu(),
            contact_threshold_n: d_thr(),
            slip_regularization: d_beta(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawActuators {
    #[serde(default = "d_vmax")]
    pub v_max_mps: f64,
    pub accel_mps2: Option<f64>,
    #[serde(default)]
    pub lag_s: f64,
}
fn d_vmax() -> f64 {
    0.05
}
impl Default for RawActuators {
    fn default() -> Self {
        Self {
            v_max_mps: d_vmax(),
            accel_mps2: None,
            lag_s: 0.0,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSensors {
    #[serde(default = "d_seed")]
    pub seed: u64,
    #[serde(default)]
    pub length_noise_m: f64,
    #[serde(default)]
    pub length_quantum_m: f64,
    #[serde(default)]
    pub force_noise_n: f64,
    #[serde(default)]
    pub force_quantum_n: f64,
    #[serde(default)]
    pub attitude_noise_deg: f64,
    #[serde(default)]
    pub attitude_quantum_deg: f64,
}
fn d_seed() -> u64 {
    1
}
impl Default for RawSensors {
    fn default() -> Self {
        Self {
            seed: d_seed(),
            length_noise_m: 0.0,
            length_quantum_m: 0.0,
            force_noise_n: 0.0,
            force_quantum_n: 0.0,
            attitude_noise_deg: 0.0,
            attitude_quantum_deg: 0.0,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSolver {
    #[serde(default = "d_method")]
    pub method: String,
    #[serde(default = "d_strategy")]
    pub strategy: String,
    #[serde(default = "d_slopes")]
    pub slopes: String,
    pub nominal_length_m: Option<f64>,
    #[serde(default = "d_degen")]
    pub degenerate_tol_m: f64,
    #[serde(default = "d_mu")]
    pub traction_mu: f64,
    #[serde(default = "d_one")]
    pub traction_slope_coeff: f64,
    pub max_slip_m: Option<f64>,
    #[serde(default = "d_replan")]
    pub replan_tolerance_deg: f64,
}
fn d_method() -> String {
    "msza".into()
}
fn d_strategy() -> String {
    "max-force-trimmed".into()
}
fn d_slopes() -> String {
    "foot-positions".into()
}
fn d_degen() -> f64 {
    0.01
}
fn d_one() -> f64 {
    1.0
}
fn d_replan() -> f64 {
    0.2
}
impl Default for RawSolver {
    fn default() -> Self {
        Self {
            method: d_method(),
            strategy: d_strategy(),
            slopes: d_slopes(),
            nominal_length_m: None,
            degenerate_tol_m: d_degen(),
            traction_mu: d_mu(),
            traction_slope_coeff: d_one(),
            max_slip_m: None,
            replan_tolerance_deg: d_replan(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawEmulator {
    pub planar: Option<String>,
    #[serde(default = "d_iter")]
    pub max_iterations: u32,
    #[serde(default = "d_tol")]
    pub force_tolerance: f64,
}
fn d_iter() -> u32 {
    40
}
fn d_tol() -> f64 {
    1e-10
}
impl Default for RawEmulator {
    fn default() -> Self {
        Self {
            planar: None,
            max_iterations: d_iter(),
            force_tolerance: d_tol(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawLoop {
    #[serde(default = "d_rate")]
    pub rate_hz: f64,
    pub deadline_us: Option<f64>,
    #[serde(default = "d_transport")]
    pub transport: String,
    #[serde(default = "d_age")]
    pub max_sample_age_us: f64,
    #[serde(default = "d_filter")]
    pub force_filter_hz: f64,
}
fn d_filter() -> f64 {
    50.0
}
fn d_rate() -> f64 {
    1000.0
}
fn d_transport() -> String {
    "iceoryx2".into()
}
fn d_age() -> f64 {
    5000.0
}
impl Default for RawLoop {
    fn default() -> Self {
        Self {
            rate_hz: d_rate(),
            deadline_us: None,
            transport: d_transport(),
            max_sample_age_us: d_age(),
            force_filter_hz: d_filter(),
        }
    }
}

/// `[processes]`: `sched`, `lock_memory` and one table per service, named as the service
/// (`[processes.msza-solver]`); the names are checked against `ServiceId` (not by serde, so
/// the list of services is spelled in one place).
#[derive(Debug, Default, Deserialize)]
pub(crate) struct RawProcesses {
    #[serde(default)]
    pub sched: Option<String>,
    pub lock_memory: Option<bool>,
    #[serde(flatten)]
    pub services: std::collections::BTreeMap<String, toml::Value>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawProcess {
    pub cpus: Option<Vec<usize>>,
    pub priority: Option<i32>,
}
