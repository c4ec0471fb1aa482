//! Foot estimator: from each valid sensor sample, the terrain slope at every foot and the
//! foot presumed not to slip (report section 4.1.1, the rig's strategy), published with the
//! stance they were computed from: the one input the solver plans with.
//!
//! With the terrain mapper, the estimator fits a plane to the newest live map around each
//! foot ([`minslip_math::elevation`]) and publishes those slopes beside its own; with
//! `solver.slopes = "terrain-map"` the plan uses them. The map is a side input, held in place
//! in shared memory and never waited for. A map older than `mapper.max_age_ms`, a foot
//! outside it or too few known cells give no plane: that foot falls back to `foot-line`
//! (Eq 9 / Eq 31 along the line between the feet), counted by reason and said in the
//! estimate.

use minslip_math::elevation::{FitError, GridView, PlaneFit};
use minslip_math::nonslip::Choice;
use minslip_math::plan::{Problem, non_slip_foot};
use minslip_math::slopes::{Dir, FootSlope, SlopeContext, SlopeOrigin, SlopeSource, ground_feet};
use minslip_math::{Attitude, Geometry, MAX_LEGS, SolverConfig};
use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::foot_estimate::{FootEstimate, map_fallback, origin};
use minslip_messages::sensor_sample::SensorSample;
use minslip_messages::terrain_map::TerrainMap;
use minslip_node::command::Offer;
use minslip_node::convert::stance;
use minslip_node::counters::Counted;
use minslip_node::stats::{EstimatorStats, Hist, new_histogram};
use minslip_node::{Detail, ServiceCtx, ServiceResult, StageCounts, StageLogic, run_stage};
use minslip_rig::Rig;
use minslip_transport::{Clock, Subscribe, Transport, TransportError};
use nalgebra::Vector3;

minslip_node::counters! {
    /// The foot estimator's counters: its logic's own, as its heartbeats and statistics carry
    /// them.
    pub struct EstimatorCounters {
        /// Samples received.
        samples,
        /// Samples delayed by an injected fault.
        delayed_by_fault,
        /// Estimates that failed (no contact, bad sample).
        estimate_failures,
        /// Terrain maps taken (the newest, when one came).
        maps_received,
        /// Foot planes fitted from the live map (used with `solver.slopes = "terrain-map"`).
        map_slopes,
        /// Feet the map gave no plane for (with `terrain-map`: fell back to `foot-line`): no map
        /// yet.
        map_fallback_no_map,
        /// ... the map was older than `mapper.max_age_ms`.
        map_fallback_stale,
        /// ... the foot lay outside the map.
        map_fallback_outside,
        /// ... too few known cells around the foot.
        map_fallback_too_few_cells,
        /// Commands refused: dated more than 50 ms after the estimator's clock.
        future_commands,
    }
}

impl EstimatorCounters {
    /// The counter of map fall-back `code` (`foot_estimate::map_fallback`; `NONE`: the planes
    /// fitted, `map_slopes`).
    pub fn map_count_mut(&mut self, code: u8) -> &mut u64 {
        use minslip_messages::foot_estimate::map_fallback as f;
        match code {
            f::NONE => &mut self.map_slopes,
            f::NO_MAP => &mut self.map_fallback_no_map,
            f::STALE => &mut self.map_fallback_stale,
            f::OUTSIDE => &mut self.map_fallback_outside,
            _ => &mut self.map_fallback_too_few_cells,
        }
    }

    /// The count of map fall-back `code`, as [`EstimatorCounters::map_count_mut`].
    pub fn map_count(&self, code: u8) -> u64 {
        let mut c = *self;
        *c.map_count_mut(code)
    }
}

