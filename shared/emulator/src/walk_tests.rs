//! The frame walker's checks of `emulator-model.md`: feet that break and make contact, the
//! drive sliding the lifted frame (or the body), the stability margin, a tip-over reported
//! rather than solved, and whole traverses that are deterministic and land where the gait
//! says.

use super::*;
use crate::traverse::{Request, traverse};
use minslip_math::Method;

/// dante-walk on level ground at z = 0, with `edit` applied to its rig text.
fn walker(edit: (&str, &str)) -> Emulator {
    let text = minslip_rig::EMBEDDED
        .iter()
        .find(|e| e.0 == "dante-walk")
        .map(|e| e.2)
        .unwrap_or_else(|| panic!("dante-walk is not shipped"));
    let ground = text.index_of_terrain();
    let text = format!(
        "{}[terrain]\nkind = \"plane\"\n{}",
        &text[..ground.0],
        &text[ground.1..]
    )
    .replacen(edit.0, edit.1, 1);
    let rig = Rig::parse(&text, std::path::Path::new("tests/dante-walk-flat.toml"))
        .unwrap_or_else(|e| panic!("{e}"));
    Emulator::new(&rig).unwrap_or_else(|e| panic!("{e}"))
}

/// Where a rig text's `[terrain]` table starts and ends.
trait TerrainTable {
    fn index_of_terrain(&self) -> (usize, usize);
}

impl TerrainTable for str {
    fn index_of_terrain(&self) -> (usize, usize) {
        let a = self
            .find("[terrain]")
            .unwrap_or_else(|| panic!("no [terrain]"));
        let b = a + self[a..]
            .find("\n\n")
            .unwrap_or_else(|| panic!("no end of [terrain]"));
        (a, b + 1)
    }
}

const OUTER: [usize; 4] = [0, 1, 2, 3];
const INNER: [usize; 4] = [4, 5, 6, 7];

/// Moves `legs` by `dl` and the drive to `drive`, ticking `ticks` times, checking the force
/// balance at every tick.
fn drive(e: &mut Emulator, legs: &[usize], dl: f64, drive: f64, ticks: u32) {
    let mut sp = *e.setpoints();
    for &i in legs {
        sp[i] += dl;
    }
    for _ in 0..ticks {
        e.set_setpoints(&sp);
        assert!(e.set_drive_setpoint(drive));
        e.tick().unwrap_or_else(|err| panic!("{err}"));
        let f = e.total_contact_force();
        let rel = (f - Vector3::new(0.0, 0.0, e.weight_n())).norm() / e.weight_n();
        assert!(
            rel < 1e-6,
            "force balance off by {rel:e} at tick {}",
            e.ticks()
        );
    }
}

#[test]
fn lifted_feet_carry_nothing_the_drive_slides_them_and_they_touch_down_where_they_land() {
    let mut e = walker(("", ""));
    assert!(e.has_drive());
    for i in 0..8 {
        assert!(e.contact(i).force.normal_n > 100.0, "foot {i}");
    }
    // Every foot down: the hull of all eight, the centre of gravity 1.1 m inside across.
    assert!(
        (e.stability_margin_m() - 1.1).abs() < 1e-3,
        "{}",
        e.stability_margin_m()
    );
    // Lift the inner frame 5 cm (0.05 / 0.08 m/s = 625 ticks).
    drive(&mut e, &INNER, -0.05, 0.0, 800);
    for i in INNER {
        assert_eq!(e.contact(i).force.normal_n, 0.0, "foot {i}");
        assert!(e.contact(i).anchor.is_none(), "foot {i}");
    }
    // The outer feet hold it: their hull is the same 2.2 m across.
    assert!((e.stability_margin_m() - 1.1).abs() < 1e-3);
    let body = e.position();
    let anchors: Vec<Vector3<f64>> = OUTER
        .iter()
        .map(|&i| e.contact(i).anchor.unwrap_or_default())
        .collect();
    let feet: Vec<Vector3<f64>> = INNER.iter().map(|&i| e.foot(i)).collect();
    // Slide it 0.25 m forward (0.25 / 0.2 m/s = 1250 ticks).
    drive(&mut e, &[], 0.0, 0.25, 1500);
    assert!((e.drive_m() - 0.25).abs() < 1e-12);
    for (k, &i) in INNER.iter().enumerate() {
        let moved = e.foot(i) - feet[k];
        // To the contacts' compliance: the front feet take more load and the body tilts
        // by microradians.
        assert!(
            (moved.y - 0.25).abs() < 1e-5 && moved.x.abs() < 1e-5,
            "{moved:?}"
        );
    }
    // The planted feet stay where they are, and so does the body (but for the centre of
    // gravity's 7.5 cm shift loading the front feet more).
    for (k, &i) in OUTER.iter().enumerate() {
        let a = e.contact(i).anchor.unwrap_or_default();
        assert!(
            (a - anchors[k]).norm() < 1e-6,
            "foot {i}: {:?}",
            a - anchors[k]
        );
        assert!(e.contact(i).slip_path_m < 1e-6);
    }
    // (0.1 mm: the front feet's extra load tilts the body by 0.1 mrad on its 1.1 m legs.)
    assert!(
        (e.position().xy() - body.xy()).norm() < 1e-4,
        "{}",
        (e.position().xy() - body.xy()).norm()
    );
    // Lower them: they touch the ground where they came down.
    drive(&mut e, &INNER, 0.05, 0.25, 800);
    for (k, &i) in INNER.iter().enumerate() {
        let a = e
            .contact(i)
            .anchor
            .unwrap_or_else(|| panic!("foot {i} did not touch down"));
        assert!(a.z.abs() < 1e-3, "foot {i} anchored at {a:?}");
        assert!(
            (a.y - (feet[k].y + 0.25)).abs() < 1e-4,
            "foot {i} anchored at {a:?}"
        );
    }
}

