//! The checks of `emulator-model.md`, unit-test ring.

use super::*;
use minslip_math::slip::planar_outcome;
use minslip_math::{Method, Problem, SolverConfig, Stance, solve};

fn rig(name: &str) -> Rig {
    Rig::embedded(name).unwrap_or_else(|e| panic!("{e}"))
}

/// Drives the emulator to `target` lengths at the speed limit and settles.
fn drive(e: &mut Emulator, target: &LegBuf, check_balance: bool) {
    let steps = 3000;
    for _ in 0..steps {
        e.set_setpoints(target);
        e.tick().unwrap_or_else(|err| panic!("{err}"));
        if check_balance {
            let f = e.total_contact_force();
            let w = e.weight_n();
            let rel = (f - Vector3::new(0.0, 0.0, w)).norm() / w;
            assert!(
                rel < 1e-6,
                "force balance off by {rel:e} at tick {}",
                e.ticks()
            );
        }
    }
}

fn table1_lengths(method: Method, deg: f64) -> LegBuf {
    let r = rig("planar2");
    let st = Stance::uniform(&r.walker.initial.lengths_m, Attitude::default());
    let cfg = SolverConfig {
        method,
        ..SolverConfig::default()
    };
    let ctx = evaluate::slope_context(&r, &cfg);
    let target = Attitude::from_deg(deg, 0.0);
    solve(
        &Problem::new(&r.walker.geometry, &st, target, &cfg, &ctx),
        Some(0),
    )
    .unwrap_or_else(|e| panic!("{e}"))
    .target_m
}

#[test]
fn table1_through_the_emulator() {
    // (commanded, method, tilt, slip cm) from Table 1.
    let rows = [
        (15.0, Method::Sza, 14.51, 1.65),
        (15.0, Method::Iaza, 15.00, 1.76),
        (15.0, Method::Msza, 15.00, 1.76),
        (15.54, Method::Sza, 15.00, 1.76),
        (15.5, Method::Msza, 15.50, 1.89),
        (15.55, Method::Iaza, 15.55, 1.90),
    ];
    for (deg, method, tilt, slip_cm) in rows {
        let mut e = Emulator::new(&rig("planar2")).unwrap_or_else(|err| panic!("{err}"));
        let l = table1_lengths(method, deg);
        drive(&mut e, &l, true);
        let pitch = e.attitude().pitch_rad.to_degrees();
        let slip = e.contact(1).slip_net_m() * 100.0;
        // The exact rigid figures (the table rounds to 0.01).
        let o =
            planar_outcome(0.5, 0.5, 0.5, l[0], l[1], 0.0).unwrap_or_else(|| panic!("no outcome"));
        assert!(
            (pitch - o.t2_rad.to_degrees()).abs() < 0.02,
            "{method:?} {deg}: tilt {pitch} vs rigid {}",
            o.t2_rad.to_degrees()
        );
        assert!(
            (slip - o.slip_m * 100.0).abs() < 0.02,
            "{method:?} {deg}: slip {slip} cm vs rigid {}",
            o.slip_m * 100.0
        );
        assert!(
            (pitch - tilt).abs() < 0.02,
            "{method:?} {deg}: tilt {pitch} vs table {tilt}"
        );
        assert!(
            (slip - slip_cm).abs() < 0.02,
            "{method:?} {deg}: slip {slip} vs table {slip_cm}"
        );
        assert!(e.contact(0).slip_net_m() < 1e-6, "anchored foot slipped");
    }
}

#[test]
fn no_drift_standing_still() {
    for name in ["dante", "ambler", "planar2", "planar3-slope"] {
        let mut e = Emulator::new(&rig(name)).unwrap_or_else(|err| panic!("{name}: {err}"));
        let start = e.position();
        let hold = *e.lengths();
        for _ in 0..10_000 {
            let _ = e.set_setpoints(&hold);
            e.tick().unwrap_or_else(|err| panic!("{name}: {err}"));
        }
        for i in 0..e.legs() {
            assert!(
                e.contact(i).slip_path_m < 1e-6,
                "{name}: foot {i} drifted {}",
                e.contact(i).slip_path_m
            );
        }
        assert!((e.position() - start).norm() < 1e-6, "{name}: body drifted");
    }
}

#[test]
fn force_balance_every_tick_on_mixed_slopes() {
    let r = rig("dante");
    let mut e = Emulator::new(&r).unwrap_or_else(|err| panic!("{err}"));
    let mut target = *e.lengths();
    for (i, t) in target.iter_mut().enumerate().take(8) {
        *t += if i % 2 == 0 { 0.05 } else { -0.04 };
    }
    drive(&mut e, &target, true);
}

#[test]
fn relative_displacement_does_not_depend_on_which_foot_holds() {
    let l = table1_lengths(Method::Msza, 15.0);
    let mut rel = Vec::new();
    for swap in [false, true] {
        let mut r = rig("planar2");
        if swap {
            r.walker.contact.mu.swap(0, 1);
        }
        let mut e = Emulator::new(&r).unwrap_or_else(|err| panic!("{err}"));
        let before = e.foot(1) - e.foot(0);
        drive(&mut e, &l, false);
        let after = e.foot(1) - e.foot(0);
        let (held, slid) = if swap { (1, 0) } else { (0, 1) };
        assert!(e.contact(held).slip_net_m() < 1e-5 && e.contact(slid).slip_net_m() > 0.01);
        rel.push(after - before);
    }
    assert!(
        (rel[0] - rel[1]).norm() < 2e-5,
        "{:?} vs {:?}",
        rel[0],
        rel[1]
    );
}

