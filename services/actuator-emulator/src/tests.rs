//! The emulator's deadline accounting and safe hold, tick by tick on a manual clock.

use super::*;
use minslip_transport::ManualClock;

/// The default rig's actuator side at time 0, and a frame to fill.
fn fixture() -> (Rig, Actuators, ManualClock, RawFrame) {
    let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
    let act = Actuators::new(&rig).unwrap_or_else(|e| panic!("{e}"));
    (rig, act, ManualClock::new(0), RawFrame::default())
}

#[test]
fn deadline_accounting_and_safe_hold() {
    let (rig, mut act, clock, mut frame) = fixture();
    let ms = 1_000_000;
    // Tick 0: nothing to check yet.
    assert!(act.on_tick(Wake::new(0, ms, ms + 20_000, 1), &clock, &mut frame));
    // The payload only: the envelope is the runtime's.
    assert_eq!(
        (frame.n_legs, frame.env, act.acc.counters.ticks),
        (8, minslip_messages::Envelope::default(), 0)
    );
    // Setpoints for tick 0 arrive in time: applied at tick 1.
    let mut sp = Setpoints {
        n_legs: 8,
        valid: 1,
        ..Default::default()
    };
    sp.env.stamps.tick_ns = ms;
    sp.env.stamps.emulator_pub_ns = ms + 25_000;
    for i in 0..8 {
        sp.length_m[i] = rig.walker.initial.lengths_m[i] + 0.01;
    }
    act.on_setpoints(&sp, ms + 90_000);
    assert!(act.on_tick(Wake::new(1, 2 * ms, 2 * ms + 10_000, 1), &clock, &mut frame));
    assert_eq!(
        (act.acc.counters.on_time, act.acc.counters.deadline_misses),
        (1, 0)
    );
    assert_eq!(act.acc.e2e.len(), 1);
    assert!(act.acc.e2e.equivalent(act.acc.e2e.max(), 90_000));
    // No setpoints for tick 1: a miss, the last setpoints kept (the legs still move).
    let before = *act.emulator().lengths();
    assert!(act.on_tick(Wake::new(2, 3 * ms, 3 * ms + 10_000, 1), &clock, &mut frame));
    assert_eq!(
        (
            act.acc.counters.deadline_misses,
            act.acc.counters.held_ticks,
            frame.held
        ),
        (1, 1, 1)
    );
    assert!(act.emulator().lengths()[0] > before[0]);
    // Second miss in a row: safe hold, nothing moves.
    act.on_tick(Wake::new(3, 4 * ms, 4 * ms + 10_000, 1), &clock, &mut frame);
    assert_eq!(
        (
            act.acc.counters.safe_hold_ticks,
            act.emu_counters.moved_on_stale
        ),
        (1, 0)
    );
    // Late setpoints (for tick 0, long after their deadline) are counted, not applied.
    act.on_setpoints(&sp, 5 * ms);
    assert_eq!(act.acc.counters.late_setpoints, 1);
    // An overrun: the timer fired 3 periods at once: 2 more missed ticks.
    act.on_tick(Wake::new(6, 7 * ms, 7 * ms + 10_000, 3), &clock, &mut frame);
    assert_eq!(act.acc.counters.overruns, 2);
    // Misses so far: ticks 2 and 3, then 3 at once in one late wake-up: 5 misses, 3 events.
    assert_eq!(
        (
            act.acc.counters.deadline_misses,
            act.acc.counters.miss_events
        ),
        (5, 3)
    );
    assert_eq!(
        act.acc.counters.ticks,
        act.acc.counters.on_time + act.acc.counters.deadline_misses
    );
    // "Hold" setpoints hold the current lengths.
    let mut hold = Setpoints {
        n_legs: 8,
        valid: 0,
        ..Default::default()
    };
    hold.env.seq = 6;
    act.on_setpoints(&hold, 7 * ms + 200_000);
    act.on_tick(Wake::new(7, 8 * ms, 8 * ms + 10_000, 1), &clock, &mut frame);
    assert_eq!(act.acc.counters.hold_commanded, 1);
}

#[test]
fn setpoints_with_a_nan_or_the_wrong_legs_are_refused_and_never_move_a_leg() {
    let (rig, mut act, clock, mut frame) = fixture();
    let ms = 1_000_000;
    act.on_tick(Wake::new(0, ms, ms, 1), &clock, &mut frame);
    let mut sp = Setpoints {
        n_legs: 8,
        valid: 1,
        ..Default::default()
    };
    sp.length_m[..8].copy_from_slice(&rig.walker.initial.lengths_m);
    sp.length_m[3] = f64::NAN;
    act.on_setpoints(&sp, ms + 50_000);
    assert_eq!(act.acc.counters.refused_setpoints, 1);
    act.on_tick(Wake::new(1, 2 * ms, 2 * ms, 1), &clock, &mut frame);
    // Refused: the tick missed its deadline, and leg 3 is still a number.
    assert_eq!(act.acc.counters.deadline_misses, 1);
    assert!(act.emulator().lengths()[3].is_finite());
    // Then valid setpoints are taken again.
    sp.length_m[3] = rig.walker.initial.lengths_m[3];
    sp.env.seq = 1;
    act.on_setpoints(&sp, 2 * ms + 50_000);
    act.on_tick(Wake::new(2, 3 * ms, 3 * ms, 1), &clock, &mut frame);
    assert_eq!(act.acc.counters.on_time, 1);
    // The wrong leg count is refused too.
    sp.n_legs = 2;
    sp.env.seq = 2;
    act.on_setpoints(&sp, 3 * ms + 50_000);
    assert_eq!(act.acc.counters.refused_setpoints, 2);
    // Duplicate and backward ticks are counted as such, not as losses.
    sp.n_legs = 8;
    act.on_setpoints(&sp, 3 * ms + 60_000);
    sp.env.seq = 0;
    act.on_setpoints(&sp, 3 * ms + 70_000);
    let c = act.loop_counters();
    assert_eq!((c.duplicates, c.reordered, c.lost_samples), (1, 1, 0));
}

#[test]
fn faults_for_legs_the_walker_does_not_have_are_refused() {
    let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
    let mut act = Actuators::new(&rig).unwrap_or_else(|e| panic!("{e}"));
    let f = |kind, target| Fault {
        fault_id: 1,
        kind,
        target,
        count: 1,
        ..Fault::default()
    };
    act.on_fault(&f(fault::STALL_ACTUATOR, 99));
    act.on_fault(&f(fault::NAN_FIELD, 7));
    act.on_fault(&f(42, 0));
    assert_eq!(act.emu_counters.refused_faults, 3);
    act.on_fault(&f(fault::STALL_ACTUATOR, 2));
    assert!(act.emulator().faults().stuck[2]);
    assert_eq!(act.emu_counters.refused_faults, 3);
}
