//! Predicted foot slip (report section 4.2, Eq 18-22; leveling-math.md §5), the rigid planar
//! outcome of commanded lengths (Eq 60, §10) and slip limits (section 6, Eq 54-59; §8).

use crate::geometry::{Attitude, Geometry, foot_body, rotation};
use crate::slopes::FootSlope;
use crate::{LegBuf, MAX_LEGS};
use std::f64::consts::{FRAC_PI_2, PI};

/// Predicted slip of every foot relative to the non-slipping foot `j`, vector form: the change
/// of `f_i - f_j` from (attitude `a1`, lengths `l1`) to (`a2`, `l2`), projected on foot `i`'s
/// terrain plane. `slip_m` gets the tangential magnitude, `off_terrain_m` the signed normal
/// part (how far the method would push the foot into (-) or off (+) its plane; zero for
/// `msza-exact`).
#[allow(clippy::too_many_arguments)]
pub fn predicted(
    g: &Geometry,
    n: usize,
    j: usize,
    (a1, l1): (Attitude, &LegBuf),
    (a2, l2): (Attitude, &LegBuf),
    slopes: &[FootSlope; MAX_LEGS],
    slip_m: &mut LegBuf,
    off_terrain_m: &mut LegBuf,
) {
    let (r1, r2) = (rotation(a1), rotation(a2));
    for i in 0..n {
        if i == j {
            slip_m[i] = 0.0;
            off_terrain_m[i] = 0.0;
            continue;
        }
        let before = r1 * (foot_body(g, i, l1[i]) - foot_body(g, j, l1[j]));
        let after = r2 * (foot_body(g, i, l2[i]) - foot_body(g, j, l2[j]));
        let d = after - before;
        let nrm = slopes[i].normal();
        let normal = nrm.dot(&d);
        slip_m[i] = (d - normal * nrm).norm();
        off_terrain_m[i] = normal;
    }
}

/// Eq 20 in closed form for the planar pitch case, angles relative to the slope at foot i:
/// `slip = (l_i' - l_j') sin t2 - (l_i - l_j) sin t1 + W (cos t2 - cos t1)` (signed, along
/// the slope).
pub fn eq20(w: f64, lj: f64, li: f64, lj2: f64, li2: f64, t1: f64, t2: f64) -> f64 {
    (li2 - lj2) * t2.sin() - (li - lj) * t1.sin() + w * (t2.cos() - t1.cos())
}

/// Eq 22 as printed: `(l_i - l_j) sin(t2 - t1) + W (1 - cos(t2 - t1))`. It does not follow
/// from Eq 20 (Table 1: 1.70 cm instead of 1.76 cm); kept only to document the report's slip.
pub fn eq22(w: f64, lj: f64, li: f64, t1: f64, t2: f64) -> f64 {
    (li - lj) * (t2 - t1).sin() + w * (1.0 - (t2 - t1).cos())
}

/// Where a planar two-foot body ends up when commanded lengths `(lj2, li2)` are applied from
/// `(lj, li)` at angle `t1` (relative to the slope): foot j fixed, foot i held on its terrain
/// line (leveling-math.md §10).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarOutcome {
    /// Final body angle relative to the slope, radians.
    pub t2_rad: f64,
    /// Signed slip of foot i along its terrain line, metres.
    pub slip_m: f64,
}

/// Solves `W sin t + (l_j' - l_i') cos t = z` with `z = W sin t1 + (l_j - l_i) cos t1` for the
/// root nearest `t1`, and the slip `y' - y`, `y = W cos t - (l_j - l_i) sin t`.
/// `None` when no body angle reaches the line (lengths incompatible with rigid kinematics).
pub fn planar_outcome(
    w: f64,
    lj: f64,
    li: f64,
    lj2: f64,
    li2: f64,
    t1: f64,
) -> Option<PlanarOutcome> {
    let z = w * t1.sin() + (lj - li) * t1.cos();
    let b = lj2 - li2;
    let r = w.hypot(b);
    if r < crate::EPS || (z / r).abs() > 1.0 {
        return None;
    }
    let phi = b.atan2(w);
    let base = (z / r).asin();
    let wrap = |t: f64| (t + PI).rem_euclid(2.0 * PI) - PI;
    let c1 = wrap(base - phi);
    let c2 = wrap(PI - base - phi);
    let t2 = if (c1 - t1).abs() <= (c2 - t1).abs() {
        c1
    } else {
        c2
    };
    let y1 = w * t1.cos() - (lj - li) * t1.sin();
    let y2 = w * t2.cos() - b * t2.sin();
    Some(PlanarOutcome {
        t2_rad: t2,
        slip_m: y2 - y1,
    })
}

