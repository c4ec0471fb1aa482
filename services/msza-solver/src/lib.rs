//! MSZA solver: plans leveling maneuvers from the foot estimate (the stance, slopes and
//! non-slipping foot the estimator computed, in one sample) and the latest attitude command,
//! and publishes the maneuver in force (leg targets) every tick.
//!
//! It plans when the command changes, takes the next step of a maneuver split under the
//! rig's slip limit when a step is done, and re-plans when, after a maneuver has settled, the
//! attitude error still exceeds the rig's tolerance. It refuses to act on invalid or stale
//! inputs (leg targets with `valid = 0`: the actuators hold) and counts each reason.
//! Time is the tick count (`seq`), so the same inputs give the same outputs (replay).
//!
//! The solver does not model the motion: the trajectory service alone turns leg targets into
//! motion (from its last setpoints, at the actuators' speed). A maneuver is over when the
//! measured legs have been at their targets for the settle time, or when they have stopped
//! getting closer for a second (a leg that never arrives: stalled, at its stroke, in the air).
//!
//! A frame walker walks under a command with `steps > 0` (`walk`: the gait planner in this
//! stage). It plans with the hips where the estimate's drive puts them, and, where the rig
//! runs the terrain mapper, checks each step's footholds and clearance on the live map (the
//! one the estimate names, held here as the estimator holds it), else on the rig's terrain.

mod walk;

pub use walk::{Halt, phase_code};

use minslip_math::nonslip::Choice;
use minslip_math::plan::{MAX_STEPS, Problem, Steps, split_given};
use minslip_math::slopes::{Dir, FootSlope, SlopeContext};
use minslip_math::{Attitude, Geometry, MAX_LEGS, Plan, PlanError, Stance, solve_given};
use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::leg_targets::{LegTargets, refusal};
use minslip_messages::terrain_map::TerrainMap;
use minslip_node::command::Offer;
use minslip_node::counters::Counted;
use minslip_node::stats::{CommandInForce, SolverStats};
use minslip_node::{Detail, ServiceCtx, ServiceResult, StageCounts, StageLogic, run_stage};
use minslip_rig::Rig;
use minslip_transport::{Clock, Subscribe, Transport, TransportError};

minslip_node::counters! {
    /// The solver's counters: its logic's own, as its heartbeats and statistics carry them.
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
        /// Walks that stopped before their last step (the statistics say where and why).
        walk_stops,
        /// Steps planned on the live terrain map (the rig runs the mapper).
        walk_steps_on_map,
        /// Steps planned on the rig's terrain although the rig runs the mapper: the estimate
        /// named no map, or one this stage did not hold, or one too old.
        walk_steps_without_map,
        /// Ground lookups of those steps' checks the map answered.
        walk_map_lookups,
        /// Ground lookups the map could not answer (cells unknown, off the grid), answered by
        /// the rig's terrain.
        walk_map_fallbacks,
    }
}

/// The maneuver being executed.
#[derive(Debug, Clone, Copy)]
struct Active {
    plan_id: u64,
    command_id: u64,
    plan: Plan,
    replans: u32,
    progress: Progress,
}

/// How far a maneuver's legs are from their targets, tick by tick.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Progress {
    /// The closest the legs have come (the largest leg's distance), m.
    best_m: f64,
    /// The tick that came `ARRIVED_M` closer than any before.
    improved_seq: u64,
    /// The first tick of the present run of ticks with every leg arrived.
    arrived_seq: Option<u64>,
}

impl Progress {
    fn start(seq: u64) -> Self {
        Self {
            best_m: f64::INFINITY,
            improved_seq: seq,
            arrived_seq: None,
        }
    }

    /// Takes the legs' largest distance to their targets at tick `seq`.
    fn observe(&mut self, seq: u64, remaining_m: f64) {
        if remaining_m <= ARRIVED_M {
            self.arrived_seq.get_or_insert(seq);
        } else {
            self.arrived_seq = None;
        }
        if remaining_m < self.best_m - ARRIVED_M {
            self.best_m = remaining_m;
            self.improved_seq = seq;
        }
    }

    /// Over: arrived and settled for `settle` ticks, or no closer for `give_up` ticks.
    fn over(&self, seq: u64, settle: u64, give_up: u64) -> bool {
        self.arrived_seq.is_some_and(|a| seq >= a + settle) || seq >= self.improved_seq + give_up
    }
}

