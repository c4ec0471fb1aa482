//! The scene's tests: a standing walker, a walking frame walker, the emulator's truth.

use super::*;
use minslip_math::Leg;

fn square() -> Geometry {
    let leg = |n: &str, x: f64, y: f64| Leg {
        name: n.into(),
        x_m: x,
        y_m: y,
        l_min_m: 0.5,
        l_max_m: 1.5,
    };
    Geometry::new(vec![
        leg("a", 1.0, 1.0),
        leg("b", 1.0, -1.0),
        leg("c", -1.0, 1.0),
        leg("d", -1.0, -1.0),
    ])
    .unwrap_or_else(|e| panic!("{e}"))
}

/// Four legs of 1 m, standing level, no odometry, no truth.
fn standing4() -> Pose3 {
    Pose3 {
        n: 4,
        length_m: [1.0; MAX_LEGS],
        contact: [true; MAX_LEGS],
        attitude: Attitude::default(),
        drive_m: 0.0,
        odometry_m: None,
        truth: None,
    }
}

#[test]
fn a_level_walker_stands_on_its_feet_and_a_moved_foot_shows_its_slip() {
    let mut s = Scene::new(Body {
        geometry: square(),
        frames: None,
        start_xy_m: [0.0; 2],
        actuator: minslip_messages::ServiceId::ActuatorEmulator,
    });
    let mut p = standing4();
    let (tf, sc) = s.draw(&p, 1_700_000_000_123_000_000);
    let t = tf.translation.unwrap_or_default();
    assert!((t.z - 1.0).abs() < 1e-12 && tf.child_frame_id == "body");
    let feet = &sc.entities[1];
    assert_eq!(feet.spheres.len(), 4);
    for f in &feet.spheres {
        let z = f.pose.and_then(|p| p.position).map_or(f64::NAN, |v| v.z);
        assert!(z.abs() < 1e-12, "foot at z {z}");
    }
    assert!(feet.arrows.is_empty());
    assert_eq!(sc.entities[0].lines[0].points.len(), 8);
    assert_eq!(
        sc.entities[2].metadata[0].value,
        "estimate: IMU attitude, no odometry"
    );
    // Pitched: the feet move; each slip is an arrow.
    p.attitude = Attitude::from_deg(5.0, 0.0);
    let (_, sc) = s.draw(&p, 1_700_000_000_124_000_000);
    assert!(!sc.entities[1].arrows.is_empty());
    let ts = sc.entities[1].timestamp.unwrap_or_default();
    assert_eq!((ts.sec(), ts.nsec()), (1_700_000_000, 124_000_000));
}

fn at(p: &Option<Pose>) -> V3<f64> {
    p.and_then(|p| p.position)
        .map_or(V3::repeat(f64::NAN), |v| V3::new(v.x, v.y, v.z))
}

#[test]
fn a_walking_frame_walker_shows_its_drive_footholds_and_feet_in_the_air() {
    let rig = minslip_rig::Rig::load(std::path::Path::new("dante-walk"))
        .unwrap_or_else(|e| panic!("{e}"));
    let fw = rig
        .walker
        .frames
        .clone()
        .unwrap_or_else(|| panic!("no frames"));
    let n = rig.legs();
    let mut s = Scene::new(Body::of(&rig));
    let mut p = Pose3 {
        n,
        length_m: [0.0; MAX_LEGS],
        contact: [true; MAX_LEGS],
        attitude: Attitude::default(),
        drive_m: 0.0,
        odometry_m: Some(rig.walker.initial.body_position_m),
        truth: None,
    };
    p.length_m[..n].copy_from_slice(&rig.walker.initial.lengths_m[..n]);
    let (_, sc) = s.draw(&p, 1);
    assert_eq!(sc.entities.len(), 4, "body, feet, source, drive");
    let feet0: Vec<V3<f64>> = sc.entities[1].spheres.iter().map(|f| at(&f.pose)).collect();
    let plate0 = at(&sc.entities[3].cubes[0].pose);
    // The moving frame lifts and the drive slides it 0.25 m: its feet are in the air (no
    // foothold), its plate and its feet moved by the drive; the planted ones stay.
    let moving: Vec<usize> = (0..n).filter(|&i| fw.moves_with_drive(i)).collect();
    assert!(!moving.is_empty() && moving.len() < n);
    for &i in &moving {
        p.contact[i] = false;
        p.length_m[i] -= 0.05;
    }
    p.drive_m = 0.25;
    let (_, sc) = s.draw(&p, 2);
    let plate = at(&sc.entities[3].cubes[0].pose);
    assert!(
        (plate.y - plate0.y - 0.25).abs() < 1e-12,
        "{plate} vs {plate0}"
    );
    let footholds = sc.entities[1].cubes.len() - n; // one terrain plane per foot besides
    assert_eq!(footholds, n - moving.len());
    for i in 0..n {
        let f = at(&sc.entities[1].spheres[i].pose);
        if moving.contains(&i) {
            assert!(
                (f.y - feet0[i].y - 0.25).abs() < 1e-12 && (f.z - feet0[i].z - 0.05).abs() < 1e-12,
                "{i}: {f}"
            );
        } else {
            assert!((f - feet0[i]).norm() < 1e-12, "{i}: {f}");
        }
    }
    // Lowered where they are: new footholds there, no slip arrow; then the body moves by
    // its odometry: the transform follows, and the feet with it.
    for &i in &moving {
        p.contact[i] = true;
        p.length_m[i] += 0.05;
    }
    let (_, sc) = s.draw(&p, 3);
    assert_eq!(sc.entities[1].cubes.len() - n, n);
    assert!(sc.entities[1].arrows.is_empty());
    p.odometry_m = p.odometry_m.map(|o| o + V3::new(0.0, 0.1, 0.0));
    let (tf, sc) = s.draw(&p, 4);
    let t = tf.translation.unwrap_or_default();
    assert!((t.y - 0.1).abs() < 1e-12 && t.x.abs() < 1e-12);
    assert!(
        (t.z - rig.walker.initial.body_position_m.z).abs() < 1e-12,
        "{t:?}"
    );
    // Without walking the feet, the body's move shows as every foot slipping 0.1 m.
    assert_eq!(sc.entities[1].arrows.len(), n);
    for a in &sc.entities[1].arrows {
        assert!((a.shaft_length + a.head_length - 0.1).abs() < 1e-9);
    }
}

