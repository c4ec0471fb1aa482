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
use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::leg_targets::LegTargets;
use minslip_messages::sensor_sample::SensorSample;
use minslip_rig::Rig;
use minslip_transport::convert::stance;
use minslip_transport::service::{
    HEARTBEAT_NS, Heartbeat, Injector, ServiceCtx, ServiceError, ServiceStats, WAIT, new_histogram,
};
use minslip_transport::{Clock, Publish, Subscribe, Transport};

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
    /// Predicted slip per foot, summed over the plans executed, m.
    pub predicted_slip_m: [f64; MAX_LEGS],
}

/// Sensor samples kept by tick, so an estimate finds its own tick's sample even when the
/// solver falls behind by a few ticks.
pub const RECENT: usize = 16;

/// Most re-plans for one command.
pub const MAX_REPLANS: u32 = 5;

impl Solver {
    /// A solver for `rig`.
    pub fn new(rig: &Rig) -> Self {
        Self {
            rig: rig.clone(),
            period_s: 1.0 / rig.control_loop.rate_hz,
            settle_ticks: (0.2 * rig.control_loop.rate_hz).ceil() as u64,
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
        }
    }

    /// Takes the latest attitude command.
    pub fn on_command(&mut self, c: &AttitudeCommand) {
        self.command = *c;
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
        for i in 0..st.n {
            self.predicted_slip_m[i] += plan.predicted_slip_m[i];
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

    fn refuse(&mut self, e: &FootEstimate, now_ns: u64) -> bool {
        self.sample = self.recent[(e.seq % RECENT as u64) as usize];
        let r = &mut self.refusals;
        if self.sample.seq != e.seq || self.sample.n_legs == 0 {
            r.no_sample += 1;
        } else if self.sample.valid == 0 {
            r.invalid_sample += 1;
        } else if e.valid == 0 {
            r.invalid_estimate += 1;
        } else if e.stamps.tick_ns > 0 && now_ns.saturating_sub(e.stamps.tick_ns) > self.max_age_ns
        {
            r.stale += 1;
        } else if self.command.command_id == 0 {
            r.no_command += 1;
        } else {
            return false;
        }
        true
    }

    /// Handles the foot estimate of one tick; fills the leg targets to publish.
    pub fn on_estimate(&mut self, e: &FootEstimate, now_ns: u64, out: &mut LegTargets) {
        out.seq = e.seq;
        out.stamps = e.stamps;
        out.stamps.solver_recv_ns = now_ns;
        out.n_legs = self.rig.legs() as u32;
        out.valid = 0;
        if self.refuse(e, now_ns) {
            return;
        }
        let cmd = self.command.command_id;
        let result = match self.active {
            _ if cmd == self.failed_command => Ok(()),
            Some(a) if a.command_id != cmd => self.start_command(e),
            None => self.start_command(e),
            Some(a) if e.seq >= a.done_seq => {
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

/// Runs the solver service until stopped.
pub fn run<T: Transport, C: Clock>(
    t: &T,
    clock: &C,
    rig: &Rig,
    ctx: &ServiceCtx,
) -> Result<ServiceStats, ServiceError> {
    let mut samples = t.side_subscriber::<SensorSample>()?;
    let mut estimates = t.subscriber::<FootEstimate>()?;
    let mut commands = t.side_subscriber::<AttitudeCommand>()?;
    let mut publ = t.publisher::<LegTargets>()?;
    let mut hb = Heartbeat::new(t, ctx.index)?;
    let mut faults = Injector::new(
        t.side_subscriber::<minslip_messages::fault::Fault>()?,
        ctx.index,
    )?;
    let mut solver = Solver::new(rig);
    let mut busy = new_histogram()?;
    hb.ready(clock)?;
    let mut next_beat = clock.now_ns() + HEARTBEAT_NS;
    let mut out = LegTargets::default();
    let (mut processed, mut last_seq) = (0u64, 0u64);
    while !ctx.stopping() {
        estimates.wait(WAIT)?;
        let _ = faults.poll()?;
        while commands.recv_with(|c| solver.on_command(c))?.is_some() {}
        loop {
            // The sample of a tick is published before its estimate: read samples first.
            while samples.recv_with(|s| solver.on_sample(s))?.is_some() {}
            if estimates
                .recv_with(|e| solver.on_estimate(e, clock.now_ns(), &mut out))?
                .is_none()
            {
                break;
            }
            faults.before_publish();
            publ.publish_with(|l| {
                *l = out;
                l.stamps.solver_pub_ns = clock.now_ns();
            })?;
            let _ = busy.record(
                clock
                    .now_ns()
                    .saturating_sub(out.stamps.solver_recv_ns)
                    .max(1),
            );
            processed += 1;
            last_seq = out.seq;
        }
        let now = clock.now_ns();
        if now >= next_beat {
            hb.beat(
                clock,
                minslip_messages::status::state::RUNNING,
                processed,
                last_seq,
            )?;
            next_beat = now + HEARTBEAT_NS;
        }
    }
    let mut st = ServiceStats {
        service: "msza-solver".into(),
        pid: std::process::id(),
        placement: ctx.placement.clone(),
        ..Default::default()
    };
    st.counters.insert("estimates".into(), processed);
    st.counters.insert("plans".into(), solver.plans);
    st.counters.insert("replans".into(), solver.replans);
    st.counters.insert("infeasible".into(), solver.infeasible);
    st.counters
        .insert("refused_no_sample".into(), solver.refusals.no_sample);
    st.counters.insert(
        "refused_invalid_sample".into(),
        solver.refusals.invalid_sample,
    );
    st.counters.insert(
        "refused_invalid_estimate".into(),
        solver.refusals.invalid_estimate,
    );
    st.counters
        .insert("refused_stale".into(), solver.refusals.stale);
    st.counters
        .insert("refused_no_command".into(), solver.refusals.no_command);
    st.arrays.insert(
        "predicted_slip_m".into(),
        solver.predicted_slip_m[..rig.legs()].to_vec(),
    );
    if let Some(e) = solver.last_error {
        st.notes.push(format!("last planning error: {e}"));
    }
    st.counters
        .insert("delayed_by_fault".into(), faults.delayed);
    st.add_histogram("busy", &busy);
    Ok(st)
}
