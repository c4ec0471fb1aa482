//! MSZA solver: plans leveling maneuvers from the sensor sample, the foot estimate and the
//! latest attitude command, and publishes the maneuver in force (leg targets) every tick.
//!
//! It plans when the command changes, takes the next step of a maneuver split under the
//! rig's slip limit when a step is done, and re-plans when, after a maneuver has settled, the
//! attitude error still exceeds the rig's tolerance. It refuses to act on invalid or stale
//! inputs (leg targets with `valid = 0`: the actuators hold) and counts each reason.
//! Time is the tick count (`seq`), so the same inputs give the same outputs (replay).

use minslip_math::nonslip::Choice;
use minslip_math::plan::{MAX_STEPS, Steps, split};
use minslip_math::slopes::{Dir, FootSlope, SlopeContext};
use minslip_math::{Attitude, MAX_LEGS, Plan, PlanError, Trajectory, solve_given};
use minslip_messages::Stage;
use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::leg_targets::{LegTargets, refusal};
use minslip_messages::sensor_sample::SensorSample;
use minslip_rig::Rig;
use minslip_transport::convert::stance;
use minslip_transport::service::{ServiceCtx, ServiceError, ServiceStats, StageLogic, run_stage};
use minslip_transport::{Clock, Subscribe, Transport, TransportError};

/// Why the solver refused to act on a tick, by count.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Refusals {
    /// No sensor sample for the estimate's tick.
    pub no_sample: u64,
    /// The sensor sample was invalid (NaN, range, age, leg count: see ingest).
    pub invalid_sample: u64,
    /// The foot estimate was invalid.
    pub invalid_estimate: u64,
    /// Inputs older than the age limit when they reached the solver.
    pub stale: u64,
    /// No attitude command yet.
    pub no_command: u64,
}

/// The maneuver being executed.
#[derive(Debug, Clone, Copy)]
struct Active {
    plan_id: u64,
    command_id: u64,
    done_seq: u64,
    plan: Plan,
    replans: u32,
}

/// The solver logic, without transport.
#[derive(Debug, Clone)]
pub struct Solver {
    rig: Rig,
    period_s: f64,
    settle_ticks: u64,
    give_up_ticks: u64,
    max_age_ns: u64,
    command: AttitudeCommand,
    sample: SensorSample,
    recent: [SensorSample; RECENT],
    active: Option<Active>,
    failed_command: u64,
    steps: Option<(Steps, usize)>,
    next_plan_id: u64,
    /// Refusals by reason.
    pub refusals: Refusals,
    /// Maneuvers planned (including steps and re-plans).
    pub plans: u64,
    /// Re-plans for residual error.
    pub replans: u64,
    /// Commands that could not be planned (infeasible, steep, ...).
    pub infeasible: u64,
    /// The last planning error.
    pub last_error: Option<PlanError>,
    /// Predicted slip per foot, summed over the commands' plans (and steps), m.
    pub predicted_slip_m: [f64; MAX_LEGS],
    /// Predicted slip of the re-plans, summed, m.
    pub replan_predicted_slip_m: [f64; MAX_LEGS],
}

/// Sensor samples kept by tick, so an estimate finds its own tick's sample even when the
/// solver falls behind by a few ticks.
pub const RECENT: usize = 16;

/// A leg within this of its commanded length has arrived, m.
pub const ARRIVED_M: f64 = 0.001;

/// Most re-plans for one command.
pub const MAX_REPLANS: u32 = 5;

impl Solver {
    /// A solver for `rig`.
    pub fn new(rig: &Rig) -> Self {
        Self {
            rig: rig.clone(),
            period_s: 1.0 / rig.control_loop.rate_hz,
            settle_ticks: (0.2 * rig.control_loop.rate_hz).ceil() as u64,
            give_up_ticks: rig.control_loop.rate_hz.ceil() as u64,
            max_age_ns: (rig.control_loop.max_sample_age_us * 1e3) as u64,
            command: AttitudeCommand::default(),
            sample: SensorSample::default(),
            recent: [SensorSample::default(); RECENT],
            active: None,
            failed_command: 0,
            steps: None,
            next_plan_id: 1,
            refusals: Refusals::default(),
            plans: 0,
            replans: 0,
            infeasible: 0,
            last_error: None,
            predicted_slip_m: [0.0; MAX_LEGS],
            replan_predicted_slip_m: [0.0; MAX_LEGS],
        }
    }

