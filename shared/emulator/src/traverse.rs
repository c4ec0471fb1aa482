//! `minslip traverse`, one traverse: a frame walker walks N steps over its rig's terrain
//! in-process, the gait planner (`minslip_gait`, pure, so a live walk can run the same code) driving the
//! emulator tick by tick through each step's lift, slide and lowering, and the method under
//! test leveling the body after it from the true stance (no sensor noise; slopes from the
//! true terrain at the footholds where the rig's `solver.slopes` looks them up), re-planning
//! until the attitude is within the goal tolerance.
//!
//! Everything is a function of the rig and the request: the same arguments give the same
//! figures bit for bit.

use crate::{Emulator, EmulatorError};
use minslip_gait::{Command, Observation, Odometry, Phase, Planner, StopReason};
use minslip_math::plan::PlanError;
use minslip_math::slopes::SlopeContext;
use minslip_math::{
    Attitude, Geometry, GeometryError, Leg, MAX_LEGS, Method, Problem, Trajectory, TrajectoryError,
    solve,
};
use minslip_rig::{FrameName, Rig};

/// The tightest goal `msza-exact` levels to, rad: its closed form reaches the target up to
/// the contacts' compliance, so it re-plans until within 0.05 deg whatever the rig's live
/// re-plan tolerance.
pub const EXACT_GOAL_RAD: f64 = 0.05 * std::f64::consts::PI / 180.0;

/// Settling after each leveling, s.
pub const SETTLE_S: f64 = 0.3;

/// Why a traverse could not start.
#[derive(Debug, thiserror::Error)]
pub enum TraverseError {
    /// The rig has no frames to walk on.
    #[error("rig {rig} is no frame walker (legs[].frame, [frame_drive]): it cannot walk")]
    NoFrames {
        /// The rig's name.
        rig: String,
    },
    /// The emulator could not settle the walker at the start.
    #[error("the emulator cannot settle the walker: {0}")]
    Emulator(#[source] EmulatorError),
}

/// Why a walk stopped before its last step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Halt {
    /// The gait planner refused or could not finish the step.
    #[error("{0}")]
    Gait(#[source] StopReason),
    /// The emulator failed (a tip-over, say).
    #[error("{0}")]
    Emulator(#[source] EmulatorError),
    /// The leveling could not be planned.
    #[error("leveling: {0}")]
    Plan(#[source] PlanError),
    /// The leveling's trajectory could not be built.
    #[error("leveling: {0}")]
    Trajectory(#[source] TrajectoryError),
    /// The walker's geometry with the drive where it is was refused.
    #[error("leveling: {0}")]
    Geometry(#[source] GeometryError),
}

impl Halt {
    /// The leg it is about, if one.
    pub fn leg(&self) -> Option<usize> {
        match self {
            Self::Gait(r) => r.leg(),
            _ => None,
        }
    }
}

/// Where and why a walk stopped.
#[derive(Debug, Clone, PartialEq)]
pub struct Stopped {
    /// The step it was in (0-based).
    pub step: u32,
    /// The phase: planning the step (`None`), or a phase of it.
    pub phase: Option<Phase>,
    /// Why.
    pub halt: Halt,
}

/// What one step did.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRecord {
    /// Step number, from 0.
    pub index: u32,
    /// The frame that stepped.
    pub frame: FrameName,
    /// Stride taken, m.
    pub stride_m: f64,
    /// Stride the gait asked for, m.
    pub stride_planned_m: f64,
    /// Whether the planner's checks shortened it.
    pub shortened: bool,
    /// The common leg change the step started with to make room for it, m.
    pub raise_m: f64,
    /// Body advance along the world's +y over the step, m.
    pub advance_m: f64,
    /// Body advance from the start of the walk, m.
    pub distance_m: f64,
    /// The attitude the step leveled to (`gait.body`).
    pub target: Attitude,
    /// Attitude error from it after the step's last leveling (`hypot` of pitch and roll), deg.
    pub attitude_error_deg: f64,
    /// Levelings run (the first plan and its re-plans).
    pub levelings: u32,
    /// Whether the leveling reached the goal tolerance.
    pub within_goal: bool,
    /// Each foot's slip along its path over the step, m.
    pub slip_m: Vec<f64>,
    /// The step's slip, all feet, m.
    pub slip_total_m: f64,
    /// Peak internal (sum of tangential) force over the step, N.
    pub internal_force_n_max: f64,
    /// Smallest stability margin of the feet in contact over the step, m.
    pub margin_min_m: f64,
    /// The margin the planner predicted for the standing frame, m.
    pub margin_planned_m: f64,
    /// Ticks the step took.
    pub ticks: u64,
    /// Body position at the end, m.
    pub body_m: [f64; 3],
    /// Where the stepping frame's feet came down: (leg, world x, y, z).
    pub footholds_m: Vec<(usize, [f64; 3])>,
    /// How far the leg odometry's body position (`minslip_gait::Odometry`, from lengths,
    /// contacts, attitude and drive alone) is from the true one at the end of the step, m.
    pub odometry_error_m: f64,
    /// The same, in the ground plane only, m (the rest is the contacts' compliance, which the
    /// odometry cannot see).
    pub odometry_error_xy_m: f64,
}

/// A whole traverse.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Steps done.
    pub steps: Vec<StepRecord>,
    /// Where it stopped early, if it did.
    pub stopped: Option<Stopped>,
    /// Goal tolerance of the levelings, rad.
    pub goal_rad: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Emulated time, s.
    pub emulated_s: f64,
    /// Body position at the start, m.
    pub start_m: [f64; 3],
}

/// What to walk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Request {
    /// The leveling method under test.
    pub method: Method,
    /// Steps to walk.
    pub steps: u32,
}

impl Request {
    /// The goal tolerance of `rig`'s levelings with this method, rad.
    pub fn goal_rad(&self, rig: &Rig) -> f64 {
        let live = rig.walker.solver.replan_tolerance_rad;
        if self.method == Method::MszaExact {
            live.min(EXACT_GOAL_RAD)
        } else {
            live
        }
    }
}

/// Per-step accumulators, and the odometry that runs beside the walk.
struct Acc<'o> {
    internal_max: f64,
    margin_min: f64,
    odometry: &'o mut Odometry,
}

impl Acc<'_> {
    fn tick(&mut self, emu: &mut Emulator) -> Result<(), EmulatorError> {
        let info = emu.tick()?;
        self.internal_max = self.internal_max.max(emu.internal_force_n());
        self.margin_min = self.margin_min.min(info.margin_m);
        self.odometry.update(&observe(emu));
        Ok(())
    }
}