/// The estimator logic, without transport.
#[derive(Debug, Clone)]
pub struct Estimator {
    rig: Rig,
    /// The rig's geometry with the hips where the sample's drive puts them (a frame walker's).
    geometry: Geometry,
    /// The body's position of the sample being handled (its odometry), m.
    body_m: Vector3<f64>,
    cfg: SolverConfig,
    /// The command in force (its target is the tilt axis' end).
    command: AttitudeCommand,
    slopes: [FootSlope; MAX_LEGS],
    /// Whether it fits the live map (the mapper is on).
    reads_map: bool,
    /// Whether the plan takes its slopes from those fits (`terrain-map` with the mapper on).
    live_map: bool,
    max_age_ticks: u64,
    /// What it counted: failed estimates (no contact, bad sample) and the map's figures; the
    /// runtime adds the samples it handled.
    pub counters: EstimatorCounters,
    /// Per foot, the last fit and what it was of. A fit
    /// depends on nothing else, so it is redone only when a new map comes or the foot moves
    /// to another cell (about ten times a second, not at every tick).
    fits: [Option<CachedFit>; MAX_LEGS],
}

/// A foot's map fit and what it was of: (map publish time, the foot's cell, the fit).
type CachedFit = (u64, (usize, usize), Result<PlaneFit, FitError>);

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
    /// The counters so far, with the stage loop's `counts`.
    pub fn counters_with(&self, counts: &StageCounts) -> EstimatorCounters {
        EstimatorCounters {
            samples: counts.processed,
            delayed_by_fault: counts.delayed,
            ..self.counters
        }
    }

    /// An estimator for `rig`.
    pub fn new(rig: &Rig) -> Self {
        Self {
            rig: rig.clone(),
            geometry: rig.walker.geometry.clone(),
            body_m: rig.walker.initial.body_position_m,
            cfg: rig.walker.solver.config,
            command: AttitudeCommand::default(),
            slopes: [FootSlope::default(); MAX_LEGS],
            reads_map: rig.walker.mapper.enabled,
            live_map: rig.walker.mapper.enabled
                && rig.walker.solver.config.slope_source == SlopeSource::TerrainMap,
            max_age_ticks: rig
                .walker
                .mapper
                .max_age_ticks(rig.deploy.control_loop.rate_hz),
            counters: EstimatorCounters::default(),
            fits: [None; MAX_LEGS],
        }
    }

    /// Whether the plan takes its slopes from the live terrain map.
    pub fn uses_live_map(&self) -> bool {
        self.live_map
    }

    /// Whether it reads the live terrain map (the rig runs the mapper).
    pub fn reads_map(&self) -> bool {
        self.reads_map
    }

    /// The latest attitude command (for the tilt-axis strategy).
    pub fn set_target(&mut self, c: &AttitudeCommand) {
        self.command = *c;
    }

    /// Takes attitude command `c`, received at `now_ns`, by the rule every stage takes
    /// commands by ([`minslip_node::command::offer`]): the newest wins, one dated too far
    /// ahead of the estimator's clock is refused and counted.
    pub fn on_command(&mut self, c: &AttitudeCommand, now_ns: u64) {
        match minslip_node::command::offer(&self.command, c, now_ns) {
            Offer::Taken => self.command = *c,
            Offer::Older => {}
            Offer::Future => self.counters.future_commands += 1,
        }
    }

    fn target(&self) -> Attitude {
        Attitude {
            pitch_rad: self.command.pitch_rad,
            roll_rad: self.command.roll_rad,
        }
    }

    fn ctx(&self) -> SlopeContext<'_> {
        if self.live_map {
            // The live map stands in for the rig's terrain, which the estimator then does not
            // read: where the map cannot serve a foot, `foot-line` does.
            return SlopeContext {
                source: SlopeSource::FootLine,
                terrain: None,
                body_position_m: self.body_m,
                degenerate_tol_m: self.cfg.degenerate_tol_m,
            };
        }
        SlopeContext {
            source: self.cfg.slope_source,
            terrain: Some(&self.rig.walker.terrain),
            body_position_m: self.body_m,
            degenerate_tol_m: self.cfg.degenerate_tol_m,
        }
    }

    /// Fits `map` around each of the `n` feet (ground frame) into `out` (or says why not); in live-map mode the fits
    /// replace the slopes, the others keep the `foot-line` slope. Allocation-free.
    fn slopes_from_map(
        &mut self,
        feet: &[Vector3<f64>; MAX_LEGS],
        n: usize,
        seq: u64,
        map: Option<&TerrainMap>,
        out: &mut FootEstimate,
    ) {
        let (all, grid) = match map {
            None => (map_fallback::NO_MAP, None),
            Some(map) => {
                out.map_published_ns = map.published_ns;
                out.map_age_ticks = seq.saturating_sub(map.seq);
                let cells = map.cells();
                let grid = GridView {
                    nx: (map.nx as usize).min(minslip_messages::terrain_map::MAX_SIDE),
                    ny: (map.ny as usize).min(minslip_messages::terrain_map::MAX_SIDE),
                    cell_m: map.cell_m,
                    origin_x_m: map.origin_x_m,
                    origin_y_m: map.origin_y_m,
                    height_m: &map.height_m[..cells],
                };
                if out.map_age_ticks > self.max_age_ticks {
                    (map_fallback::STALE, None)
                } else {
                    (map_fallback::NONE, Some(grid))
                }
            }
        };
        for i in 0..n {
            let reason = match grid {
                None => all,
                Some(g) => match self.fit(i, &g, out.map_published_ns, feet[i]) {
                    Ok(f) => {
                        // theta_F rises along +y; gamma_F = atan(-dz/dx) (Eq 31's sign).
                        let fit = FootSlope {
                            pitch: Dir::from_tan(f.dz_dy),
                            roll: Dir::from_tan(-f.dz_dx),
                            pitch_origin: SlopeOrigin::TerrainMap,
                            roll_origin: SlopeOrigin::TerrainMap,
                        };
                        out.map_pitch_slope_rad[i] = fit.pitch.angle() as f32;
                        out.map_roll_slope_rad[i] = fit.roll.angle() as f32;
                        if self.live_map {
                            self.slopes[i] = fit;
                        }
                        out.map_cells[i] = f.cells.min(u32::from(u16::MAX)) as u16;
                        out.map_residual_m[i] = f.residual_m as f32;
                        map_fallback::NONE
                    }
                    Err(FitError::Outside) => map_fallback::OUTSIDE,
                    Err(FitError::TooFewCells { .. }) => map_fallback::TOO_FEW_CELLS,
                },
            };
            out.map_fallback[i] = reason;
            if reason != map_fallback::NONE {
                out.map_pitch_slope_rad[i] = f32::NAN;
                out.map_roll_slope_rad[i] = f32::NAN;
            }
            *self.counters.map_count_mut(reason) += 1;
        }
    }

    /// The map's plane around foot `i` at ground-frame `at`, from the cache when it holds the
    /// fit of this map and this cell.
    fn fit(
        &mut self,
        i: usize,
        g: &GridView<'_>,
        map_ns: u64,
        at: Vector3<f64>,
    ) -> Result<PlaneFit, FitError> {
        let cell = g.cell_of(at.x, at.y).ok_or(FitError::Outside)?;
        if let Some((ns, c, fit)) = self.fits[i]
            && ns == map_ns
            && c == cell
        {
            return fit;
        }
        let m = &self.rig.walker.mapper;
        let fit = g.fit_plane(at.x, at.y, m.fit_radius_m, m.min_cells);
        self.fits[i] = Some((map_ns, cell, fit));
        fit
    }

    /// Takes sample `s`'s drive and body position: the hips where the drive puts them, the
    /// body where its odometry does (the rig's initial position where it carries none);
    /// false when the drive's position is not finite.
    fn place(&mut self, s: &SensorSample) -> bool {
        self.body_m = if s.position_valid != 0 {
            s.body_position_m.into()
        } else {
            self.rig.walker.initial.body_position_m
        };
        match &self.rig.walker.frames {
            Some(f) => minslip_gait::place_hips(
                f,
                &self.rig.walker.geometry,
                s.drive_m,
                &mut self.geometry,
            )
            .is_ok(),
            None => true,
        }
    }

    /// Estimates for sample `s` into `out` (its envelope is the runtime's), with the newest
    /// terrain map when there is one. Allocation-free.
    pub fn on_sample(
        &mut self,
        s: &SensorSample,
        map: Option<&TerrainMap>,
        out: &mut FootEstimate,
    ) {
        out.n_legs = s.n_legs;
        out.sample_valid = s.valid;
        out.command_id = self.command.command_id;
        let n = (s.n_legs as usize).min(minslip_messages::MAX_LEGS);
        out.length_m[..n].copy_from_slice(&s.length_m[..n]);
        out.normal_force_n[..n].copy_from_slice(&s.normal_force_n[..n]);
        out.contact[..n].copy_from_slice(&s.contact[..n]);
        out.pitch_rad = s.pitch_rad;
        out.roll_rad = s.roll_rad;
        out.drive_m = s.drive_m;
        out.has_drive = s.has_drive;
        out.position_valid = s.position_valid;
        out.body_position_m = s.body_position_m;
        if s.valid == 0 || s.n_legs as usize != self.rig.legs() || !self.place(s) {
            self.counters.estimate_failures += 1;
            return;
        }
        let st = stance(s);
        let ctx = self.ctx();
        let problem = Problem::new(&self.geometry, &st, self.target(), &self.cfg, &ctx);
        let Ok(choice): Result<Choice, _> = non_slip_foot(&problem, None) else {
            self.counters.estimate_failures += 1;
            return;
        };
        // The feet in the ground frame, once: for the slopes and for the map's look-ups.
        let mut feet = [Vector3::zeros(); MAX_LEGS];
        ground_feet(&self.geometry, &st, &mut feet);
        self.slopes = problem.slopes_at(&feet, choice.foot);
        if self.reads_map {
            self.slopes_from_map(&feet, st.n, s.env.seq, map, out);
        }
        for i in 0..st.n {
            let (pitch, roll) = (self.slopes[i].pitch, self.slopes[i].roll);
            out.pitch_slope_rad[i] = pitch.angle();
            out.roll_slope_rad[i] = roll.angle();
            out.pitch_slope_cos_sin[i] = [pitch.cos, pitch.sin];
            out.roll_slope_cos_sin[i] = [roll.cos, roll.sin];
            out.pitch_slope_origin[i] = origin_code(self.slopes[i].pitch_origin);
            out.roll_slope_origin[i] = origin_code(self.slopes[i].roll_origin);
        }
        out.non_slip_foot = choice.foot as u32;
        out.fallback = u8::from(choice.fallback);
        out.valid = 1;
    }
}

