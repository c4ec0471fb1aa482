//! Local terrain slope at each foot (leveling-math.md §4; report Eq 9 and Eq 31).
//!
//! A slope is kept as a unit direction `(cos, sin)` of its angle rather than the angle, so the
//! per-tick path needs one square root per foot and axis instead of `atan` plus `sin`/`cos`.
//! Slopes are in the ground frame (gravity-aligned, yaw-aligned with the body): the pitch
//! slope `theta_F` rises along +y, the roll slope `gamma_F` is `atan(-dz/dx)` (Eq 31's sign).

use crate::geometry::{Geometry, Stance, foot_body, rotation};
use crate::terrain::Terrain;
use crate::{EPS, MAX_LEGS};
use nalgebra::Vector3;

/// The unit direction of an angle: `(cos a, sin a)` with `cos >= 0` (|a| <= 90 deg).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dir {
    /// Cosine of the angle.
    pub cos: f64,
    /// Sine of the angle.
    pub sin: f64,
}

impl Dir {
    /// Level: angle zero.
    pub const LEVEL: Dir = Dir { cos: 1.0, sin: 0.0 };

    /// The angle `atan(rise / run)` from a rise over a run with `run > 0`.
    pub fn from_rise_run(rise: f64, run: f64) -> Dir {
        let h = rise.hypot(run);
        if h < EPS || !h.is_finite() {
            return Dir::LEVEL;
        }
        Dir {
            cos: run / h,
            sin: rise / h,
        }
    }

    /// The angle `atan(t)`.
    pub fn from_tan(t: f64) -> Dir {
        Dir::from_rise_run(t, 1.0)
    }

    /// The angle, radians.
    pub fn angle(self) -> f64 {
        self.sin.atan2(self.cos)
    }

    /// `tan` of the angle.
    pub fn tan(self) -> f64 {
        self.sin / self.cos
    }
}

minslip_names::named! {
    /// Where a foot's slope came from.
    #[derive(Default)]
    pub enum SlopeOrigin: "slope origin" {
        /// Relative foot positions, Eq 9 / Eq 31.
        FootPositions = "foot-positions",
        /// Relative foot positions along the line between the feet ([`SlopeSource::FootLine`]).
        FootLine = "foot-line",
        /// The rig's terrain map.
        TerrainMap = "terrain-map",
        /// A least-squares plane through the ground-contact feet.
        LeastSquares = "least-squares",
        /// Nothing better was available: level assumed.
        #[default]
        Level = "level",
    }
}

minslip_names::named! {
    /// Which slope estimate to prefer; the others are fall-backs, in the order
    /// terrain map, least-squares plane, level.
    #[derive(Default)]
    pub enum SlopeSource: "slope source" {
        /// From foot positions relative to the non-slipping foot (Eq 9, Eq 31).
        #[default]
        FootPositions = "foot-positions",
        /// From foot positions relative to the non-slipping foot, credited to the line between
        /// the two feet (minslip's 3-D reading of Eq 9 / Eq 31): the height change `dz` over the
        /// horizontal offset `(dx, dy)` is the terrain's rise along that line and none across
        /// it, the minimum-norm gradient `dz (dx, dy) / (dx^2 + dy^2)`. It equals Eq 9 when
        /// `dx = 0` and Eq 31 when `dy = 0`; for a foot diagonal to the non-slipping one Eq 9
        /// and Eq 31 each credit the whole `dz` to their own axis (`atan(b + a dx/dy)` on a
        /// plane `z = a x + b y`), which this does not, and it divides by zero only when the
        /// feet are above each other.
        FootLine = "foot-line",
        /// From the rig's terrain map.
        TerrainMap = "terrain-map",
        /// From a least-squares plane through the ground-contact feet.
        LeastSquares = "least-squares",
    }
}

/// The slope at one foot, in both planes, with its unit normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootSlope {
    /// Pitch-plane slope theta_F (Y-Z plane).
    pub pitch: Dir,
    /// Roll-plane slope gamma_F (X-Z plane).
    pub roll: Dir,
    /// Where the pitch slope came from.
    pub pitch_origin: SlopeOrigin,
    /// Where the roll slope came from.
    pub roll_origin: SlopeOrigin,
}

impl Default for FootSlope {
    fn default() -> Self {
        Self {
            pitch: Dir::LEVEL,
            roll: Dir::LEVEL,
            pitch_origin: SlopeOrigin::Level,
            roll_origin: SlopeOrigin::Level,
        }
    }
}

impl FootSlope {
    /// Unit upward terrain normal `normalize(tan gamma_F, -tan theta_F, 1)`.
    pub fn normal(&self) -> Vector3<f64> {
        Vector3::new(self.roll.tan(), -self.pitch.tan(), 1.0).normalize()
    }

