//! Terrain: one plane, one plane per foot, or a height-map grid with bilinear heights.
//!
//! Coordinates are world coordinates, gravity-aligned (z up). The leveling math uses the
//! local normal at a foot; the emulator uses the local tangent plane as its contact surface.

use nalgebra::Vector3;

/// A plane through `point` with unit upward `normal` (`normal.z > 0`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Plane {
    /// A point on the plane, metres.
    pub point: Vector3<f64>,
    /// Unit normal, pointing up.
    pub normal: Vector3<f64>,
}

impl Plane {
    /// A plane through `point` with normal `normal` (any length, must point up).
    pub fn new(point: Vector3<f64>, normal: Vector3<f64>) -> Result<Self, TerrainError> {
        let len = normal.norm();
        if !(len.is_finite() && point.iter().all(|v| v.is_finite())) || len < crate::EPS {
            return Err(TerrainError::BadPlane);
        }
        let n = normal / len;
        if n.z <= 1e-6 {
            return Err(TerrainError::NormalNotUp { nz: n.z });
        }
        Ok(Self { point, normal: n })
    }

    /// A plane through `point` with slopes: rising `pitch_slope_rad` along +y (the report's
    /// theta_F) and `roll_slope_rad` (gamma_F: the surface falls along +x for positive values).
    pub fn from_slopes(
        point: Vector3<f64>,
        pitch_slope_rad: f64,
        roll_slope_rad: f64,
    ) -> Result<Self, TerrainError> {
        Self::new(
            point,
            Vector3::new(roll_slope_rad.tan(), -pitch_slope_rad.tan(), 1.0),
        )
    }

    /// Height of the plane above (x, y).
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        let n = self.normal;
        self.point.z - (n.x * (x - self.point.x) + n.y * (y - self.point.y)) / n.z
    }
}

/// A regular grid of heights, row-major in y then x: `heights[iy * nx + ix]` at
/// `(origin_x + ix * dx, origin_y + iy * dy)`. Bilinear inside, clamped to the edge outside.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HeightMap {
    origin_x: f64,
    origin_y: f64,
    dx: f64,
    dy: f64,
    nx: usize,
    ny: usize,
    heights: Vec<f64>,
}

/// Why a terrain was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TerrainError {
    /// Plane point or normal not finite, or the normal has zero length.
    #[error("plane point and normal must be finite and the normal non-zero")]
    BadPlane,
    /// Normal points down or lies flat.
    #[error("plane normal must point up (normalized z = {nz})")]
    NormalNotUp {
        /// Normalized z of the normal.
        nz: f64,
    },
    /// Grid shape wrong.
    #[error(
        "height map needs nx >= 2, ny >= 2 and nx * ny heights, got nx {nx}, ny {ny}, {len} heights"
    )]
    GridShape {
        /// Columns.
        nx: usize,
        /// Rows.
        ny: usize,
        /// Heights given.
        len: usize,
    },
    /// Grid spacing not positive or a value not finite.
    #[error("height map spacing must be positive and every value finite")]
    GridValue,
    /// A per-foot terrain lists a different number of planes than there are legs.
    #[error("per-foot terrain has {planes} planes for {legs} legs")]
    PerFootCount {
        /// Planes given.
        planes: usize,
        /// Legs of the walker.
        legs: usize,
    },
}

impl HeightMap {
    /// Checks and builds a grid: its origin and spacing (x, y), metres, its size (columns,
    /// rows) and the heights, row-major.
    pub fn new(
        (origin_x, origin_y): (f64, f64),
        (dx, dy): (f64, f64),
        (nx, ny): (usize, usize),
        heights: Vec<f64>,
    ) -> Result<Self, TerrainError> {
        if nx < 2 || ny < 2 || heights.len() != nx * ny {
            return Err(TerrainError::GridShape {
                nx,
                ny,
                len: heights.len(),
            });
        }
        let finite = [origin_x, origin_y, dx, dy]
            .iter()
            .chain(heights.iter())
            .all(|v| v.is_finite());
        if !finite || dx <= 0.0 || dy <= 0.0 {
            return Err(TerrainError::GridValue);
        }
        Ok(Self {
            origin_x,
            origin_y,
            dx,
            dy,
            nx,
            ny,
            heights,
        })
    }

    fn cell(&self, x: f64, y: f64) -> (usize, usize, f64, f64) {
        let fx = ((x - self.origin_x) / self.dx).clamp(0.0, (self.nx - 1) as f64);
        let fy = ((y - self.origin_y) / self.dy).clamp(0.0, (self.ny - 1) as f64);
        let ix = (fx.floor() as usize).min(self.nx - 2);
        let iy = (fy.floor() as usize).min(self.ny - 2);
        (ix, iy, fx - ix as f64, fy - iy as f64)
    }

    /// The cell's corner heights `(h00, h10, h01, h11)` and the position `(u, v)` inside it.
    fn corners(&self, x: f64, y: f64) -> ([f64; 4], f64, f64) {
        let (ix, iy, u, v) = self.cell(x, y);
        let h = |ix: usize, iy: usize| self.heights[iy * self.nx + ix];
        let c = [h(ix, iy), h(ix + 1, iy), h(ix, iy + 1), h(ix + 1, iy + 1)];
        (c, u, v)
    }

    /// Whether (x, y) lies on the grid (outside it the heights are the edge's, clamped).
    pub fn covers(&self, x: f64, y: f64) -> bool {
        let (ex, ey) = (
            self.origin_x + (self.nx - 1) as f64 * self.dx,
            self.origin_y + (self.ny - 1) as f64 * self.dy,
        );
        (self.origin_x..=ex).contains(&x) && (self.origin_y..=ey).contains(&y)
    }

