//! The z-axes attitude control methods: leg length changes for a body rotation from the
//! stance's attitude to a target attitude (leveling-math.md §2-§4).

use crate::LegBuf;
use crate::geometry::{Attitude, Geometry, Maneuver, foot_body, rotation};
use crate::slopes::{Dir, Slopes};
use nalgebra::Vector3;

/// Below this `cos` of the final angle to the local slope the body is ~90 deg from the slope:
/// an input error, not a number to divide by.
pub const MIN_COS: f64 = 1e-6;

minslip_names::named! {
    /// A leveling method (in the report's order).
    #[derive(Default)]
    pub enum Method: "leveling method" {
        /// Simple z-axes, Eq 1-3 (small-angle).
        Sza = "sza",
        /// Iso-altitude z-axes, Eq 4-8.
        Iaza = "iaza",
        /// Minimum-slip z-axes, planar formulas superposed, Eq 9-17, 31-39, 43-45.
        #[default]
        Msza = "msza",
        /// Minimum-slip, closed-form 3-D (leveling-math.md §4, the project's addition).
        MszaExact = "msza-exact",
    }
}

impl Method {
    /// Whether the method presumes a non-slipping foot and leaves the altitude free (MSZA).
    pub fn is_minimum_slip(self) -> bool {
        matches!(self, Method::Msza | Method::MszaExact)
    }
}

/// Why a method could not compute length changes.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum MethodError {
    /// The final body attitude is ~90 deg from the local slope at a foot (cos t2 ~ 0).
    #[error(
        "leg {leg}: the target attitude is about 90 deg from the local slope (cos = {cos:.2e})"
    )]
    TiltTooSteep {
        /// Leg index.
        leg: usize,
        /// The offending cosine.
        cos: f64,
    },
}

/// SZA, Eq 3: `dl_i = y_i sin(dtheta) - x_i sin(dgamma)` (small-angle; lands near, not at,
/// the target).
pub fn sza(m: &Maneuver<'_>, out: &mut LegBuf) {
    let (g, stance, target) = (m.geometry, m.stance, m.target);
    let st = (target.pitch_rad - stance.attitude.pitch_rad).sin();
    let sg = (target.roll_rad - stance.attitude.roll_rad).sin();
    for (i, leg) in g.legs().iter().enumerate().take(stance.n) {
        out[i] = leg.y_m * st - leg.x_m * sg;
    }
}

/// IAZA, Eq 6-8, with `z_1i = -l_i` (the foot's body-frame z, negative) and `dl_i = -dz_i`
/// (leveling-math.md §3 fixes the report's mixed sign conventions).
pub fn iaza(m: &Maneuver<'_>, out: &mut LegBuf) -> Result<(), MethodError> {
    let (g, stance) = (m.geometry, m.stance);
    let [(s1, c1), (s2, c2), (sg1, cg1), (sg2, cg2)] = m.sin_cos();
    for (i, leg) in g.legs().iter().enumerate().take(stance.n) {
        if c2 < MIN_COS || cg2 < MIN_COS {
            return Err(MethodError::TiltTooSteep {
                leg: i,
                cos: c2.min(cg2),
            });
        }
        let z1 = -stance.length_m[i];
        // Eq 6 (pitch) and Eq 7 (roll), superposed by Eq 8.
        let dz_theta = (z1 * (c1 - c2) + leg.y_m * (s1 - s2)) / c2;
        let dz_gamma = (z1 * (cg1 - cg2) - leg.x_m * (sg1 - sg2)) / cg2;
        out[i] = -(dz_theta + dz_gamma);
    }
    Ok(())
}

/// `angle - slope` as a direction, from the angle's sine/cosine and the slope's direction.
fn relative(s: f64, c: f64, slope: Dir) -> (f64, f64) {
    (s * slope.cos - c * slope.sin, c * slope.cos + s * slope.sin)
}

