//! The planner's checks against hand-worked geometry: stride and shortening, clearance,
//! the standing frame's margin, the phases on a flat ground.

use super::*;
use minslip_math::Terrain;
use minslip_math::terrain::Plane;
use minslip_rig::builder::PlaneSpec;
use minslip_rig::builder::RigBuilder;

fn walk_rig() -> Rig {
    Rig::embedded("dante-walk").unwrap_or_else(|e| panic!("{e}"))
}

/// dante-walk on a level plane at z = 0, body 1.1 m up, level.
fn flat() -> (Planner, Observation, Terrain) {
    let rig = RigBuilder::from_rig(&walk_rig())
        .and_then(|b| {
            b.terrain_plane(PlaneSpec::default())
                .initial_lengths_from_terrain()
                .build()
        })
        .unwrap_or_else(|e| panic!("{e}"));
    let p = Planner::new(&rig).unwrap_or_else(|| panic!("no frames"));
    let mut obs = Observation {
        lengths_m: [0.0; MAX_LEGS],
        contact: [false; MAX_LEGS],
        drive_m: 0.0,
        position_m: Vector3::new(0.0, 0.0, 1.1),
        rotation: Matrix3::identity(),
    };
    for i in 0..rig.legs() {
        obs.lengths_m[i] = 1.1;
        obs.contact[i] = true;
    }
    (p, obs, rig.walker.terrain.clone())
}

#[test]
fn the_first_step_is_half_a_stride_of_the_inner_frame_then_they_alternate() {
    let (mut p, obs, t) = flat();
    let s = p.begin_step(&obs, &t).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.frame, FrameName::Inner);
    assert_eq!((s.drive_from_m, s.drive_to_m), (0.0, 0.25));
    assert!(!s.shortened);
    // The outer frame (the body's) stands: its feet at x = +-1.1, y = +-1.35; the centre of
    // gravity moves by 30 % of the drive, to y = 0.075: the margin is 1.1 (across).
    assert!((s.margin_m - 1.1).abs() < 1e-9, "{}", s.margin_m);
    p.leveled();
    let mut o2 = obs;
    o2.drive_m = 0.25;
    let s = p.begin_step(&o2, &t).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.frame, FrameName::Outer);
    assert_eq!((s.drive_from_m, s.drive_to_m), (0.25, -0.25));
    // The inner feet stand at y = 0.7 +- 0.45 ... now 0.25 + 0.45 = 0.7 and 0.25 - 0.45; the
    // centre of gravity starts at 0.3 * 0.25 = 0.075 and ends, with the body moved 0.5 forward
    // and the drive at -0.25, at 0.5 - 0.075 = 0.425: 0.7 - 0.425 = 0.275 from the front edge.
    assert!((s.margin_m - 0.275).abs() < 1e-9, "{}", s.margin_m);
}