    /// The finer of the two grid spacings, m.
    pub fn cell_min_m(&self) -> f64 {
        self.dx.min(self.dy)
    }

    /// Bilinear height at (x, y).
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        let ([h00, h10, h01, h11], u, v) = self.corners(x, y);
        h00 * (1.0 - u) * (1.0 - v) + h10 * u * (1.0 - v) + h01 * (1.0 - u) * v + h11 * u * v
    }

    /// Unit upward normal of the bilinear patch at (x, y).
    pub fn normal_at(&self, x: f64, y: f64) -> Vector3<f64> {
        let ([h00, h10, h01, h11], u, v) = self.corners(x, y);
        let dhdx = ((h10 - h00) * (1.0 - v) + (h11 - h01) * v) / self.dx;
        let dhdy = ((h01 - h00) * (1.0 - u) + (h11 - h10) * u) / self.dy;
        Vector3::new(-dhdx, -dhdy, 1.0).normalize()
    }
}

/// The ground the walker stands on.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Terrain {
    /// One plane under every foot.
    Plane(Plane),
    /// Foot `i` stands on plane `i`.
    PerFoot(Vec<Plane>),
    /// A height-map grid.
    HeightMap(HeightMap),
    /// A seeded generator's ground, heights and normals analytic.
    Generated(crate::generate::Generated),
}

impl Terrain {
    /// Local tangent plane under foot `foot` at world (x, y).
    pub fn plane_at(&self, foot: usize, x: f64, y: f64) -> Plane {
        match self {
            Terrain::Plane(p) => *p,
            Terrain::PerFoot(ps) => ps.get(foot).or(ps.last()).copied().unwrap_or(LEVEL),
            Terrain::HeightMap(m) => Plane {
                point: Vector3::new(x, y, m.height_at(x, y)),
                normal: m.normal_at(x, y),
            },
            Terrain::Generated(g) => {
                let (h, normal) = g.height_normal_at(x, y);
                Plane {
                    point: Vector3::new(x, y, h),
                    normal,
                }
            }
        }
    }

    /// Unit upward normal under foot `foot` at world (x, y).
    pub fn normal_at(&self, foot: usize, x: f64, y: f64) -> Vector3<f64> {
        self.plane_at(foot, x, y).normal
    }

    /// Terrain height under foot `foot` at world (x, y).
    pub fn height_at(&self, foot: usize, x: f64, y: f64) -> f64 {
        match self {
            Terrain::HeightMap(m) => m.height_at(x, y),
            Terrain::Generated(g) => g.height_at(x, y),
            _ => self.plane_at(foot, x, y).height_at(x, y),
        }
    }

    /// Whether the terrain is known at (x, y): everywhere but off a height map's grid.
    pub fn covers(&self, x: f64, y: f64) -> bool {
        match self {
            Terrain::HeightMap(m) => m.covers(x, y),
            _ => x.is_finite() && y.is_finite(),
        }
    }

    /// Checks that a per-foot terrain has one plane per leg.
    pub fn check_legs(&self, legs: usize) -> Result<(), TerrainError> {
        match self {
            Terrain::PerFoot(ps) if ps.len() != legs => Err(TerrainError::PerFootCount {
                planes: ps.len(),
                legs,
            }),
            _ => Ok(()),
        }
    }
}

/// Flat level ground through the origin.
pub const LEVEL: Plane = Plane {
    point: Vector3::new(0.0, 0.0, 0.0),
    normal: Vector3::new(0.0, 0.0, 1.0),
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_from_slopes_rises_along_y_for_positive_pitch_slope() {
        let p = Plane::from_slopes(Vector3::zeros(), 10f64.to_radians(), 0.0).unwrap_or(LEVEL);
        assert!((p.height_at(0.0, 1.0) - 10f64.to_radians().tan()).abs() < 1e-12);
        let p = Plane::from_slopes(Vector3::zeros(), 0.0, 10f64.to_radians()).unwrap_or(LEVEL);
        assert!((p.height_at(1.0, 0.0) + 10f64.to_radians().tan()).abs() < 1e-12);
    }

    #[test]
    fn height_map_is_bilinear_and_its_normal_matches_a_plane() {
        // A tilted plane z = 0.1 x + 0.2 y sampled on a grid is reproduced exactly.
        let mut h = Vec::new();
        for iy in 0..4 {
            for ix in 0..3 {
                h.push(0.1 * ix as f64 * 0.5 + 0.2 * (iy as f64 * 0.5 - 1.0));
            }
        }
        let m = HeightMap::new((0.0, -1.0), (0.5, 0.5), (3, 4), h).map_err(|e| e.to_string());
        let m = match m {
            Ok(m) => m,
            Err(e) => panic!("{e}"),
        };
        assert!((m.height_at(0.3, 0.2) - (0.03 + 0.04)).abs() < 1e-12);
        let n = m.normal_at(0.7, -0.3);
        let want = Vector3::new(-0.1, -0.2, 1.0).normalize();
        assert!((n - want).norm() < 1e-12);
    }

    #[test]
    fn bad_terrain_is_refused() {
        assert_eq!(
            Plane::new(Vector3::zeros(), Vector3::new(0.0, 0.0, -1.0)),
            Err(TerrainError::NormalNotUp { nz: -1.0 })
        );
        assert!(matches!(
            HeightMap::new((0.0, 0.0), (1.0, 1.0), (2, 2), vec![0.0; 3]),
            Err(TerrainError::GridShape { .. })
        ));
        assert_eq!(
            HeightMap::new((0.0, 0.0), (0.0, 1.0), (2, 2), vec![0.0; 4]),
            Err(TerrainError::GridValue)
        );
    }
}