/// Eq 17 (pitch, `sign = +1`) and Eq 39 (roll, `sign = -1`):
/// `Lambda = [l_j (cos t1 - cos t2) + l_i (cos t2 - cos t1) + sign W (sin t1 - sin t2)] / cos t2`,
/// with `dl_j - dl_i = Lambda` (Eq 16, 38). Angles are relative to the local slope
/// (Eq 10-11, 32-33), given as (sin, cos).
pub fn lambda_planar(w: f64, lj: f64, li: f64, t1: (f64, f64), t2: (f64, f64), sign: f64) -> f64 {
    let ((s1, c1), (s2, c2)) = (t1, t2);
    (lj * (c1 - c2) + li * (c2 - c1) + sign * w * (s1 - s2)) / c2
}

/// MSZA by superposition (Eq 43-45): `dl_i = dl_j - Lambda_i(pitch) - Lambda_i(roll)` with
/// `dl_j = 0`; [`crate::altitude`] then shifts all legs. Feet in the air are moved the same way,
/// on the slope their entry in `slopes` presumes.
pub fn msza(m: &Maneuver, j: usize, slopes: &Slopes, out: &mut LegBuf) -> Result<(), MethodError> {
    let (g, stance) = (m.geometry, m.stance);
    let [(s1, c1), (s2, c2), (sg1, cg1), (sg2, cg2)] = m.sin_cos();
    let (lj, hj) = (stance.length_m[j], g.hip(j));
    for i in 0..stance.n {
        if i == j {
            out[i] = 0.0;
            continue;
        }
        let (li, hi) = (stance.length_m[i], g.hip(i));
        let sl = &slopes[i];
        let (t1, t2) = (relative(s1, c1, sl.pitch), relative(s2, c2, sl.pitch));
        let (g1, g2) = (relative(sg1, cg1, sl.roll), relative(sg2, cg2, sl.roll));
        if t2.1 < MIN_COS || g2.1 < MIN_COS {
            return Err(MethodError::TiltTooSteep {
                leg: i,
                cos: t2.1.min(g2.1),
            });
        }
        let lp = lambda_planar(hi.y - hj.y, lj, li, t1, t2, 1.0);
        let lr = lambda_planar(hi.x - hj.x, lj, li, g1, g2, -1.0);
        out[i] = -(lp + lr);
    }
    Ok(())
}

/// MSZA, closed-form 3-D (leveling-math.md §4): with local normal `n_i`, `d = h_i - h_j`,
/// foot `i` stays on its plane iff
/// `(l_j' - l_i') = [n_i.R1 (d + (l_j - l_i) e_z) - n_i.R2 d] / (n_i.R2 e_z)`.
/// Output as for [`msza`]: `dl_i` with `dl_j = 0`.
pub fn msza_exact(
    m: &Maneuver,
    j: usize,
    slopes: &Slopes,
    out: &mut LegBuf,
) -> Result<(), MethodError> {
    let (g, stance, target) = (m.geometry, m.stance, m.target);
    let r1 = rotation(stance.attitude);
    let r2 = rotation(target);
    let lj = stance.length_m[j];
    let hj = g.hip(j);
    for i in 0..stance.n {
        if i == j {
            out[i] = 0.0;
            continue;
        }
        let n = slopes[i].normal();
        let d = g.hip(i) - hj;
        let li = stance.length_m[i];
        let n1 = r1.tr_mul(&n);
        let n2 = r2.tr_mul(&n);
        let den = n2.z;
        if den < MIN_COS {
            return Err(MethodError::TiltTooSteep { leg: i, cos: den });
        }
        let a = d + Vector3::new(0.0, 0.0, lj - li);
        let new_diff = (n1.dot(&a) - n2.dot(&d)) / den;
        // dl_j - dl_i = new_diff - (l_j - l_i), dl_j = 0.
        out[i] = -(new_diff - (lj - li));
    }
    Ok(())
}

