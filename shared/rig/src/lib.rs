//! Rig files for minslip: the walker, its terrain, contacts, actuators, sensors, solver,
//! control loop and process placement, read from TOML once and checked into domain types.
//!
//! Every key, unit and default is listed in `rigs/README.md`. Parsing is strict: unknown keys
//! are errors (`deny_unknown_fields`), and every check names the file, the key and the value.
//! The rigs shipped in `rigs/` are embedded, so `--rig dante` works without the checkout.
#![warn(missing_docs)]

mod raw;
pub mod scenario;

use minslip_math::geometry::Leg;
use minslip_math::nonslip::Traction;
use minslip_math::terrain::{HeightMap, Plane};
use minslip_math::{
    Attitude, Geometry, Method, SlopeSource, SolverConfig, Strategy, Terrain, rotation,
};
use nalgebra::Vector3;
use std::fmt::Display;
use std::path::{Path, PathBuf};

/// Most legs a rig may have: the IPC messages carry fixed arrays of this size.
pub const MAX_RIG_LEGS: usize = 16;

/// The rigs shipped in `rigs/`, embedded: (name, file name, text).
pub const EMBEDDED: [(&str, &str, &str); 4] = [
    (
        "dante",
        "dante.toml",
        include_str!("../../../rigs/dante.toml"),
    ),
    (
        "planar2",
        "planar2.toml",
        include_str!("../../../rigs/planar2.toml"),
    ),
    (
        "planar3-slope",
        "planar3-slope.toml",
        include_str!("../../../rigs/planar3-slope.toml"),
    ),
    (
        "ambler",
        "ambler.toml",
        include_str!("../../../rigs/ambler.toml"),
    ),
];

/// The default rig (Dante-like, mixed slopes).
pub const DEFAULT_RIG: &str = "dante";

/// Why a rig file was refused.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Read {
        /// File.
        file: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Not valid TOML, an unknown key, or a value of the wrong type.
    #[error("{file}: {message}")]
    Parse {
        /// File.
        file: PathBuf,
        /// The parser's message (it names the key and the line).
        message: String,
    },
    /// A key has a value the rig cannot use.
    #[error("{file}: {key} = {value}: {problem}")]
    Invalid {
        /// File.
        file: PathBuf,
        /// Dotted key, e.g. `legs[2].stroke_m`.
        key: String,
        /// The value as written.
        value: String,
        /// What is wrong with it.
        problem: String,
    },
}

/// Body mass properties.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Centre of gravity in the body frame, m.
    pub cog_m: Vector3<f64>,
}

/// Contact model parameters (emulator).
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    /// Normal stiffness, N/m.
    pub normal_stiffness_n_per_m: f64,
    /// Tangential (stick) stiffness, N/m.
    pub tangential_stiffness_n_per_m: f64,
    /// Coulomb friction coefficient per foot.
    pub mu: Vec<f64>,
    /// Normal force above which a foot reports contact, N.
    pub contact_threshold_n: f64,
    /// Viscoplastic friction regularization (0 = pure Coulomb; see the emulator).
    pub slip_regularization: f64,
}

/// Actuator parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Actuators {
    /// Speed limit per leg, m/s.
    pub v_max_mps: Vec<f64>,
    /// Acceleration limit for trapezoidal trajectories, m/s^2 (`None`: constant speed).
    pub accel_mps2: Option<f64>,
    /// First-order lag time constant, s (0: none).
    pub lag_s: f64,
}

impl Actuators {
    /// The slowest leg's speed limit: synchronized motion runs at it.
    pub fn v_sync_mps(&self) -> f64 {
        self.v_max_mps.iter().copied().fold(f64::INFINITY, f64::min)
    }

    /// The trajectory profile the rig asks for.
    pub fn profile(&self) -> minslip_math::Profile {
        match self.accel_mps2 {
            Some(a) => minslip_math::Profile::Trapezoid { accel_mps2: a },
            None => minslip_math::Profile::ConstantSpeed,
        }
    }
}

/// Sensor noise and quantization (zero: exact).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensors {
    /// RNG seed: the same seed gives the same frames.
    pub seed: u64,
    /// Leg length noise (std dev), m.
    pub length_noise_m: f64,
    /// Encoder quantum, m.
    pub length_quantum_m: f64,
    /// Load cell noise (std dev), N.
    pub force_noise_n: f64,
    /// Load cell quantum, N.
    pub force_quantum_n: f64,
    /// IMU noise (std dev), rad.
    pub attitude_noise_rad: f64,
    /// IMU quantum, rad.
    pub attitude_quantum_rad: f64,
}

