//! The live walk: the solver hosts the frame walker's gait planner (`minslip_gait`, the same
//! code `minslip traverse` runs in-process). A command with `steps > 0` walks: each step the
//! planner's lift, slide, lowering and altitude change go out as this tick's lengths and
//! drive setpoint (`LegTargets::walk` says so; the trajectory passes them on), then the
//! solver levels the body to the planner's target with the rig's method, re-planning up to
//! `gait.max_relevels` times until within `solver.replan_tolerance_deg`, and the next step
//! begins. Time is the tick count and the inputs are the foot estimate's (the stance, the
//! drive, the body's odometry) and the terrain map it names, so a replay walks the same walk.
//!
//! Where the rig runs the mapper, a step's checks (footholds against the strokes, the
//! slide's clearance) look the ground up on the live map ([`MapGround`]: the cells the
//! scanner saw, placed in the world by the scan's body position) and on the rig's terrain only
//! where the map saw nothing; the counters say how many lookups each answered.

use crate::Solver;
use minslip_gait::{Command, MapGround, Observation, Phase, Planner, StopReason};
use minslip_math::elevation::GridView;
use minslip_math::{Attitude, MAX_LEGS, PlanError, rotation};
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::leg_targets::{LegTargets, walk as code};
use minslip_messages::terrain_map::{MAX_SIDE, TerrainMap};
use minslip_node::walk_stats::{PlannedStep, STEPS_KEPT, WalkStats, WalkStop};

/// The wire code of a gait phase (`leg_targets::walk`, by the same names).
pub fn phase_code(p: Phase) -> u8 {
    match p {
        Phase::Lift => code::LIFT,
        Phase::Slide => code::SLIDE,
        Phase::Lower => code::LOWER,
        Phase::Altitude => code::ALTITUDE,
        Phase::Level => code::LEVEL,
    }
}

/// Where a walk is.
#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    /// The next step is to be planned.
    Begin,
    /// The planner moves the legs and the drive.
    Stepping,
    /// The solver levels the body after the step.
    Leveling,
    /// Every step asked for is done.
    Done,
    /// It stopped early.
    Stopped,
}