    /// Takes the latest attitude command.
    ///
    /// The newest command wins: one issued before the command in force is ignored (the
    /// launcher re-sends its last command for late joiners, which must not undo a newer
    /// command from the ground station through the zenoh bridge).
    pub fn on_command(&mut self, c: &AttitudeCommand) {
        if c.issued_ns >= self.command.issued_ns {
            self.command = *c;
        }
    }

    /// Keeps a sensor sample (by tick).
    pub fn on_sample(&mut self, s: &SensorSample) {
        self.recent[(s.seq % RECENT as u64) as usize] = *s;
    }

    fn ctx(&self) -> SlopeContext<'_> {
        SlopeContext {
            source: self.rig.solver.config.slope_source,
            terrain: Some(&self.rig.terrain),
            body_position_m: self.rig.initial.body_position_m,
            degenerate_tol_m: self.rig.solver.config.degenerate_tol_m,
        }
    }

    fn target(&self) -> Attitude {
        Attitude {
            pitch_rad: self.command.pitch_rad,
            roll_rad: self.command.roll_rad,
        }
    }

    /// Plans towards `end` from the current sample with the estimate's foot and slopes.
    fn plan(
        &mut self,
        e: &FootEstimate,
        end: Attitude,
        command_id: u64,
        replans: u32,
    ) -> Result<(), PlanError> {
        let st = stance(&self.sample);
        let mut slopes = [FootSlope::default(); MAX_LEGS];
        for (i, s) in slopes.iter_mut().enumerate().take(st.n) {
            let (ps, pc) = e.pitch_slope_rad[i].sin_cos();
            let (rs, rc) = e.roll_slope_rad[i].sin_cos();
            s.pitch = Dir { cos: pc, sin: ps };
            s.roll = Dir { cos: rc, sin: rs };
        }
        let choice = Choice {
            foot: e.non_slip_foot as usize,
            fallback: e.fallback != 0,
        };
        let plan = solve_given(
            &self.rig.geometry,
            &st,
            end,
            &self.rig.solver.config,
            choice,
            &slopes,
        )?;
        let traj = Trajectory::new(
            st.n,
            &plan.start_m,
            &plan.target_m,
            self.rig.actuators.v_sync_mps(),
            self.rig.actuators.profile(),
        )
        .map_err(|_| PlanError::BadLength {
            leg: 0,
            value: f64::NAN,
        })?;
        let ticks = (traj.duration_s() / self.period_s).ceil() as u64;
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
            done_seq: e.seq + ticks + self.settle_ticks,
            plan,
            replans,
        });
        self.next_plan_id += 1;
        self.plans += 1;
        Ok(())
    }

    /// Starts a new command: split under the slip limit if the rig sets one, plan step one.
    fn start_command(&mut self, e: &FootEstimate) -> Result<(), PlanError> {
        let target = self.target();
        self.steps = None;
        if let Some(c) = self.rig.solver.max_slip_m {
            let st = stance(&self.sample);
            let steps = split(
                &self.rig.geometry,
                &st,
                target,
                &self.rig.solver.config,
                &self.ctx(),
                Some(e.non_slip_foot as usize),
                c,
            )?;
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
        self.sample = self.recent[(e.seq % RECENT as u64) as usize];
        let r = &mut self.refusals;
        let (why, count) = if self.sample.seq != e.seq || self.sample.n_legs == 0 {
            (refusal::NO_SAMPLE, &mut r.no_sample)
        } else if self.sample.valid == 0 {
            (refusal::INVALID_SAMPLE, &mut r.invalid_sample)
        } else if e.valid == 0 {
            (refusal::INVALID_ESTIMATE, &mut r.invalid_estimate)
        } else if e.stamps.tick_ns > 0 && now_ns.saturating_sub(e.stamps.tick_ns) > self.max_age_ns
        {
            (refusal::STALE, &mut r.stale)
        } else if self.command.command_id == 0 {
            (refusal::NO_COMMAND, &mut r.no_command)
        } else {
            return 0;
        };
        *count += 1;
        why
    }

    fn arrived(&self, plan: &Plan) -> bool {
        (0..plan.n).all(|i| (self.sample.length_m[i] - plan.target_m[i]).abs() <= ARRIVED_M)
    }

    /// The command in force (its id is in every leg targets sample).
    pub fn command(&self) -> AttitudeCommand {
        self.command
    }

    /// Handles the foot estimate of one tick; fills the leg targets to publish.
    pub fn on_estimate(&mut self, e: &FootEstimate, now_ns: u64, out: &mut LegTargets) {
        out.seq = e.seq;
        out.stamps = e.stamps;
        out.stamps.solver_recv_ns = now_ns;
        out.n_legs = self.rig.legs() as u32;
        out.valid = 0;
        out.command_id = self.command.command_id;
        out.refusal = self.refuse(e, now_ns);
        if out.refusal != 0 {
            return;
        }
        let cmd = self.command.command_id;
        let result = match self.active {
            _ if cmd == self.failed_command => Ok(()),
            Some(a) if a.command_id != cmd => self.start_command(e),
            None => self.start_command(e),
            // A maneuver is over when its time is up and the legs are where it sent them (or,
            // if they never get there, a second later).
            Some(a)
                if e.seq >= a.done_seq
                    && (self.arrived(&a.plan) || e.seq >= a.done_seq + self.give_up_ticks) =>
            {
                if let Some((steps, next)) = self.steps {
                    if next < steps.count && next < MAX_STEPS {
                        self.steps = Some((steps, next + 1));
                        self.plan(e, steps.end[next], cmd, 0)
                    } else {
                        self.steps = None;
                        Ok(())
                    }
                } else {
                    let t = self.target();
                    let err = (self.sample.pitch_rad - t.pitch_rad)
                        .hypot(self.sample.roll_rad - t.roll_rad);
                    if err > self.rig.solver.replan_tolerance_rad && a.replans < MAX_REPLANS {
                        self.replans += 1;
                        self.plan(e, t, cmd, a.replans + 1)
                    } else {
                        Ok(())
                    }
                }
            }
            Some(_) => Ok(()),
        };
        if let Err(err) = result {
            self.infeasible += 1;
            self.last_error = Some(err);
            self.failed_command = cmd;
        }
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

/// The solver with its side inputs: the sensor samples (by tick) and the attitude command.
struct WithInputs<'a, S1, S2> {
    solver: &'a mut Solver,
    samples: S1,
    commands: S2,
}

impl<S1: Subscribe<SensorSample>, S2: Subscribe<AttitudeCommand>>
    StageLogic<FootEstimate, LegTargets> for WithInputs<'_, S1, S2>
{
    fn before_input(&mut self) -> Result<(), TransportError> {
        while let Some(c) = self.commands.try_recv()? {
            self.solver.on_command(&c);
        }
        // The sample of a tick is published before its estimate: read samples first.
        while self
            .samples
            .recv_with(|s| self.solver.on_sample(s))?
            .is_some()
        {}
        Ok(())
    }

    fn on_input(&mut self, e: &FootEstimate, now_ns: u64, out: &mut LegTargets) {
        self.solver.on_estimate(e, now_ns, out);
    }
}

/// Runs the solver service until stopped.
pub fn run<T: Transport, C: Clock>(
    t: &T,
    clock: &C,
    rig: &Rig,
    ctx: &ServiceCtx,
) -> Result<ServiceStats, ServiceError> {
    let mut solver = Solver::new(rig);
    let mut logic = WithInputs {
        solver: &mut solver,
        samples: t.side_subscriber::<SensorSample>()?,
        commands: t.side_subscriber::<AttitudeCommand>()?,
    };
    let mut st = run_stage(t, clock, ctx, Stage::Solver, &mut logic)?.into_stats(
        "msza-solver",
        ctx,
        "estimates",
    );
    let r = solver.refusals;
    st.add_counters(&[
        ("plans", solver.plans),
        ("replans", solver.replans),
        ("infeasible", solver.infeasible),
        ("refused_no_sample", r.no_sample),
        ("refused_invalid_sample", r.invalid_sample),
        ("refused_invalid_estimate", r.invalid_estimate),
        ("refused_stale", r.stale),
        ("refused_no_command", r.no_command),
    ]);
    st.arrays.insert(
        "predicted_slip_m".into(),
        solver.predicted_slip_m[..rig.legs()].to_vec(),
    );
    st.arrays.insert(
        "replan_predicted_slip_m".into(),
        solver.replan_predicted_slip_m[..rig.legs()].to_vec(),
    );
    if let Some(e) = solver.last_error {
        st.notes.push(format!("last planning error: {e}"));
    }
    Ok(st)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs(rig: &Rig, seq: u64) -> (SensorSample, FootEstimate) {
        let mut s = SensorSample {
            seq,
            n_legs: rig.legs() as u32,
            valid: 1,
            ..Default::default()
        };
        s.pitch_rad = rig.initial.attitude.pitch_rad;
        s.roll_rad = rig.initial.attitude.roll_rad;
        for i in 0..rig.legs() {
            s.length_m[i] = rig.initial.lengths_m[i];
            s.normal_force_n[i] = 500.0;
            s.contact[i] = 1;
        }
        let mut e = FootEstimate {
            seq,
            n_legs: rig.legs() as u32,
            valid: 1,
            non_slip_foot: 3,
            ..Default::default()
        };
        e.stamps.tick_ns = 1_000_000;
        (s, e)
    }

    #[test]
    fn refuses_bad_inputs_and_plans_on_a_command() {
        let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
        let mut solver = Solver::new(&rig);
        let mut out = LegTargets::default();
        // No command yet: hold.
        let (s, e) = inputs(&rig, 1);
        solver.on_sample(&s);
        solver.on_estimate(&e, 1_100_000, &mut out);
        assert_eq!((out.valid, solver.refusals.no_command), (0, 1));
        solver.on_command(&AttitudeCommand {
            command_id: 1,
            issued_ns: 0,
            pitch_rad: 0.0,
            roll_rad: 0.0,
        });
        // Estimate without its tick's sample.
        let (_, e2) = inputs(&rig, 2);
        solver.on_estimate(&e2, 1_100_000, &mut out);
        assert_eq!((out.valid, solver.refusals.no_sample), (0, 1));
        // Invalid sample (ingest saw a NaN).
        let (mut s3, e3) = inputs(&rig, 3);
        s3.valid = 0;
        solver.on_sample(&s3);
        solver.on_estimate(&e3, 1_100_000, &mut out);
        assert_eq!((out.valid, solver.refusals.invalid_sample), (0, 1));
        // Stale: the tick is 10 ms old when the estimate arrives.
        let (s4, e4) = inputs(&rig, 4);
        solver.on_sample(&s4);
        solver.on_estimate(&e4, 11_000_000, &mut out);
        assert_eq!((out.valid, solver.refusals.stale), (0, 1));
        // Good inputs: a plan towards level, published every tick with the same id.
        let (s5, e5) = inputs(&rig, 5);
        solver.on_sample(&s5);
        solver.on_estimate(&e5, 1_100_000, &mut out);
        assert_eq!(
            (out.valid, out.plan_id, out.non_slip_foot, solver.plans),
            (1, 1, 3, 1)
        );
        assert_eq!(out.target_pitch_rad, 0.0);
        let (s6, e6) = inputs(&rig, 6);
        solver.on_sample(&s6);
        solver.on_estimate(&e6, 1_100_000, &mut out);
        assert_eq!((out.plan_id, solver.plans), (1, 1));
        assert!(solver.predicted_slip_m[..8].iter().any(|v| *v > 0.0));
        // A new command re-plans.
        solver.on_command(&AttitudeCommand {
            command_id: 2,
            issued_ns: 0,
            pitch_rad: 0.02,
            roll_rad: 0.0,
        });
        let (s7, e7) = inputs(&rig, 7);
        solver.on_sample(&s7);
        solver.on_estimate(&e7, 1_100_000, &mut out);
        assert_eq!((out.plan_id, solver.plans), (2, 2));
    }
}