#[test]
fn sliding_the_drive_with_the_body_frame_lifted_moves_the_body() {
    let mut e = walker(("", ""));
    drive(&mut e, &OUTER, -0.05, 0.0, 800);
    // The inner feet's hull: 0.45 m to the front and rear edges.
    assert!(
        (e.stability_margin_m() - 0.45).abs() < 1e-3,
        "{}",
        e.stability_margin_m()
    );
    let body = e.position();
    let anchors: Vec<Vector3<f64>> = INNER
        .iter()
        .map(|&i| e.contact(i).anchor.unwrap_or_default())
        .collect();
    drive(&mut e, &[], 0.0, -0.2, 1500);
    // The inner frame stays planted: the body (the outer frame) moves 0.2 m forward (to
    // 0.5 mm: the centre of gravity moving towards the front feet loads them more, and the
    // body tilts by 0.4 mrad on its 1.1 m legs).
    assert!(
        (e.position().y - body.y - 0.2).abs() < 5e-4,
        "{}",
        e.position().y - body.y
    );
    for (k, &i) in INNER.iter().enumerate() {
        let a = e.contact(i).anchor.unwrap_or_default();
        assert!(
            (a - anchors[k]).norm() < 1e-6,
            "foot {i}: {:?}",
            a - anchors[k]
        );
    }
    // The centre of gravity: 0.2 forward with the body, 30 % of the drive's -0.2 back with the
    // inner frame's mass: 0.14 ahead of the inner feet's centre, 0.31 from their front edge.
    assert!(
        (e.stability_margin_m() - 0.31).abs() < 2e-3,
        "{}",
        e.stability_margin_m()
    );
}

#[test]
fn a_centre_of_gravity_driven_out_of_the_support_polygon_is_a_tip_over() {
    // The centre of gravity 0.3 m forward: 0.15 m inside the inner feet with the outer
    // lifted; driving the body forward moves it 0.7 m per metre of drive, out past 0.45.
    let mut e = walker(("cog_m = [0.0, 0.0, 0.2]", "cog_m = [0.0, 0.3, 0.2]"));
    drive(&mut e, &OUTER, -0.05, 0.0, 800);
    assert!(
        (e.stability_margin_m() - 0.15).abs() < 2e-3,
        "{}",
        e.stability_margin_m()
    );
    let mut last = e.clone();
    let err = loop {
        assert!(e.set_drive_setpoint(-0.3));
        match e.tick() {
            Ok(info) => {
                assert!(info.margin_m > -1e-6, "solved outside: {}", info.margin_m);
                assert!(e.ticks() < 20_000, "never tipped");
                last = e.clone();
            }
            Err(err) => break err,
        }
    };
    match err {
        EmulatorError::TipOver {
            margin_m, contacts, ..
        } => {
            assert_eq!(contacts, 4);
            // At the edge: the tick that crosses it tips.
            assert!(margin_m.abs() < 1e-3, "{margin_m}");
        }
        other => panic!("{other}"),
    }
    // Where the centre of gravity crossed the front edge: 0.15 / 0.7 = 0.214 m of drive (3 mm
    // sooner: the body leans onto the loaded front feet as it goes); and the emulator keeps
    // the last pose it had.
    assert!((e.drive_m() + 0.214).abs() < 5e-3, "{}", e.drive_m());
    assert_eq!(e.position(), last.position());
    assert_eq!(e.rotation(), last.rotation());
    assert_eq!(e.lengths(), last.lengths());
}

