//! The solver's unit tests: refusals, planning on a command, and when a maneuver is over.
use super::*;

/// A valid estimate of tick `seq` from the default rig's initial stance.
fn estimate(rig: &Rig, seq: u64) -> FootEstimate {
    let mut e = FootEstimate {
        n_legs: rig.legs() as u32,
        valid: 1,
        sample_valid: 1,
        non_slip_foot: 3,
        ..Default::default()
    };
    e.env.seq = seq;
    e.env.stamps.tick_ns = 1_000_000;
    e.pitch_rad = rig.walker.initial.attitude.pitch_rad;
    e.roll_rad = rig.walker.initial.attitude.roll_rad;
    for i in 0..rig.legs() {
        e.length_m[i] = rig.walker.initial.lengths_m[i];
        e.normal_force_n[i] = 500.0;
        e.contact[i] = 1;
        // Level ground, as the estimator writes it.
        e.pitch_slope_cos_sin[i] = [1.0, 0.0];
        e.roll_slope_cos_sin[i] = [1.0, 0.0];
    }
    e
}

fn command(id: u64, pitch_rad: f64) -> AttitudeCommand {
    AttitudeCommand {
        command_id: id,
        pitch_rad,
        ..Default::default()
    }
}

#[test]
fn refuses_bad_inputs_and_plans_on_a_command() {
    let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
    let mut solver = Solver::new(&rig);
    let mut out = LegTargets::default();
    // No command yet: hold.
    solver.on_estimate(&estimate(&rig, 1), 1_100_000, &mut out);
    assert_eq!((out.valid, solver.counts.refused_no_command), (0, 1));
    solver.on_command(&command(1, 0.0), 0);
    // Invalid sample (ingest saw a NaN): the estimate says so.
    let mut e3 = estimate(&rig, 3);
    (e3.sample_valid, e3.valid) = (0, 0);
    solver.on_estimate(&e3, 1_100_000, &mut out);
    assert_eq!(
        (out.valid, out.refusal, solver.counts.refused_invalid_sample),
        (0, refusal::INVALID_SAMPLE, 1)
    );
    // A valid sample the estimator could not use.
    let mut e2 = estimate(&rig, 2);
    e2.valid = 0;
    solver.on_estimate(&e2, 1_100_000, &mut out);
    assert_eq!((out.valid, solver.counts.refused_invalid_estimate), (0, 1));
    // Stale: the tick is 10 ms old when the estimate arrives.
    solver.on_estimate(&estimate(&rig, 4), 11_000_000, &mut out);
    assert_eq!((out.valid, solver.counts.refused_stale), (0, 1));
    // Good inputs: a plan towards level, published every tick with the same id.
    solver.on_estimate(&estimate(&rig, 5), 1_100_000, &mut out);
    assert_eq!(
        (
            out.valid,
            out.plan_id,
            out.non_slip_foot,
            solver.counts.plans
        ),
        (1, 1, 3, 1)
    );
    assert_eq!(out.target_pitch_rad, 0.0);
    solver.on_estimate(&estimate(&rig, 6), 1_100_000, &mut out);
    assert_eq!((out.plan_id, solver.counts.plans), (1, 1));
    assert!(solver.predicted_slip_m[..8].iter().any(|v| *v > 0.0));
    // A new command re-plans; the command in force is in the statistics.
    let mut c2 = command(2, 0.02);
    c2.source = minslip_messages::attitude_command::source::GROUND;
    solver.on_command(&c2, 0);
    solver.on_estimate(&estimate(&rig, 7), 1_100_000, &mut out);
    assert_eq!((out.plan_id, solver.counts.plans), (2, 2));
    let st = solver.stats();
    assert_eq!(
        (
            st.command.command_id,
            st.command.source,
            st.command.pitch_rad
        ),
        (2, 2, 0.02)
    );
    assert_eq!(solver.counters(&StageCounts::default()).refused_stale, 1);
}

#[test]
fn progress_is_over_when_settled_at_the_targets_or_no_longer_closing() {
    let mut p = Progress::start(10);
    // Closing in: never over, however long it takes.
    for (k, seq) in (11..400).enumerate() {
        p.observe(seq, 0.5 - k as f64 * 0.0012);
        assert!(!p.over(seq, 200, 1000), "over while closing at {seq}");
    }
    // Arrived at 400: over once 200 ticks have passed with every leg there.
    p.observe(400, 0.0005);
    assert!(!p.over(599, 200, 1000));
    p.observe(599, 0.0004);
    assert!(p.over(600, 200, 1000));
    // Leaving the target resets the settle time.
    p.observe(601, 0.01);
    assert!(!p.over(700, 200, 1000));
    // A stalled leg: no closer by a millimetre for 1000 ticks ends the maneuver.
    let mut s = Progress::start(0);
    s.observe(1, 0.2);
    for seq in 2..1001 {
        s.observe(seq, 0.1995);
        assert!(!s.over(seq, 200, 1000));
    }
    assert!(s.over(1001, 200, 1000));
}

