//! Trajectory: turns the maneuver in force (leg targets) into this tick's actuator setpoints,
//! all legs synchronized (report end of section 4.4.2): a new plan starts from the last
//! setpoints sent, so the commanded motion never jumps. Invalid targets give "hold" setpoints.
//! A walking frame walker's step phases (`LegTargets::walk`: lift, slide, lower, altitude,
//! or stopped) are already this tick's lengths, moved at the legs' speed by the gait planner:
//! they pass on as they are, and the next leveling starts from them. The frame drive's
//! setpoint and the walk's phase and step always pass on.

use minslip_math::{LegBuf, MAX_LEGS, Profile, Trajectory};
use minslip_messages::leg_targets::{LegTargets, walk};
use minslip_messages::setpoints::Setpoints;
use minslip_node::counters::Counted;
use minslip_node::{Detail, ServiceCtx, ServiceResult, StageCounts, StageLogic, run_stage};
use minslip_rig::Rig;
use minslip_transport::{Clock, Transport};

minslip_node::counters! {
    /// The trajectory's counters: the generator's own, as its heartbeats and statistics carry
    /// them.
    pub struct TrajectoryCounters {
        /// Leg targets received.
        targets,
        /// Samples delayed by an injected fault.
        delayed_by_fault,
        /// Plans started.
        trajectories,
        /// Ticks answered with hold.
        holds,
        /// Trajectories that could not be built.
        failures,
        /// Ticks of a walk's step phases passed on as they came.
        walk_ticks,
    }
}

/// The trajectory logic, without transport.
#[derive(Debug, Clone)]
pub struct Generator {
    n: usize,
    v_mps: f64,
    profile: Profile,
    period_s: f64,
    current: Option<(u64, u64, Trajectory)>,
    last: Option<LegBuf>,
    /// What it counted (the stage loop's figures filled in by [`Generator::counters`]).
    pub counts: TrajectoryCounters,
}

impl Generator {
    /// A generator for `rig`.
    pub fn new(rig: &Rig) -> Self {
        Self {
            n: rig.legs(),
            v_mps: rig.walker.actuators.v_sync_mps(),
            profile: rig.walker.actuators.profile(),
            period_s: rig.deploy.control_loop.period_s(),
            current: None,
            last: None,
            counts: TrajectoryCounters::default(),
        }
    }

    /// Setpoints answering the leg targets of one tick (their envelope is the runtime's).
    pub fn on_targets(&mut self, t: &LegTargets, out: &mut Setpoints) {
        out.n_legs = self.n as u32;
        out.valid = 0;
        out.walk = t.walk;
        out.step = t.step;
        out.has_drive = t.has_drive;
        out.drive_m = t.drive_m;
        if t.valid != 0 && t.n_legs as usize == self.n && passes_on(t.walk) {
            // The gait planner's lengths for this tick.
            let mut sp = [0.0; MAX_LEGS];
            sp[..self.n].copy_from_slice(&t.target_m[..self.n]);
            out.length_m[..self.n].copy_from_slice(&sp[..self.n]);
            out.valid = 1;
            self.current = None;
            self.last = Some(sp);
            self.counts.walk_ticks += 1;
            return;
        }
        if t.valid == 0 || t.plan_id == 0 || t.n_legs as usize != self.n {
            // Hold: and resynchronize from the last setpoints when targets come back.
            self.current = None;
            self.counts.holds += 1;
            return;
        }
        if self
            .current
            .as_ref()
            .is_none_or(|(id, _, _)| *id != t.plan_id)
        {
            let mut start = [0.0; MAX_LEGS];
            let mut end = [0.0; MAX_LEGS];
            start[..self.n].copy_from_slice(&t.start_m[..self.n]);
            end[..self.n].copy_from_slice(&t.target_m[..self.n]);
            if let Some(last) = &self.last {
                start = *last;
            }
            match Trajectory::new(self.n, &start, &end, self.v_mps, self.profile) {
                Ok(tr) => {
                    self.current = Some((t.plan_id, t.env.seq, tr));
                    self.counts.trajectories += 1;
                }
                Err(_) => {
                    self.counts.failures += 1;
                    self.counts.holds += 1;
                    return;
                }
            }
        }
        let Some((_, start_seq, tr)) = &self.current else {
            return;
        };
        // These setpoints are applied at the next tick: one period after this one.
        let t_s = (t.env.seq.saturating_sub(*start_seq) + 1) as f64 * self.period_s;
        let mut sp = [0.0; MAX_LEGS];
        tr.setpoints_at(t_s, &mut sp);
        out.length_m[..self.n].copy_from_slice(&sp[..self.n]);
        out.valid = 1;
        self.last = Some(sp);
    }
}

