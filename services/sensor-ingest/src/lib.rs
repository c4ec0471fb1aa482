//! Sensor ingest: the first hop after the hardware. Validates each raw frame (leg count, NaN,
//! physical ranges, the tick's order, age), converts it (contact flags, units) and filters the
//! load cells (first-order low-pass), then publishes the sensor sample. A frame whose tick
//! repeats or goes back is refused (counted as out of order), never used: it would run the
//! filter backwards in time. On a frame walker it also tracks the body's position from the
//! planted feet (leg odometry), which every stage after it places the feet with.

use minslip_gait::{Observation, Odometry, Planner};
use minslip_math::{Attitude, rotation};
use minslip_messages::MAX_LEGS;
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::sensor_sample::{SensorSample, reject};
use minslip_messages::seq::{SeqClass, SeqTracker};
use minslip_node::counters::Counted;
use minslip_node::{Detail, ServiceCtx, ServiceResult, StageCounts, StageLogic, run_stage};
use minslip_rig::Rig;
use minslip_transport::{Clock, Transport};
use nalgebra::Vector3;

/// Old ticks in a row after which ingest follows the peer's new count (a restarted actuator
/// side that numbers from scratch): the refused frames are counted, the loop goes on.
pub const RESYNC_AFTER: u32 = 50;

minslip_node::counters! {
    /// Sensor ingest's counters: the ingest logic's own, as its heartbeats and statistics carry
    /// them.
    pub struct IngestCounters {
        /// Frames received.
        frames,
        /// Samples delayed by an injected fault.
        delayed_by_fault,
        /// Frames lost in transport (sequence gaps).
        lost_samples,
        /// Frames refused: NaN or infinite values.
        rejected_not_finite,
        /// Frames refused: out of physical range.
        rejected_out_of_range,
        /// Frames refused: older than the age limit.
        rejected_too_old,
        /// Frames refused: wrong leg count.
        rejected_leg_count,
        /// Frames refused: a tick already seen (duplicate) or older than the last (reordered).
        rejected_out_of_order,
        /// Forward jumps of the tick larger than any plausible gap (a restarted actuator side).
        tick_jumps,
    }
}

impl IngestCounters {
    /// Counts one frame refused for the [`reject`] flags in `why` (each flag its counter).
    pub fn count_reject(&mut self, why: u32) {
        let counters = [
            (reject::NOT_FINITE, &mut self.rejected_not_finite),
            (reject::OUT_OF_RANGE, &mut self.rejected_out_of_range),
            (reject::TOO_OLD, &mut self.rejected_too_old),
            (reject::LEG_COUNT, &mut self.rejected_leg_count),
            (reject::OUT_OF_ORDER, &mut self.rejected_out_of_order),
        ];
        for (flag, n) in counters {
            *n += u64::from(why & flag != 0);
        }
    }
}

/// The ingest logic, without transport.
#[derive(Debug, Clone)]
pub struct Ingest {
    n: usize,
    l_lo: [f64; MAX_LEGS],
    l_hi: [f64; MAX_LEGS],
    force_max_n: f64,
    contact_threshold_n: f64,
    max_age_ns: u64,
    alpha: f64,
    filtered: [f64; MAX_LEGS],
    primed: bool,
    ticks: SeqTracker,
    old_in_row: u32,
    /// The frame walker's gait planner, for its geometry (the odometry's hips and drive).
    frames: Option<Planner>,
    /// The body's position estimate once the first valid frame started it.
    odometry: Option<Odometry>,
    /// The body's position at the start (the rig's), m.
    initial_m: Vector3<f64>,
    /// What it counted (the sequence tracker's figures and the stage loop's are filled in by
    /// [`Ingest::counters`]).
    counts: IngestCounters,
}