#[cfg(test)]
pub(crate) fn observe_for_tests(emu: &Emulator) -> Observation {
    observe(emu)
}

fn observe(emu: &Emulator) -> Observation {
    let st = emu.true_stance();
    Observation {
        lengths_m: *emu.lengths(),
        contact: st.contact,
        drive_m: emu.drive_m(),
        position_m: emu.position(),
        rotation: *emu.rotation(),
    }
}

/// Walks `req.steps` steps of `rig`'s frame walker with `req.method` leveling after each.
pub fn traverse(rig: &Rig, req: &Request) -> Result<Outcome, TraverseError> {
    let mut planner = Planner::new(rig).ok_or_else(|| TraverseError::NoFrames {
        rig: rig.name.clone(),
    })?;
    let mut emu = Emulator::new(rig).map_err(TraverseError::Emulator)?;
    let start = emu.position();
    let mut odometry = Odometry::new(&planner, &observe(&emu), start);
    let goal = req.goal_rad(rig);
    let mut out = Outcome {
        steps: Vec::with_capacity(req.steps as usize),
        stopped: None,
        goal_rad: goal,
        ticks: 0,
        emulated_s: 0.0,
        start_m: start.into(),
    };
    for k in 0..req.steps {
        match step(
            rig,
            req,
            goal,
            &mut planner,
            &mut odometry,
            &mut emu,
            start.y,
        ) {
            Ok(rec) => out.steps.push(rec),
            Err((phase, halt)) => {
                emu.hold();
                out.stopped = Some(Stopped {
                    step: k,
                    phase,
                    halt,
                });
                break;
            }
        }
    }
    out.ticks = emu.ticks();
    out.emulated_s = emu.ticks() as f64 * emu.dt_s();
    Ok(out)
}

type StepFail = (Option<Phase>, Halt);

