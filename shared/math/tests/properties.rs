//! Property tests of the leveling math: Eq 26 (the fixed foot does not matter on a constant
//! slope), msza-exact = planar formulas in planar cases, IAZA = MSZA on flat ground, and no
//! NaN for any finite valid input.

use minslip_math::geometry::Leg;
use minslip_math::nonslip::Strategy;
use minslip_math::slopes::SlopeContext;
use minslip_math::terrain::{LEVEL, Plane};
use minslip_math::{
    Attitude, Geometry, MAX_LEGS, Method, Plan, PlanError, Problem, SlopeSource, SolverConfig,
    Stance, Terrain, rotation, solve,
};
use nalgebra::Vector3;
use proptest::prelude::*;

fn geometry(hips: &[(f64, f64)]) -> Geometry {
    let legs = hips
        .iter()
        .enumerate()
        .map(|(i, &hip)| Leg::new(format!("leg{i}"), hip, (0.02, 6.0)))
        .collect();
    Geometry::new(legs).unwrap_or_else(|e| panic!("{e}"))
}

/// Lengths putting every foot on `plane` (through the origin) with the body at `a`, leg 0
/// being `l0` long.
fn lengths_on_plane(g: &Geometry, a: Attitude, plane: &Plane, l0: f64) -> Vec<f64> {
    let r = rotation(a);
    let n = plane.normal;
    let down = (r * Vector3::z()).dot(&n);
    let c = (r * g.hip(0)).dot(&n) - l0 * down;
    (0..g.len())
        .map(|i| ((r * g.hip(i)).dot(&n) - c) / down)
        .collect()
}

fn ctx<'a>(source: SlopeSource, terrain: Option<&'a Terrain>) -> SlopeContext<'a> {
    SlopeContext {
        source,
        terrain,
        body_position_m: Vector3::zeros(),
        degenerate_tol_m: 1e-3,
    }
}

