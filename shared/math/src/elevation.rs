//! Elevation maps: a foot's local plane from a 2.5-D grid, and the rays a scanning range
//! sensor casts on a [`Terrain`] (leveling-math.md §4: the report takes each foot's slope
//! "from terrain maps" when the walker has them, report section 4.1.1, and falls back on
//! Eq 9 / Eq 31 without one).
//!
//! The grid is read through a [`GridView`] of borrowed arrays, so a map held in shared memory
//! is fitted where it lies. Unknown cells are NaN and are skipped, never read as zero.

use crate::terrain::{Plane, Terrain};
use nalgebra::Vector3;

/// A row-major grid of cell heights: cell `(ix, iy)` is `height_m[iy * nx + ix]`, centred at
/// `(origin_x_m + (ix + 0.5) cell_m, origin_y_m + (iy + 0.5) cell_m)`; NaN is unknown.
#[derive(Debug, Clone, Copy)]
pub struct GridView<'a> {
    /// Columns (x).
    pub nx: usize,
    /// Rows (y).
    pub ny: usize,
    /// Cell edge, m.
    pub cell_m: f64,
    /// x of the grid's low corner, m.
    pub origin_x_m: f64,
    /// y of the grid's low corner, m.
    pub origin_y_m: f64,
    /// Heights, at least `nx * ny` of them.
    pub height_m: &'a [f32],
}

/// A local plane `z = c + dz_dx (x - x0) + dz_dy (y - y0)` fitted around a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneFit {
    /// Rise along +x.
    pub dz_dx: f64,
    /// Rise along +y.
    pub dz_dy: f64,
    /// Root-mean-square distance (vertical) of the cells from the plane, m.
    pub residual_m: f64,
    /// Known cells the fit used.
    pub cells: u32,
}

/// Why no plane could be fitted at a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FitError {
    /// The point lies outside the grid.
    #[error("the point lies outside the map")]
    Outside,
    /// Too few known cells in the window (or they lie on a line).
    #[error("{found} known cells in the window, {needed} needed")]
    TooFewCells {
        /// Known cells found.
        found: u32,
        /// Cells asked for.
        needed: u32,
    },
}

/// The cell `(ix, iy)` of a grid with low corner `(x0, y0)`, square cells of `cell_m` and
/// `nx` x `ny` cells that holds `(x, y)`; `None` off the grid (or for a non-finite point).
pub fn cell_index(
    (x0, y0): (f64, f64),
    cell_m: f64,
    (nx, ny): (usize, usize),
    (x, y): (f64, f64),
) -> Option<(usize, usize)> {
    let (fx, fy) = ((x - x0) / cell_m, (y - y0) / cell_m);
    // NaN fails every comparison, so a non-finite point or cell size is off the grid.
    (cell_m > 0.0 && fx >= 0.0 && fy >= 0.0 && fx < nx as f64 && fy < ny as f64)
        .then_some((fx as usize, fy as usize))
}