/// The solver logic, without transport.
#[derive(Debug, Clone)]
pub struct Solver {
    rig: Rig,
    /// The rig's geometry with the hips where the estimate's drive puts them.
    geometry: Geometry,
    /// A frame walker's walk (`None`: the rig has no frames).
    walk: Option<walk::Walk>,
    settle_ticks: u64,
    give_up_ticks: u64,
    max_age_ns: u64,
    command: AttitudeCommand,
    /// The stance and slopes of the estimate being handled (computed once per tick).
    stance: Stance,
    slopes: [FootSlope; MAX_LEGS],
    active: Option<Active>,
    failed_command: u64,
    steps: Option<(Steps, usize)>,
    next_plan_id: u64,
    settled: bool,
    /// What it counted (the stage loop's figures filled in by [`Solver::counters`]).
    pub counts: SolverCounters,
    /// The last planning error.
    pub last_error: Option<PlanError>,
    /// Predicted slip per foot, summed over the commands' plans (and steps), m.
    pub predicted_slip_m: [f64; MAX_LEGS],
    /// Predicted slip of the re-plans, summed, m.
    pub replan_predicted_slip_m: [f64; MAX_LEGS],
}

/// A leg within this of its commanded length has arrived, m.
pub const ARRIVED_M: f64 = 0.001;

/// Most re-plans for one command.
pub const MAX_REPLANS: u32 = 5;

impl Solver {
    /// A solver for `rig`.
    pub fn new(rig: &Rig) -> Self {
        Self {
            rig: rig.clone(),
            geometry: rig.walker.geometry.clone(),
            walk: minslip_gait::Planner::new(rig).map(walk::Walk::new),
            settle_ticks: (0.2 * rig.deploy.control_loop.rate_hz).ceil() as u64,
            give_up_ticks: rig.deploy.control_loop.rate_hz.ceil() as u64,
            max_age_ns: (rig.deploy.control_loop.max_sample_age_us * 1e3) as u64,
            command: AttitudeCommand::default(),
            stance: minslip_node::convert::estimate_stance(&FootEstimate::default()),
            slopes: [FootSlope::default(); MAX_LEGS],
            active: None,
            failed_command: 0,
            steps: None,
            next_plan_id: 1,
            settled: false,
            counts: SolverCounters::default(),
            last_error: None,
            predicted_slip_m: [0.0; MAX_LEGS],
            replan_predicted_slip_m: [0.0; MAX_LEGS],
        }
    }

    /// Takes attitude command `c`, received at `now_ns`, by the one rule every stage takes
    /// commands by ([`minslip_node::command::offer`]): the newest wins (the launcher re-sends
    /// its last command for late joiners, which must not undo a newer one from the ground), and
    /// one dated too far ahead of the solver's clock is refused and counted.
    pub fn on_command(&mut self, c: &AttitudeCommand, now_ns: u64) {
        match minslip_node::command::offer(&self.command, c, now_ns) {
            Offer::Taken => self.command = *c,
            Offer::Older => {}
            Offer::Future => self.counts.future_commands += 1,
        }
    }

    /// Whether it walks on the live terrain map: a frame walker on a rig that runs the mapper.
    pub fn walks_on_map(&self) -> bool {
        self.walk.is_some() && self.rig.walker.mapper.enabled
    }

    /// Makes `c` the command in force, as a recorded output says it was (replay).
    pub fn set_command(&mut self, c: &AttitudeCommand) {
        self.command = *c;
    }