    fn from_normal(n: Vector3<f64>, origin: SlopeOrigin) -> Self {
        Self {
            pitch: Dir::from_rise_run(-n.y, n.z),
            roll: Dir::from_rise_run(n.x, n.z),
            pitch_origin: origin,
            roll_origin: origin,
        }
    }
}

/// The slope at every foot, as the planning functions take it.
pub type Slopes = [FootSlope; MAX_LEGS];

/// What the slope estimate may use besides the stance.
#[derive(Debug, Clone, Copy)]
pub struct SlopeContext<'a> {
    /// Preferred estimate.
    pub source: SlopeSource,
    /// The rig's terrain map, if any.
    pub terrain: Option<&'a Terrain>,
    /// World position of the body reference point (for map look-ups), metres.
    pub body_position_m: Vector3<f64>,
    /// Below this horizontal foot separation (metres) Eq 9 / Eq 31 count as dividing by zero.
    pub degenerate_tol_m: f64,
}

/// Least-squares plane `z = a x + b y + c` through the ground-contact feet (ground frame);
/// `None` with fewer than three contacts or when they are (nearly) collinear.
pub fn contact_plane(feet: &[Vector3<f64>; MAX_LEGS], stance: &Stance) -> Option<(f64, f64)> {
    let (mut n, mut mx, mut my, mut mz) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..stance.n {
        if stance.contact[i] {
            n += 1.0;
            mx += feet[i].x;
            my += feet[i].y;
            mz += feet[i].z;
        }
    }
    if n < 3.0 {
        return None;
    }
    let (mx, my, mz) = (mx / n, my / n, mz / n);
    let (mut sxx, mut sxy, mut syy, mut sxz, mut syz) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..stance.n {
        if stance.contact[i] {
            let (x, y, z) = (feet[i].x - mx, feet[i].y - my, feet[i].z - mz);
            sxx += x * x;
            sxy += x * y;
            syy += y * y;
            sxz += x * z;
            syz += y * z;
        }
    }
    let det = sxx * syy - sxy * sxy;
    if det.is_nan() || det <= 1e-6 * (sxx + syy) * (sxx + syy) {
        return None;
    }
    Some(((sxz * syy - syz * sxy) / det, (syz * sxx - sxz * sxy) / det))
}

/// Ground-frame foot positions `R (h_i - l_i e_z)` for the stance (leveling-math.md §1).
pub fn ground_feet(g: &Geometry, stance: &Stance, out: &mut [Vector3<f64>; MAX_LEGS]) {
    let r = rotation(stance.attitude);
    for (i, f) in out.iter_mut().enumerate().take(stance.n) {
        *f = r * foot_body(g, i, stance.length_m[i]);
    }
}

/// Fills `out[..n]` with the slope at every foot, presuming foot `j` does not slip.
///
/// Feet out of contact, the non-slipping foot itself and the divide-by-zero cases of Eq 9 /
/// Eq 31 (horizontal separation under `degenerate_tol_m`) take the fall-back: terrain map,
/// else least-squares plane through the contacts, else level. Every value is finite.
pub fn foot_slopes(
    g: &Geometry,
    stance: &Stance,
    j: usize,
    ctx: &SlopeContext<'_>,
    out: &mut [FootSlope; MAX_LEGS],
) {
    let mut feet = [Vector3::zeros(); MAX_LEGS];
    ground_feet(g, stance, &mut feet);
    slopes_at_feet(&feet, stance, j, ctx, out);
}