#[test]
fn a_traverse_is_deterministic_and_steps_where_the_gait_says() {
    let rig = Rig::embedded("dante-walk").unwrap_or_else(|e| panic!("{e}"));
    let req = Request {
        method: Method::MszaExact,
        steps: 3,
    };
    let a = traverse(&rig, &req).unwrap_or_else(|e| panic!("{e}"));
    let b = traverse(&rig, &req).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(a, b);
    assert!(a.stopped.is_none(), "{:?}", a.stopped);
    assert_eq!(a.steps.len(), 3);
    // Half a stride of the inner frame, a stride of the body's, another of the inner's.
    let strides: Vec<f64> = a.steps.iter().map(|s| s.stride_m).collect();
    assert_eq!(strides, [0.25, 0.5, 0.5]);
    let advance: Vec<f64> = a.steps.iter().map(|s| s.advance_m).collect();
    assert!(
        advance[0].abs() < 2e-3 && (advance[1] - 0.5).abs() < 2e-3 && advance[2].abs() < 2e-3,
        "{advance:?}"
    );
    for s in &a.steps {
        // msza-exact levels to 0.05 deg, and the footholds are on the ground.
        assert!(s.attitude_error_deg <= 0.05 && s.within_goal, "{s:?}");
        assert!(s.margin_min_m > 0.2, "{s:?}");
        for (i, at) in &s.footholds_m {
            let h = rig.walker.terrain.height_at(*i, at[0], at[1]);
            assert!((at[2] - h).abs() < 1e-3, "foot {i} at {at:?}, ground {h}");
        }
    }
}

#[test]
fn the_leg_odometry_follows_the_body_to_the_contacts_compliance() {
    // Lift the inner frame: the outer feet take its load and sink 0.28 mm more (450 kg on
    // four feet of 2 MN/m instead of eight); the odometry, which sees leg lengths and
    // contacts only, keeps the body where it was over the ground, so it is that much high.
    let rig = Rig::embedded("dante-walk").unwrap_or_else(|e| panic!("{e}"));
    let planner = minslip_gait::Planner::new(&rig).unwrap_or_else(|| panic!("no frames"));
    let mut emu = Emulator::new(&rig).unwrap_or_else(|e| panic!("{e}"));
    let mut odo = minslip_gait::Odometry::new(
        &planner,
        &crate::traverse::observe_for_tests(&emu),
        emu.position(),
    );
    let mut sp = *emu.setpoints();
    for l in &mut sp[4..8] {
        *l -= 0.05;
    }
    for _ in 0..1500 {
        emu.set_setpoints(&sp);
        emu.tick().unwrap_or_else(|e| panic!("{e}"));
        odo.update(&crate::traverse::observe_for_tests(&emu));
    }
    let err = odo.position() - emu.position();
    assert!(err.xy().norm() < 5e-5, "{err:?}");
    let sink = 450.0 * GRAVITY / 2e6 * (1.0 / 4.0 - 1.0 / 8.0);
    assert!((err.z - sink).abs() < 0.2 * sink, "{err:?} against {sink}");
    // Slide it 0.25 m and put it down: the body estimate moves with the planted feet only.
    assert!(emu.set_drive_setpoint(0.25));
    for _ in 0..1500 {
        emu.set_setpoints(&sp);
        emu.tick().unwrap_or_else(|e| panic!("{e}"));
        odo.update(&crate::traverse::observe_for_tests(&emu));
    }
    let err = odo.position() - emu.position();
    assert!(err.xy().norm() < 1e-4, "{err:?}");
}
