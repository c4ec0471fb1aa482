//! The walker model of a rig: legs, body, contacts, actuators, sensors, the solver's
//! settings, the emulator's, and the terrain and starting state (`ground`). Nothing here says
//! how the processes run: that is [`crate::deploy`].

use crate::check::Ctx;
use crate::raw;
use crate::{MAX_LEGS, RigError};
use minslip_math::geometry::Leg;
use minslip_math::nonslip::Traction;
use minslip_math::{Attitude, Geometry, SolverConfig, Terrain};
use nalgebra::Vector3;

/// Body mass properties.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Body {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Centre of gravity in the body frame, m.
    pub cog_m: Vector3<f64>,
}

/// Contact model parameters (emulator).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactParams {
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
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ActuatorParams {
    /// Speed limit per leg, m/s.
    pub v_max_mps: Vec<f64>,
    /// Acceleration limit for trapezoidal trajectories, m/s^2 (`None`: constant speed).
    pub accel_mps2: Option<f64>,
    /// First-order lag time constant, s (0: none).
    pub lag_s: f64,
}

impl ActuatorParams {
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
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SensorParams {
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
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SolverParams {
    /// The math settings.
    pub config: SolverConfig,
    /// Maximum predicted slip per step, m (`None`: no limit).
    pub max_slip_m: Option<f64>,
    /// Residual attitude error that triggers a re-plan after a maneuver, rad.
    pub replan_tolerance_rad: f64,
}

minslip_names::named! {
    /// Planar emulation: the pose restricted to one plane (3 DOF).
    pub enum PlanarMode: "planar mode" {
        /// The Y-Z (pitch) plane.
        Yz = "yz",
        /// The X-Z (roll) plane.
        Xz = "xz",
    }
}

/// Emulator settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EmulatorParams {
    /// Planar mode, or full 6-DOF (`None`).
    pub planar: Option<PlanarMode>,
    /// Newton iterations per tick at most.
    pub max_iterations: u32,
    /// Convergence tolerance on the force residual, relative to the weight.
    pub force_tolerance: f64,
}

/// Starting state.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Initial {
    /// Body attitude.
    pub attitude: Attitude,
    /// Leg lengths, m (given, or computed so every foot touches the terrain).
    pub lengths_m: Vec<f64>,
    /// World position of the body reference point, m.
    pub body_position_m: Vector3<f64>,
}

/// The walker and its world: what the math, the emulator and the estimator know of it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Walker {
    /// Legs.
    pub geometry: Geometry,
    /// Body.
    pub body: Body,
    /// Starting state.
    pub initial: Initial,
    /// Terrain.
    pub terrain: Terrain,
    /// Contacts.
    pub contact: ContactParams,
    /// Actuators.
    pub actuators: ActuatorParams,
    /// Sensors.
    pub sensors: SensorParams,
    /// Solver.
    pub solver: SolverParams,
    /// Emulator.
    pub emulator: EmulatorParams,
    /// The terrain mapper (`[mapper]`).
    pub mapper: crate::mapper::Mapper,
    /// The frame walker's frames, drive and gait (`None`: a walker that only stands).
    pub frames: Option<crate::frames::FrameWalker>,
}

/// What the leg tables give beyond the geometry: per-leg friction and speed.
pub(crate) struct Legs {
    pub geometry: Geometry,
    pub mu: Vec<f64>,
    pub v_max_mps: Vec<f64>,
}

