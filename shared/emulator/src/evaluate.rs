//! `minslip evaluate`: plan a maneuver with the math core, drive its trajectory through the
//! emulator in-process at the rig's tick rate, and compare emulated with predicted slip.

use crate::{Emulator, EmulatorError, Frame};
use minslip_math::plan::{PlanError, Problem, split};
use minslip_math::slopes::SlopeContext;
use minslip_math::{
    Attitude, MAX_LEGS, Plan, SolverConfig, Stance, Trajectory, TrajectoryError, solve,
};
use minslip_rig::Rig;

/// Why an evaluation failed.
#[derive(Debug, thiserror::Error)]
pub enum EvaluateError {
    /// The emulator failed.
    #[error("emulator: {0}")]
    Emulator(EmulatorError),
    /// The maneuver could not be planned.
    #[error("plan: {0}")]
    Plan(PlanError),
    /// The trajectory could not be built.
    #[error("trajectory: {0}")]
    Trajectory(TrajectoryError),
    /// The sensors gave no frame.
    #[error("the emulator gave no sensor frame")]
    NoFrame,
}

// The messages carry the cause (no `source()` chain, so `{:#}` does not say it twice).
impl From<EmulatorError> for EvaluateError {
    fn from(e: EmulatorError) -> Self {
        Self::Emulator(e)
    }
}

impl From<PlanError> for EvaluateError {
    fn from(e: PlanError) -> Self {
        Self::Plan(e)
    }
}

impl From<TrajectoryError> for EvaluateError {
    fn from(e: TrajectoryError) -> Self {
        Self::Trajectory(e)
    }
}

/// What to evaluate.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// Solver settings (method, strategy, ...).
    pub config: SolverConfig,
    /// Absolute target attitude.
    pub target: Attitude,
    /// Non-slip foot override.
    pub non_slip_foot: Option<usize>,
    /// Maximum predicted slip per step, m.
    pub max_slip_m: Option<f64>,
    /// Settling time after the last step, s.
    pub settle_s: f64,
    /// The terrain the slope estimate looks up under `slopes = "terrain-map"` instead of the
    /// rig's true terrain: per-foot planes fitted to a live map, say (`minslip compare`).
    pub slope_terrain: Option<minslip_math::Terrain>,
}

impl Request {
    /// Reaching `target` with `config`, settling `settle_s` after it: the strategy's foot, no
    /// slip limit, the rig's own terrain for the slopes.
    pub fn new(config: SolverConfig, target: Attitude, settle_s: f64) -> Self {
        Self {
            config,
            target,
            non_slip_foot: None,
            max_slip_m: None,
            settle_s,
            slope_terrain: None,
        }
    }
}

/// One foot's result.
#[derive(Debug, Clone, PartialEq)]
pub struct FootResult {
    /// Leg index.
    pub index: usize,
    /// Leg name.
    pub name: String,
    /// Emulated net slip (anchor displacement), m.
    pub slip_m: f64,
    /// Emulated slip along the path, m.
    pub slip_path_m: f64,
    /// Predicted slip (sum over steps), m.
    pub predicted_slip_m: f64,
}

/// The outcome of an evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// The first step's plan.
    pub plan: Plan,
    /// Steps executed.
    pub steps: usize,
    /// Final true attitude.
    pub final_attitude: Attitude,
    /// `hypot` of the pitch and roll errors, deg.
    pub attitude_error_deg: f64,
    /// Per-foot slip.
    pub feet: Vec<FootResult>,
    /// Peak internal (sum of tangential) force, N.
    pub internal_force_n_max: f64,
    /// Emulated time, s.
    pub duration_s: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Largest relative force residual over the ticks.
    pub residual_max: f64,
}