/// The estimator with the map it saw for each input: the replay's stage logic (made for each
/// stretch of a log a streaming replay takes, around the estimator it keeps).
#[derive(Debug)]
pub struct WithMap<'a> {
    /// The estimator.
    pub est: &'a mut Estimator,
    /// The map for the next input (a replay sets it from the recorded estimate).
    pub map: Option<&'a TerrainMap>,
}

impl StageLogic<SensorSample, FootEstimate> for WithMap<'_> {
    type Counters = EstimatorCounters;

    fn counters(&self, counts: &StageCounts) -> EstimatorCounters {
        self.est.counters_with(counts)
    }

    fn on_input(&mut self, s: &SensorSample, _now_ns: u64, out: &mut FootEstimate) {
        self.est.on_sample(s, self.map, out);
    }
}

/// The live estimator with its side inputs: the attitude command (for the tilt-axis
/// strategy) and the newest terrain map, held in place.
struct Live<'a, C, S, M: Subscribe<TerrainMap>> {
    est: &'a mut Estimator,
    clock: &'a C,
    commands: S,
    maps: Option<M>,
    map: Option<M::Held>,
    period_ns: u64,
    map_hop: hdrhistogram::Histogram<u64>,
    map_age: hdrhistogram::Histogram<u64>,
}