/// Solver settings beyond the math's [`SolverConfig`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solver {
    /// The math settings.
    pub config: SolverConfig,
    /// Maximum predicted slip per step, m (`None`: no limit).
    pub max_slip_m: Option<f64>,
    /// Residual attitude error that triggers a re-plan after a maneuver, rad.
    pub replan_tolerance_rad: f64,
}

/// Planar emulation: the pose restricted to one plane (3 DOF).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanarMode {
    /// The Y-Z (pitch) plane.
    Yz,
    /// The X-Z (roll) plane.
    Xz,
}

/// Emulator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Emulator {
    /// Planar mode, or full 6-DOF (`None`).
    pub planar: Option<PlanarMode>,
    /// Newton iterations per tick at most.
    pub max_iterations: u32,
    /// Convergence tolerance on the force residual, relative to the weight.
    pub force_tolerance: f64,
}

/// Which transport carries the samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transport {
    /// iceoryx2 shared memory (zero-copy).
    Iceoryx2,
    /// Unix domain sockets, SOCK_SEQPACKET.
    Uds,
}

impl Transport {
    /// The rig-file / CLI name.
    pub fn as_str(self) -> &'static str {
        match self {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::Uds => "uds",
        }
    }

    /// Parses a rig-file / CLI name.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "iceoryx2" => Some(Transport::Iceoryx2),
            "uds" => Some(Transport::Uds),
            _ => None,
        }
    }
}

/// Control loop settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Loop {
    /// Tick rate, Hz.
    pub rate_hz: f64,
    /// Deadline for tick k's setpoints to reach the emulator, microseconds (default: one period).
    pub deadline_us: f64,
    /// Transport.
    pub transport: Transport,
    /// Oldest sensor sample the solver acts on, microseconds.
    pub max_sample_age_us: f64,
    /// Cut-off of ingest's load-cell low-pass filter, Hz.
    pub force_filter_hz: f64,
}

impl Loop {
    /// Tick period, nanoseconds.
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }
}

/// Scheduling class of the services.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sched {
    /// SCHED_FIFO real-time.
    Fifo,
    /// SCHED_OTHER (normal).
    Other,
}

impl Sched {
    /// Lowercase name.
    pub fn as_str(self) -> &'static str {
        match self {
            Sched::Fifo => "fifo",
            Sched::Other => "other",
        }
    }
}

/// The five services of the loop, in data-flow order.
pub const SERVICES: [&str; 5] = [
    "actuator-emulator",
    "sensor-ingest",
    "foot-estimator",
    "msza-solver",
    "trajectory",
];

/// The actuator side of the loop (slot 0 of [`SERVICES`]) when the walker is real.
pub const HARDWARE_BRIDGE: &str = "hardware-bridge";

/// What stands at the actuator end of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// The walker physics (`services/actuator-emulator`).
    Emulator,
    /// The walker's controllers, over UDP (`services/hardware-bridge`).
    Hardware,
}

impl Backend {
    /// The rig-file name.
    pub fn as_str(self) -> &'static str {
        match self {
            Backend::Emulator => "emulator",
            Backend::Hardware => "hardware",
        }
    }
}

/// The walker's controllers and the bridge's UDP link to them (rig table `[hardware]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hardware {
    /// Emulator or hardware.
    pub backend: Backend,
    /// The controllers' UDP address (required for the hardware backend).
    pub controller: Option<std::net::SocketAddr>,
    /// The bridge's own UDP address.
    pub bind: std::net::SocketAddr,
    /// No sensor frame for this long: the link is down, ms.
    pub link_timeout_ms: f64,
    /// While the link is down the bridge says hello this often, ms.
    pub hello_interval_ms: f64,
}

/// Placement of one service.
#[derive(Debug, Clone, PartialEq)]
pub struct Process {
    /// Service name (one of [`SERVICES`]).
    pub name: &'static str,
    /// CPUs it may run on (empty: any).
    pub cpus: Vec<usize>,
    /// SCHED_FIFO priority (1-99).
    pub priority: i32,
}

/// Placement and scheduling of the services.
#[derive(Debug, Clone, PartialEq)]
pub struct Processes {
    /// Scheduling class.
    pub sched: Sched,
    /// One entry per loop service, in [`SERVICES`] order; slot 0 is the actuator side
    /// (`actuator-emulator`, or `hardware-bridge` with the hardware backend).
    pub list: Vec<Process>,
    /// Lock the services' memory (mlockall) so page faults never stall the loop.
    pub lock_memory: bool,
}