/// Eq 60: resulting tilt `atan((l_2' - l_1') / W)` of a level two-leg walker on flat ground.
pub fn eq60_tilt(w: f64, l1_new: f64, l2_new: f64) -> f64 {
    ((l2_new - l1_new) / w).atan()
}

/// Eq 58 / 59, the report's small-angle bound on the tilt change for slip `c`:
/// `|dt| = c / |l_i - l_j|`; `None` (unbounded) when the lengths are equal, although the
/// `W (1 - cos)` term still slips there.
pub fn small_angle_bound(c: f64, lj: f64, li: f64) -> Option<f64> {
    let a = (li - lj).abs();
    if a < crate::EPS { None } else { Some(c / a) }
}

/// Exact MSZA tilt bound for slip magnitude `c` (leveling-math.md §8): with
/// `slip(t2) = W / cos t2 - z tan t2 - y`, solve `slip = +-c` as
/// `t2 = atan2(z, A) +- acos(W / hypot(A, z))`, `A = y + c`, and return the smallest
/// `|t2 - t1|` on the maneuver's side (`direction` > 0 for increasing angle). `None` when no
/// angle within (-90 deg, 90 deg) reaches the limit.
pub fn exact_bound_planar(
    w: f64,
    lj: f64,
    li: f64,
    t1: f64,
    c: f64,
    direction: f64,
) -> Option<f64> {
    let z = w * t1.sin() + (lj - li) * t1.cos();
    let y = w * t1.cos() - (lj - li) * t1.sin();
    let mut best: Option<f64> = None;
    for cs in [c, -c] {
        let a = y + cs;
        let h = a.hypot(z);
        if h < crate::EPS || (w / h).abs() > 1.0 {
            continue;
        }
        let phi = z.atan2(a);
        let acos = (w / h).acos();
        for t2 in [phi + acos, phi - acos] {
            if t2.abs() >= FRAC_PI_2 {
                continue;
            }
            let d = t2 - t1;
            if d * direction > 0.0 && best.is_none_or(|b| d.abs() < b) {
                best = Some(d.abs());
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq22_disagrees_with_eq20_on_table1() {
        let t2 = 15f64.to_radians();
        // MSZA lengths on flat ground: l_i' - l_j' = W tan t2.
        let s20 = eq20(0.5, 0.5, 0.5, 0.5, 0.5 + 0.5 * t2.tan(), 0.0, t2);
        assert!((s20 * 100.0 - 1.76).abs() < 0.005, "{s20}");
        assert!((eq22(0.5, 0.5, 0.5, 0.0, t2) * 100.0 - 1.70).abs() < 0.005);
    }

    #[test]
    fn planar_outcome_of_msza_lengths_is_the_command() {
        let t2 = 15f64.to_radians();
        let o = planar_outcome(0.5, 0.5, 0.5, 0.5, 0.5 + 0.5 * t2.tan(), 0.0);
        let o = o.unwrap_or(PlanarOutcome {
            t2_rad: f64::NAN,
            slip_m: f64::NAN,
        });
        assert!((o.t2_rad - t2).abs() < 1e-12);
        assert!((o.slip_m - 0.5 * (1.0 / t2.cos() - 1.0)).abs() < 1e-12);
    }

    #[test]
    fn exact_bound_hits_the_limit() {
        // Unequal legs on a slope-relative start angle: the bound's end slips exactly c.
        let (w, lj, li, t1, c) = (0.8, 0.6, 0.9, 0.1, 0.01);
        for dir in [1.0, -1.0] {
            let d = exact_bound_planar(w, lj, li, t1, c, dir).unwrap_or(f64::NAN);
            let t2 = t1 + dir * d;
            let z = w * t1.sin() + (lj - li) * t1.cos();
            let y = w * t1.cos() - (lj - li) * t1.sin();
            let slip = w / t2.cos() - z * t2.tan() - y;
            assert!((slip.abs() - c).abs() < 1e-12, "dir {dir}: slip {slip}");
            // Small-angle bound is of the same size for small c.
            let sa = small_angle_bound(c, lj, li).unwrap_or(f64::NAN);
            assert!((sa - d).abs() / d < 0.2, "{sa} vs {d}");
        }
        assert_eq!(small_angle_bound(0.01, 0.5, 0.5), None);
    }
}