    /// The slope context of estimate `e`: the body where its odometry puts it (the rig's
    /// initial position where it carries none).
    fn ctx(&self, e: &FootEstimate) -> SlopeContext<'_> {
        SlopeContext {
            source: self.rig.walker.solver.config.slope_source,
            terrain: Some(&self.rig.walker.terrain),
            body_position_m: if e.position_valid != 0 {
                e.body_position_m.into()
            } else {
                self.rig.walker.initial.body_position_m
            },
            degenerate_tol_m: self.rig.walker.solver.config.degenerate_tol_m,
        }
    }

    fn target(&self) -> Attitude {
        Attitude {
            pitch_rad: self.command.pitch_rad,
            roll_rad: self.command.roll_rad,
        }
    }

    /// Takes the stance and slopes of estimate `e` (once per tick).
    fn take_estimate(&mut self, e: &FootEstimate) {
        self.stance = minslip_node::convert::estimate_stance(e);
        // The slopes as the estimator worked them out, (cos, sin): no trigonometry here.
        for i in 0..self.stance.n {
            let ([pc, ps], [rc, rs]) = (e.pitch_slope_cos_sin[i], e.roll_slope_cos_sin[i]);
            self.slopes[i].pitch = Dir { cos: pc, sin: ps };
            self.slopes[i].roll = Dir { cos: rc, sin: rs };
        }
    }

    /// Plans towards `end` from the estimate's stance, foot and slopes.
    fn plan(
        &mut self,
        e: &FootEstimate,
        end: Attitude,
        command_id: u64,
        replans: u32,
    ) -> Result<(), PlanError> {
        let st = self.stance;
        let slopes = self.slopes;
        let choice = Choice {
            foot: e.non_slip_foot as usize,
            fallback: e.fallback != 0,
        };
        let (w, ctx) = (&self.rig.walker, self.ctx(e));
        let problem = Problem::new(&self.geometry, &st, end, &w.solver.config, &ctx);
        let plan = solve_given(&problem, choice, &slopes)?;
        // What the command was predicted to cost: its plan (and steps); a re-plan only
        // corrects the residual of a motion already counted.
        let sum = if replans == 0 {
            &mut self.predicted_slip_m
        } else {
            &mut self.replan_predicted_slip_m
        };
        for i in 0..st.n {
            sum[i] += plan.predicted_slip_m[i];
        }
        self.active = Some(Active {
            plan_id: self.next_plan_id,
            command_id,
            plan,
            replans,
            progress: Progress::start(e.env.seq),
        });
        self.next_plan_id += 1;
        self.counts.plans += 1;
        self.settled = false;
        Ok(())
    }

    /// Starts a new command: split under the slip limit if the rig sets one (with the
    /// estimate's foot and slopes, the ones every step's plan uses), plan step one.
    fn start_command(&mut self, e: &FootEstimate) -> Result<(), PlanError> {
        let target = self.target();
        self.steps = None;
        if let Some(c) = self.rig.walker.solver.max_slip_m {
            let (w, ctx) = (&self.rig.walker, self.ctx(e));
            let problem =
                Problem::new(&self.geometry, &self.stance, target, &w.solver.config, &ctx);
            let choice = Choice {
                foot: e.non_slip_foot as usize,
                fallback: e.fallback != 0,
            };
            let steps = split_given(&problem, choice, &self.slopes, c)?;
            if steps.count > 1 {
                let first = steps.end[0];
                self.steps = Some((steps, 1));
                return self.plan(e, first, self.command.command_id, 0);
            }
        }
        self.plan(e, target, self.command.command_id, 0)
    }

    /// The reason to refuse this tick, if any ([`refusal`] values), counting it.
    fn refuse(&mut self, e: &FootEstimate, now_ns: u64) -> u32 {
        let placed = self.place_hips(e.drive_m);
        let r = &mut self.counts;
        let tick_ns = e.env.stamps.tick_ns;
        let (why, count) = if e.sample_valid == 0 {
            (refusal::INVALID_SAMPLE, &mut r.refused_invalid_sample)
        } else if e.valid == 0 || e.n_legs as usize != self.rig.legs() || !placed {
            (refusal::INVALID_ESTIMATE, &mut r.refused_invalid_estimate)
        } else if tick_ns > 0 && now_ns.saturating_sub(tick_ns) > self.max_age_ns {
            (refusal::STALE, &mut r.refused_stale)
        } else if self.command.command_id == 0 {
            (refusal::NO_COMMAND, &mut r.refused_no_command)
        } else {
            return 0;
        };
        *count += 1;
        why
    }

    /// The largest distance of a measured leg from its target in `plan`, m.
    fn remaining_m(&self, plan: &Plan) -> f64 {
        (0..plan.n)
            .map(|i| (self.stance.length_m[i] - plan.target_m[i]).abs())
            .fold(0.0, f64::max)
    }

    /// The command in force (its id is in every leg targets sample).
    pub fn command(&self) -> AttitudeCommand {
        self.command
    }

    /// Handles the foot estimate of one tick, received at `now_ns`; fills the leg targets to
    /// publish (their envelope is the runtime's).
    pub fn on_estimate(&mut self, e: &FootEstimate, now_ns: u64, out: &mut LegTargets) {
        self.on_estimate_with_map(e, now_ns, None, out);
    }

    /// [`Solver::on_estimate`] with the terrain map this stage holds (a walk's steps are
    /// checked on it when it is the one the estimate names).
    pub fn on_estimate_with_map(
        &mut self,
        e: &FootEstimate,
        now_ns: u64,
        map: Option<&TerrainMap>,
        out: &mut LegTargets,
    ) {
        out.n_legs = self.rig.legs() as u32;
        out.valid = 0;
        out.command_id = self.command.command_id;
        out.refusal = self.refuse(e, now_ns);
        if out.refusal != 0 {
            return;
        }
        self.take_estimate(e);
        let seq = e.env.seq;
        let cmd = self.command.command_id;
        if let Some(a) = &self.active {
            let remaining = self.remaining_m(&a.plan);
            if let Some(a) = &mut self.active {
                a.progress.observe(seq, remaining);
            }
        }
        if let Some(w) = &mut self.walk
            && self.command.steps > 0
        {
            if !w.for_command(cmd) {
                w.start(cmd, self.command.steps);
            }
            self.walk_tick(e, map, out);
            return;
        }
        let (settle, give_up) = (self.settle_ticks, self.give_up_ticks);
        let result = match self.active {
            _ if cmd == self.failed_command => Ok(()),
            Some(a) if a.command_id != cmd => self.start_command(e),
            None => self.start_command(e),
            Some(a) if a.progress.over(seq, settle, give_up) => {
                if let Some((steps, next)) = self.steps {
                    if next < steps.count && next < MAX_STEPS {
                        self.steps = Some((steps, next + 1));
                        self.plan(e, steps.end[next], cmd, 0)
                    } else {
                        self.steps = None;
                        Ok(())
                    }
                } else if self.settled {
                    Ok(())
                } else {
                    let t = self.target();
                    let a0 = self.stance.attitude;
                    let err = (a0.pitch_rad - t.pitch_rad).hypot(a0.roll_rad - t.roll_rad);
                    if err > self.rig.walker.solver.replan_tolerance_rad && a.replans < MAX_REPLANS
                    {
                        self.counts.replans += 1;
                        self.plan(e, t, cmd, a.replans + 1)
                    } else {
                        self.settled = true;
                        Ok(())
                    }
                }
            }
            Some(_) => Ok(()),
        };
        if let Err(err) = result {
            self.counts.infeasible += 1;
            self.last_error = Some(err);
            self.failed_command = cmd;
            self.settled = true;
        }
        self.fill(out);
    }

    /// Places the hips where drive position `d` puts them (a frame walker's; every other
    /// walker's stay the rig's); false when `d` is not finite.
    fn place_hips(&mut self, d: f64) -> bool {
        let Some(w) = &self.walk else { return true };
        minslip_gait::place_hips(w.frames(), &self.rig.walker.geometry, d, &mut self.geometry)
            .is_ok()
    }

    /// Fills `out` with the maneuver in force, if there is one.
    fn fill(&self, out: &mut LegTargets) {
        let Some(a) = &self.active else { return };
        let n = a.plan.n.min(minslip_messages::MAX_LEGS);
        out.valid = 1;
        out.plan_id = a.plan_id;
        out.non_slip_foot = a.plan.non_slip_foot as u32;
        out.target_pitch_rad = a.plan.target_attitude.pitch_rad;
        out.target_roll_rad = a.plan.target_attitude.roll_rad;
        out.start_m[..n].copy_from_slice(&a.plan.start_m[..n]);
        out.target_m[..n].copy_from_slice(&a.plan.target_m[..n]);
        out.predicted_slip_m[..n].copy_from_slice(&a.plan.predicted_slip_m[..n]);
    }
}

