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