/// Why a walk stopped.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Halt {
    /// The gait planner refused or could not finish the step.
    #[error("{0}")]
    Gait(#[source] StopReason),
    /// The leveling after it could not be planned.
    #[error("leveling: {0}")]
    Plan(#[source] PlanError),
}

/// A walk in progress (or over) for one command.
#[derive(Debug, Clone)]
pub(crate) struct Walk {
    command_id: u64,
    asked: u32,
    state: State,
    planner: Planner,
    cmd: Command,
    began_seq: u64,
    levelings: u32,
    target: Attitude,
    steps: Vec<PlannedStep>,
    unrecorded: u64,
    stop: Option<(u32, Option<Phase>, Halt, u64)>,
}

impl Walk {
    /// A walker's walks: one planner and room for [`STEPS_KEPT`] steps, made once.
    pub(crate) fn new(planner: Planner) -> Self {
        Self {
            command_id: 0,
            asked: 0,
            state: State::Done,
            planner,
            cmd: Command {
                setpoints_m: [0.0; MAX_LEGS],
                drive_m: 0.0,
            },
            began_seq: 0,
            levelings: 0,
            target: Attitude::default(),
            steps: Vec::with_capacity(STEPS_KEPT),
            unrecorded: 0,
            stop: None,
        }
    }

    /// Whether it walks for command `id`.
    pub(crate) fn for_command(&self, id: u64) -> bool {
        self.command_id == id && self.asked > 0
    }

    /// Starts walking `asked` steps for command `id` (nothing allocated).
    pub(crate) fn start(&mut self, id: u64, asked: u32) {
        self.command_id = id;
        self.asked = asked;
        self.state = State::Begin;
        self.planner.reset();
        self.steps.clear();
        self.unrecorded = 0;
        self.stop = None;
    }

    /// The walker's frames.
    pub(crate) fn frames(&self) -> &minslip_rig::FrameWalker {
        self.planner.frames()
    }

    /// The statistics.
    pub(crate) fn stats(&self) -> WalkStats {
        WalkStats {
            steps_asked: self.asked,
            steps: self.steps.clone(),
            steps_unrecorded: self.unrecorded,
            stopped: self.stop.map(|(step, phase, halt, tick)| WalkStop {
                step,
                phase,
                leg: match halt {
                    Halt::Gait(r) => r.leg(),
                    _ => None,
                },
                reason: halt.to_string(),
                tick,
            }),
        }
    }
}

/// The planner's view of estimate `e`: its stance, drive and body position (the rig's
/// initial one where the estimate carries none: a log from before it did).
fn observe(e: &FootEstimate, n: usize, initial: nalgebra::Vector3<f64>) -> Observation {
    let mut o = Observation {
        lengths_m: [0.0; MAX_LEGS],
        contact: [false; MAX_LEGS],
        drive_m: e.drive_m,
        position_m: if e.position_valid != 0 {
            e.body_position_m.into()
        } else {
            initial
        },
        rotation: rotation(Attitude {
            pitch_rad: e.pitch_rad,
            roll_rad: e.roll_rad,
        }),
    };
    for i in 0..n.min(MAX_LEGS) {
        o.lengths_m[i] = e.length_m[i];
        o.contact[i] = e.contact[i] != 0;
    }
    o
}

impl Solver {
    /// One tick of the walk for estimate `e` (inputs checked, stance taken): fills `out`.
    pub(crate) fn walk_tick(
        &mut self,
        e: &FootEstimate,
        map: Option<&TerrainMap>,
        out: &mut LegTargets,
    ) {
        let Some(mut w) = self.walk.take() else {
            return;
        };
        let seq = e.env.seq;
        let obs = observe(e, self.rig.legs(), self.rig.walker.initial.body_position_m);
        if w.state == State::Leveling {
            self.walk_leveling(&mut w, e, &obs);
        }
        if w.state == State::Begin {
            let begun = match self.map_for(e, map) {
                Some(m) => {
                    let cfg = &self.rig.walker.mapper;
                    let grid = GridView {
                        nx: (m.nx as usize).min(MAX_SIDE),
                        ny: (m.ny as usize).min(MAX_SIDE),
                        cell_m: m.cell_m,
                        origin_x_m: m.origin_x_m,
                        origin_y_m: m.origin_y_m,
                        height_m: &m.height_m[..m.cells()],
                    };
                    let ground = MapGround::new(
                        grid,
                        m.body_position_m.into(),
                        cfg.fit_radius_m,
                        cfg.min_cells,
                        &self.rig.walker.terrain,
                    );
                    let r = w.planner.begin_step(&obs, &ground);
                    let (on_map, fell) = ground.lookups();
                    self.counts.walk_steps_on_map += 1;
                    self.counts.walk_map_lookups += on_map;
                    self.counts.walk_map_fallbacks += fell;
                    r
                }
                None => {
                    if self.rig.walker.mapper.enabled {
                        self.counts.walk_steps_without_map += 1;
                    }
                    w.planner.begin_step(&obs, &self.rig.walker.terrain)
                }
            };
            match begun {
                Ok(_) => {
                    w.state = State::Stepping;
                    w.began_seq = seq;
                }
                Err(r) => self.walk_stop(&mut w, None, Halt::Gait(r), &obs, seq),
            }
        }
        if w.state == State::Stepping {
            let phase = w.planner.phase();
            match w.planner.tick(&obs, &mut w.cmd) {
                Ok(Phase::Level) => match w.planner.target(&obs) {
                    Some(t) => {
                        w.target = t;
                        w.levelings = 1;
                        match self.plan(e, t, w.command_id, 0) {
                            Ok(()) => w.state = State::Leveling,
                            Err(err) => self.walk_stop(
                                &mut w,
                                Some(Phase::Level),
                                Halt::Plan(err),
                                &obs,
                                seq,
                            ),
                        }
                    }
                    None => self.walk_stop(
                        &mut w,
                        Some(Phase::Level),
                        Halt::Gait(StopReason::NoPlane),
                        &obs,
                        seq,
                    ),
                },
                Ok(p) => {
                    fill_direct(out, &w, phase_code(p), self.rig.legs());
                    self.walk = Some(w);
                    return;
                }
                Err(r) => self.walk_stop(&mut w, Some(phase), Halt::Gait(r), &obs, seq),
            }
        }
        match w.state {
            State::Stopped => fill_direct(out, &w, code::STOPPED, self.rig.legs()),
            s => {
                let c = if s == State::Done {
                    code::DONE
                } else {
                    code::LEVEL
                };
                self.fill(out);
                out.walk = c;
                out.step = w.planner.steps_done();
                out.has_drive = 1;
                out.drive_m = w.cmd.drive_m;
            }
        }
        self.walk = Some(w);
    }

    /// The leveling after a step: over once the legs settle; re-plans while the measured
    /// attitude is beyond the tolerance (at most `gait.max_relevels` times), then the step is
    /// done and the next begins.
    fn walk_leveling(&mut self, w: &mut Walk, e: &FootEstimate, obs: &Observation) {
        let seq = e.env.seq;
        let over = self
            .active
            .is_some_and(|a| a.progress.over(seq, self.settle_ticks, self.give_up_ticks));
        if !over {
            return;
        }
        let a0 = self.stance.attitude;
        let t = w.target;
        let err = (a0.pitch_rad - t.pitch_rad).hypot(a0.roll_rad - t.roll_rad);
        let tol = self.rig.walker.solver.replan_tolerance_rad;
        if err > tol && w.levelings <= w.planner.frames().gait.max_relevels {
            self.counts.replans += 1;
            match self.plan(e, t, w.command_id, w.levelings) {
                Ok(()) => w.levelings += 1,
                Err(err) => self.walk_stop(w, Some(Phase::Level), Halt::Plan(err), obs, seq),
            }
            return;
        }
        if let Some(s) = w.planner.step().copied() {
            let rec = PlannedStep {
                index: s.index,
                frame: s.frame,
                stride_m: s.stride_m,
                stride_planned_m: s.stride_planned_m,
                shortened: s.shortened,
                raise_m: s.raise_m,
                margin_planned_m: s.margin_m,
                target_pitch_rad: t.pitch_rad,
                target_roll_rad: t.roll_rad,
                levelings: w.levelings,
                attitude_error_deg: err.to_degrees(),
                within_goal: err <= tol,
                ticks: [w.began_seq, seq],
                body_m: obs.position_m.into(),
            };
            if w.steps.len() < w.steps.capacity() {
                w.steps.push(rec);
            } else {
                w.unrecorded += 1;
            }
        }
        w.planner.leveled();
        w.state = if w.planner.steps_done() >= w.asked {
            State::Done
        } else {
            State::Begin
        };
    }

    fn walk_stop(
        &mut self,
        w: &mut Walk,
        phase: Option<Phase>,
        h: Halt,
        obs: &Observation,
        seq: u64,
    ) {
        w.stop
            .get_or_insert((w.planner.steps_done(), phase, h, seq));
        w.state = State::Stopped;
        w.cmd.setpoints_m = obs.lengths_m;
        w.cmd.drive_m = obs.drive_m;
        self.counts.walk_stops += 1;
    }
}

impl Solver {
    /// The map a walker's step is checked on: `map`, where the rig runs the mapper, it is the one
    /// estimate `e` names (so a replay, given the maps the estimates name, checks on the same),
    /// not older than the estimator would use, and placed in the world by its scan.
    fn map_for<'m>(&self, e: &FootEstimate, map: Option<&'m TerrainMap>) -> Option<&'m TerrainMap> {
        let cfg = &self.rig.walker.mapper;
        let max_age = cfg.max_age_ticks(self.rig.deploy.control_loop.rate_hz);
        map.filter(|m| {
            cfg.enabled
                && e.map_published_ns != 0
                && m.published_ns == e.map_published_ns
                && m.pose_valid != 0
                && e.env.seq.saturating_sub(m.seq) <= max_age
        })
    }
}

/// This tick's lengths and drive setpoint straight from the planner.
fn fill_direct(out: &mut LegTargets, w: &Walk, walk: u8, n: usize) {
    let n = n.min(MAX_LEGS);
    out.valid = 1;
    out.walk = walk;
    out.step = w.planner.steps_done();
    out.has_drive = 1;
    out.drive_m = w.cmd.drive_m;
    out.target_m[..n].copy_from_slice(&w.cmd.setpoints_m[..n]);
    out.start_m[..n].copy_from_slice(&w.cmd.setpoints_m[..n]);
}