fn step(
    rig: &Rig,
    req: &Request,
    goal: f64,
    planner: &mut Planner,
    odometry: &mut Odometry,
    emu: &mut Emulator,
    start_y: f64,
) -> Result<StepRecord, StepFail> {
    let n = rig.legs();
    let t0 = emu.ticks();
    let p0 = emu.position();
    let slip0: Vec<f64> = (0..n).map(|i| emu.contact(i).slip_path_m).collect();
    let terrain = &rig.walker.terrain;
    let planned = planner
        .begin_step(&observe(emu), terrain)
        .map_err(|e| (None, Halt::Gait(e)))?;
    let mut acc = Acc {
        internal_max: 0.0,
        margin_min: f64::INFINITY,
        odometry,
    };
    let mut cmd = Command {
        setpoints_m: [0.0; MAX_LEGS],
        drive_m: 0.0,
    };
    loop {
        let phase = planner.phase();
        let next = planner
            .tick(&observe(emu), &mut cmd)
            .map_err(|e| (Some(phase), Halt::Gait(e)))?;
        if next == Phase::Level {
            break;
        }
        emu.set_setpoints(&cmd.setpoints_m);
        emu.set_drive_setpoint(cmd.drive_m);
        acc.tick(emu)
            .map_err(|e| (Some(phase), Halt::Emulator(e)))?;
    }
    let fail = |h: Halt| (Some(Phase::Level), h);
    let target = planner
        .target(&observe(emu))
        .ok_or(fail(Halt::Gait(StopReason::NoPlane)))?;
    let mut levelings = 0;
    let mut err = attitude_error(emu, target);
    for _ in 0..=planner.frames().gait.max_relevels {
        level(rig, req.method, target, emu, &mut acc).map_err(fail)?;
        levelings += 1;
        err = attitude_error(emu, target);
        if err <= goal {
            break;
        }
    }
    planner.leveled();
    let frame = planned.frame;
    let footholds = planner
        .frames()
        .legs_of(frame)
        .map(|i| (i, emu.foot(i).into()))
        .collect();
    let slip: Vec<f64> = (0..n)
        .map(|i| emu.contact(i).slip_path_m - slip0[i])
        .collect();
    let p = emu.position();
    let odometry_error_m = (acc.odometry.position() - p).norm();
    let odometry_error_xy_m = (acc.odometry.position() - p).xy().norm();
    Ok(StepRecord {
        index: planned.index,
        frame,
        stride_m: planned.stride_m,
        stride_planned_m: planned.stride_planned_m,
        shortened: planned.shortened,
        raise_m: planned.raise_m,
        advance_m: p.y - p0.y,
        distance_m: p.y - start_y,
        target,
        attitude_error_deg: err.to_degrees(),
        levelings,
        within_goal: err <= goal,
        slip_total_m: slip.iter().sum(),
        slip_m: slip,
        internal_force_n_max: acc.internal_max,
        margin_min_m: acc.margin_min,
        margin_planned_m: planned.margin_m,
        ticks: emu.ticks() - t0,
        body_m: p.into(),
        footholds_m: footholds,
        odometry_error_m,
        odometry_error_xy_m,
    })
}

/// The body's attitude error from `target`, rad.
fn attitude_error(emu: &Emulator, target: Attitude) -> f64 {
    let a = emu.attitude();
    (a.pitch_rad - target.pitch_rad).hypot(a.roll_rad - target.roll_rad)
}

/// One leveling: plan from the true stance with the drive where it is, drive the legs along
/// the synchronized trajectory, settle.
fn level(
    rig: &Rig,
    method: Method,
    target: Attitude,
    emu: &mut Emulator,
    acc: &mut Acc,
) -> Result<(), Halt> {
    let n = rig.legs();
    let g = &rig.walker.geometry;
    let legs = (0..n)
        .map(|i| {
            let h = emu.hip(i);
            let l = &g.legs()[i];
            Leg::new(l.name.clone(), (h.x, h.y), (l.l_min_m, l.l_max_m))
        })
        .collect();
    let geometry = Geometry::new(legs).map_err(Halt::Geometry)?;
    let stance = emu.true_stance();
    let mut config = rig.walker.solver.config;
    config.method = method;
    let ctx = SlopeContext {
        source: config.slope_source,
        terrain: Some(&rig.walker.terrain),
        body_position_m: emu.position(),
        degenerate_tol_m: config.degenerate_tol_m,
    };
    let problem = Problem::new(&geometry, &stance, target, &config, &ctx);
    let plan = solve(&problem, None).map_err(Halt::Plan)?;
    let traj = Trajectory::new(
        n,
        emu.lengths(),
        &plan.target_m,
        rig.walker.actuators.v_sync_mps(),
        rig.walker.actuators.profile(),
    )
    .map_err(Halt::Trajectory)?;
    let dt = emu.dt_s();
    let ticks = (traj.duration_s() / dt).ceil() as u64 + 1 + (SETTLE_S / dt).ceil() as u64;
    let mut sp = [0.0; MAX_LEGS];
    let drive = emu.drive_m();
    for k in 1..=ticks {
        traj.setpoints_at(k as f64 * dt, &mut sp);
        emu.set_setpoints(&sp);
        emu.set_drive_setpoint(drive);
        acc.tick(emu).map_err(Halt::Emulator)?;
    }
    Ok(())
}
