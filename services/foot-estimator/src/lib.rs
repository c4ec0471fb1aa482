//! Foot estimator: from each valid sensor sample, the terrain slope at every foot and the
//! foot presumed not to slip (report section 4.1.1, the rig's strategy), published as the
//! foot estimate the solver plans with.

use minslip_math::nonslip::Choice;
use minslip_math::plan::non_slip_foot;
use minslip_math::slopes::{FootSlope, SlopeContext, foot_slopes};
use minslip_math::{Attitude, MAX_LEGS, SolverConfig};
use minslip_messages::Stage;
use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::sensor_sample::SensorSample;
use minslip_rig::Rig;
use minslip_transport::service::{ServiceCtx, ServiceError, ServiceStats, StageLogic, run_stage};
use minslip_transport::{Clock, Subscribe, Transport, TransportError};

pub use minslip_transport::convert::stance;

/// The estimator logic, without transport.
#[derive(Debug, Clone)]
pub struct Estimator {
    rig: Rig,
    cfg: SolverConfig,
    target: Attitude,
    slopes: [FootSlope; MAX_LEGS],
    command_id: u64,
    /// Estimates that failed (no contact, bad sample), by count.
    pub failures: u64,
}

impl Estimator {
    /// An estimator for `rig`.
    pub fn new(rig: &Rig) -> Self {
        Self {
            rig: rig.clone(),
            cfg: rig.solver.config,
            target: Attitude::default(),
            slopes: [FootSlope::default(); MAX_LEGS],
            command_id: 0,
            failures: 0,
        }
    }

    /// The latest attitude command (for the tilt-axis strategy).
    pub fn set_target(&mut self, c: &AttitudeCommand) {
        self.command_id = c.command_id;
        self.target = Attitude {
            pitch_rad: c.pitch_rad,
            roll_rad: c.roll_rad,
        };
    }

    fn ctx(&self) -> SlopeContext<'_> {
        SlopeContext {
            source: self.cfg.slope_source,
            terrain: Some(&self.rig.terrain),
            body_position_m: self.rig.initial.body_position_m,
            degenerate_tol_m: self.cfg.degenerate_tol_m,
        }
    }

    /// Estimates for sample `s` into `out`. Allocation-free.
    pub fn on_sample(&mut self, s: &SensorSample, now_ns: u64, out: &mut FootEstimate) {
        out.seq = s.seq;
        out.stamps = s.stamps;
        out.stamps.estimator_recv_ns = now_ns;
        out.n_legs = s.n_legs;
        out.valid = 0;
        out.command_id = self.command_id;
        if s.valid == 0 || s.n_legs as usize != self.rig.legs() {
            self.failures += 1;
            return;
        }
        let st = stance(s);
        let choice: Choice = match non_slip_foot(
            &self.rig.geometry,
            &st,
            self.target,
            &self.cfg,
            &self.ctx(),
            None,
        ) {
            Ok(c) => c,
            Err(_) => {
                self.failures += 1;
                return;
            }
        };
        let mut slopes = self.slopes;
        foot_slopes(
            &self.rig.geometry,
            &st,
            choice.foot,
            &self.ctx(),
            &mut slopes,
        );
        self.slopes = slopes;
        for i in 0..st.n {
            out.pitch_slope_rad[i] = self.slopes[i].pitch.angle();
            out.roll_slope_rad[i] = self.slopes[i].roll.angle();
        }
        out.non_slip_foot = choice.foot as u32;
        out.fallback = u8::from(choice.fallback);
        out.valid = 1;
    }
}

/// The estimator with its side input, the attitude command (for the tilt-axis strategy).
struct WithCommands<'a, S> {
    est: &'a mut Estimator,
    commands: S,
}

impl<S: Subscribe<AttitudeCommand>> StageLogic<SensorSample, FootEstimate> for WithCommands<'_, S> {
    fn before_input(&mut self) -> Result<(), TransportError> {
        while let Some(c) = self.commands.try_recv()? {
            self.est.set_target(&c);
        }
        Ok(())
    }

    fn on_input(&mut self, s: &SensorSample, now_ns: u64, out: &mut FootEstimate) {
        self.est.on_sample(s, now_ns, out);
    }
}

/// Runs the estimator service until stopped.
pub fn run<T: Transport, C: Clock>(
    t: &T,
    clock: &C,
    rig: &Rig,
    ctx: &ServiceCtx,
) -> Result<ServiceStats, ServiceError> {
    let mut est = Estimator::new(rig);
    let mut logic = WithCommands {
        est: &mut est,
        commands: t.side_subscriber::<AttitudeCommand>()?,
    };
    let mut st = run_stage(t, clock, ctx, Stage::Estimator, &mut logic)?.into_stats(
        "foot-estimator",
        ctx,
        "samples",
    );
    st.add_counters(&[("estimate_failures", est.failures)]);
    Ok(st)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn estimates_from_a_sample() {
        let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
        let mut est = Estimator::new(&rig);
        let mut s = SensorSample {
            seq: 9,
            n_legs: 8,
            valid: 1,
            ..Default::default()
        };
        s.pitch_rad = rig.initial.attitude.pitch_rad;
        s.roll_rad = rig.initial.attitude.roll_rad;
        for i in 0..8 {
            s.length_m[i] = rig.initial.lengths_m[i];
            s.contact[i] = 1;
            s.normal_force_n[i] = 400.0 + i as f64;
        }
        let mut out = FootEstimate::default();
        est.on_sample(&s, 5, &mut out);
        assert_eq!(
            (out.valid, out.seq, out.stamps.estimator_recv_ns),
            (1, 9, 5)
        );
        assert!(out.non_slip_foot < 8);
        assert!(
            out.pitch_slope_rad[..8]
                .iter()
                .all(|v| v.is_finite() && v.abs() < 1.0)
        );
        s.valid = 0;
        est.on_sample(&s, 6, &mut out);
        assert_eq!((out.valid, est.failures), (0, 1));
    }
}