pub(crate) fn legs(c: &Ctx<'_>, r: &raw::RawRig) -> Result<Legs, RigError> {
    let n = r.legs.len();
    if n == 0 || n > MAX_LEGS {
        return Err(c.err(
            "legs",
            format!("{n} legs"),
            format!("a rig needs 1 to {MAX_LEGS} legs"),
        ));
    }
    let contact_mu = c.non_negative("contact.mu", r.contact.mu)?;
    let act_v = c.positive("actuators.v_max_mps", r.actuators.v_max_mps)?;
    let mut mu = Vec::with_capacity(n);
    let mut v_max_mps = Vec::with_capacity(n);
    let mut legs = Vec::with_capacity(n);
    for (i, l) in r.legs.iter().enumerate() {
        let k = |f: &str| format!("legs[{i}].{f}");
        if l.name.trim().is_empty() {
            return Err(c.err(k("name"), "\"\"", "must not be empty"));
        }
        if let Some(j) = r.legs[..i].iter().position(|o| o.name == l.name) {
            return Err(c.err(
                k("name"),
                format!("\"{}\"", l.name),
                format!("duplicate leg name (also legs[{j}].name)"),
            ));
        }
        let [x, y] = c.coords::<2>(&k("hip_m"), &l.hip_m)?;
        if l.stroke_m.len() != 2 {
            return Err(c.err(
                k("stroke_m"),
                format!("{:?}", l.stroke_m),
                format!("needs exactly 2 values, got {}", l.stroke_m.len()),
            ));
        }
        let (lo, hi) = (l.stroke_m[0], l.stroke_m[1]);
        c.distance(&format!("{}[0]", k("stroke_m")), lo)?;
        c.distance(&format!("{}[1]", k("stroke_m")), hi)?;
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
        v_max_mps.push(match l.v_max_mps {
            Some(v) => c.within(&k("v_max_mps"), v, f64::MIN_POSITIVE, 100.0)?,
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
    Ok(Legs {
        geometry,
        mu,
        v_max_mps,
    })
}

pub(crate) fn body(c: &Ctx<'_>, b: &raw::RawBody) -> Result<Body, RigError> {
    Ok(Body {
        mass_kg: c.within(
            "body.mass_kg",
            c.positive("body.mass_kg", b.mass_kg)?,
            0.0,
            1e7,
        )?,
        cog_m: c.vec3("body.cog_m", &b.cog_m)?,
    })
}

pub(crate) fn contact(
    c: &Ctx<'_>,
    r: &raw::RawContact,
    mu: Vec<f64>,
) -> Result<ContactParams, RigError> {
    let b = c.non_negative("contact.slip_regularization", r.slip_regularization)?;
    if b >= 0.5 {
        return Err(c.err("contact.slip_regularization", b, "must be below 0.5"));
    }
    Ok(ContactParams {
        normal_stiffness_n_per_m: c.positive(
            "contact.normal_stiffness_n_per_m",
            r.normal_stiffness_n_per_m,
        )?,
        tangential_stiffness_n_per_m: c.positive(
            "contact.tangential_stiffness_n_per_m",
            r.tangential_stiffness_n_per_m,
        )?,
        mu,
        contact_threshold_n: c
            .non_negative("contact.contact_threshold_n", r.contact_threshold_n)?,
        slip_regularization: b,
    })
}

pub(crate) fn actuators(
    c: &Ctx<'_>,
    r: &raw::RawActuators,
    v_max_mps: Vec<f64>,
) -> Result<ActuatorParams, RigError> {
    c.within("actuators.v_max_mps", r.v_max_mps, f64::MIN_POSITIVE, 100.0)?;
    Ok(ActuatorParams {
        v_max_mps,
        accel_mps2: match r.accel_mps2 {
            Some(a) => Some(c.positive("actuators.accel_mps2", a)?),
            None => None,
        },
        lag_s: c.within(
            "actuators.lag_s",
            c.non_negative("actuators.lag_s", r.lag_s)?,
            0.0,
            10.0,
        )?,
    })
}

pub(crate) fn sensors(c: &Ctx<'_>, s: &raw::RawSensors) -> Result<SensorParams, RigError> {
    Ok(SensorParams {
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
    })
}

pub(crate) fn solver(c: &Ctx<'_>, sv: &raw::RawSolver) -> Result<SolverParams, RigError> {
    let (method, strategy, slope_source) = (sv.method, sv.strategy, sv.slopes);
    if let Some(l) = sv.nominal_length_m {
        c.distance("solver.nominal_length_m", l)?;
    }
    Ok(SolverParams {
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
            Some(v) => Some(c.distance("solver.max_slip_m", v)?),
            None => None,
        },
        replan_tolerance_rad: c
            .positive("solver.replan_tolerance_deg", sv.replan_tolerance_deg)?
            .to_radians(),
    })
}

pub(crate) fn emulator(
    c: &Ctx<'_>,
    e: &raw::RawEmulator,
    g: &Geometry,
) -> Result<EmulatorParams, RigError> {
    let planar = e.planar;
    // A planar walker's legs lie in its plane: the Y-Z plane holds x = 0, the X-Z plane y = 0.
    if let Some(p) = planar {
        let (axis, off) = match p {
            PlanarMode::Yz => ("x", g.legs().iter().position(|l| l.x_m.abs() > 1e-9)),
            PlanarMode::Xz => ("y", g.legs().iter().position(|l| l.y_m.abs() > 1e-9)),
        };
        if let Some(i) = off {
            return Err(c.err(
                "emulator.planar",
                format!("\"{p}\""),
                format!(
                    "legs[{i}] ({}) has its hip off the plane ({axis} = {}): a planar walker's hips have {axis} = 0",
                    g.legs()[i].name,
                    if axis == "x" { g.legs()[i].x_m } else { g.legs()[i].y_m }
                ),
            ));
        }
    }
    if e.max_iterations == 0 || e.max_iterations > 10_000 {
        return Err(c.err(
            "emulator.max_iterations",
            e.max_iterations,
            "must be 1 to 10000",
        ));
    }
    Ok(EmulatorParams {
        planar,
        max_iterations: e.max_iterations,
        force_tolerance: c.positive("emulator.force_tolerance", e.force_tolerance)?,
    })
}

/// A statically stable walker stands: the centre of gravity lies over the support polygon of
/// its hips (3-D), or between its feet along the plane (planar). A rig that cannot stand is
/// refused here, where its file and keys are known, instead of by every command later.
pub(crate) fn stability(
    c: &Ctx<'_>,
    g: &Geometry,
    cog: Vector3<f64>,
    planar: Option<PlanarMode>,
) -> Result<(), RigError> {
    let pts: Vec<(f64, f64)> = g.legs().iter().map(|l| (l.x_m, l.y_m)).collect();
    let (cx, cy) = (cog.x, cog.y);
    let problem = match planar {
        Some(p) => {
            let (v, along) = match p {
                PlanarMode::Yz => (pts.iter().map(|q| q.1).collect::<Vec<_>>(), cy),
                PlanarMode::Xz => (pts.iter().map(|q| q.0).collect::<Vec<_>>(), cx),
            };
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if v.len() < 2 || hi - lo < 1e-6 {
                Some("a planar walker needs two feet apart along its plane".to_string())
            } else if along < lo - 1e-9 || along > hi + 1e-9 {
                Some(format!(
                    "the centre of gravity ({along}) is outside the feet's span [{lo}, {hi}]: the walker would tip over"
                ))
            } else {
                None
            }
        }
        None => support_problem(&pts, cx, cy),
    };
    match problem {
        None => Ok(()),
        Some(p) => Err(c.err("body.cog_m", format!("[{cx}, {cy}, {}]", cog.z), p)),
    }
}

fn support_problem(pts: &[(f64, f64)], cx: f64, cy: f64) -> Option<String> {
    if pts.len() < 3 {
        return Some(format!(
            "{} leg(s) cannot hold a 3-D body statically (at least 3, not in a line; a planar walker sets emulator.planar)",
            pts.len()
        ));
    }
    let m = minslip_math::support::margin(pts, (cx, cy));
    if m == f64::NEG_INFINITY {
        return Some("the hips lie on one line: the body turns freely about it".into());
    }
    (m < -1e-9).then(|| {
        "the centre of gravity is outside the support polygon of the hips: the walker would tip over"
            .to_string()
    })
}