/// With the emulator's truth the scene is the truth: the body where it is (its height
/// too), each foot where it is, each planted foot's arrow and label its net slip (the
/// report's `slip_m`), whatever the IMU and the odometry say; the non-slipping foot ringed.
#[test]
fn the_scene_draws_the_true_pose_and_each_feet_true_slip() {
    let mut s = Scene::new(Body {
        geometry: square(),
        frames: None,
        start_xy_m: [10.0, 20.0],
        actuator: minslip_messages::ServiceId::ActuatorEmulator,
    });
    s.set_non_slip(Some(2));
    let body = V3::new(10.5, 20.0, 1.25);
    let attitude = Attitude::from_deg(2.0, -1.0);
    let r = rotation(attitude);
    let mut truth = Truth {
        body_m: body,
        attitude,
        foot_m: [V3::zeros(); MAX_LEGS],
        slip_m: [V3::zeros(); MAX_LEGS],
        contact: [true; MAX_LEGS],
    };
    let g = square();
    for i in 0..4 {
        truth.foot_m[i] = body + r * (g.hip(i) - V3::new(0.0, 0.0, 1.2));
    }
    truth.slip_m[1] = V3::new(0.003, -0.004, 0.0);
    truth.slip_m[3] = V3::new(0.0, 0.0009, 0.0);
    // What the sensors say is not what is drawn.
    let mut p = Pose3 {
        odometry_m: Some(V3::new(0.0, 0.0, 9.0)),
        truth: Some(truth),
        ..standing4()
    };
    // The switch of foot 2 reads no contact; it stands all the same. Foot 0 is in the air.
    p.contact[2] = false;
    if let Some(t) = &mut p.truth {
        t.contact[0] = false;
    }
    let (tf, sc) = s.draw(&p, 5);
    let t = tf.translation.unwrap_or_default();
    assert!(
        (V3::new(t.x, t.y, t.z) - V3::new(0.5, 0.0, 1.25)).norm() < 1e-12,
        "{t:?}"
    );
    let q = tf.rotation.unwrap_or_default();
    let want = UnitQuaternion::from_matrix(&r);
    assert!((q.w - want.w).abs() < 1e-9 && (q.x - want.i).abs() < 1e-9);
    let feet = &sc.entities[1];
    for i in 0..4 {
        let f = at(&feet.spheres[i].pose);
        assert!((f - s.world(truth.foot_m[i])).norm() < 1e-12, "{i}: {f}");
    }
    // Each planted foot's slip in the metadata and the label; arrows only where it moved.
    let slip = |i: usize| {
        feet.metadata
            .iter()
            .find(|kv| kv.key == format!("slip_m/{i}"))
            .map_or(f64::NAN, |kv| kv.value.parse().unwrap_or(f64::NAN))
    };
    assert!((slip(1) - 0.005).abs() < 1e-9 && (slip(3) - 0.0009).abs() < 1e-9);
    assert_eq!((slip(0), slip(2)), (0.0, 0.0));
    assert_eq!(feet.arrows.len(), 2);
    let lens: Vec<f64> = feet
        .arrows
        .iter()
        .map(|a| a.shaft_length + a.head_length)
        .collect();
    assert!((lens[0] - 0.005).abs() < 1e-12 && (lens[1] - 0.0009).abs() < 1e-12);
    // The arrow ends at the foot: it starts where the foot stood.
    let start = at(&feet.arrows[0].pose);
    assert!((start + truth.slip_m[1] - s.world(truth.foot_m[1])).norm() < 1e-12);
    assert!(
        feet.texts.iter().any(|t| t.text == "b slip 5.00 mm"),
        "{:?}",
        feet.texts
    );
    assert!(
        !feet.texts.iter().any(|t| t.text.starts_with("a ")),
        "{:?}",
        feet.texts
    );
    assert_eq!(feet.texts.len(), 3);
    assert!(
        feet.metadata
            .iter()
            .any(|kv| kv.key == "non_slip_foot" && kv.value == "2")
    );
    assert_eq!(sc.entities[2].metadata[0].value, "emulator truth");
    // Each leg ends at its true foot (drawn in the body frame).
    let pts = &sc.entities[0].lines[0].points;
    let foot1 = r * V3::new(pts[3].x, pts[3].y, pts[3].z) + body;
    assert!((foot1 - truth.foot_m[1]).norm() < 1e-12);
}
