//! The contract's own checks: names and codes round-trip, every list is derived from the
//! enums, samples are fixed-size and aligned.

use super::*;

#[test]
fn hops_from_stamps() {
    let s = Stamps {
        tick_ns: 100,
        emulator_pub_ns: 110,
        ingest_recv_ns: 130,
        ingest_pub_ns: 135,
        estimator_recv_ns: 150,
        estimator_pub_ns: 152,
        solver_recv_ns: 170,
        solver_pub_ns: 175,
        trajectory_recv_ns: 190,
        trajectory_pub_ns: 191,
    };
    assert_eq!(
        s.hops(211),
        [Some(20), Some(15), Some(18), Some(15), Some(20)]
    );
    let mut broken = s;
    broken.ingest_recv_ns = 0;
    assert_eq!(broken.hops(211)[0], None);
}

#[test]
fn the_runtime_forwards_the_envelope_and_stamps_each_end_once() {
    let mut e = Envelope {
        seq: 7,
        ..Envelope::default()
    };
    *e.stamps.published_mut(Hop::RawFrame).unwrap_or(&mut 0) = 5;
    let f = Envelope::forwarded(&e, Hop::RawFrame, 9);
    assert_eq!(
        (f.seq, f.stamps.emulator_pub_ns, f.stamps.ingest_recv_ns),
        (7, 5, 9)
    );
    // The last hop's receive is the actuator side's measurement, not a stamp.
    assert_eq!(Envelope::forwarded(&e, Hop::Setpoints, 9), e);
    assert!(e.stamps.published_mut(Hop::Udp).is_none());
}

#[test]
fn names_and_codes_round_trip() {
    for s in ServiceId::ALL {
        assert_eq!(ServiceId::parse(s.name()), Some(s));
        assert_eq!(s.code().id(), Some(s));
    }
    assert_eq!(ServiceCode(0).id(), None);
    assert_eq!(ServiceCode(99).id(), None);
    for t in TopicId::ALL {
        assert_eq!(TopicId::from_tag(t.tag()), Some(t));
        assert_eq!(TopicId::parse(t.name()), Some(t));
        assert_eq!(t.service(), format!("minslip/{}", t.name()));
    }
    // The log tags of the recorded topics are the ones every log version used.
    let tags: Vec<u8> = TopicId::RECORDED.iter().map(|t| t.tag()).collect();
    assert_eq!(tags, [0, 1, 2, 3, 4, 5, 6, 10]);
    for (i, h) in Hop::ALL.iter().enumerate() {
        assert_eq!(h.index(), i);
    }
    for h in Hop::CHAIN {
        let t = TopicId::parse(h.name());
        assert_eq!(t.and_then(TopicId::hop), Some(h));
    }
    assert_eq!(raw_frame::RawFrame::SERVICE, "minslip/raw_frame");
    assert_eq!(<setpoints::Setpoints as LoopSample>::HOP, Hop::Setpoints);
}

#[test]
fn samples_are_fixed_size_and_aligned() {
    assert_eq!(size_of::<Stamps>(), 80);
    assert_eq!(size_of::<Envelope>(), 96);
    assert_eq!(align_of::<raw_frame::RawFrame>(), 8);
    for t in TopicId::ALL {
        assert_eq!(t.size() % 8, 0, "{}", t.name());
    }
}

#[test]
fn every_code_has_its_own_name_and_others_get_the_default() {
    use foot_estimate::{map_fallback, origin};
    use leg_targets::refusal;
    // (listed names, name of an unlisted code, the default it must get)
    let tables: [(Vec<&str>, &str, &str); 4] = [
        (
            origin::NAMES.map(|(c, _)| origin::name(c)).to_vec(),
            origin::name(99),
            "unknown",
        ),
        (
            map_fallback::NAMES
                .map(|(c, _)| map_fallback::name(c))
                .to_vec(),
            map_fallback::name(99),
            "none",
        ),
        (
            refusal::NAMES.map(|(c, _)| refusal::name(c)).to_vec(),
            refusal::name(99),
            "unknown",
        ),
        (
            status::state::NAMES
                .map(|(c, _)| status::state::name(c))
                .to_vec(),
            status::state::name(0),
            "unknown",
        ),
    ];
    for (names, unlisted, default) in tables {
        let mut unique = names.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), names.len(), "{names:?}");
        assert!(!names.contains(&"unknown"), "{names:?}");
        assert_eq!(unlisted, default);
    }
    assert_eq!(refusal::name(refusal::NONE), "none");
    assert_eq!(origin::name(origin::FOOT_LINE), "foot-line");
    let set = sensor_sample::reject::TOO_OLD | sensor_sample::reject::NOT_FINITE;
    assert_eq!(
        sensor_sample::reject::names(set).collect::<Vec<_>>(),
        ["not_finite", "too_old"]
    );
}