#[test]
fn a_margin_below_the_minimum_shortens_the_stride_or_stops() {
    let (mut p, mut obs, t) = flat();
    p.next = FrameName::Outer;
    // After a shortened inner step the drive is at 0.1: the centre of gravity starts 0.07
    // behind the inner feet's centre (0.03 - 0.1), margin 0.38; the full stride to -0.25
    // (0.35) ends it 0.07 - 0.7 * 0.35 = 0.175 ahead, margin 0.275.
    obs.drive_m = 0.1;
    p.frames.gait.min_margin_m = 0.3;
    let s = p.begin_step(&obs, &t).unwrap_or_else(|e| panic!("{e}"));
    // A margin of 0.3 holds for strides up to 0.314: the first of the tries
    // (0.35 - k 0.25 / 8) under it is 0.2875, margin 0.45 - (0.7 * 0.2875 - 0.07).
    assert!(s.shortened, "{s:?}");
    assert!((s.stride_m - 0.2875).abs() < 1e-9, "{}", s.stride_m);
    assert!((s.margin_m - 0.31875).abs() < 1e-9, "{}", s.margin_m);
    // The start of a step bounds the margin too: from 0.25 it is 0.275 whatever the stride.
    obs.drive_m = 0.25;
    assert!(matches!(
        p.begin_step(&obs, &t),
        Err(StopReason::Stability { margin_m, .. }) if (margin_m - 0.275).abs() < 1e-9
    ));
    // Past what the inner feet can ever give (0.45 across the frame's length): stop.
    p.frames.gait.min_margin_m = 0.5;
    match p.begin_step(&obs, &t) {
        Err(StopReason::Stability {
            frame, margin_m, ..
        }) => {
            assert_eq!(frame, FrameName::Outer);
            assert!(margin_m < 0.5);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_ledge_raises_the_body_or_past_the_stroke_stops_the_walk() {
    let (mut p, obs, _) = flat();
    // A ledge of `H` m from y = 0.6 on.
    struct Ledge(f64);
    impl Ground for Ledge {
        fn height_at(&self, _: usize, _: f64, y: f64) -> Option<f64> {
            Some(if y > 0.6 { self.0 } else { 0.0 })
        }
        fn slope_at(&self, _: usize, _: f64, _: f64) -> Option<f64> {
            Some(0.0)
        }
    }
    // 0.7 m: the inner front feet (y = 0.45, moving to 0.7) would need 0.4 m legs at the
    // foothold, and 1.1 - 0.76 = 0.34 m to clear it: the body rises 0.1 + 0.059 m (and a
    // millimetre each), so the lift leaves 0.501 m, within the 0.5 m stroke.
    let s = p
        .begin_step(&obs, &Ledge(0.7))
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(!s.shortened && (s.raise_m - 0.161).abs() < 1e-9, "{s:?}");
    assert_eq!(p.phase(), Phase::Altitude);
    // 1.5 m: no raise within the legs' strokes (0.6 m up) makes room.
    let (mut p, obs, _) = flat();
    match p.begin_step(&obs, &Ledge(1.5)) {
        Err(StopReason::Stroke { leg, need_m, .. }) => {
            assert_eq!(p.frames.leg_frame[leg], FrameName::Inner);
            // Every stride was tried: the shortest (0.1, to y = 0.55) passes the foothold
            // but not the lookahead's clearance (0.55 + 0.15 > 0.6): 1.1 - 1.56 m.
            assert!((need_m + 0.46).abs() < 1e-9, "{need_m}");
        }
        other => panic!("{other:?}"),
    }
    // Off the ground: a height map's edge.
    struct Island;
    impl Ground for Island {
        fn height_at(&self, _: usize, _: f64, y: f64) -> Option<f64> {
            (y < 0.5).then_some(0.0)
        }
        fn slope_at(&self, _: usize, _: f64, y: f64) -> Option<f64> {
            (y < 0.5).then_some(0.0)
        }
    }
    assert!(matches!(
        p.begin_step(&obs, &Island),
        Err(StopReason::OffTerrain { .. })
    ));
}

#[test]
fn the_phases_lift_to_the_clearance_slide_and_lower_to_contact() {
    let (mut p, mut obs, t) = flat();
    let s = p.begin_step(&obs, &t).unwrap_or_else(|e| panic!("{e}"));
    let mut cmd = Command {
        setpoints_m: [0.0; MAX_LEGS],
        drive_m: 0.0,
    };
    let inner: Vec<usize> = p.frames().legs_of(FrameName::Inner).collect();
    let outer: Vec<usize> = p.frames().legs_of(FrameName::Outer).collect();
    // Lift: the inner legs go to 1.1 - 0.06 (flat ground, 6 cm clearance); the outer hold.
    assert_eq!(p.tick(&obs, &mut cmd), Ok(Phase::Lift));
    for &i in &inner {
        assert!((cmd.setpoints_m[i] - 1.04).abs() < 1e-12);
    }
    for &j in &outer {
        assert_eq!(cmd.setpoints_m[j], 1.1);
    }
    assert_eq!(cmd.drive_m, 0.0);
    for &i in &inner {
        obs.lengths_m[i] = 1.04;
        obs.contact[i] = false;
    }
    assert_eq!(p.tick(&obs, &mut cmd), Ok(Phase::Slide));
    // Slide: the drive goes to the step's end, the feet keep their height.
    assert_eq!(p.tick(&obs, &mut cmd), Ok(Phase::Slide));
    assert_eq!(cmd.drive_m, s.drive_to_m);
    obs.drive_m = s.drive_to_m;
    assert_eq!(p.tick(&obs, &mut cmd), Ok(Phase::Lower));
    // Lower: each inner leg extends until it touches, then holds.
    assert_eq!(p.tick(&obs, &mut cmd), Ok(Phase::Lower));
    for &i in &inner {
        assert!(cmd.setpoints_m[i] > 1.04);
    }
    for (k, &i) in inner.iter().enumerate() {
        obs.lengths_m[i] = 1.1 + 0.001 * k as f64;
        obs.contact[i] = true;
    }
    assert_eq!(p.tick(&obs, &mut cmd), Ok(Phase::Level));
    for (k, &i) in inner.iter().enumerate() {
        assert_eq!(cmd.setpoints_m[i], 1.1 + 0.001 * k as f64);
    }
    p.leveled();
    assert_eq!(p.steps_done(), 1);
    // A leg that extends to its stroke's end without touching: no ground.
    let s = p.begin_step(&obs, &t).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.frame, FrameName::Outer);
    p.phase = Phase::Lower;
    for &j in &outer {
        obs.contact[j] = false;
        obs.lengths_m[j] = 1.7;
    }
    assert!(matches!(
        p.tick(&obs, &mut cmd),
        Err(StopReason::NoGround { max_m, .. }) if max_m == 1.7
    ));
}

#[test]
fn a_lifted_foot_keeps_its_clearance_over_a_slope_and_rises_ahead_of_a_ledge() {
    let (mut p, mut obs, _) = flat();
    // A 10 deg incline rising along +y through the origin.
    let plane = Terrain::Plane(
        Plane::from_slopes(Vector3::zeros(), 10f64.to_radians(), 0.0)
            .unwrap_or_else(|e| panic!("{e:?}")),
    );
    for i in 0..8 {
        let hip = p.hip(i, 0.0);
        obs.lengths_m[i] = 1.1 - plane.height_at(i, hip.x, hip.y);
    }
    let step = p.begin_step(&obs, &plane).unwrap_or_else(|e| panic!("{e}"));
    let i = 4; // fl-inner, hip at (-0.8, 0.45)
    // The incline (0.18 m a metre) rises slower than the foot can (0.8 * 0.08 / 0.2 = 0.32 m
    // a metre of slide): the foot keeps 6 cm over the higher of its 2 cm samples.
    let l = p.lifted_length(&obs, &step, i);
    let h = Terrain::height_at(&plane, i, -0.8, 0.45 + 0.02);
    assert!((l - (1.1 - h - 0.06)).abs() < 1e-9, "{l} {h}");
    // Halfway along the slide: the profile at the foot's progress, to its 2 cm samples (the
    // incline rises 3.5 mm over one).
    obs.drive_m = 0.125;
    let l = p.lifted_length(&obs, &step, i);
    let h = Terrain::height_at(&plane, i, -0.8, 0.45 + 0.125 + 0.02);
    assert!((l - (1.1 - h - 0.06)).abs() < 0.0036, "{l} {h}");
    assert!(l < 1.1 - Terrain::height_at(&plane, i, -0.8, 0.45 + 0.125) - 0.06 + 1e-12);
    // A 0.2 m ledge 0.3 m ahead of the foot: it rises before it gets there, at 0.32 m a metre
    // of slide. The sample at y = 0.75 takes its neighbour's 0.2 m (the ledge starts past
    // it), so the foot starts 0.26 - 0.32 * 0.3 = 0.164 m up.
    struct Ledge;
    impl Ground for Ledge {
        fn height_at(&self, _: usize, _: f64, y: f64) -> Option<f64> {
            Some(if y > 0.75 { 0.2 } else { 0.0 })
        }
        fn slope_at(&self, _: usize, _: f64, _: f64) -> Option<f64> {
            Some(0.0)
        }
    }
    let (mut p, obs, _) = flat();
    let step = p.begin_step(&obs, &Ledge).unwrap_or_else(|e| panic!("{e}"));
    let l = p.lifted_length(&obs, &step, i);
    let rise = 0.26 - 0.32 * (0.75 - 0.45);
    assert!((l - (1.1 - rise)).abs() < 1e-9, "{l} {rise}");
}

#[test]
fn a_steep_foothold_shortens_the_stride() {
    let (mut p, obs, _) = flat();
    // The inner front feet would come down at y = 0.7 on a 40 deg flank from 0.65 to 0.72.
    struct Flank;
    impl Ground for Flank {
        fn height_at(&self, _: usize, _: f64, _: f64) -> Option<f64> {
            Some(0.0)
        }
        fn slope_at(&self, _: usize, _: f64, y: f64) -> Option<f64> {
            Some(if (0.65..0.72).contains(&y) {
                40f64.to_radians()
            } else {
                0.0
            })
        }
    }
    let s = p.begin_step(&obs, &Flank).unwrap_or_else(|e| panic!("{e}"));
    // Tries of 0.25 - k 0.15 / 8 (min_stride 0.1): 0.25 and 0.23125 land on it, 0.2125 (to
    // 0.6625) too; 0.19375 (0.64375) is the first that does not.
    assert!(s.shortened);
    assert!((s.stride_m - 0.19375).abs() < 1e-9, "{}", s.stride_m);
}