impl Processes {
    /// The CPUs of a machine with `online` CPUs (and at least those the rig names) that no
    /// loop service is pinned to (empty when a service may run anywhere): where the
    /// launcher's own helpers (the recorder, the zenoh bridge) belong.
    pub fn spare_cpus(&self, online: usize) -> Vec<usize> {
        if self.list.iter().any(|p| p.cpus.is_empty()) {
            return Vec::new();
        }
        let named = self
            .list
            .iter()
            .flat_map(|p| p.cpus.iter().map(|c| c + 1))
            .max()
            .unwrap_or(0);
        (0..online.max(named))
            .filter(|c| !self.list.iter().any(|p| p.cpus.contains(c)))
            .collect()
    }
}

/// What the launcher does when a service dies or hangs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Restart {
    /// Stop the run.
    Never,
    /// Restart the service (up to `max_restarts`, after `backoff_ms`).
    OnFailure,
}

/// Supervision of the services by the launcher.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Supervision {
    /// Restart policy.
    pub restart: Restart,
    /// Restarts per service at most.
    pub max_restarts: u32,
    /// Wait before a restart, ms.
    pub backoff_ms: f64,
    /// A service whose heartbeat is older than this many ticks is hung.
    pub heartbeat_timeout_ticks: u32,
}

/// Starting state.
#[derive(Debug, Clone, PartialEq)]
pub struct Initial {
    /// Body attitude.
    pub attitude: Attitude,
    /// Leg lengths, m (given, or computed so every foot touches the terrain).
    pub lengths_m: Vec<f64>,
    /// World position of the body reference point, m.
    pub body_position_m: Vector3<f64>,
}

/// A checked rig.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    /// Rig name.
    pub name: String,
    /// Free text.
    pub description: String,
    /// Where it was read from (or `<embedded>/NAME.toml`).
    pub source: PathBuf,
    /// Legs.
    pub geometry: Geometry,
    /// Body.
    pub body: Body,
    /// Starting state.
    pub initial: Initial,
    /// Terrain.
    pub terrain: Terrain,
    /// Contacts.
    pub contact: Contact,
    /// Actuators.
    pub actuators: Actuators,
    /// Sensors.
    pub sensors: Sensors,
    /// Solver.
    pub solver: Solver,
    /// Emulator.
    pub emulator: Emulator,
    /// Control loop.
    pub control_loop: Loop,
    /// Process placement.
    pub processes: Processes,
    /// Supervision.
    pub supervision: Supervision,
    /// Emulator or hardware, and the link to the controllers.
    pub hardware: Hardware,
}

struct Ctx<'a> {
    file: &'a Path,
}

impl Ctx<'_> {
    fn err(
        &self,
        key: impl Into<String>,
        value: impl Display,
        problem: impl Into<String>,
    ) -> RigError {
        RigError::Invalid {
            file: self.file.to_path_buf(),
            key: key.into(),
            value: value.to_string(),
            problem: problem.into(),
        }
    }

    fn finite(&self, key: &str, v: f64) -> Result<f64, RigError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(key, v, "must be a finite number"))
        }
    }

    fn positive(&self, key: &str, v: f64) -> Result<f64, RigError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(key, v, "must be a finite number > 0"))
        }
    }

    fn non_negative(&self, key: &str, v: f64) -> Result<f64, RigError> {
        if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(self.err(key, v, "must be a finite number >= 0"))
        }
    }

    fn vec3(&self, key: &str, v: [f64; 3]) -> Result<Vector3<f64>, RigError> {
        for (i, x) in v.iter().enumerate() {
            self.finite(&format!("{key}[{i}]"), *x)?;
        }
        Ok(Vector3::new(v[0], v[1], v[2]))
    }

    fn angle(&self, key: &str, deg: f64, limit: f64) -> Result<f64, RigError> {
        if deg.is_finite() && deg.abs() < limit {
            Ok(deg.to_radians())
        } else {
            Err(self.err(
                key,
                deg,
                format!("must be a finite angle with |angle| < {limit} deg"),
            ))
        }
    }
}

fn plane(c: &Ctx<'_>, key: &str, p: &raw::RawPlane) -> Result<Plane, RigError> {
    let point = c.vec3(&format!("{key}.point_m"), p.point_m)?;
    let ps = c.angle(&format!("{key}.pitch_slope_deg"), p.pitch_slope_deg, 80.0)?;
    let rs = c.angle(&format!("{key}.roll_slope_deg"), p.roll_slope_deg, 80.0)?;
    Plane::from_slopes(point, ps, rs)
        .map_err(|e| c.err(key, format!("{:?}", p.point_m), e.to_string()))
}