/// The stance a sensor frame describes.
pub fn stance_from_frame(f: &Frame) -> Stance {
    Stance {
        n: f.n,
        length_m: f.length_m,
        contact: f.contact,
        normal_force_n: f.normal_force_n,
        attitude: Attitude {
            pitch_rad: f.pitch_rad,
            roll_rad: f.roll_rad,
        },
    }
}

/// The slope context of a rig.
pub fn slope_context<'a>(rig: &'a Rig, cfg: &SolverConfig) -> SlopeContext<'a> {
    SlopeContext {
        source: cfg.slope_source,
        terrain: Some(&rig.walker.terrain),
        body_position_m: rig.walker.initial.body_position_m,
        degenerate_tol_m: cfg.degenerate_tol_m,
    }
}

/// Runs the evaluation.
pub fn evaluate(rig: &Rig, req: &Request) -> Result<Evaluation, EvaluateError> {
    let mut emu = Emulator::new(rig)?;
    let mut ctx = slope_context(rig, &req.config);
    if let Some(t) = &req.slope_terrain {
        ctx.terrain = Some(t);
    }
    let first = emu.frame().ok_or(EvaluateError::NoFrame)?;
    let stance = stance_from_frame(&first);
    let problem = Problem::new(&rig.walker.geometry, &stance, req.target, &req.config, &ctx);
    let first_plan = solve(&problem, req.non_slip_foot)?;
    let j = first_plan.non_slip_foot;
    let ends = match req.max_slip_m {
        Some(c) => {
            let s = split(&problem, Some(j), c)?;
            s.end[..s.count].to_vec()
        }
        None => vec![req.target],
    };
    let mut predicted = [0.0; MAX_LEGS];
    let mut internal_max: f64 = 0.0;
    let mut residual_max: f64 = 0.0;
    let mut sp = [0.0; MAX_LEGS];
    for end in &ends {
        // Closed loop between steps: plan from what the sensors say now.
        let f = emu.frame().ok_or(EvaluateError::NoFrame)?;
        let plan = solve(&problem.from_stance(&stance_from_frame(&f), *end), Some(j))?;
        for (p, s) in predicted.iter_mut().zip(plan.predicted_slip_m.iter()) {
            *p += s;
        }
        // Start from the commanded lengths (setpoints), not the noisy encoder readings.
        let start = *emu.lengths();
        let traj = Trajectory::new(
            rig.legs(),
            &start,
            &plan.target_m,
            rig.walker.actuators.v_sync_mps(),
            rig.walker.actuators.profile(),
        )?;
        let ticks = (traj.duration_s() / emu.dt_s()).ceil() as u64 + 1;
        for k in 1..=ticks {
            traj.setpoints_at(k as f64 * emu.dt_s(), &mut sp);
            let _ = emu.set_setpoints(&sp);
            let info = emu.tick()?;
            residual_max = residual_max.max(info.residual);
            internal_max = internal_max.max(emu.internal_force_n());
        }
    }
    let settle = (req.settle_s / emu.dt_s()).ceil() as u64;
    for _ in 0..settle {
        let info = emu.tick()?;
        residual_max = residual_max.max(info.residual);
        internal_max = internal_max.max(emu.internal_force_n());
    }
    let fin = emu.attitude();
    let err = (fin.pitch_rad - req.target.pitch_rad)
        .hypot(fin.roll_rad - req.target.roll_rad)
        .to_degrees();
    let feet = (0..rig.legs())
        .map(|i| FootResult {
            index: i,
            name: rig.walker.geometry.name(i).to_string(),
            slip_m: emu.contact(i).slip_net_m(),
            slip_path_m: emu.contact(i).slip_path_m,
            predicted_slip_m: predicted[i],
        })
        .collect();
    Ok(Evaluation {
        plan: first_plan,
        steps: ends.len(),
        final_attitude: fin,
        attitude_error_deg: err,
        feet,
        internal_force_n_max: internal_max,
        duration_s: emu.ticks() as f64 * emu.dt_s(),
        ticks: emu.ticks(),
        residual_max,
    })
}