impl<C: Clock, S: Subscribe<AttitudeCommand>, M: Subscribe<TerrainMap>>
    StageLogic<SensorSample, FootEstimate> for Live<'_, C, S, M>
{
    type Counters = EstimatorCounters;

    fn counters(&self, counts: &StageCounts) -> EstimatorCounters {
        self.est.counters_with(counts)
    }

    fn before_input(&mut self) -> Result<(), TransportError> {
        while let Some(c) = self.commands.try_recv()? {
            let now = self.clock.now_ns();
            self.est.on_command(&c, now);
        }
        if let Some(maps) = &mut self.maps
            && let Some(m) = maps.take_latest()?
        {
            let now = self.clock.now_ns();
            self.map_hop
                .saturating_record(now.saturating_sub(m.published_ns).max(1));
            self.est.counters.maps_received += 1;
            // The previous map goes back to the mapper's pool here.
            self.map = Some(m);
        }
        Ok(())
    }

    fn on_input(&mut self, s: &SensorSample, _now_ns: u64, out: &mut FootEstimate) {
        self.est.on_sample(s, self.map.as_deref(), out);
        if out.map_published_ns != 0
            && out.map_fallback[..(out.n_legs as usize).min(MAX_LEGS)].contains(&map_fallback::NONE)
        {
            self.map_age
                .saturating_record((out.map_age_ticks * self.period_ns).max(1));
        }
    }
}