fn read_csv(c: &Ctx<'_>, key: &str, name: &str) -> Result<Vec<f64>, RigError> {
    let path = c.file.parent().unwrap_or(Path::new(".")).join(name);
    let text = std::fs::read_to_string(&path).map_err(|e| {
        c.err(
            key,
            format!("\"{name}\""),
            format!("cannot read {}: {e}", path.display()),
        )
    })?;
    let mut out = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        for (col, cell) in line.split(',').enumerate() {
            let v: f64 = cell.trim().parse().map_err(|_| {
                c.err(
                    key,
                    format!("\"{name}\""),
                    format!(
                        "{}:{}:{}: '{}' is not a number",
                        path.display(),
                        ln + 1,
                        col + 1,
                        cell.trim()
                    ),
                )
            })?;
            if !v.is_finite() {
                return Err(c.err(
                    key,
                    format!("\"{name}\""),
                    format!(
                        "{}:{}:{}: height {v} is not finite",
                        path.display(),
                        ln + 1,
                        col + 1
                    ),
                ));
            }
            out.push(v);
        }
    }
    Ok(out)
}

fn terrain(c: &Ctx<'_>, t: &raw::RawTerrain, legs: usize) -> Result<Terrain, RigError> {
    Ok(match t {
        raw::RawTerrain::Plane(p) => Terrain::Plane(plane(c, "terrain", p)?),
        raw::RawTerrain::PerFoot { feet } => {
            if feet.len() != legs {
                return Err(c.err(
                    "terrain.feet",
                    format!("{} planes", feet.len()),
                    format!("needs one plane per leg ({legs})"),
                ));
            }
            Terrain::PerFoot(
                feet.iter()
                    .enumerate()
                    .map(|(i, p)| plane(c, &format!("terrain.feet[{i}]"), p))
                    .collect::<Result<_, _>>()?,
            )
        }
        raw::RawTerrain::HeightMap(m) => {
            let heights = match (&m.heights_m, &m.csv) {
                (Some(h), None) => {
                    for (i, v) in h.iter().enumerate() {
                        c.finite(&format!("terrain.heights_m[{i}]"), *v)?;
                    }
                    h.clone()
                }
                (None, Some(name)) => read_csv(c, "terrain.csv", name)?,
                _ => {
                    return Err(c.err(
                        "terrain",
                        "height-map",
                        "give exactly one of heights_m and csv",
                    ));
                }
            };
            c.positive("terrain.spacing_m[0]", m.spacing_m[0])?;
            c.positive("terrain.spacing_m[1]", m.spacing_m[1])?;
            c.finite("terrain.origin_m[0]", m.origin_m[0])?;
            c.finite("terrain.origin_m[1]", m.origin_m[1])?;
            let len = heights.len();
            let hm = HeightMap::new(
                m.origin_m[0],
                m.origin_m[1],
                m.spacing_m[0],
                m.spacing_m[1],
                m.nx,
                m.ny,
                heights,
            )
            .map_err(|e| {
                c.err(
                    "terrain.nx * terrain.ny",
                    format!("{} * {} ({len} heights)", m.nx, m.ny),
                    e.to_string(),
                )
            })?;
            Terrain::HeightMap(hm)
        }
    })
}

/// Leg length putting foot `i` on the terrain with the body at `p`, attitude `a`.
fn touching_length(g: &Geometry, t: &Terrain, i: usize, p: Vector3<f64>, a: Attitude) -> f64 {
    let r = rotation(a);
    let down = r * Vector3::new(0.0, 0.0, -1.0);
    let hip = p + r * g.hip(i);
    // Fixed point on the foot's xy: l such that hip + l * down lies on the terrain.
    let mut l = hip.z - t.height_at(i, hip.x, hip.y);
    for _ in 0..50 {
        let f = hip + l * down;
        let pl = t.plane_at(i, f.x, f.y);
        let den = pl.normal.dot(&down);
        if den.abs() < 1e-9 {
            break;
        }
        let next = pl.normal.dot(&(pl.point - hip)) / den;
        if (next - l).abs() < 1e-13 {
            l = next;
            break;
        }
        l = next;
    }
    l
}