/// Whether leg targets in walk phase `w` are this tick's lengths (the gait planner's step
/// phases, or a stopped walk's hold).
fn passes_on(w: u8) -> bool {
    matches!(
        w,
        walk::LIFT | walk::SLIDE | walk::LOWER | walk::ALTITUDE | walk::STOPPED
    )
}

impl Generator {
    /// The counters so far, with the stage loop's `counts`.
    pub fn counters(&self, counts: &StageCounts) -> TrajectoryCounters {
        TrajectoryCounters {
            targets: counts.processed,
            delayed_by_fault: counts.delayed,
            ..self.counts
        }
    }
}

impl StageLogic<LegTargets, Setpoints> for Generator {
    type Counters = TrajectoryCounters;

    fn counters(&self, counts: &StageCounts) -> TrajectoryCounters {
        Generator::counters(self, counts)
    }

    fn on_input(&mut self, t: &LegTargets, _now_ns: u64, out: &mut Setpoints) {
        self.on_targets(t, out);
    }
}

/// Runs the trajectory service until stopped.
pub fn run<T: Transport, C: Clock>(t: &T, clock: &C, rig: &Rig, ctx: &ServiceCtx) -> ServiceResult {
    let mut generator = Generator::new(rig);
    let st = run_stage(t, clock, ctx, &mut generator)?;
    let c = generator.counters(&st.counts());
    Ok(st.into_stats(ctx, Counted::of(&c), Detail::Stage))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synchronized_setpoints_and_holds() {
        let rig = Rig::embedded("planar2").unwrap_or_else(|e| panic!("{e}"));
        let mut g = Generator::new(&rig);
        let mut t = LegTargets {
            n_legs: 2,
            valid: 1,
            plan_id: 1,
            ..Default::default()
        };
        t.start_m[..2].copy_from_slice(&[0.5, 0.5]);
        t.target_m[..2].copy_from_slice(&[0.45, 0.6]);
        t.env.seq = 10;
        let mut out = Setpoints::default();
        g.on_targets(&t, &mut out);
        // First setpoint: one tick at 0.05 m/s along the largest change (0.1 m on leg 1).
        assert_eq!(out.valid, 1);
        assert!((out.length_m[1] - (0.5 + 0.05e-3)).abs() < 1e-12);
        assert!((out.length_m[0] - (0.5 - 0.025e-3)).abs() < 1e-12);
        t.env.seq = 10 + 5000;
        g.on_targets(&t, &mut out);
        assert_eq!(&out.length_m[..2], &[0.45, 0.6]);
        t.valid = 0;
        g.on_targets(&t, &mut out);
        assert_eq!((out.valid, g.counts.holds), (0, 1));
    }

    #[test]
    fn step_phases_pass_on_and_the_leveling_after_starts_from_them() {
        let rig = Rig::embedded("planar2").unwrap_or_else(|e| panic!("{e}"));
        let mut g = Generator::new(&rig);
        let mut out = Setpoints::default();
        // A lift tick: its lengths and drive setpoint go out as they came.
        let mut t = LegTargets {
            n_legs: 2,
            valid: 1,
            walk: walk::LIFT,
            step: 3,
            has_drive: 1,
            drive_m: 0.125,
            ..Default::default()
        };
        t.target_m[..2].copy_from_slice(&[0.48, 0.5]);
        g.on_targets(&t, &mut out);
        assert_eq!(out.valid, 1);
        assert_eq!(&out.length_m[..2], &[0.48, 0.5]);
        assert_eq!(
            (out.walk, out.step, out.has_drive, out.drive_m),
            (walk::LIFT, 3, 1, 0.125)
        );
        assert_eq!(g.counts.walk_ticks, 1);
        // Then the leveling: a plan from 0.48 to 0.47 on leg 0 starts at the lift's lengths
        // (the setpoints never jump), one tick at the legs' speed.
        let mut lv = LegTargets {
            n_legs: 2,
            valid: 1,
            plan_id: 7,
            walk: walk::LEVEL,
            step: 3,
            has_drive: 1,
            drive_m: 0.125,
            ..Default::default()
        };
        lv.start_m[..2].copy_from_slice(&[0.48, 0.5]);
        lv.target_m[..2].copy_from_slice(&[0.47, 0.5]);
        lv.env.seq = 100;
        g.on_targets(&lv, &mut out);
        assert_eq!((out.valid, out.walk, out.drive_m), (1, walk::LEVEL, 0.125));
        assert!(
            (out.length_m[0] - (0.48 - 0.05e-3)).abs() < 1e-12,
            "{}",
            out.length_m[0]
        );
        assert_eq!(out.length_m[1], 0.5);
        assert_eq!(g.counts.walk_ticks, 1);
        // A leveling phase is not passed on: it needs a plan.
        assert!(!passes_on(walk::LEVEL) && !passes_on(walk::DONE) && !passes_on(walk::NONE));
        assert!(passes_on(walk::STOPPED));
    }
}
