//! What the planner stands on: a [`Ground`] it looks heights and slopes up in. The rig's
//! terrain is one; the live terrain map is another ([`MapGround`]: the mapper's grid placed in
//! the world by the body position of its scan), which answers where it saw the ground and
//! hands every other lookup to a fallback (the rig's terrain), counting both.

use minslip_math::Terrain;
use minslip_math::elevation::GridView;
use nalgebra::Vector3;
use std::cell::Cell;

/// Terrain heights the planner may look up.
pub trait Ground {
    /// Height under foot `foot` at world (x, y), m; `None` where the ground is not known.
    fn height_at(&self, foot: usize, x: f64, y: f64) -> Option<f64>;

    /// The ground's inclination under foot `foot` at world (x, y), rad (0: level).
    fn slope_at(&self, foot: usize, x: f64, y: f64) -> Option<f64>;
}

impl Ground for Terrain {
    fn height_at(&self, foot: usize, x: f64, y: f64) -> Option<f64> {
        self.covers(x, y)
            .then(|| Terrain::height_at(self, foot, x, y))
    }

    fn slope_at(&self, foot: usize, x: f64, y: f64) -> Option<f64> {
        self.covers(x, y)
            .then(|| self.normal_at(foot, x, y).z.clamp(-1.0, 1.0).acos())
    }
}

/// The live terrain map as the planner's ground. The grid is in the body ground frame of its
/// scan (heights relative to the body reference point, gravity- and yaw-aligned), so a world
/// point is looked up at its offset from `scan_body_m`, the body's world position the scan
/// was cast from.
///
/// A height is the highest known cell of the 3 x 3 block around the point's cell: a lifted
/// foot clears what the map saw between two path samples, and a lookup costs nine cells (a
/// step's checks make a few thousand). A slope is the plane fitted through the known cells
/// within `radius_m` (the estimator's window, `mapper.fit_radius_m`). Where the map has
/// neither (off the grid, unknown cells, too few for a plane) the lookup goes to the fallback.
pub struct MapGround<'a> {
    grid: GridView<'a>,
    scan_body_m: Vector3<f64>,
    radius_m: f64,
    min_cells: u32,
    fallback: &'a dyn Ground,
    answered: Cell<u64>,
    fell_back: Cell<u64>,
}

impl std::fmt::Debug for MapGround<'_> {
    /// The placement and the counts (the cells are the map's).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MapGround")
            .field("nx", &self.grid.nx)
            .field("ny", &self.grid.ny)
            .field("scan_body_m", &self.scan_body_m)
            .field("lookups", &self.lookups())
            .finish_non_exhaustive()
    }
}

impl<'a> MapGround<'a> {
    /// Map `grid`, scanned from body position `scan_body_m`, fitting slopes over `radius_m`
    /// with at least `min_cells` known cells; `fallback` answers the rest.
    pub fn new(
        grid: GridView<'a>,
        scan_body_m: Vector3<f64>,
        radius_m: f64,
        min_cells: u32,
        fallback: &'a dyn Ground,
    ) -> Self {
        Self {
            grid,
            scan_body_m,
            radius_m,
            min_cells,
            fallback,
            answered: Cell::new(0),
            fell_back: Cell::new(0),
        }
    }

    /// Lookups so far: `(answered by the map, handed to the fallback)`.
    pub fn lookups(&self) -> (u64, u64) {
        (self.answered.get(), self.fell_back.get())
    }

    /// The map's own height at world (x, y), if it saw the ground there.
    fn map_height(&self, x: f64, y: f64) -> Option<f64> {
        let g = &self.grid;
        let (lx, ly) = (x - self.scan_body_m.x, y - self.scan_body_m.y);
        let (cx, cy) = g.cell_of(lx, ly)?;
        let mut top = f64::NEG_INFINITY;
        for iy in cy.saturating_sub(1)..=(cy + 1).min(g.ny - 1) {
            for ix in cx.saturating_sub(1)..=(cx + 1).min(g.nx - 1) {
                let h = f64::from(g.height_m[iy * g.nx + ix]);
                if h.is_finite() {
                    top = top.max(h);
                }
            }
        }
        top.is_finite().then_some(top + self.scan_body_m.z)
    }