#[test]
fn a_maneuver_ends_when_the_measured_legs_arrive_not_on_a_modelled_clock() {
    let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
    let mut solver = Solver::new(&rig);
    let mut out = LegTargets::default();
    solver.on_command(&command(1, 0.0), 0);
    solver.on_estimate(&estimate(&rig, 1), 1_100_000, &mut out);
    assert_eq!((out.valid, solver.counts.plans), (1, 1));
    let target = out.target_m;
    // The legs do not move (the trajectory holds, say): the maneuver is not over at
    // any modelled duration, only when they have closed in no further for the give-up time.
    let give_up = solver.give_up_ticks;
    for seq in 2..=give_up {
        solver.on_estimate(&estimate(&rig, seq), 1_100_000, &mut out);
        assert!(
            !solver.settled,
            "settled at {seq} with the legs where they started"
        );
    }
    // Then the legs arrive, the body at the commanded attitude: settled after the
    // settle time, with no re-plan.
    let mut at = estimate(&rig, 0);
    at.length_m = target;
    at.pitch_rad = 0.0;
    at.roll_rad = 0.0;
    let first = give_up + 1;
    let settle = solver.settle_ticks;
    for seq in first..first + settle {
        at.env.seq = seq;
        solver.on_estimate(&at, 1_100_000, &mut out);
    }
    at.env.seq = first + settle;
    solver.on_estimate(&at, 1_100_000, &mut out);
    assert!(solver.settled);
    assert_eq!((solver.counts.plans, solver.counts.replans), (1, 0));
}

/// A walk's step is checked on the live map where the rig runs the mapper: the map the
/// estimate names, placed by its scan's body position; another map, or none, leaves the rig's
/// terrain to answer.
#[test]
fn a_walks_steps_are_checked_on_the_map_the_estimate_names() {
    let mut rig = Rig::load(std::path::Path::new("dante-walk")).unwrap_or_else(|e| panic!("{e}"));
    rig.walker.mapper.enabled = true;
    let body = rig.walker.initial.body_position_m;
    let mut e = estimate(&rig, 10);
    e.has_drive = 1;
    e.position_valid = 1;
    e.body_position_m = body.into();
    e.map_published_ns = 77;
    let feet: Vec<(f64, f64)> = (0..rig.legs())
        .map(|i| {
            let l = &rig.walker.geometry.legs()[i];
            (body.x + l.x_m, body.y + l.y_m)
        })
        .collect();
    // A map of the rig's own terrain, and one with a 1.5 m wall everywhere but 0.1 m round
    // each foot (no leg can lift over it), both scanned from the body's position.
    let map_of = |wall: bool| {
        let mut m = Box::<TerrainMap>::default();
        let (n, c) = (256usize, 0.02);
        (m.nx, m.ny, m.cell_m) = (n as u32, n as u32, c);
        (m.origin_x_m, m.origin_y_m) = (-(n as f64) * c / 2.0, -(n as f64) * c / 2.0);
        m.published_ns = 77;
        m.seq = 10;
        m.body_position_m = body.into();
        m.pose_valid = 1;
        for iy in 0..n {
            for ix in 0..n {
                let x = body.x + m.origin_x_m + (ix as f64 + 0.5) * c;
                let y = body.y + m.origin_y_m + (iy as f64 + 0.5) * c;
                let near = feet.iter().any(|&(fx, fy)| (fx - x).hypot(fy - y) < 0.1);
                let rise = if wall && !near { 1.5 } else { 0.0 };
                let h = rig.walker.terrain.height_at(0, x, y) + rise - body.z;
                m.height_m[iy * n + ix] = h as f32;
            }
        }
        m
    };
    let walk = |map: Option<&TerrainMap>, e: &FootEstimate| {
        let mut s = Solver::new(&rig);
        s.on_command(
            &AttitudeCommand {
                command_id: 1,
                steps: 1,
                ..Default::default()
            },
            1_000_000,
        );
        let mut out = LegTargets::default();
        s.on_estimate_with_map(e, 1_100_000, map, &mut out);
        (s.counters(&StageCounts::default()), out)
    };
    // The true ground on the map: the step begins (the legs lift), every lookup answered.
    let truth = map_of(false);
    let (c, out) = walk(Some(&truth), &e);
    assert_eq!(out.walk, walk::phase_code(minslip_gait::Phase::Lift));
    assert_eq!((c.walk_steps_on_map, c.walk_steps_without_map), (1, 0));
    // At least the four footholds, their slopes and ten path samples per stepping leg.
    assert!(c.walk_map_lookups >= 4 * 12, "{c:?}");
    assert_eq!(c.walk_map_fallbacks, 0);
    // The wall on the map: the step is refused (the walk stops); the rig's terrain alone
    // would have walked.
    let wall = map_of(true);
    let (c, out) = walk(Some(&wall), &e);
    assert_eq!(
        (c.walk_stops, out.walk),
        (1, minslip_messages::leg_targets::walk::STOPPED)
    );
    // A map the estimate does not name, or an old one: the rig's terrain, counted.
    let mut other = e;
    other.map_published_ns = 78;
    let (c, out) = walk(Some(&wall), &other);
    assert_eq!(
        (c.walk_steps_on_map, c.walk_steps_without_map, c.walk_stops),
        (0, 1, 0)
    );
    assert_eq!(out.walk, walk::phase_code(minslip_gait::Phase::Lift));
    let mut late = e;
    late.env.seq = 10
        + rig
            .walker
            .mapper
            .max_age_ticks(rig.deploy.control_loop.rate_hz)
        + 1;
    let (c, _) = walk(Some(&wall), &late);
    assert_eq!((c.walk_steps_on_map, c.walk_steps_without_map), (0, 1));
}