impl GridView<'_> {
    /// The cell `(ix, iy)` holding `(x, y)`, if it lies on the grid.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let origin = (self.origin_x_m, self.origin_y_m);
        cell_index(origin, self.cell_m, (self.nx, self.ny), (x, y))
    }

    /// Least-squares plane through the known cells whose centres lie within `radius_m` of the
    /// centre of the cell holding `(x, y)`; at least `min_cells` of them (and not all on a
    /// line). A function of the map and that cell only, so a caller may keep a fit for as
    /// long as the point stays in its cell. Allocation-free.
    pub fn fit_plane(
        &self,
        x: f64,
        y: f64,
        radius_m: f64,
        min_cells: u32,
    ) -> Result<PlaneFit, FitError> {
        let (cx, cy) = self.cell_of(x, y).ok_or(FitError::Outside)?;
        let (cx, cy) = (cx as i64, cy as i64);
        // The window's centre: the cell's.
        let x = self.origin_x_m + (cx as f64 + 0.5) * self.cell_m;
        let y = self.origin_y_m + (cy as f64 + 0.5) * self.cell_m;
        let span = (radius_m / self.cell_m).ceil() as i64;
        let r2 = radius_m * radius_m;
        // Sums about (x, y), so the normal equations stay well conditioned.
        let (mut n, mut sx, mut sy, mut sz) = (0.0, 0.0, 0.0, 0.0);
        let (mut sxx, mut sxy, mut syy, mut sxz, mut syz, mut szz) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for iy in (cy - span).max(0)..=(cy + span).min(self.ny as i64 - 1) {
            for ix in (cx - span).max(0)..=(cx + span).min(self.nx as i64 - 1) {
                let px = self.origin_x_m + (ix as f64 + 0.5) * self.cell_m - x;
                let py = self.origin_y_m + (iy as f64 + 0.5) * self.cell_m - y;
                if px * px + py * py > r2 {
                    continue;
                }
                let z = f64::from(self.height_m[iy as usize * self.nx + ix as usize]);
                if !z.is_finite() {
                    continue;
                }
                n += 1.0;
                sx += px;
                sy += py;
                sz += z;
                sxx += px * px;
                sxy += px * py;
                syy += py * py;
                sxz += px * z;
                syz += py * z;
                szz += z * z;
            }
        }
        let cells = n as u32;
        let too_few = FitError::TooFewCells {
            found: cells,
            needed: min_cells.max(3),
        };
        if cells < min_cells.max(3) {
            return Err(too_few);
        }
        // Centred moments.
        let (mx, my, mz) = (sx / n, sy / n, sz / n);
        let cxx = sxx / n - mx * mx;
        let cxy = sxy / n - mx * my;
        let cyy = syy / n - my * my;
        let cxz = sxz / n - mx * mz;
        let cyz = syz / n - my * mz;
        let czz = szz / n - mz * mz;
        let det = cxx * cyy - cxy * cxy;
        // NaN-safe: a NaN determinant is refused too.
        if det.is_nan() || det <= 1e-6 * (cxx + cyy) * (cxx + cyy) {
            return Err(too_few);
        }
        let a = (cxz * cyy - cyz * cxy) / det;
        let b = (cyz * cxx - cxz * cxy) / det;
        // Residual variance: var(z) minus what the plane explains.
        let res = (czz - a * cxz - b * cyz).max(0.0);
        Ok(PlaneFit {
            dz_dx: a,
            dz_dy: b,
            residual_m: res.sqrt(),
            cells,
        })
    }
}

/// The surface a ray meets: a terrain seen from above, as one height field. A per-foot
/// terrain is a patchwork: each plane holds the ground nearest (horizontally) its own point,
/// the foot's touchdown, so under every foot the field is that foot's plane.
pub fn surface_plane(t: &Terrain, x: f64, y: f64) -> Plane {
    match t {
        Terrain::PerFoot(ps) => {
            let mut best = (f64::INFINITY, 0);
            for (i, p) in ps.iter().enumerate() {
                let d = (p.point.x - x).powi(2) + (p.point.y - y).powi(2);
                if d < best.0 {
                    best = (d, i);
                }
            }
            t.plane_at(best.1, x, y)
        }
        _ => t.plane_at(0, x, y),
    }
}