/// [`foot_slopes`] for feet already placed in the ground frame ([`ground_feet`]): for a
/// caller that needs the feet too.
pub fn slopes_at_feet(
    feet: &[Vector3<f64>; MAX_LEGS],
    stance: &Stance,
    j: usize,
    ctx: &SlopeContext<'_>,
    out: &mut [FootSlope; MAX_LEGS],
) {
    let plane = contact_plane(feet, stance);
    let lsq = plane.map(|(a, b)| FootSlope {
        pitch: Dir::from_tan(b),
        roll: Dir::from_tan(-a),
        pitch_origin: SlopeOrigin::LeastSquares,
        roll_origin: SlopeOrigin::LeastSquares,
    });
    for i in 0..stance.n {
        let from_map = ctx.terrain.map(|t| {
            let w = ctx.body_position_m + feet[i];
            FootSlope::from_normal(t.normal_at(i, w.x, w.y), SlopeOrigin::TerrainMap)
        });
        let fallback = from_map.or(lsq).unwrap_or_default();
        let mut s = match ctx.source {
            SlopeSource::TerrainMap => fallback,
            SlopeSource::LeastSquares => lsq.or(from_map).unwrap_or_default(),
            SlopeSource::FootPositions | SlopeSource::FootLine => fallback,
        };
        // Relative to the non-slip foot, when both stand on the ground.
        let both_down = i != j && j < stance.n && stance.contact[i] && stance.contact[j];
        if ctx.source == SlopeSource::FootPositions && both_down {
            let d = feet[i] - feet[j];
            if d.y.abs() >= ctx.degenerate_tol_m {
                // Eq 9: theta_F = atan((z_i - z_j) / (y_i - y_j)).
                s.pitch = Dir::from_rise_run(d.z * d.y.signum(), d.y.abs());
                s.pitch_origin = SlopeOrigin::FootPositions;
            }
            if d.x.abs() >= ctx.degenerate_tol_m {
                // Eq 31: gamma_F = atan(-(z_i - z_j) / (x_i - x_j)).
                s.roll = Dir::from_rise_run(-d.z * d.x.signum(), d.x.abs());
                s.roll_origin = SlopeOrigin::FootPositions;
            }
        }
        if ctx.source == SlopeSource::FootLine && both_down {
            let d = feet[i] - feet[j];
            let r2 = d.x * d.x + d.y * d.y;
            if r2.sqrt() >= ctx.degenerate_tol_m {
                // tan theta_F = g_y, tan gamma_F = -g_x, g = dz (dx, dy) / r^2.
                s.pitch = Dir::from_rise_run(d.z * d.y, r2);
                s.roll = Dir::from_rise_run(-d.z * d.x, r2);
                s.pitch_origin = SlopeOrigin::FootLine;
                s.roll_origin = SlopeOrigin::FootLine;
            }
        }
        out[i] = s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Attitude, Leg};
    use crate::terrain::Plane;

    fn geom(hips: &[(f64, f64)]) -> Geometry {
        let legs = hips
            .iter()
            .enumerate()
            .map(|(i, &(x, y))| Leg {
                name: format!("l{i}"),
                x_m: x,
                y_m: y,
                l_min_m: 0.1,
                l_max_m: 2.0,
            })
            .collect();
        Geometry::new(legs).unwrap_or_else(|e| panic!("{e}"))
    }

    fn ctx(source: SlopeSource, terrain: Option<&Terrain>) -> SlopeContext<'_> {
        SlopeContext {
            source,
            terrain,
            body_position_m: Vector3::zeros(),
            degenerate_tol_m: 0.01,
        }
    }

    #[test]
    fn eq9_slope_from_foot_positions() {
        // Level body, feet at y = 0 and y = 0.5, foot 2 0.1 m higher (shorter leg).
        let g = geom(&[(0.0, 0.0), (0.0, 0.5)]);
        let st = Stance::uniform(&[0.6, 0.5], Attitude::default());
        let mut out = [FootSlope::default(); MAX_LEGS];
        foot_slopes(&g, &st, 0, &ctx(SlopeSource::FootPositions, None), &mut out);
        assert!((out[1].pitch.angle() - (0.1f64 / 0.5).atan()).abs() < 1e-12);
        assert_eq!(out[1].pitch_origin, SlopeOrigin::FootPositions);
        // Same y for the roll plane: Eq 31 divides by zero, falls back to level (no map, 2 feet).
        assert_eq!(out[1].roll_origin, SlopeOrigin::Level);
        assert!(out[1].roll.angle().abs() < 1e-15);
        // Seen from foot 1 the slope at foot 0 is the same line.
        foot_slopes(&g, &st, 1, &ctx(SlopeSource::FootPositions, None), &mut out);
        assert!((out[0].pitch.angle() - (0.1f64 / 0.5).atan()).abs() < 1e-12);
    }

    #[test]
    fn foot_line_credits_the_rise_to_the_line_between_the_feet() {
        // Level body over the plane z = 0.1 x + 0.2 y - 1 (feet at z = -l_i).
        let hips = [(0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (1.0, 1.0), (2.0, 0.5)];
        let g = geom(&hips);
        let (a, b) = (0.1, 0.2);
        let lengths: Vec<f64> = hips.iter().map(|(x, y)| 1.0 - a * x - b * y).collect();
        let st = Stance::uniform(&lengths, Attitude::default());
        let (mut line, mut eq) = (
            [FootSlope::default(); MAX_LEGS],
            [FootSlope::default(); MAX_LEGS],
        );
        foot_slopes(&g, &st, 0, &ctx(SlopeSource::FootLine, None), &mut line);
        foot_slopes(&g, &st, 0, &ctx(SlopeSource::FootPositions, None), &mut eq);
        for (i, &(x, y)) in hips.iter().enumerate().skip(1) {
            let s = line[i];
            assert_eq!(
                (s.pitch_origin, s.roll_origin),
                (SlopeOrigin::FootLine, SlopeOrigin::FootLine)
            );
            // The terrain's rise along the line from foot 0 is reproduced exactly:
            // g = (-tan gamma_F, tan theta_F), g . (dx, dy) = dz.
            let rise = -s.roll.tan() * x + s.pitch.tan() * y;
            assert!((rise - (a * x + b * y)).abs() < 1e-12, "foot {i}: {rise}");
        }
        // Along an axis it is Eq 9 (foot 1: dx = 0) or Eq 31 (foot 2: dy = 0).
        assert!((line[1].pitch.tan() - eq[1].pitch.tan()).abs() < 1e-12);
        assert!((line[1].pitch.tan() - b).abs() < 1e-12);
        assert!((line[2].roll.tan() - eq[2].roll.tan()).abs() < 1e-12);
        assert!((line[2].roll.tan() + a).abs() < 1e-12);
        // Diagonal feet: Eq 9 / Eq 31 credit the whole rise to their own axis; the line
        // estimate is nearer the plane's true slopes in both.
        for i in [3, 4] {
            let err = |f: &FootSlope| (f.pitch.tan() - b).abs() + (f.roll.tan() + a).abs();
            assert!(
                err(&line[i]) < err(&eq[i]),
                "foot {i}: {} vs {}",
                err(&line[i]),
                err(&eq[i])
            );
        }
    }

    #[test]
    fn eq31_sign_and_degenerate_pitch_fall_back_to_the_map() {
        let g = geom(&[(0.0, 0.0), (0.5, 0.0)]);
        // Front foot lower (longer leg): the ground falls along +x, gamma_F > 0 by Eq 31.
        let st = Stance::uniform(&[0.5, 0.6], Attitude::default());
        let map = Terrain::Plane(
            Plane::from_slopes(Vector3::zeros(), 0.2, 0.0).unwrap_or(crate::terrain::LEVEL),
        );
        let mut out = [FootSlope::default(); MAX_LEGS];
        foot_slopes(
            &g,
            &st,
            0,
            &ctx(SlopeSource::FootPositions, Some(&map)),
            &mut out,
        );
        assert!((out[1].roll.angle() - (0.1f64 / 0.5).atan()).abs() < 1e-12);
        assert_eq!(out[1].pitch_origin, SlopeOrigin::TerrainMap);
        assert!((out[1].pitch.angle() - 0.2).abs() < 1e-12);
    }

    #[test]
    fn least_squares_plane_recovers_a_constant_slope() {
        let g = geom(&[(0.5, 0.4), (0.5, -0.4), (-0.5, 0.4), (-0.5, -0.4)]);
        // Ground z = -0.1 x + 0.2 y; level body at height 1: l = 1 - z.
        let ls: Vec<f64> = g
            .legs()
            .iter()
            .map(|l| 1.0 - (-0.1 * l.x_m + 0.2 * l.y_m))
            .collect();
        let st = Stance::uniform(&ls, Attitude::default());
        let mut out = [FootSlope::default(); MAX_LEGS];
        foot_slopes(&g, &st, 0, &ctx(SlopeSource::LeastSquares, None), &mut out);
        for s in &out[..4] {
            assert!((s.pitch.tan() - 0.2).abs() < 1e-12 && (s.roll.tan() - 0.1).abs() < 1e-12);
            assert_eq!(s.pitch_origin, SlopeOrigin::LeastSquares);
        }
        let n = out[0].normal();
        assert!((n - Vector3::new(0.1, -0.2, 1.0).normalize()).norm() < 1e-12);
    }

    #[test]
    fn feet_in_the_air_take_the_slope_near_them() {
        let g = geom(&[(0.5, 0.4), (0.5, -0.4), (-0.5, 0.4), (-0.5, -0.4)]);
        let ls: Vec<f64> = g.legs().iter().map(|l| 1.0 - 0.2 * l.y_m).collect();
        let mut st = Stance::uniform(&ls, Attitude::default());
        st.contact[3] = false;
        st.length_m[3] = 0.3; // lifted high
        let mut out = [FootSlope::default(); MAX_LEGS];
        foot_slopes(&g, &st, 0, &ctx(SlopeSource::FootPositions, None), &mut out);
        assert_eq!(out[3].pitch_origin, SlopeOrigin::LeastSquares);
        assert!((out[3].pitch.tan() - 0.2).abs() < 1e-12);
    }
}