impl StageLogic<FootEstimate, LegTargets> for Solver {
    type Counters = SolverCounters;

    fn counters(&self, counts: &StageCounts) -> SolverCounters {
        Solver::counters(self, counts)
    }

    fn on_input(&mut self, e: &FootEstimate, now_ns: u64, out: &mut LegTargets) {
        self.on_estimate(e, now_ns, out);
    }
}

/// The solver with the maps a log holds, by the publish time the estimates name them by:
/// the replay's stage logic.
#[derive(Debug)]
pub struct WithMaps<'a> {
    /// The solver.
    pub solver: &'a mut Solver,
    /// The recorded maps.
    pub maps: &'a std::collections::BTreeMap<u64, Box<TerrainMap>>,
}

impl StageLogic<FootEstimate, LegTargets> for WithMaps<'_> {
    type Counters = SolverCounters;

    fn counters(&self, counts: &StageCounts) -> SolverCounters {
        self.solver.counters(counts)
    }

    fn on_input(&mut self, e: &FootEstimate, now_ns: u64, out: &mut LegTargets) {
        let map = self.maps.get(&e.map_published_ns).map(|m| &**m);
        self.solver.on_estimate_with_map(e, now_ns, map, out);
    }
}

/// The solver with its side inputs: the attitude command and (a frame walker's, where the
/// rig runs the mapper) the two newest terrain maps, held in place: the estimate names the
/// map the estimator used, which a map published between the two stages' reads would
/// otherwise have taken from this one.
struct WithCommands<'a, C, S, M: Subscribe<TerrainMap>> {
    solver: &'a mut Solver,
    clock: &'a C,
    commands: S,
    maps: Option<M>,
    map: Option<M::Held>,
    previous: Option<M::Held>,
}