/// A foot estimate written before it carried its slopes as (cos, sin) reads as today's: its
/// fields as written, the (cos, sin) of its angles; other lengths are refused.
#[test]
fn an_older_foot_estimate_reads_with_its_slopes_worked_out() {
    use crate::Topic;
    use crate::foot_estimate::{FootEstimate, SIZE_WITHOUT_COS_SIN};
    let mut e = FootEstimate {
        n_legs: 4,
        valid: 1,
        non_slip_foot: 2,
        ..FootEstimate::default()
    };
    e.env.seq = 77;
    e.pitch_slope_rad[1] = 0.2;
    e.roll_slope_rad[3] = -0.1;
    e.map_residual_m[3] = 0.5;
    // SAFETY: a plain-data sample, viewed as its bytes for as long as it is borrowed.
    let bytes = unsafe {
        std::slice::from_raw_parts(
            (&raw const e).cast::<u8>(),
            std::mem::size_of::<FootEstimate>(),
        )
    };
    assert!(SIZE_WITHOUT_COS_SIN < bytes.len());
    let old = <FootEstimate as Topic>::upgrade(&bytes[..SIZE_WITHOUT_COS_SIN]);
    let old = old.unwrap_or_else(|| panic!("the older layout did not read"));
    assert_eq!(
        (
            old.env.seq,
            old.n_legs,
            old.non_slip_foot,
            old.map_residual_m[3]
        ),
        (77, 4, 2, 0.5)
    );
    assert_eq!(old.pitch_slope_cos_sin[1], [0.2f64.cos(), 0.2f64.sin()]);
    assert_eq!(
        old.roll_slope_cos_sin[3],
        [(-0.1f64).cos(), (-0.1f64).sin()]
    );
    assert_eq!(old.pitch_slope_cos_sin[0], [1.0, 0.0]);
    assert!(<FootEstimate as Topic>::upgrade(&bytes[..SIZE_WITHOUT_COS_SIN - 1]).is_none());
    assert!(<FootEstimate as Topic>::upgrade(bytes).is_none());
}

/// Every earlier layout of every topic reads as today's sample: its fields as written, the
/// walk's fields (appended since) at their meaning for a log without them (no drive, the
/// body's position not estimated, not walking); a length that is no layout's is refused.
#[test]
fn the_samples_of_earlier_layouts_read_with_the_fields_appended_since_at_default() {
    use crate::leg_targets::LegTargets;
    use crate::raw_frame::RawFrame;
    use crate::sensor_sample::SensorSample;
    use crate::setpoints::Setpoints;
    fn check<T: Topic + PartialEq>(mut v: T, set: impl Fn(&mut T), old: &dyn Fn(&T) -> bool) {
        set(&mut v);
        let bytes = crate::bytes_of(&v).to_vec();
        let older = T::OLDER;
        assert!(!older.is_empty(), "{}", T::NAME);
        for &len in older {
            let up = T::ID.upgrade(&bytes[..len]);
            let up = up.unwrap_or_else(|| panic!("{} of {len} bytes did not read", T::NAME));
            let back = T::upgrade(&bytes[..len])
                .unwrap_or_else(|| panic!("{} of {len} bytes did not upgrade", T::NAME));
            // The wire's upgrade (by topic id, as the log reader does it) is the same bytes.
            assert_eq!(crate::bytes_of(&back), &up[..], "{}", T::NAME);
            assert!(old(&back), "{} from {len} bytes: {back:?}", T::NAME);
            assert_ne!(back, v, "{}: the appended fields came through", T::NAME);
            assert!(T::ID.upgrade(&bytes[..len - 1]).is_none());
        }
        assert!(
            T::ID.upgrade(&bytes).is_none(),
            "today's layout is no upgrade"
        );
    }
    check(
        RawFrame::default(),
        |f| {
            f.n_legs = 8;
            f.roll_rad = 0.25;
            f.drive_m = 0.1;
            f.has_drive = 1;
            f.truth_valid = 1;
            f.truth_body_position_m = [1.0, 2.0, 3.0];
            f.truth_slip_m[7] = [0.001, 0.0, 0.0];
        },
        // The layout before the drive has neither; the one before the truth has the drive.
        &|f| {
            let drive = (f.drive_m, f.has_drive);
            f.n_legs == 8
                && f.roll_rad == 0.25
                && (drive == (0.0, 0) || drive == (0.1, 1))
                && f.truth_valid == 0
                && f.truth_body_position_m == [0.0; 3]
                && f.truth_slip_m == [[0.0; 3]; crate::MAX_LEGS]
        },
    );
    // A map is 0.5 MB, and the check holds a few on its stack.
    let map = std::thread::Builder::new()
        .stack_size(64 << 20)
        .spawn(|| {
            check(
                crate::terrain_map::TerrainMap::default(),
                |m| {
                    m.nx = 4;
                    m.height_m[3] = 0.5;
                    m.body_position_m = [1.0, 2.0, 3.0];
                    m.pose_valid = 1;
                },
                &|m| {
                    m.nx == 4
                        && m.height_m[3] == 0.5
                        && m.pose_valid == 0
                        && m.body_position_m == [0.0; 3]
                },
            )
        })
        .map(std::thread::JoinHandle::join);
    assert!(matches!(map, Ok(Ok(()))), "the terrain map's check failed");
    check(
        SensorSample::default(),
        |s| {
            s.lost = 3;
            s.roll_rad = -0.5;
            s.position_valid = 1;
            s.body_position_m = [1.0, 2.0, 3.0];
        },
        &|s| {
            s.lost == 3
                && s.roll_rad == -0.5
                && s.position_valid == 0
                && s.body_position_m == [0.0; 3]
        },
    );
    check(
        LegTargets::default(),
        |t| {
            t.plan_id = 9;
            t.refusal = 2;
            t.walk = crate::codes::walk::SLIDE;
            t.step = 4;
        },
        &|t| t.plan_id == 9 && t.refusal == 2 && t.walk == crate::codes::walk::NONE && t.step == 0,
    );
    check(
        Setpoints::default(),
        |s| {
            s.valid = 1;
            s.length_m[15] = 1.5;
            s.drive_m = -0.2;
            s.has_drive = 1;
        },
        &|s| s.valid == 1 && s.length_m[15] == 1.5 && s.drive_m == 0.0 && s.has_drive == 0,
    );
}