impl Ingest {
    /// Ingest for `rig`.
    pub fn new(rig: &Rig) -> Self {
        let n = rig.legs();
        let (mut l_lo, mut l_hi) = ([0.0; MAX_LEGS], [0.0; MAX_LEGS]);
        for (i, leg) in rig.walker.geometry.legs().iter().enumerate() {
            // Encoders may read a little past the stroke ends; more than 5 % is a fault.
            let margin = 0.05 * (leg.l_max_m - leg.l_min_m);
            l_lo[i] = leg.l_min_m - margin;
            l_hi[i] = leg.l_max_m + margin;
        }
        let dt = rig.deploy.control_loop.period_s();
        let tau = 1.0 / (2.0 * std::f64::consts::PI * rig.deploy.control_loop.force_filter_hz);
        Self {
            n,
            l_lo,
            l_hi,
            force_max_n: 20.0 * rig.walker.body.mass_kg * 9.81,
            contact_threshold_n: rig.walker.contact.contact_threshold_n,
            max_age_ns: (rig.deploy.control_loop.max_sample_age_us * 1e3) as u64,
            alpha: dt / (tau + dt),
            filtered: [0.0; MAX_LEGS],
            primed: false,
            ticks: SeqTracker::default(),
            old_in_row: 0,
            frames: Planner::new(rig),
            odometry: None,
            initial_m: rig.walker.initial.body_position_m,
            counts: IngestCounters::default(),
        }
    }

    /// Frames lost before the ones received (sequence gaps, each at most
    /// [`minslip_messages::seq::MAX_GAP`]).
    pub fn lost(&self) -> u64 {
        self.ticks.counts.lost
    }

    /// The counters so far, with the stage loop's `counts` (for the heartbeat and the
    /// statistics).
    pub fn counters(&self, counts: &StageCounts) -> IngestCounters {
        IngestCounters {
            delayed_by_fault: counts.delayed,
            lost_samples: self.lost(),
            tick_jumps: self.ticks.counts.jumps,
            ..self.counts
        }
    }

    /// Validates and converts `f`, received at `now_ns`, into `out`.
    pub fn on_frame(&mut self, f: &RawFrame, now_ns: u64, out: &mut SensorSample) {
        self.counts.frames += 1;
        let mut why = 0;
        let mut lost = 0;
        let restarted = f.env.flags & minslip_messages::envelope_flags::RESTARTED != 0;
        match self.ticks.observe(f.env.seq) {
            // The actuator side restarted: the ticks before its first frame never existed.
            SeqClass::Gap(_) if restarted => {}
            SeqClass::Gap(n) => {
                lost = n;
                why |= reject::SEQUENCE_GAP;
            }
            SeqClass::Duplicate | SeqClass::Reordered => {
                why |= reject::OUT_OF_ORDER;
                self.old_in_row += 1;
                // A peer that keeps sending older ticks restarted its count: follow it.
                if self.old_in_row >= RESYNC_AFTER {
                    self.ticks.resync(f.env.seq);
                    self.old_in_row = 0;
                }
            }
            SeqClass::First | SeqClass::Next | SeqClass::Jump => {}
        }
        if why & reject::OUT_OF_ORDER == 0 {
            self.old_in_row = 0;
        }
        if f.n_legs as usize != self.n {
            why |= reject::LEG_COUNT;
        }
        let n = (f.n_legs as usize).min(self.n);
        let finite = f.pitch_rad.is_finite()
            && f.roll_rad.is_finite()
            && f.drive_m.is_finite()
            && f.length_m[..n]
                .iter()
                .chain(&f.normal_force_n[..n])
                .all(|v| v.is_finite());
        if !finite {
            why |= reject::NOT_FINITE;
        } else {
            let lim = 80f64.to_radians();
            let in_range = f.pitch_rad.abs() < lim
                && f.roll_rad.abs() < lim
                && (0..n).all(|i| {
                    f.length_m[i] >= self.l_lo[i]
                        && f.length_m[i] <= self.l_hi[i]
                        && f.normal_force_n[i] >= 0.0
                        && f.normal_force_n[i] <= self.force_max_n
                });
            if !in_range {
                why |= reject::OUT_OF_RANGE;
            }
        }
        if f.env.stamps.tick_ns > 0 && now_ns.saturating_sub(f.env.stamps.tick_ns) > self.max_age_ns
        {
            why |= reject::TOO_OLD;
        }
        let invalid = why & !reject::SEQUENCE_GAP;
        self.counts.count_reject(invalid);
        out.n_legs = self.n as u32;
        out.valid = u8::from(invalid == 0);
        out.reject = why;
        out.lost = lost.min(u64::from(u32::MAX)) as u32;
        out.pitch_rad = f.pitch_rad;
        out.roll_rad = f.roll_rad;
        out.length_m[..n].copy_from_slice(&f.length_m[..n]);
        if invalid == 0 {
            for i in 0..n {
                let raw = f.normal_force_n[i];
                self.filtered[i] = if self.primed {
                    self.filtered[i] + self.alpha * (raw - self.filtered[i])
                } else {
                    raw
                };
                // Contact from the switch, confirmed by the (unfiltered) load cell.
                out.contact[i] = u8::from(f.contact[i] != 0 && raw > self.contact_threshold_n);
            }
            self.primed = true;
        }
        out.normal_force_n[..n].copy_from_slice(&self.filtered[..n]);
        out.drive_m = f.drive_m;
        out.has_drive = u8::from(f.has_drive != 0);
        if invalid == 0 {
            self.odometry_update(out);
        }
        let p = self
            .odometry
            .as_ref()
            .map_or(self.initial_m, Odometry::position);
        out.body_position_m = [p.x, p.y, p.z];
        out.position_valid = 1;
    }