impl<C: Clock, S: Subscribe<AttitudeCommand>, M: Subscribe<TerrainMap>>
    StageLogic<FootEstimate, LegTargets> for WithCommands<'_, C, S, M>
{
    type Counters = SolverCounters;

    fn counters(&self, counts: &StageCounts) -> SolverCounters {
        self.solver.counters(counts)
    }

    fn before_input(&mut self) -> Result<(), TransportError> {
        while let Some(c) = self.commands.try_recv()? {
            let now = self.clock.now_ns();
            self.solver.on_command(&c, now);
        }
        if let Some(maps) = &mut self.maps
            && let Some(m) = maps.take_latest()?
        {
            // The one before the previous goes back to the mapper's pool here.
            self.previous = self.map.replace(m);
        }
        Ok(())
    }

    fn on_input(&mut self, e: &FootEstimate, now_ns: u64, out: &mut LegTargets) {
        let named = |m: &&TerrainMap| m.published_ns == e.map_published_ns;
        let map = self
            .map
            .as_deref()
            .filter(named)
            .or(self.previous.as_deref().filter(named));
        self.solver.on_estimate_with_map(e, now_ns, map, out);
    }
}

impl Solver {
    /// The counters so far, with the stage loop's `counts`.
    pub fn counters(&self, counts: &StageCounts) -> SolverCounters {
        SolverCounters {
            estimates: counts.processed,
            delayed_by_fault: counts.delayed,
            ..self.counts
        }
    }

    /// The statistics' detail.
    pub fn stats(&self) -> SolverStats {
        let n = self.rig.legs();
        SolverStats {
            predicted_slip_m: self.predicted_slip_m[..n].to_vec(),
            replan_predicted_slip_m: self.replan_predicted_slip_m[..n].to_vec(),
            command: CommandInForce {
                command_id: self.command.command_id,
                source: self.command.source,
                pitch_rad: self.command.pitch_rad,
                roll_rad: self.command.roll_rad,
            },
            settled: self.settled,
            walk: self
                .walk
                .as_ref()
                .filter(|w| w.for_command(self.command.command_id))
                .map(walk::Walk::stats),
        }
    }
}

/// Runs the solver service until stopped.
pub fn run<T: Transport, C: Clock>(t: &T, clock: &C, rig: &Rig, ctx: &ServiceCtx) -> ServiceResult {
    let mut solver = Solver::new(rig);
    let maps = if solver.walks_on_map() {
        Some(t.side_subscriber::<TerrainMap>()?)
    } else {
        None
    };
    let mut logic = WithCommands {
        solver: &mut solver,
        clock,
        commands: t.side_subscriber::<AttitudeCommand>()?,
        maps,
        map: None,
        previous: None,
    };
    let st = run_stage(t, clock, ctx, &mut logic)?;
    drop((logic.map, logic.previous));
    let (counts, detail) = (st.counts(), Detail::Solver(solver.stats()));
    let mut stats = st.into_stats(ctx, Counted::of(&solver.counters(&counts)), detail);
    if let Some(e) = solver.last_error {
        stats.notes.push(format!("last planning error: {e}"));
    }
    Ok(stats)
}

#[cfg(test)]
mod tests;