    fn count(&self, from_map: bool) {
        let c = if from_map {
            &self.answered
        } else {
            &self.fell_back
        };
        c.set(c.get() + 1);
    }
}

impl Ground for MapGround<'_> {
    fn height_at(&self, foot: usize, x: f64, y: f64) -> Option<f64> {
        let h = self.map_height(x, y);
        self.count(h.is_some());
        h.or_else(|| self.fallback.height_at(foot, x, y))
    }

    fn slope_at(&self, foot: usize, x: f64, y: f64) -> Option<f64> {
        let (lx, ly) = (x - self.scan_body_m.x, y - self.scan_body_m.y);
        let fit = self
            .grid
            .fit_plane(lx, ly, self.radius_m, self.min_cells)
            .ok();
        self.count(fit.is_some());
        match fit {
            Some(f) => Some(f.dz_dx.hypot(f.dz_dy).atan()),
            None => self.fallback.slope_at(foot, x, y),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use minslip_math::terrain::Plane;

    /// A 20 x 20 grid of 0.1 m cells centred on the scan's body, the ground 1 m below the
    /// body and rising 0.2 m per m along +y; the cells with ix < 5 unknown.
    fn grid() -> Vec<f32> {
        let mut h = vec![f32::NAN; 400];
        for iy in 0..20 {
            for ix in 5..20 {
                let y = -1.0 + (iy as f64 + 0.5) * 0.1;
                h[iy * 20 + ix] = (-1.0 + 0.2 * y) as f32;
            }
        }
        h
    }

    #[test]
    fn the_map_is_placed_by_its_scan_and_hands_what_it_did_not_see_to_the_fallback() {
        let h = grid();
        let view = GridView {
            nx: 20,
            ny: 20,
            cell_m: 0.1,
            origin_x_m: -1.0,
            origin_y_m: -1.0,
            height_m: &h,
        };
        // The fallback: level ground at z = 5 (nothing like the map, so a lookup shows which
        // answered).
        let flat = Terrain::Plane(Plane {
            point: Vector3::new(0.0, 0.0, 5.0),
            normal: Vector3::z(),
        });
        let body = Vector3::new(10.0, 20.0, 3.0);
        let g = MapGround::new(view, body, 0.25, 6, &flat);
        // World (10.33, 20.43): grid (0.33, 0.43), cell row 14; the 3 x 3 block's highest row is
        // 15, whose centre is y = 0.55: -1 + 0.2 * 0.55 below the body, at its world height.
        let z = g.height_at(0, 10.33, 20.43).unwrap_or(f64::NAN);
        let want = 3.0 - 1.0 + 0.2 * 0.55;
        assert!((z - want).abs() < 1e-6, "{z} {want}");
        // The slope: atan(0.2), from the plane through the window.
        let s = g.slope_at(0, 10.33, 20.43).unwrap_or(f64::NAN);
        assert!((s - 0.2_f64.atan()).abs() < 1e-5, "{s}");
        assert_eq!(g.lookups(), (2, 0));
        // Where the map saw nothing (grid x < -0.6) or off the grid: the fallback's ground.
        assert_eq!(g.height_at(0, 9.2, 20.0), Some(5.0));
        assert_eq!(g.height_at(0, 30.0, 20.0), Some(5.0));
        assert_eq!(g.slope_at(0, 9.2, 20.0), Some(0.0));
        assert_eq!(g.lookups(), (2, 3));
        // At the unknown edge the block still finds the known column beside it.
        assert!(g.height_at(0, 10.0 - 0.55, 20.0).is_some_and(|z| z < 3.0));
    }
}