    /// The body's position from the planted feet of valid sample `s` (a frame walker's leg
    /// odometry, `minslip_gait::Odometry`, started from the rig's initial position at the
    /// first valid sample); a walker without frames stays where the rig puts it.
    fn odometry_update(&mut self, s: &SensorSample) {
        let Some(planner) = &self.frames else { return };
        let mut obs = Observation {
            lengths_m: [0.0; minslip_math::MAX_LEGS],
            contact: [false; minslip_math::MAX_LEGS],
            drive_m: s.drive_m,
            position_m: self.initial_m,
            rotation: rotation(Attitude {
                pitch_rad: s.pitch_rad,
                roll_rad: s.roll_rad,
            }),
        };
        obs.lengths_m[..self.n].copy_from_slice(&s.length_m[..self.n]);
        for i in 0..self.n {
            obs.contact[i] = s.contact[i] != 0;
        }
        match &mut self.odometry {
            Some(o) => {
                o.update(&obs);
            }
            None => self.odometry = Some(Odometry::new(planner, &obs, self.initial_m)),
        }
    }
}

impl StageLogic<RawFrame, SensorSample> for Ingest {
    type Counters = IngestCounters;

    fn counters(&self, counts: &StageCounts) -> IngestCounters {
        Ingest::counters(self, counts)
    }

    fn on_input(&mut self, f: &RawFrame, now_ns: u64, out: &mut SensorSample) {
        self.on_frame(f, now_ns, out);
    }
}