/// The distance along unit direction `dir` from `origin` (above the ground) at which the ray
/// first meets the terrain's surface ([`surface_plane`]), if within `max_range_m`. Planes and
/// per-foot patches are intersected exactly; a height map is marched in steps of half its
/// finest cell, a generated terrain in steps of a quarter of its finest feature (both longer
/// while the height gap is large) and the crossing bisected.
pub fn ray_hit(
    t: &Terrain,
    origin: Vector3<f64>,
    dir: Vector3<f64>,
    max_range_m: f64,
) -> Option<f64> {
    match t {
        Terrain::Plane(p) => plane_hit(p, origin, dir, max_range_m),
        Terrain::PerFoot(ps) => {
            // The nearest crossing of a patch's plane that lies in that patch.
            let mut best: Option<f64> = None;
            for p in ps {
                if let Some(d) = plane_hit(p, origin, dir, max_range_m)
                    && best.is_none_or(|b| d < b)
                {
                    let q = origin + dir * d;
                    if surface_plane(t, q.x, q.y) == *p {
                        best = Some(d);
                    }
                }
            }
            best
        }
        Terrain::HeightMap(m) => {
            let gap = gap_of(|x, y| m.height_at(x, y), origin, dir);
            let (mut lo, _, mut hi, _) = bracket(&gap, 0.5 * m.cell_min_m(), dir, max_range_m)?;
            for _ in 0..24 {
                let mid = 0.5 * (lo + hi);
                if gap(mid) > 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            Some(0.5 * (lo + hi))
        }
        // A smooth field: the crossing refined by the Illinois method (regula falsi that
        // halves the stale end's weight), a few evaluations to well under a micrometre where
        // bisection takes twenty.
        Terrain::Generated(g) => {
            let gap = gap_of(|x, y| g.height_at(x, y), origin, dir);
            let step = 0.25 * g.generator().finest_m();
            let (mut a, mut fa, mut b, mut fb) = bracket(&gap, step, dir, max_range_m)?;
            let mut side = 0i8;
            for _ in 0..30 {
                let c = (a * fb - b * fa) / (fb - fa);
                let fc = gap(c);
                if fc.abs() < 1e-7 || (b - a).abs() < 1e-9 {
                    return Some(c);
                }
                if fc > 0.0 {
                    (a, fa) = (c, fc);
                    if side == 1 {
                        fb *= 0.5;
                    }
                    side = 1;
                } else {
                    (b, fb) = (c, fc);
                    if side == -1 {
                        fa *= 0.5;
                    }
                    side = -1;
                }
            }
            Some(0.5 * (a + b))
        }
    }
}

/// The ray's height above a height field at distance `d`.
fn gap_of(
    height: impl Fn(f64, f64) -> f64,
    origin: Vector3<f64>,
    dir: Vector3<f64>,
) -> impl Fn(f64) -> f64 {
    move |d: f64| {
        let q = origin + dir * d;
        q.z - height(q.x, q.y)
    }
}

/// The first stretch of the ray in which it crosses the field, `(d0, gap0, d1, gap1)` with
/// `gap0 > 0 >= gap1`: marched in steps of `step` (longer while the gap is large), up to
/// `max_range_m`.
fn bracket(
    gap: &impl Fn(f64) -> f64,
    step: f64,
    dir: Vector3<f64>,
    max_range_m: f64,
) -> Option<(f64, f64, f64, f64)> {
    let (mut d0, mut g0) = (0.0, gap(0.0));
    if g0 <= 0.0 {
        return None;
    }
    while d0 < max_range_m {
        let d1 = (d0 + step.max(0.5 * g0 * dir.z.abs().max(0.05))).min(max_range_m);
        let g1 = gap(d1);
        if g1 <= 0.0 {
            return Some((d0, g0, d1, g1));
        }
        (d0, g0) = (d1, g1);
    }
    None
}

fn plane_hit(p: &Plane, origin: Vector3<f64>, dir: Vector3<f64>, max_range_m: f64) -> Option<f64> {
    let den = p.normal.dot(&dir);
    if den >= -1e-12 {
        return None;
    }
    let d = p.normal.dot(&(p.point - origin)) / den;
    (d > 0.0 && d <= max_range_m).then_some(d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::terrain::HeightMap;

    /// A grid of the plane `z = a x + b y + c` over `n x n` cells of `cell` m centred on 0.
    fn grid(n: usize, cell: f64, a: f64, b: f64, c: f64) -> (Vec<f32>, f64) {
        let o = -(n as f64) * cell / 2.0;
        let mut h = vec![f32::NAN; n * n];
        for iy in 0..n {
            for ix in 0..n {
                let (x, y) = (o + (ix as f64 + 0.5) * cell, o + (iy as f64 + 0.5) * cell);
                h[iy * n + ix] = (a * x + b * y + c) as f32;
            }
        }
        (h, o)
    }

    fn view(h: &[f32], n: usize, cell: f64, o: f64) -> GridView<'_> {
        GridView {
            nx: n,
            ny: n,
            cell_m: cell,
            origin_x_m: o,
            origin_y_m: o,
            height_m: h,
        }
    }

    #[test]
    fn a_plane_is_recovered_and_unknown_cells_are_skipped() {
        let check = |a: f64, b: f64, at: (f64, f64)| {
            let (mut h, o) = grid(64, 0.02, a, b, -1.0);
            // Every third cell unknown: skipped, not read as zero.
            for v in h.iter_mut().step_by(3) {
                *v = f32::NAN;
            }
            let f = view(&h, 64, 0.02, o)
                .fit_plane(at.0, at.1, 0.1, 10)
                .unwrap_or_else(|e| panic!("{e}"));
            assert!(
                (f.dz_dx - a).abs() < 1e-5 && (f.dz_dy - b).abs() < 1e-5,
                "{f:?}"
            );
            assert!(f.residual_m < 1e-5, "{f:?}");
            assert!((45..=80).contains(&f.cells), "{f:?}");
        };
        check(0.0, 0.0, (0.0, 0.0));
        check(0.2, -0.1, (0.3, -0.2));
        check(-0.25, 0.25, (-0.5, 0.5));
    }

    #[test]
    fn outside_and_sparse_windows_are_refused() {
        let (h, o) = grid(32, 0.02, 0.1, 0.0, 0.0);
        let v = view(&h, 32, 0.02, o);
        assert_eq!(v.fit_plane(0.5, 0.0, 0.1, 10), Err(FitError::Outside));
        assert_eq!(v.fit_plane(f64::NAN, 0.0, 0.1, 10), Err(FitError::Outside));
        let unknown = vec![f32::NAN; 32 * 32];
        assert_eq!(
            view(&unknown, 32, 0.02, o).fit_plane(0.0, 0.0, 0.1, 10),
            Err(FitError::TooFewCells {
                found: 0,
                needed: 10
            })
        );
        // One known row is a line: no plane.
        let mut row = vec![f32::NAN; 32 * 32];
        row[16 * 32..17 * 32].fill(0.0);
        assert!(matches!(
            view(&row, 32, 0.02, o).fit_plane(0.0, 0.0, 0.2, 3),
            Err(FitError::TooFewCells { .. })
        ));
    }

    #[test]
    fn rays_meet_planes_patches_and_height_maps_where_they_are() {
        let plane = Plane::from_slopes(Vector3::new(0.0, 0.0, 0.0), 0.2, -0.1)
            .unwrap_or_else(|e| panic!("{e}"));
        let up = Vector3::new(0.0, 0.0, 1.0);
        let down = Vector3::new(0.3, -0.2, -1.0).normalize();
        let o = Vector3::new(0.1, 0.2, 1.5);
        for t in [
            Terrain::Plane(plane),
            Terrain::PerFoot(vec![
                plane,
                Plane::new(Vector3::new(5.0, 0.0, 1.0), up).unwrap_or_else(|e| panic!("{e}")),
            ]),
        ] {
            let d = ray_hit(&t, o, down, 10.0).unwrap_or_else(|| panic!("no hit"));
            let q = o + down * d;
            assert!((q.z - plane.height_at(q.x, q.y)).abs() < 1e-12);
            assert_eq!(ray_hit(&t, o, up, 10.0), None);
            assert_eq!(ray_hit(&t, o, down, 0.5), None);
        }
        // A patchwork: the ray down at x = 4.9 meets the raised patch nearest it.
        let t = Terrain::PerFoot(vec![
            plane,
            Plane::new(Vector3::new(5.0, 0.0, 1.0), up).unwrap_or_else(|e| panic!("{e}")),
        ]);
        let d = ray_hit(&t, Vector3::new(4.9, 0.0, 3.0), -up, 10.0);
        assert!(d.is_some_and(|d| (d - 2.0).abs() < 1e-12), "{d:?}");
        // A height map of the same plane: marched and bisected to the same point.
        let n = 201;
        let heights = (0..n * n)
            .map(|k| {
                let (x, y) = (-5.0 + 0.05 * (k % n) as f64, -5.0 + 0.05 * (k / n) as f64);
                plane.height_at(x, y)
            })
            .collect();
        let m = HeightMap::new((-5.0, -5.0), (0.05, 0.05), (n, n), heights)
            .unwrap_or_else(|e| panic!("{e}"));
        let d = ray_hit(&Terrain::HeightMap(m), o, down, 10.0).unwrap_or_else(|| panic!("miss"));
        let q = o + down * d;
        assert!((q.z - plane.height_at(q.x, q.y)).abs() < 1e-6, "{q:?}");
    }

    #[test]
    fn a_ray_meets_generated_ground_where_the_generator_puts_it() {
        use crate::generate::{Generated, Generator, GeneratorKind};
        for &kind in GeneratorKind::ALL {
            let g = Generated::new(Generator::defaults(kind), 3).unwrap_or_else(|e| panic!("{e}"));
            let t = Terrain::Generated(g);
            for k in 0..50 {
                let (x, y) = (0.37 * k as f64 - 9.0, 0.53 * k as f64 - 4.0);
                let origin = Vector3::new(x, y, g.height_at(x, y) + 2.0);
                let dir = Vector3::new(0.3, -0.2, -1.0).normalize();
                let d = ray_hit(&t, origin, dir, 10.0).unwrap_or_else(|| panic!("{kind}: miss"));
                let q = origin + dir * d;
                assert!(
                    (q.z - g.height_at(q.x, q.y)).abs() < 1e-6,
                    "{kind} at {q:?}"
                );
            }
        }
    }
}
