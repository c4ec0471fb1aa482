//! Foot estimator: from each valid sensor sample, the terrain slope at every foot and the
//! foot presumed not to slip (report section 4.1.1, the rig's strategy), published with the
//! stance they were computed from: the one input the solver plans with.

use minslip_math::nonslip::Choice;
use minslip_math::plan::non_slip_foot;
use minslip_math::slopes::{FootSlope, SlopeContext, SlopeOrigin, foot_slopes};
use minslip_math::{Attitude, MAX_LEGS, SolverConfig};
use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::foot_estimate::{FootEstimate, origin};
use minslip_messages::sensor_sample::SensorSample;
use minslip_node::convert::stance;
use minslip_node::stats::EstimatorCounters;
use minslip_node::{Detail, ServiceCtx, ServiceResult, StageLogic, run_stage};
use minslip_rig::Rig;
use minslip_transport::{Clock, Subscribe, Transport, TransportError};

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

/// The message code of a slope origin.
pub fn origin_code(o: SlopeOrigin) -> u8 {
    match o {
        SlopeOrigin::FootPositions => origin::FOOT_POSITIONS,
        SlopeOrigin::FootLine => origin::FOOT_LINE,
        SlopeOrigin::TerrainMap => origin::TERRAIN_MAP,
        SlopeOrigin::LeastSquares => origin::LEAST_SQUARES,
        SlopeOrigin::Level => origin::LEVEL,
    }
}

impl Estimator {
    /// An estimator for `rig`.
    pub fn new(rig: &Rig) -> Self {
        Self {
            rig: rig.clone(),
            cfg: rig.walker.solver.config,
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
            terrain: Some(&self.rig.walker.terrain),
            body_position_m: self.rig.walker.initial.body_position_m,
            degenerate_tol_m: self.cfg.degenerate_tol_m,
        }
    }

    /// Estimates for sample `s` into `out` (its envelope is the runtime's). Allocation-free.
    pub fn on_sample(&mut self, s: &SensorSample, out: &mut FootEstimate) {
        out.n_legs = s.n_legs;
        out.sample_valid = s.valid;
        out.command_id = self.command_id;
        let n = (s.n_legs as usize).min(minslip_messages::MAX_LEGS);
        out.length_m[..n].copy_from_slice(&s.length_m[..n]);
        out.normal_force_n[..n].copy_from_slice(&s.normal_force_n[..n]);
        out.contact[..n].copy_from_slice(&s.contact[..n]);
        out.pitch_rad = s.pitch_rad;
        out.roll_rad = s.roll_rad;
        if s.valid == 0 || s.n_legs as usize != self.rig.legs() {
            self.failures += 1;
            return;
        }
        let st = stance(s);
        let Ok(choice): Result<Choice, _> = non_slip_foot(
            &self.rig.walker.geometry,
            &st,
            self.target,
            &self.cfg,
            &self.ctx(),
            None,
        ) else {
            self.failures += 1;
            return;
        };
        let mut slopes = self.slopes;
        foot_slopes(
            &self.rig.walker.geometry,
            &st,
            choice.foot,
            &self.ctx(),
            &mut slopes,
        );
        self.slopes = slopes;
        for i in 0..st.n {
            out.pitch_slope_rad[i] = self.slopes[i].pitch.angle();
            out.roll_slope_rad[i] = self.slopes[i].roll.angle();
            out.pitch_slope_origin[i] = origin_code(self.slopes[i].pitch_origin);
            out.roll_slope_origin[i] = origin_code(self.slopes[i].roll_origin);
        }
        out.non_slip_foot = choice.foot as u32;
        out.fallback = u8::from(choice.fallback);
        out.valid = 1;
    }
}

impl StageLogic<SensorSample, FootEstimate> for Estimator {
    fn on_input(&mut self, s: &SensorSample, _now_ns: u64, out: &mut FootEstimate) {
        self.on_sample(s, out);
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

    fn on_input(&mut self, s: &SensorSample, _now_ns: u64, out: &mut FootEstimate) {
        self.est.on_sample(s, out);
    }
}

/// Runs the estimator service until stopped.
pub fn run<T: Transport, C: Clock>(t: &T, clock: &C, rig: &Rig, ctx: &ServiceCtx) -> ServiceResult {
    let mut est = Estimator::new(rig);
    let mut logic = WithCommands {
        est: &mut est,
        commands: t.side_subscriber::<AttitudeCommand>()?,
    };
    let st = run_stage(t, clock, ctx, &mut logic)?;
    let c = EstimatorCounters {
        samples: st.processed,
        delayed_by_fault: st.delayed,
        estimate_failures: est.failures,
    };
    Ok(st.into_stats(ctx, Detail::Estimator(c)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn estimates_from_a_sample() {
        let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
        let mut est = Estimator::new(&rig);
        let mut s = SensorSample {
            n_legs: 8,
            valid: 1,
            ..Default::default()
        };
        s.pitch_rad = rig.walker.initial.attitude.pitch_rad;
        s.roll_rad = rig.walker.initial.attitude.roll_rad;
        for i in 0..8 {
            s.length_m[i] = rig.walker.initial.lengths_m[i];
            s.contact[i] = 1;
            s.normal_force_n[i] = 400.0 + i as f64;
        }
        let mut out = FootEstimate::default();
        est.on_sample(&s, &mut out);
        assert_eq!((out.valid, out.sample_valid), (1, 1));
        assert!(out.non_slip_foot < 8);
        assert!(
            out.pitch_slope_rad[..8]
                .iter()
                .all(|v| v.is_finite() && v.abs() < 1.0)
        );
        // The stance travels with the estimate; the default rig's slopes are foot-line.
        assert_eq!(out.length_m[..8], s.length_m[..8]);
        assert_eq!(out.pitch_rad, s.pitch_rad);
        assert!(
            out.pitch_slope_origin[..8]
                .iter()
                .chain(&out.roll_slope_origin[..8])
                .all(|o| *o != 0),
            "{:?} {:?}",
            out.pitch_slope_origin,
            out.roll_slope_origin
        );
        s.valid = 0;
        let mut out = FootEstimate::default();
        est.on_sample(&s, &mut out);
        assert_eq!((out.valid, out.sample_valid, est.failures), (0, 0, 1));
    }
}
