//! The generators against their definitions: ranges, determinism by seed, gradients against
//! finite differences, and each shape's own figures.

use super::noise::{hash, unit};
use super::*;

const ROUGH: Rough = Rough {
    amplitude_m: 0.08,
    feature_m: 1.5,
    octaves: 4,
};

fn all() -> Vec<Generator> {
    vec![
        Generator::Rough(ROUGH),
        Generator::Slope(Slope {
            along_deg: 20.0,
            across_deg: -10.0,
            rough: ROUGH,
        }),
        Generator::Steps(Steps {
            height_m: 0.15,
            run_m: 0.8,
            first_m: 1.0,
            count: 5,
            edge_m: 0.05,
            rough: Rough {
                amplitude_m: 0.01,
                ..ROUGH
            },
        }),
        Generator::Boulders(Boulders {
            spacing_m: 1.2,
            fill: 0.6,
            radius_m: 0.4,
            height_m: 0.25,
            rough: Rough {
                amplitude_m: 0.02,
                ..ROUGH
            },
        }),
        Generator::CraterRim(CraterRim {
            climb_deg: 25.0,
            climb_length_m: 8.0,
            rim_width_m: 1.5,
            descent_deg: 30.0,
            descent_length_m: 4.0,
            rough: Rough {
                amplitude_m: 0.03,
                ..ROUGH
            },
        }),
    ]
}

/// Points over a 20 m x 20 m square, deterministic.
fn points(n: usize) -> impl Iterator<Item = (f64, f64)> {
    (0..n).map(move |i| {
        let a = unit(hash(7, i as i64, 0));
        let b = unit(hash(7, i as i64, 1));
        (20.0 * a - 10.0, 20.0 * b - 5.0)
    })
}

#[test]
fn rough_noise_stays_within_its_amplitude_and_uses_it() {
    let g = Generated::new(Generator::Rough(ROUGH), 3).unwrap_or_else(|e| panic!("{e}"));
    let mut peak: f64 = 0.0;
    for (x, y) in points(20_000) {
        let h = g.height_at(x, y);
        assert!(h.abs() <= ROUGH.amplitude_m + 1e-12, "{h} at ({x}, {y})");
        peak = peak.max(h.abs());
    }
    // The noise spans a good part of its range (not a flat field).
    assert!(peak > 0.3 * ROUGH.amplitude_m, "peak {peak}");
}

#[test]
fn the_same_seed_gives_the_same_terrain_and_another_seed_another() {
    for generator in all() {
        let a = Generated::new(generator, 11).unwrap_or_else(|e| panic!("{e}"));
        let b = Generated::new(generator, 11).unwrap_or_else(|e| panic!("{e}"));
        let c = Generated::new(generator, 12).unwrap_or_else(|e| panic!("{e}"));
        let mut differs = false;
        for (x, y) in points(500) {
            assert_eq!(a.height_at(x, y).to_bits(), b.height_at(x, y).to_bits());
            differs |= (a.height_at(x, y) - c.height_at(x, y)).abs() > 1e-6;
        }
        assert!(
            differs,
            "{}: seeds 11 and 12 give the same ground",
            generator.name()
        );
    }
}

#[test]
fn gradients_match_finite_differences_everywhere() {
    // Central differences of the height against the analytic gradient, at 2,000 points of
    // every generator: the normal under a foot is the surface's.
    let e = 1e-6;
    for generator in all() {
        let g = Generated::new(generator, 5).unwrap_or_else(|e| panic!("{e}"));
        let mut worst: f64 = 0.0;
        for (x, y) in points(2_000) {
            let (gx, gy) = g.gradient_at(x, y);
            let fx = (g.height_at(x + e, y) - g.height_at(x - e, y)) / (2.0 * e);
            let fy = (g.height_at(x, y + e) - g.height_at(x, y - e)) / (2.0 * e);
            worst = worst.max((gx - fx).abs()).max((gy - fy).abs());
        }
        assert!(
            worst < 1e-5,
            "{}: gradient off by {worst}",
            generator.name()
        );
        // The height alone is the full evaluation's, bit for bit.
        for (x, y) in points(200) {
            let full = g.generator().eval(g.seed(), x, y).0;
            assert_eq!(
                g.height_at(x, y).to_bits(),
                full.to_bits(),
                "{}",
                generator.name()
            );
        }
        // The normal is the gradient's, unit and up.
        let n = g.normal_at(0.3, 0.7);
        let (gx, gy) = g.gradient_at(0.3, 0.7);
        assert!((n.norm() - 1.0).abs() < 1e-12 && n.z > 0.0);
        assert!((n.x / n.z + gx).abs() < 1e-12 && (n.y / n.z + gy).abs() < 1e-12);
    }
}