fn targets(
    g: &Geometry,
    st: &Stance,
    to: Attitude,
    cfg: &SolverConfig,
    c: &SlopeContext<'_>,
    j: usize,
) -> Option<Vec<f64>> {
    solve(&Problem::new(g, st, to, cfg, c), Some(j))
        .ok()
        .map(|p| p.target_m[..st.n].to_vec())
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Eq 26: three (or more) feet on one constant slope, planar pitch: the commanded lengths
    /// do not depend on which foot is presumed fixed, for both MSZA forms and both slope sources.
    #[test]
    fn constant_slope_fixed_foot_does_not_matter(
        ys in prop::collection::vec(-1.5f64..1.5, 3..6),
        slope_deg in -30.0f64..30.0,
        from_deg in -20.0f64..20.0,
        to_deg in -25.0f64..25.0,
    ) {
        let mut ys = ys;
        ys.sort_by(f64::total_cmp);
        prop_assume!(ys.windows(2).all(|w| w[1] - w[0] > 0.05));
        let hips: Vec<(f64, f64)> = ys.iter().map(|&y| (0.0, y)).collect();
        let g = geometry(&hips);
        let plane = Plane::from_slopes(Vector3::zeros(), slope_deg.to_radians(), 0.0).unwrap_or(LEVEL);
        let a1 = Attitude::from_deg(from_deg, 0.0);
        let ls = lengths_on_plane(&g, a1, &plane, 2.0);
        prop_assume!(ls.iter().all(|l| *l > 0.3 && *l < 5.0));
        let st = Stance::uniform(&ls, a1);
        let terrain = Terrain::Plane(plane);
        for method in [Method::Msza, Method::MszaExact] {
            for source in [SlopeSource::FootPositions, SlopeSource::TerrainMap] {
                let cfg = SolverConfig { method, ..SolverConfig::default() };
                let c = ctx(source, Some(&terrain));
                let first = targets(&g, &st, Attitude::from_deg(to_deg, 0.0), &cfg, &c, 0);
                prop_assume!(first.is_some());
                let first = first.unwrap_or_default();
                for j in 1..g.len() {
                    let other = targets(&g, &st, Attitude::from_deg(to_deg, 0.0), &cfg, &c, j).unwrap_or_default();
                    prop_assert!(close(&first, &other, 1e-9), "{:?} {:?} j={j}: {first:?} vs {other:?}", method, source);
                }
            }
        }
    }

    /// msza-exact equals the planar formulas (Eq 17 / Eq 39) in planar cases, any per-foot slopes.
    #[test]
    fn exact_equals_planar_in_planar_cases(
        ws in prop::collection::vec(-1.5f64..1.5, 2..6),
        slopes in prop::collection::vec(-25.0f64..25.0, 6),
        ls in prop::collection::vec(0.4f64..1.6, 6),
        from_deg in -20.0f64..20.0,
        to_deg in -25.0f64..25.0,
        roll_plane in any::<bool>(),
        j in 0usize..6,
    ) {
        let n = ws.len();
        let j = j % n;
        let hips: Vec<(f64, f64)> = ws.iter().map(|&w| if roll_plane { (w, 0.0) } else { (0.0, w) }).collect();
        let g = geometry(&hips);
        let planes: Vec<Plane> = slopes[..n].iter().map(|s| {
            let s = s.to_radians();
            let (p, r) = if roll_plane { (0.0, s) } else { (s, 0.0) };
            Plane::from_slopes(Vector3::zeros(), p, r).unwrap_or(LEVEL)
        }).collect();
        let terrain = Terrain::PerFoot(planes);
        let att = |d: f64| if roll_plane { Attitude::from_deg(0.0, d) } else { Attitude::from_deg(d, 0.0) };
        let st = Stance::uniform(&ls[..n], att(from_deg));
        let c = ctx(SlopeSource::TerrainMap, Some(&terrain));
        let planar = targets(&g, &st, att(to_deg), &SolverConfig { method: Method::Msza, ..SolverConfig::default() }, &c, j);
        let exact = targets(&g, &st, att(to_deg), &SolverConfig { method: Method::MszaExact, ..SolverConfig::default() }, &c, j);
        prop_assert_eq!(planar.is_some(), exact.is_some());
        if let (Some(p), Some(e)) = (planar, exact) {
            prop_assert!(close(&p, &e, 1e-9), "{p:?} vs {e:?}");
        }
    }

    /// IAZA equals MSZA on flat ground (report section 7): the same relative length changes,
    /// in 3-D with pitch and roll together.
    #[test]
    fn iaza_equals_msza_on_flat_ground(
        hips in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 3..8),
        from in (-15.0f64..15.0, -15.0f64..15.0),
        to in (-20.0f64..20.0, -20.0f64..20.0),
        j in 0usize..8,
    ) {
        let g = geometry(&hips);
        let j = j % g.len();
        let a1 = Attitude::from_deg(from.0, from.1);
        let ls = lengths_on_plane(&g, a1, &LEVEL, 1.5);
        prop_assume!(ls.iter().all(|l| *l > 0.2 && *l < 5.0));
        let st = Stance::uniform(&ls, a1);
        let terrain = Terrain::Plane(LEVEL);
        let to = Attitude::from_deg(to.0, to.1);
        for source in [SlopeSource::TerrainMap, SlopeSource::FootPositions, SlopeSource::FootLine] {
            let c = ctx(source, Some(&terrain));
            let i = targets(&g, &st, to, &SolverConfig { method: Method::Iaza, ..SolverConfig::default() }, &c, j);
            let m = targets(&g, &st, to, &SolverConfig { method: Method::Msza, ..SolverConfig::default() }, &c, j);
            if let (Some(i), Some(m)) = (i, m) {
                let di: Vec<f64> = i.iter().map(|v| v - i[j]).collect();
                let dm: Vec<f64> = m.iter().map(|v| v - m[j]).collect();
                prop_assert!(close(&di, &dm, 1e-9), "{source:?}: {di:?} vs {dm:?}");
            }
        }
    }

    /// No NaN ever leaves the crate: any finite valid input gives finite output or an error.
    #[test]
    fn no_nan_for_finite_valid_input(
        hips in prop::collection::vec((-2.0f64..2.0, -2.0f64..2.0), 1..MAX_LEGS),
        ls in prop::collection::vec(0.05f64..5.9, MAX_LEGS),
        forces in prop::collection::vec(0.0f64..2000.0, MAX_LEGS),
        contact in prop::collection::vec(any::<bool>(), MAX_LEGS),
        from in (-89.0f64..89.0, -89.0f64..89.0),
        to in (-89.0f64..89.0, -89.0f64..89.0),
        method in 0usize..4,
        strategy in 0usize..4,
        source in 0usize..4,
        slope in (-60.0f64..60.0, -60.0f64..60.0),
    ) {
        let g = geometry(&hips);
        let n = g.len();
        let mut st = Stance::uniform(&ls[..n], Attitude::from_deg(from.0, from.1));
        st.normal_force_n[..n].copy_from_slice(&forces[..n]);
        st.contact[..n].copy_from_slice(&contact[..n]);
        let terrain = Terrain::Plane(Plane::from_slopes(Vector3::zeros(), slope.0.to_radians(), slope.1.to_radians()).unwrap_or(LEVEL));
        let sources = [SlopeSource::FootPositions, SlopeSource::FootLine, SlopeSource::TerrainMap, SlopeSource::LeastSquares];
        let cfg = SolverConfig { method: Method::ALL[method], strategy: Strategy::ALL[strategy], ..SolverConfig::default() };
        let c = ctx(sources[source], Some(&terrain));
        if let Ok(p) = solve(&Problem::new(&g, &st, Attitude::from_deg(to.0, to.1), &cfg, &c), None) {
            for i in 0..n {
                prop_assert!(p.target_m[i].is_finite() && p.predicted_slip_m[i].is_finite() && p.off_terrain_m[i].is_finite());
                prop_assert!(p.slopes[i].pitch.angle().is_finite() && p.slopes[i].roll.angle().is_finite());
            }
            prop_assert!(p.non_slip_foot < n && st.contact[p.non_slip_foot]);
        }
    }
}