/// Ground-frame position of foot `i` relative to foot `j` for lengths `l` at attitude `a`.
pub fn relative_foot(g: &Geometry, a: Attitude, l: &LegBuf, i: usize, j: usize) -> Vector3<f64> {
    rotation(a) * (foot_body(g, i, l[i]) - foot_body(g, j, l[j]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::MAX_LEGS;
    use crate::geometry::{Leg, Stance};
    use crate::slopes::FootSlope;

    fn planar2() -> Geometry {
        let leg = |name: &str, y_m| Leg::new(name, (0.0, y_m), (0.1, 1.0));
        Geometry::new(vec![leg("left", 0.25), leg("right", -0.25)])
            .unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn sza_and_iaza_on_table1_walker() {
        let g = planar2();
        let st = Stance::uniform(&[0.5, 0.5], Attitude::default());
        let target = Attitude::from_deg(15.0, 0.0);
        let mut dl = [0.0; MAX_LEGS];
        let m = Maneuver {
            geometry: &g,
            stance: &st,
            target,
        };
        sza(&m, &mut dl);
        assert!((dl[0] - dl[1] - 0.5 * 15f64.to_radians().sin()).abs() < 1e-12);
        iaza(&m, &mut dl).unwrap_or_else(|e| panic!("{e}"));
        assert!((dl[0] - dl[1] - 0.5 * 15f64.to_radians().tan()).abs() < 1e-12);
        // IAZA keeps the body reference point at constant height above both feet.
        let t = 15f64.to_radians();
        for (i, y) in [(0, 0.25), (1, -0.25)] {
            let z2 = -(0.5 + dl[i]);
            assert!((y * t.sin() + z2 * t.cos() - (-0.5)).abs() < 1e-12);
        }
    }

    #[test]
    fn msza_exact_keeps_every_foot_on_its_plane() {
        let leg = |x_m, y_m| Leg::new(format!("{x_m},{y_m}"), (x_m, y_m), (0.1, 2.0));
        let g = Geometry::new(vec![
            leg(0.6, 0.4),
            leg(0.6, -0.4),
            leg(-0.6, 0.4),
            leg(-0.6, -0.4),
        ])
        .unwrap_or_else(|e| panic!("{e}"));
        let st = Stance::uniform(&[0.9, 1.0, 1.1, 0.95], Attitude::from_deg(4.0, -3.0));
        let mut slopes = [FootSlope::default(); MAX_LEGS];
        for (i, s) in slopes.iter_mut().enumerate().take(4) {
            s.pitch = Dir::from_tan(0.1 * i as f64);
            s.roll = Dir::from_tan(-0.05 * i as f64);
        }
        let target = Attitude::from_deg(-6.0, 5.0);
        let mut dl = [0.0; MAX_LEGS];
        let m = Maneuver {
            geometry: &g,
            stance: &st,
            target,
        };
        msza_exact(&m, 1, &slopes, &mut dl).unwrap_or_else(|e| panic!("{e}"));
        let mut l2 = st.length_m;
        for i in 0..4 {
            l2[i] += dl[i];
        }
        for i in 0..4 {
            let before = relative_foot(&g, st.attitude, &st.length_m, i, 1);
            let after = relative_foot(&g, target, &l2, i, 1);
            assert!(
                slopes[i].normal().dot(&(after - before)).abs() < 1e-12,
                "foot {i} left its plane"
            );
        }
    }

    #[test]
    fn steep_target_is_an_error_not_a_number() {
        let g = planar2();
        let st = Stance::uniform(&[0.5, 0.5], Attitude::default());
        let mut slopes = [FootSlope::default(); MAX_LEGS];
        slopes[1].pitch = Dir::from_tan(-1e9);
        let mut dl = [0.0; MAX_LEGS];
        let m = Maneuver {
            geometry: &g,
            stance: &st,
            target: Attitude {
                pitch_rad: std::f64::consts::FRAC_PI_2,
                roll_rad: 0.0,
            },
        };
        let r = msza(&m, 0, &slopes, &mut dl);
        assert!(matches!(r, Err(MethodError::TiltTooSteep { leg: 1, .. })));
    }
}