#[test]
fn same_seed_same_bytes() {
    let run = |seed: u64| {
        let mut r = rig("dante");
        r.walker.sensors.seed = seed;
        r.walker.sensors.length_noise_m = 1e-4;
        let mut e = Emulator::new(&r).unwrap_or_else(|err| panic!("{err}"));
        let mut bytes = Vec::new();
        let mut target = *e.lengths();
        target[0] += 0.02;
        for _ in 0..300 {
            let _ = e.set_setpoints(&target);
            e.tick().unwrap_or_else(|err| panic!("{err}"));
            if let Some(f) = e.frame() {
                f.to_bytes(&mut bytes);
            }
        }
        bytes
    };
    let (a, b, c) = (run(3), run(3), run(4));
    assert!(!a.is_empty());
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn faults_stuck_ignored_dropped_corrupted() {
    let mut e = Emulator::new(&rig("dante")).unwrap_or_else(|err| panic!("{err}"));
    let start = *e.lengths();
    let mut target = start;
    for t in target.iter_mut().take(8) {
        *t += 0.01;
    }
    e.faults_mut().stuck[2] = true;
    e.faults_mut().drop_frames = 2;
    e.faults_mut().corrupt_frames = 1;
    for _ in 0..400 {
        let _ = e.set_setpoints(&target);
        e.tick().unwrap_or_else(|err| panic!("{err}"));
    }
    assert_eq!(e.lengths()[2], start[2], "stuck actuator moved");
    assert!((e.lengths()[0] - target[0]).abs() < 1e-12);
    assert!(e.frame().is_none() && e.frame().is_none());
    assert!(e.frame().is_some_and(|f| f.length_m[0].is_nan()));
    assert!(e.frame().is_some_and(|f| f.length_m[0].is_finite()));
    e.faults_mut().ignore_setpoints = true;
    let now = *e.lengths();
    let mut away = now;
    away[1] -= 0.05;
    let _ = e.set_setpoints(&away);
    e.tick().unwrap_or_else(|err| panic!("{err}"));
    assert_eq!(e.lengths()[1], now[1], "ignored setpoints were applied");
}

#[test]
fn actuators_respect_speed_and_stroke() {
    let r = rig("planar2");
    let mut e = Emulator::new(&r).unwrap_or_else(|err| panic!("{err}"));
    let mut target = *e.lengths();
    // Beyond the stroke: the actuators stop at l_max (both, so the two-leg body stays up).
    target[0] = 5.0;
    target[1] = 5.0;
    let mut stops = 0;
    let mut prev = e.lengths()[0];
    for _ in 0..6000 {
        let _ = e.set_setpoints(&target);
        stops += e.tick().unwrap_or_else(|err| panic!("{err}")).stroke_stops;
        assert!(e.lengths()[0] - prev <= 0.05 * e.dt_s() + 1e-12);
        prev = e.lengths()[0];
    }
    assert_eq!(e.lengths()[0], 0.75);
    assert!(stops > 0);
}

#[test]
fn first_order_lag_slows_the_approach() {
    let mut r = rig("dante");
    r.walker.actuators.lag_s = 0.05;
    let mut e = Emulator::new(&r).unwrap_or_else(|err| panic!("{err}"));
    let start = e.lengths()[0];
    let mut target = *e.lengths();
    target[0] += 0.001; // small step: the lag, not the speed limit, governs
    for _ in 0..50 {
        let _ = e.set_setpoints(&target);
        e.tick().unwrap_or_else(|err| panic!("{err}"));
    }
    // After one time constant (50 ticks of 1 ms) about 63 % of the step is done.
    let frac = (e.lengths()[0] - start) / 0.001;
    assert!((frac - (1.0 - (-1.0f64).exp())).abs() < 0.01, "{frac}");
}

#[test]
fn height_map_terrain_holds_still_and_levels() {
    let mut heights = Vec::new();
    for iy in 0..9 {
        for ix in 0..9 {
            let (x, y) = (-4.0 + ix as f64, -4.0 + iy as f64);
            heights.push(0.05 * x + 0.02 * y + 0.01 * (x * y).sin());
        }
    }
    let list: Vec<String> = heights.iter().map(|h| format!("{h:.6}")).collect();
    let text = minslip_rig::EMBEDDED[3].2;
    let start = text.find("[terrain]").unwrap_or(0);
    let end = text.find("[contact]").unwrap_or(text.len());
    let terrain = format!(
        "[terrain]\nkind = \"height-map\"\norigin_m = [-4.0, -4.0]\nspacing_m = [1.0, 1.0]\nnx = 9\nny = 9\nheights_m = [{}]\n\n",
        list.join(", ")
    );
    let text = format!("{}{}{}", &text[..start], terrain, &text[end..]);
    let r =
        Rig::parse(&text, std::path::Path::new("hm-ambler.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert!(matches!(
        r.walker.terrain,
        minslip_math::Terrain::HeightMap(_)
    ));
    let mut e = Emulator::new(&r).unwrap_or_else(|err| panic!("{err}"));
    let hold = *e.lengths();
    for _ in 0..2000 {
        let _ = e.set_setpoints(&hold);
        e.tick().unwrap_or_else(|err| panic!("{err}"));
    }
    for i in 0..6 {
        assert!(e.contact(i).slip_path_m < 1e-6, "foot {i} drifted");
        let f = e.foot(i);
        // Feet sit on the map (up to the contact's static penetration).
        assert!((f.z - r.walker.terrain.height_at(i, f.x, f.y)).abs() < 5e-3);
    }
}