impl Rig {
    /// Reads and checks a rig file; a name of an embedded rig (e.g. `dante`) works too when no
    /// such file exists.
    pub fn load(path: &Path) -> Result<Self, RigError> {
        match std::fs::read_to_string(path) {
            Ok(text) => Self::parse(&text, path),
            Err(e) => {
                let name = path.to_string_lossy();
                let stem = name.strip_suffix(".toml").unwrap_or(&name);
                let stem = stem.strip_prefix("rigs/").unwrap_or(stem);
                match EMBEDDED.iter().find(|(n, _, _)| *n == stem) {
                    Some((_, file, text)) => Self::parse(text, &Path::new("<embedded>").join(file)),
                    None => Err(RigError::Read {
                        file: path.to_path_buf(),
                        source: e,
                    }),
                }
            }
        }
    }

    /// The embedded rig `name`.
    pub fn embedded(name: &str) -> Result<Self, RigError> {
        Self::load(Path::new(name))
    }

    /// The default rig.
    pub fn default_rig() -> Result<Self, RigError> {
        Self::embedded(DEFAULT_RIG)
    }

    /// Parses and checks rig text; `file` names it in errors.
    pub fn parse(text: &str, file: &Path) -> Result<Self, RigError> {
        let raw: raw::RawRig = toml::from_str(text).map_err(|e| RigError::Parse {
            file: file.to_path_buf(),
            message: e.to_string().trim_end().replace('\n', " | "),
        })?;
        let c = Ctx { file };
        if raw.name.trim().is_empty() {
            return Err(c.err("name", "\"\"", "must not be empty"));
        }
        let n = raw.legs.len();
        if n == 0 || n > MAX_RIG_LEGS {
            return Err(c.err(
                "legs",
                format!("{n} legs"),
                format!("a rig needs 1 to {MAX_RIG_LEGS} legs"),
            ));
        }
        let body = Body {
            mass_kg: c.positive("body.mass_kg", raw.body.mass_kg)?,
            cog_m: c.vec3("body.cog_m", raw.body.cog_m)?,
        };
        let mut legs = Vec::with_capacity(n);
        let mut mu = Vec::with_capacity(n);
        let mut vmax = Vec::with_capacity(n);
        let contact_mu = c.non_negative("contact.mu", raw.contact.mu)?;
        let act_v = c.positive("actuators.v_max_mps", raw.actuators.v_max_mps)?;
        for (i, l) in raw.legs.iter().enumerate() {
            let k = |f: &str| format!("legs[{i}].{f}");
            if l.name.trim().is_empty() {
                return Err(c.err(k("name"), "\"\"", "must not be empty"));
            }
            if let Some(j) = raw.legs[..i].iter().position(|o| o.name == l.name) {
                return Err(c.err(
                    k("name"),
                    format!("\"{}\"", l.name),
                    format!("duplicate leg name (also legs[{j}].name)"),
                ));
            }
            let x = c.finite(&format!("{}[0]", k("hip_m")), l.hip_m[0])?;
            let y = c.finite(&format!("{}[1]", k("hip_m")), l.hip_m[1])?;
            let (lo, hi) = (l.stroke_m[0], l.stroke_m[1]);
            c.positive(&format!("{}[0]", k("stroke_m")), lo)?;
            c.positive(&format!("{}[1]", k("stroke_m")), hi)?;
            if lo >= hi {
                return Err(c.err(
                    k("stroke_m"),
                    format!("[{lo}, {hi}]"),
                    "stroke min must be less than stroke max",
                ));
            }
            if let Some(len) = l.initial_length_m {
                c.positive(&k("initial_length_m"), len)?;
                if len < lo || len > hi {
                    return Err(c.err(
                        k("initial_length_m"),
                        len,
                        format!("outside the leg's stroke [{lo}, {hi}]"),
                    ));
                }
            }
            mu.push(match l.mu {
                Some(m) => c.non_negative(&k("mu"), m)?,
                None => contact_mu,
            });
            vmax.push(match l.v_max_mps {
                Some(v) => c.positive(&k("v_max_mps"), v)?,
                None => act_v,
            });
            legs.push(Leg {
                name: l.name.clone(),
                x_m: x,
                y_m: y,
                l_min_m: lo,
                l_max_m: hi,
            });
        }
        let geometry =
            Geometry::new(legs).map_err(|e| c.err("legs", format!("{n} legs"), e.to_string()))?;
        let terrain = terrain(&c, &raw.terrain, n)?;

        let attitude = Attitude {
            pitch_rad: c.angle("initial.pitch_deg", raw.initial.pitch_deg, 60.0)?,
            roll_rad: c.angle("initial.roll_deg", raw.initial.roll_deg, 60.0)?,
        };
        let bx = c.finite("initial.body_xy_m[0]", raw.initial.body_xy_m[0])?;
        let by = c.finite("initial.body_xy_m[1]", raw.initial.body_xy_m[1])?;
        let given: Vec<Option<f64>> = raw.legs.iter().map(|l| l.initial_length_m).collect();
        let (lengths_m, body_position_m) = if given.iter().all(Option::is_some) {
            if raw.initial.body_height_m.is_some() {
                return Err(c.err(
                    "initial.body_height_m",
                    raw.initial.body_height_m.unwrap_or_default(),
                    "give either body_height_m or every legs[].initial_length_m, not both",
                ));
            }
            let ls: Vec<f64> = given.iter().map(|v| v.unwrap_or_default()).collect();
            // Body height from the mean of the heights each leg would need.
            let z = (0..n)
                .map(|i| {
                    ls[i]
                        + terrain.height_at(
                            i,
                            bx + geometry.legs()[i].x_m,
                            by + geometry.legs()[i].y_m,
                        )
                })
                .sum::<f64>()
                / n as f64;
            (ls, Vector3::new(bx, by, z))
        } else if given.iter().any(Option::is_some) {
            let i = given.iter().position(Option::is_none).unwrap_or(0);
            return Err(c.err(
                format!("legs[{i}].initial_length_m"),
                "(missing)",
                "give initial_length_m for every leg or for none",
            ));
        } else {
            let ground = terrain.height_at(0, bx, by);
            let h = match raw.initial.body_height_m {
                Some(h) => c.finite("initial.body_height_m", h)?,
                None => ground + geometry.mid_stroke_m(),
            };
            let p = Vector3::new(bx, by, h);
            let ls: Vec<f64> = (0..n)
                .map(|i| touching_length(&geometry, &terrain, i, p, attitude))
                .collect();
            for (i, (l, leg)) in ls.iter().zip(geometry.legs()).enumerate() {
                if !(l.is_finite() && *l >= leg.l_min_m && *l <= leg.l_max_m) {
                    return Err(c.err("initial.body_height_m", h, format!("leg {i} ({}) would need length {l:.4} m to touch the terrain, outside its stroke [{}, {}]", leg.name, leg.l_min_m, leg.l_max_m)));
                }
            }
            (ls, p)
        };

        let contact = Contact {
            normal_stiffness_n_per_m: c.positive(
                "contact.normal_stiffness_n_per_m",
                raw.contact.normal_stiffness_n_per_m,
            )?,
            tangential_stiffness_n_per_m: c.positive(
                "contact.tangential_stiffness_n_per_m",
                raw.contact.tangential_stiffness_n_per_m,
            )?,
            mu,
            contact_threshold_n: c.non_negative(
                "contact.contact_threshold_n",
                raw.contact.contact_threshold_n,
            )?,
            slip_regularization: {
                let b = c.non_negative(
                    "contact.slip_regularization",
                    raw.contact.slip_regularization,
                )?;
                if b >= 0.5 {
                    return Err(c.err("contact.slip_regularization", b, "must be below 0.5"));
                }
                b
            },
        };
        let actuators = Actuators {
            v_max_mps: vmax,
            accel_mps2: match raw.actuators.accel_mps2 {
                Some(a) => Some(c.positive("actuators.accel_mps2", a)?),
                None => None,
            },
            lag_s: c.non_negative("actuators.lag_s", raw.actuators.lag_s)?,
        };
        let s = &raw.sensors;
        let sensors = Sensors {
            seed: s.seed,
            length_noise_m: c.non_negative("sensors.length_noise_m", s.length_noise_m)?,
            length_quantum_m: c.non_negative("sensors.length_quantum_m", s.length_quantum_m)?,
            force_noise_n: c.non_negative("sensors.force_noise_n", s.force_noise_n)?,
            force_quantum_n: c.non_negative("sensors.force_quantum_n", s.force_quantum_n)?,
            attitude_noise_rad: c
                .non_negative("sensors.attitude_noise_deg", s.attitude_noise_deg)?
                .to_radians(),
            attitude_quantum_rad: c
                .non_negative("sensors.attitude_quantum_deg", s.attitude_quantum_deg)?
                .to_radians(),
        };
        let sv = &raw.solver;
        let method = Method::parse(&sv.method).ok_or_else(|| {
            c.err(
                "solver.method",
                format!("\"{}\"", sv.method),
                "expected one of sza, iaza, msza, msza-exact",
            )
        })?;
        let strategy = Strategy::parse(&sv.strategy).ok_or_else(|| {
            c.err(
                "solver.strategy",
                format!("\"{}\"", sv.strategy),
                "expected one of closest-to-mean, max-force-trimmed, max-traction, tilt-axis",
            )
        })?;
        let slope_source = SlopeSource::parse(&sv.slopes).ok_or_else(|| {
            c.err(
                "solver.slopes",
                format!("\"{}\"", sv.slopes),
                "expected one of foot-positions, foot-line, terrain-map, least-squares",
            )
        })?;
        if let Some(l) = sv.nominal_length_m {
            c.positive("solver.nominal_length_m", l)?;
        }
        let solver = Solver {
            config: SolverConfig {
                method,
                strategy,
                traction: Traction {
                    mu: c.non_negative("solver.traction_mu", sv.traction_mu)?,
                    slope_coeff: c
                        .non_negative("solver.traction_slope_coeff", sv.traction_slope_coeff)?,
                },
                slope_source,
                degenerate_tol_m: c.positive("solver.degenerate_tol_m", sv.degenerate_tol_m)?,
                nominal_length_m: sv.nominal_length_m,
            },
            max_slip_m: match sv.max_slip_m {
                Some(v) => Some(c.positive("solver.max_slip_m", v)?),
                None => None,
            },
            replan_tolerance_rad: c
                .positive("solver.replan_tolerance_deg", sv.replan_tolerance_deg)?
                .to_radians(),
        };
        let planar = match raw.emulator.planar.as_deref() {
            None => None,
            Some("yz") => Some(PlanarMode::Yz),
            Some("xz") => Some(PlanarMode::Xz),
            Some(o) => {
                return Err(c.err(
                    "emulator.planar",
                    format!("\"{o}\""),
                    "expected \"yz\" or \"xz\"",
                ));
            }
        };
        if raw.emulator.max_iterations == 0 {
            return Err(c.err("emulator.max_iterations", 0, "must be at least 1"));
        }
        let emulator = Emulator {
            planar,
            max_iterations: raw.emulator.max_iterations,
            force_tolerance: c
                .positive("emulator.force_tolerance", raw.emulator.force_tolerance)?,
        };
        let lp = &raw.control_loop;
        let rate_hz = c.positive("loop.rate_hz", lp.rate_hz)?;
        if !(10.0..=20_000.0).contains(&rate_hz) {
            return Err(c.err("loop.rate_hz", rate_hz, "must be between 10 and 20000 Hz"));
        }
        let deadline_us = match lp.deadline_us {
            Some(d) => c.positive("loop.deadline_us", d)?,
            None => 1e6 / rate_hz,
        };
        let transport = match lp.transport.as_str() {
            "iceoryx2" => Transport::Iceoryx2,
            "uds" => Transport::Uds,
            o => {
                return Err(c.err(
                    "loop.transport",
                    format!("\"{o}\""),
                    "expected \"iceoryx2\" or \"uds\"",
                ));
            }
        };
        let control_loop = Loop {
            rate_hz,
            deadline_us,
            transport,
            max_sample_age_us: c.positive("loop.max_sample_age_us", lp.max_sample_age_us)?,
            force_filter_hz: c.positive("loop.force_filter_hz", lp.force_filter_hz)?,
        };
        let hardware = hardware(&c, &raw.hardware)?;
        let processes = processes(&c, &raw.processes, hardware.backend)?;
        let sv = &raw.supervision;
        let supervision = Supervision {
            restart: match sv.restart.as_str() {
                "never" => Restart::Never,
                "on-failure" => Restart::OnFailure,
                o => {
                    return Err(c.err(
                        "supervision.restart",
                        format!("\"{o}\""),
                        "expected \"never\" or \"on-failure\"",
                    ));
                }
            },
            max_restarts: sv.max_restarts,
            backoff_ms: c.non_negative("supervision.backoff_ms", sv.backoff_ms)?,
            heartbeat_timeout_ticks: if sv.heartbeat_timeout_ticks >= 20 {
                sv.heartbeat_timeout_ticks
            } else {
                return Err(c.err(
                    "supervision.heartbeat_timeout_ticks",
                    sv.heartbeat_timeout_ticks,
                    "must be at least 20 (heartbeats come every 10 ms)",
                ));
            },
        };
        Ok(Rig {
            name: raw.name,
            description: raw.description,
            source: file.to_path_buf(),
            geometry,
            body,
            initial: Initial {
                attitude,
                lengths_m,
                body_position_m,
            },
            terrain,
            contact,
            actuators,
            sensors,
            solver,
            emulator,
            control_loop,
            processes,
            supervision,
            hardware,
        })
    }