#[test]
fn a_slope_rises_at_its_angles_under_its_roughness() {
    let s = Slope {
        along_deg: 20.0,
        across_deg: -10.0,
        rough: Rough::NONE,
    };
    let g = Generated::new(Generator::Slope(s), 0).unwrap_or_else(|e| panic!("{e}"));
    assert!((g.height_at(0.0, 1.0) - 20f64.to_radians().tan()).abs() < 1e-12);
    assert!((g.height_at(1.0, 0.0) + 10f64.to_radians().tan()).abs() < 1e-12);
    // With roughness, the mean slope over 40 m is still the incline's.
    let g = Generated::new(Generator::Slope(Slope { rough: ROUGH, ..s }), 0)
        .unwrap_or_else(|e| panic!("{e}"));
    let rise = (g.height_at(0.0, 40.0) - g.height_at(0.0, 0.0)) / 40.0;
    assert!((rise - 20f64.to_radians().tan()).abs() < 2.0 * ROUGH.amplitude_m / 40.0 + 1e-12);
}

#[test]
fn steps_rise_by_their_risers_and_stop_after_the_last() {
    let s = Steps {
        height_m: 0.2,
        run_m: 0.5,
        first_m: 1.0,
        count: 3,
        edge_m: 0.04,
        rough: Rough::NONE,
    };
    let g = Generated::new(Generator::Steps(s), 0).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(g.height_at(0.0, 0.99), 0.0);
    // Mid-tread of the k-th step: k risers up, flat.
    for k in 1..=3 {
        let y = 1.0 + (k as f64 - 1.0) * 0.5 + 0.3;
        assert!(
            (g.height_at(2.0, y) - 0.2 * k as f64).abs() < 1e-12,
            "step {k}"
        );
        assert_eq!(g.gradient_at(2.0, y), (0.0, 0.0));
    }
    assert!((g.height_at(0.0, 50.0) - 0.6).abs() < 1e-12);
    // Halfway up a riser the ramp is at its steepest: 1.875 x height / edge.
    let (_, gy) = g.gradient_at(0.0, 1.02);
    assert!((gy - 1.875 * 0.2 / 0.04).abs() < 1e-9, "{gy}");
    // Going down.
    let down = Generated::new(
        Generator::Steps(Steps {
            height_m: -0.1,
            ..s
        }),
        0,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert!((down.height_at(0.0, 50.0) + 0.3).abs() < 1e-12);
}

#[test]
fn boulders_stand_on_the_ground_within_their_bounds() {
    let b = Boulders {
        spacing_m: 1.0,
        fill: 1.0,
        radius_m: 0.3,
        height_m: 0.2,
        rough: Rough::NONE,
    };
    let g = Generated::new(Generator::Boulders(b), 9).unwrap_or_else(|e| panic!("{e}"));
    let (mut top, mut ground) = (0.0f64, 0usize);
    for (x, y) in points(20_000) {
        let h = g.height_at(x, y);
        assert!((0.0..=0.2 + 1e-12).contains(&h), "{h}");
        top = top.max(h);
        ground += usize::from(h == 0.0);
    }
    // Every cell has one, each at least 0.6 of the height at its centre; between them the
    // ground (a disc of at most 0.3 m in a 1 m cell covers under 29 % of it).
    assert!(top > 0.12, "top {top}");
    assert!(ground > 20_000 * 6 / 10, "{ground} points on the ground");
    let none = Generated::new(Generator::Boulders(Boulders { fill: 0.0, ..b }), 9)
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(points(1000).all(|(x, y)| none.height_at(x, y) == 0.0));
}

#[test]
fn a_crater_rim_climbs_crests_and_descends_to_its_floor() {
    let c = CraterRim {
        climb_deg: 25.0,
        climb_length_m: 8.0,
        rim_width_m: 2.0,
        descent_deg: 30.0,
        descent_length_m: 4.0,
        rough: Rough::NONE,
    };
    let g = Generated::new(Generator::CraterRim(c), 0).unwrap_or_else(|e| panic!("{e}"));
    let (up, down) = (25f64.to_radians().tan(), 30f64.to_radians().tan());
    assert_eq!(g.height_at(0.0, -1.0), 0.0);
    assert!((g.gradient_at(0.0, 4.0).1 - up).abs() < 1e-12);
    assert!((g.gradient_at(0.0, 11.0).1 + down).abs() < 1e-12);
    // The crest is where the slope crosses zero, inside the rim; the heights are the
    // slopes' integrals: the ease (0.25 up), the climb to the rim, half the rim each way.
    let crest_y = 7.0 + 2.0 * up / (up + down);
    assert!(g.gradient_at(0.0, crest_y).1.abs() < 1e-12);
    let at_rim0 = 0.25 * up + 7.0 * up;
    assert!((g.height_at(0.0, 7.0) - at_rim0).abs() < 1e-12);
    let floor = at_rim0 + 0.5 * (up - down) * 2.0 - 4.0 * down - 0.25 * down;
    assert!(
        (g.height_at(0.0, 30.0) - floor).abs() < 1e-12,
        "{}",
        g.height_at(0.0, 30.0)
    );
    assert_eq!(g.gradient_at(0.0, 30.0).1, 0.0);
}

#[test]
fn parameters_out_of_range_are_refused_by_name() {
    let bad = Generator::Rough(Rough {
        amplitude_m: 0.9,
        ..ROUGH
    });
    let e = Generated::new(bad, 0).err();
    assert_eq!(
        e.map(|e| (e.name, e.value)),
        Some(("amplitude_m", 0.9)),
        "amplitude"
    );
    let wide = Generator::Boulders(Boulders {
        spacing_m: 1.0,
        fill: 0.5,
        radius_m: 0.6,
        height_m: 0.2,
        rough: ROUGH,
    });
    assert_eq!(
        Generated::new(wide, 0).err().map(|e| e.name),
        Some("radius_m")
    );
    let nan = Generator::Slope(Slope {
        along_deg: f64::NAN,
        across_deg: 0.0,
        rough: ROUGH,
    });
    assert_eq!(
        Generated::new(nan, 0).err().map(|e| e.name),
        Some("along_deg")
    );
    // The benchmarks' ranges are inside: roughness to 0.15 m, slopes to 0.4 rad and Dante's
    // 30 deg, steps of 0.05-0.25 m.
    for (name, v) in [
        ("amplitude_m", 0.15),
        ("along_deg", 30.0),
        ("across_deg", 0.4f64.to_degrees()),
        ("height_m", 0.25),
        ("height_m", 0.05),
    ] {
        assert_eq!(check(name, v), Ok(v));
    }
}

#[test]
fn every_kind_sets_exactly_its_parameters_and_refuses_the_rest() {
    for &kind in GeneratorKind::ALL {
        let mut g = Generator::defaults(kind);
        assert_eq!(g.kind(), kind);
        assert!(g.checked().is_ok(), "{kind}'s defaults are out of range");
        let keys: Vec<&str> = g.params().iter().map(|p| p.0).collect();
        assert_eq!(keys, kind.params());
        for key in kind.params() {
            // Every key of the kind is in the range table.
            assert!(RANGES.iter().any(|r| r.0 == *key), "{key}");
            g.set(key, 2.0).unwrap_or_else(|e| panic!("{e}"));
            assert!(g.params().contains(&(key, 2.0)), "{kind} {key}");
        }
        for (key, ..) in RANGES {
            if !kind.params().contains(key) {
                assert!(
                    matches!(g.set(key, 1.0), Err(SetError::Unknown { .. })),
                    "{kind} took {key}"
                );
            }
        }
    }
    let mut g = Generator::defaults(GeneratorKind::Rough);
    assert!(matches!(
        g.set("octaves", 2.5),
        Err(SetError::NotWhole { .. })
    ));
    assert!(matches!(
        g.set("octaves", -1.0),
        Err(SetError::NotWhole { .. })
    ));
    let e = g.set("height_m", 0.1).err().map(|e| e.to_string());
    assert_eq!(
        e.as_deref(),
        Some(
            "height_m is not a parameter of generator rough (its parameters: amplitude_m, feature_m, octaves)"
        )
    );
}