/// Runs the estimator service until stopped.
pub fn run<T: Transport, C: Clock>(t: &T, clock: &C, rig: &Rig, ctx: &ServiceCtx) -> ServiceResult {
    let mut est = Estimator::new(rig);
    let live_map = est.reads_map();
    let mut logic = Live {
        est: &mut est,
        clock,
        commands: t.side_subscriber::<AttitudeCommand>()?,
        maps: if live_map {
            Some(t.side_subscriber::<TerrainMap>()?)
        } else {
            None
        },
        map: None,
        period_ns: rig.deploy.control_loop.period_ns(),
        map_hop: new_histogram()?,
        map_age: new_histogram()?,
    };
    let st = run_stage(t, clock, ctx, &mut logic)?;
    let (map_hop, map_age) = (logic.map_hop, logic.map_age);
    drop(logic.map);
    let c = est.counters_with(&st.counts());
    let e = EstimatorStats {
        map_hop: live_map.then_some(Hist(map_hop)),
        map_age: live_map.then_some(Hist(map_age)),
    };
    Ok(st.into_stats(ctx, Counted::of(&c), Detail::Estimator(Box::new(e))))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A slope origin has one name: the math's, which the wire code's table repeats for
    /// readers outside Rust; every origin has its own code.
    #[test]
    fn a_slope_origins_wire_code_names_it_as_the_math_does() {
        let mut codes: Vec<u8> = SlopeOrigin::ALL.iter().map(|&o| origin_code(o)).collect();
        for &o in SlopeOrigin::ALL {
            assert_eq!(origin::name(origin_code(o)), o.as_str());
        }
        codes.sort_unstable();
        codes.dedup();
        assert_eq!(codes.len(), SlopeOrigin::ALL.len());
        assert_eq!(origin::NAMES.len(), SlopeOrigin::ALL.len());
    }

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
        est.on_sample(&s, None, &mut out);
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
        est.on_sample(&s, None, &mut out);
        assert_eq!(
            (out.valid, out.sample_valid, est.counters.estimate_failures),
            (0, 0, 1)
        );
    }
}