/// Runs the ingest service until stopped.
pub fn run<T: Transport, C: Clock>(t: &T, clock: &C, rig: &Rig, ctx: &ServiceCtx) -> ServiceResult {
    let mut ingest = Ingest::new(rig);
    let st = run_stage(t, clock, ctx, &mut ingest)?;
    let c = ingest.counters(&st.counts());
    Ok(st.into_stats(ctx, Counted::of(&c), Detail::Stage))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(rig: &Rig, seq: u64) -> RawFrame {
        let mut f = RawFrame {
            n_legs: rig.legs() as u32,
            ..Default::default()
        };
        f.env.seq = seq;
        f.env.stamps.tick_ns = 1_000_000;
        for i in 0..rig.legs() {
            f.length_m[i] = rig.walker.initial.lengths_m[i];
            f.normal_force_n[i] = 500.0;
            f.contact[i] = 1;
        }
        f
    }

    fn check(name: &str, edit: impl Fn(&mut RawFrame), now_ns: u64, valid: bool, flags: u32) {
        let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
        let mut ing = Ingest::new(&rig);
        let mut out = SensorSample::default();
        ing.on_frame(&frame(&rig, 1), 1_100_000, &mut out);
        let mut f = frame(&rig, 2);
        edit(&mut f);
        ing.on_frame(&f, now_ns, &mut out);
        assert_eq!((out.valid == 1, out.reject), (valid, flags), "{name}");
    }

    #[test]
    fn frames_are_validated() {
        check("good", |_| {}, 1_200_000, true, 0);
        check(
            "nan length",
            |f| f.length_m[3] = f64::NAN,
            1_200_000,
            false,
            reject::NOT_FINITE,
        );
        check(
            "inf pitch",
            |f| f.pitch_rad = f64::INFINITY,
            1_200_000,
            false,
            reject::NOT_FINITE,
        );
        check(
            "nan drive",
            |f| f.drive_m = f64::NAN,
            1_200_000,
            false,
            reject::NOT_FINITE,
        );
        check(
            "negative force",
            |f| f.normal_force_n[0] = -5.0,
            1_200_000,
            false,
            reject::OUT_OF_RANGE,
        );
        check(
            "leg past stroke",
            |f| f.length_m[0] = 5.0,
            1_200_000,
            false,
            reject::OUT_OF_RANGE,
        );
        check(
            "roll 85 deg",
            |f| f.roll_rad = 85f64.to_radians(),
            1_200_000,
            false,
            reject::OUT_OF_RANGE,
        );
        check(
            "too old",
            |_| {},
            1_000_000 + 6_000_000,
            false,
            reject::TOO_OLD,
        );
        check(
            "gap",
            |f| f.env.seq = 5,
            1_200_000,
            true,
            reject::SEQUENCE_GAP,
        );
        check(
            "duplicate tick",
            |f| f.env.seq = 1,
            1_200_000,
            false,
            reject::OUT_OF_ORDER,
        );
        check(
            "tick back",
            |f| f.env.seq = 0,
            1_200_000,
            false,
            reject::OUT_OF_ORDER,
        );
        // A hostile tick far ahead is a jump: not billions of lost frames.
        check("tick jump", |f| f.env.seq = 1 << 63, 1_200_000, true, 0);
        check(
            "leg count",
            |f| f.n_legs = 3,
            1_200_000,
            false,
            reject::LEG_COUNT,
        );
    }

    /// The loop sees what the sensors read: the emulator's truth in a frame changes nothing
    /// ingest publishes (a NaN there included), so the loop runs the same on hardware.
    #[test]
    fn the_truth_in_a_frame_changes_nothing_downstream() {
        let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
        let run = |truth: bool| {
            let mut ing = Ingest::new(&rig);
            let mut outs = Vec::new();
            for seq in 1..=3 {
                let mut f = frame(&rig, seq);
                f.length_m[0] += 0.001 * seq as f64;
                if truth {
                    f.truth_valid = 1;
                    f.truth_body_position_m = [1.0, 2.0, f64::NAN];
                    f.truth_pitch_rad = 0.3;
                    f.truth_foot_m[0] = [5.0; 3];
                    f.truth_slip_m[1] = [0.01, 0.0, 0.0];
                    f.truth_contact[2] = 1;
                }
                let mut out = SensorSample::default();
                ing.on_frame(&f, 1_000_000 + seq * 100_000, &mut out);
                outs.push(minslip_messages::bytes_of(&out).to_vec());
            }
            outs
        };
        let (with, without) = (run(true), run(false));
        assert!(with.iter().all(|b| !b.is_empty()));
        assert_eq!(with, without);
    }

    #[test]
    fn each_reject_flag_counts_its_own_reason() {
        let mut r = IngestCounters::default();
        r.count_reject(reject::NOT_FINITE | reject::TOO_OLD);
        r.count_reject(reject::OUT_OF_ORDER | reject::TOO_OLD);
        r.count_reject(reject::LEG_COUNT | reject::OUT_OF_RANGE);
        let want = IngestCounters {
            rejected_not_finite: 1,
            rejected_out_of_range: 1,
            rejected_too_old: 2,
            rejected_leg_count: 1,
            rejected_out_of_order: 1,
            ..IngestCounters::default()
        };
        assert_eq!(r, want);
    }

    #[test]
    fn gaps_are_counted_and_forces_filtered() {
        let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
        let mut ing = Ingest::new(&rig);
        let mut out = SensorSample::default();
        ing.on_frame(&frame(&rig, 1), 1_000_000, &mut out);
        let mut f = frame(&rig, 4);
        f.normal_force_n[0] = 1500.0;
        ing.on_frame(&f, 1_000_000, &mut out);
        assert_eq!((ing.lost(), out.lost), (2, 2));
        ing.on_frame(&frame(&rig, u64::MAX - 1), 1_000_000, &mut out);
        assert_eq!(
            (ing.lost(), ing.counters(&StageCounts::default()).tick_jumps),
            (2, 1)
        );
        // First-order filter: moves part of the way from 500 N towards 1500 N.
        assert!(out.normal_force_n[0] > 500.0 && out.normal_force_n[0] < 1500.0);
        assert_eq!(out.normal_force_n[1], 500.0);
    }

    #[test]
    fn the_body_moves_with_the_drive_over_the_planted_frame() {
        // dante-walk: the drive slides the inner frame's hips along the body's +y. With only
        // the inner feet down, at unchanged lengths and attitude, the body moves against the
        // drive: feet fixed, hip = body + hip0 + drive, so the body's y falls by the drive's rise.
        let rig = Rig::load(std::path::Path::new("dante-walk")).unwrap_or_else(|e| panic!("{e}"));
        let frames = rig
            .walker
            .frames
            .clone()
            .unwrap_or_else(|| panic!("no frames"));
        let mut ing = Ingest::new(&rig);
        let mut out = SensorSample::default();
        let b0 = rig.walker.initial.body_position_m;
        let mut f = frame(&rig, 1);
        f.has_drive = 1;
        ing.on_frame(&f, 1_100_000, &mut out);
        assert_eq!(out.position_valid, 1);
        assert_eq!(out.body_position_m, [b0.x, b0.y, b0.z]);
        for i in 0..rig.legs() {
            f.contact[i] = u8::from(frames.moves_with_drive(i));
        }
        for k in 1..=250u64 {
            f.env.seq = 1 + k;
            f.env.stamps.tick_ns = 1_000_000 * (1 + k);
            f.drive_m = -0.001 * k as f64;
            ing.on_frame(&f, f.env.stamps.tick_ns + 100_000, &mut out);
            assert_eq!(out.valid, 1, "tick {k}: {:#x}", out.reject);
        }
        assert_eq!((out.drive_m, out.has_drive), (-0.25, 1));
        let p = out.body_position_m;
        assert!((p[1] - (b0.y + 0.25)).abs() < 1e-9, "{p:?}");
        assert!(
            (p[0] - b0.x).abs() < 1e-9 && (p[2] - b0.z).abs() < 1e-9,
            "{p:?}"
        );
        // A walker without frames stays where its rig puts it.
        let dante = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
        let mut ing = Ingest::new(&dante);
        ing.on_frame(&frame(&dante, 1), 1_100_000, &mut out);
        let b = dante.walker.initial.body_position_m;
        assert_eq!(
            (out.position_valid, out.body_position_m),
            (1, [b.x, b.y, b.z])
        );
    }
}