    /// The loop's five services, in [`SERVICES`] order, with the actuator side this rig uses.
    pub fn service_names(&self) -> [&'static str; 5] {
        let mut n = SERVICES;
        n[0] = self.processes.list[0].name;
        n
    }

    /// Number of legs.
    pub fn legs(&self) -> usize {
        self.geometry.len()
    }
}

/// Default placement: every service on CPU 1, SCHED_FIFO, the emulator (which owns the tick)
/// highest. See ARCHITECTURE.md for the measurements behind it.
fn default_process(name: &'static str) -> Process {
    let priority = match name {
        "actuator-emulator" | HARDWARE_BRIDGE => 80,
        _ => 70,
    };
    Process {
        name,
        cpus: vec![1],
        priority,
    }
}

fn hardware(c: &Ctx<'_>, h: &raw::RawHardware) -> Result<Hardware, RigError> {
    let addr = |key: &str, v: &str| {
        v.parse::<std::net::SocketAddr>().map_err(|_| {
            c.err(
                key,
                format!("\"{v}\""),
                "expected an IP address and port, e.g. \"192.168.1.20:47100\"",
            )
        })
    };
    let backend = match h.backend.as_str() {
        "emulator" => Backend::Emulator,
        "hardware" => Backend::Hardware,
        o => {
            return Err(c.err(
                "hardware.backend",
                format!("\"{o}\""),
                "expected \"emulator\" or \"hardware\"",
            ));
        }
    };
    let controller = match &h.controller {
        Some(v) => Some(addr("hardware.controller", v)?),
        None if backend == Backend::Hardware => {
            return Err(c.err(
                "hardware.controller",
                "(missing)",
                "the hardware backend needs the controllers' UDP address",
            ));
        }
        None => None,
    };
    let link_timeout_ms = c.positive("hardware.link_timeout_ms", h.link_timeout_ms)?;
    let hello_interval_ms = c.positive("hardware.hello_interval_ms", h.hello_interval_ms)?;
    Ok(Hardware {
        backend,
        controller,
        bind: addr("hardware.bind", &h.bind)?,
        link_timeout_ms,
        hello_interval_ms,
    })
}