/// Every method's plan pitching `st` by `deg` with foot 0 fixed, slopes from foot positions.
fn pitch_with_every_method(
    g: &Geometry,
    st: &Stance,
    deg: f64,
) -> Vec<(Method, Result<Plan, PlanError>)> {
    let c = ctx(SlopeSource::FootPositions, None);
    let target = Attitude::from_deg(deg, 0.0);
    Method::ALL
        .iter()
        .map(|&method| {
            let cfg = SolverConfig {
                method,
                ..SolverConfig::default()
            };
            (
                method,
                solve(&Problem::new(g, st, target, &cfg, &c), Some(0)),
            )
        })
        .collect()
}

#[test]
fn degenerate_equal_hip_y_gives_finite_sensible_lengths() {
    // Two hips on the same y (side by side along x): pitching cannot use Eq 9 between them.
    let g = geometry(&[(0.5, 0.0), (-0.5, 0.0), (0.0, 0.6)]);
    let st = Stance::uniform(&[1.0, 1.0, 1.0], Attitude::default());
    for (method, p) in pitch_with_every_method(&g, &st, 8.0) {
        let p = p.unwrap_or_else(|e| panic!("{}: {e}", method.as_str()));
        assert!(p.target_m[..3].iter().all(|l| l.is_finite()));
        // The two equal-y legs keep equal lengths; the left leg extends by about y tan(8 deg).
        assert!(
            (p.target_m[0] - p.target_m[1]).abs() < 1e-12,
            "{}",
            method.as_str()
        );
        let d = p.target_m[2] - p.target_m[0];
        assert!(
            (d - 0.6 * 8f64.to_radians().tan()).abs() < 0.6 * 0.02,
            "{}: {d}",
            method.as_str()
        );
    }
    // A two-leg walker whose hips share y, asked to pitch: both legs stay equal, finite.
    let g = geometry(&[(0.5, 0.0), (-0.5, 0.0)]);
    let st = Stance::uniform(&[1.0, 1.0], Attitude::default());
    for (method, p) in pitch_with_every_method(&g, &st, 10.0) {
        let p = p.unwrap_or_else(|e| panic!("{}: {e}", method.as_str()));
        assert!((p.target_m[0] - p.target_m[1]).abs() < 1e-12 && p.target_m[0].is_finite());
    }
}

/// A pitch maneuver of a four-legged walker on a 15 deg incline (slopes known from the terrain)
/// split under a 5 mm slip limit: `split_given` with the slopes `split` works out itself gives
/// the very same steps; with the level slopes a foot-line estimate of a flat patch would give,
/// the split predicts other slip and takes another number of steps, so the slopes it is
/// given are the ones it uses.
#[test]
fn a_split_uses_the_slopes_it_is_given() {
    use minslip_math::nonslip::Choice;
    use minslip_math::plan::{split, split_given};
    use minslip_math::slopes::FootSlope;
    let g = geometry(&[(1.0, 0.6), (1.0, -0.6), (-1.0, 0.6), (-1.0, -0.6)]);
    let plane = Plane::from_slopes(Vector3::zeros(), 15f64.to_radians(), 0.0).unwrap_or(LEVEL);
    let a1 = Attitude::from_deg(0.0, 0.0);
    let st = Stance::uniform(&lengths_on_plane(&g, a1, &plane, 1.2), a1);
    let terrain = Terrain::Plane(plane);
    let c = ctx(SlopeSource::TerrainMap, Some(&terrain));
    let cfg = SolverConfig::default();
    let p = Problem::new(&g, &st, Attitude::from_deg(12.0, 0.0), &cfg, &c);
    let limit = 0.005;
    let own = split(&p, Some(0), limit).unwrap_or_else(|e| panic!("{e}"));
    assert!(own.count > 1, "the limit splits the maneuver: {own:?}");
    let choice = Choice {
        foot: 0,
        fallback: false,
    };
    let same = split_given(&p, choice, &p.slopes(0), limit).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(same, own);
    let level = [FootSlope::default(); MAX_LEGS];
    let flat = split_given(&p, choice, &level, limit).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(flat.end[flat.count - 1], Attitude::from_deg(12.0, 0.0));
    assert!(
        flat.count != own.count || flat.max_slip_m[0] != own.max_slip_m[0],
        "level slopes predict other slip: {flat:?} vs {own:?}"
    );
    assert!(
        flat.max_slip_m[..flat.count]
            .iter()
            .all(|s| *s <= limit + 1e-12)
    );
    // A foot the walker does not have is refused, not indexed.
    let far = Choice {
        foot: 9,
        fallback: false,
    };
    assert!(matches!(
        split_given(&p, far, &level, limit),
        Err(PlanError::NoSuchFoot { foot: 9, legs: 4 })
    ));
}