fn placement(
    c: &Ctx<'_>,
    name: &'static str,
    g: Option<&raw::RawProcess>,
) -> Result<Process, RigError> {
    let mut proc_ = default_process(name);
    let Some(g) = g else { return Ok(proc_) };
    if let Some(cpus) = &g.cpus {
        for cpu in cpus {
            if *cpu >= 1024 {
                return Err(c.err(
                    format!("processes.{name}.cpus"),
                    format!("{cpus:?}"),
                    "CPU numbers must be below 1024",
                ));
            }
        }
        proc_.cpus = cpus.clone();
    }
    if let Some(prio) = g.priority {
        if !(1..=99).contains(&prio) {
            return Err(c.err(
                format!("processes.{name}.priority"),
                prio,
                "SCHED_FIFO priority must be 1 to 99",
            ));
        }
        proc_.priority = prio;
    }
    Ok(proc_)
}

fn processes(c: &Ctx<'_>, p: &raw::RawProcesses, backend: Backend) -> Result<Processes, RigError> {
    let sched = match p.sched.as_deref() {
        None | Some("fifo") => Sched::Fifo,
        Some("other") => Sched::Other,
        Some(o) => {
            return Err(c.err(
                "processes.sched",
                format!("\"{o}\""),
                "expected \"fifo\" or \"other\"",
            ));
        }
    };
    let actuator = match backend {
        Backend::Emulator => placement(c, SERVICES[0], p.actuator_emulator.as_ref())?,
        Backend::Hardware => placement(c, HARDWARE_BRIDGE, p.hardware_bridge.as_ref())?,
    };
    let mut list = vec![actuator];
    for (name, g) in SERVICES[1..].iter().zip([
        &p.sensor_ingest,
        &p.foot_estimator,
        &p.msza_solver,
        &p.trajectory,
    ]) {
        list.push(placement(c, name, g.as_ref())?);
    }
    Ok(Processes {
        sched,
        list,
        lock_memory: p.lock_memory.unwrap_or(true),
    })
}

#[cfg(test)]
mod tests;
