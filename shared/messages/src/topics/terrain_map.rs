//! Terrain mapper -> foot estimator (and recorder, monitors): a body-centred 2.5-D elevation
//! grid (report section 4.1.1: slopes "from terrain maps" when the walker has them), about
//! 0.5 MB a sample: the one topic large enough for zero-copy to matter. The mapper loans the
//! sample and writes the grid in place; the estimator holds the newest sample in place (no
//! listener, never waited for) until a newer one comes. Never copied on the way.
//!
//! Frame: the body's ground frame at the scan (gravity-aligned, yaw-aligned with the body,
//! origin at the body reference point), so heights are relative to the body and a foot's
//! ground-frame position indexes the grid directly; `body_position_m`, the body's world
//! position at the scan, places it in the world (the gait planner's clearance, the views).

use super::prelude::*;

// Only the newest map matters: two queued, not 256 (each is 0.5 MB). The solver of a
// walker holds two (the one the estimate names and the newest) while it takes a third.
topic!(
    TerrainMap,
    "terrain_map",
    buffer = 2,
    borrows = 3,
    older = [core::mem::offset_of!(TerrainMap, body_position_m)]
);

/// Cells per side at most.
pub const MAX_SIDE: usize = 256;
/// Cells at most (`MAX_SIDE`^2).
pub const MAX_CELLS: usize = MAX_SIDE * MAX_SIDE;

/// One elevation map. Cell `(ix, iy)` is `height_m[iy * nx + ix]`, centred at
/// `(origin_x_m + (ix + 0.5) cell_m, origin_y_m + (iy + 0.5) cell_m)`; a cell never seen holds
/// NaN in both arrays (unknown, not zero); entries beyond `nx * ny` are unused.
#[repr(C)]
#[derive(Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("minslip::TerrainMap")]
pub struct TerrainMap {
    /// The tick of the sensor sample whose pose the scan used (the map's age is counted from
    /// it, in ticks, so the estimator's choice replays exactly).
    pub seq: u64,
    /// When the mapper published it, CLOCK_MONOTONIC ns (also the map's identity in a log:
    /// the foot estimate names the map it used by it).
    pub published_ns: u64,
    /// Scans fused since the mapper (re)started.
    pub scans: u64,
    /// Columns (x) in use, at most [`MAX_SIDE`].
    pub nx: u32,
    /// Rows (y) in use, at most [`MAX_SIDE`].
    pub ny: u32,
    /// Cell edge, m.
    pub cell_m: f64,
    /// x of the grid's low corner in the body ground frame, m.
    pub origin_x_m: f64,
    /// y of the grid's low corner in the body ground frame, m.
    pub origin_y_m: f64,
    /// Cells with a height.
    pub known_cells: u32,
    /// Rays the last scan cast.
    pub rays: u32,
    /// Of them, returns that fell in the grid.
    pub hits: u32,
    /// Padding.
    pub _pad: u32,
    /// Height of each cell above the body reference point (negative: below), m; NaN: unknown.
    pub height_m: [f32; MAX_CELLS],
    /// Variance of each cell's height estimate, m^2; NaN: unknown.
    pub variance_m2: [f32; MAX_CELLS],
    /// World position of the body reference point the scan was cast from, m (with
    /// `pose_valid`): a reader places the grid in the world by it (grid point + this).
    pub body_position_m: [f64; 3],
    /// 1 when `body_position_m` holds the scan's position (0 in a map from before it did).
    pub pose_valid: u8,
    /// Padding.
    pub _pad_pose: [u8; 7],
}

impl Default for TerrainMap {
    /// An empty grid: no cell known (arrays of this size have no derived `Default`).
    fn default() -> Self {
        Self {
            seq: 0,
            published_ns: 0,
            scans: 0,
            nx: 0,
            ny: 0,
            cell_m: 0.0,
            origin_x_m: 0.0,
            origin_y_m: 0.0,
            known_cells: 0,
            rays: 0,
            hits: 0,
            _pad: 0,
            height_m: [f32::NAN; MAX_CELLS],
            variance_m2: [f32::NAN; MAX_CELLS],
            body_position_m: [0.0; 3],
            pose_valid: 0,
            _pad_pose: [0; 7],
        }
    }
}

impl core::fmt::Debug for TerrainMap {
    /// The header only: half a megabyte of heights is no debug output.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("TerrainMap")
            .field("seq", &self.seq)
            .field("published_ns", &self.published_ns)
            .field("scans", &self.scans)
            .field("nx", &self.nx)
            .field("ny", &self.ny)
            .field("cell_m", &self.cell_m)
            .field("origin_x_m", &self.origin_x_m)
            .field("origin_y_m", &self.origin_y_m)
            .field("known_cells", &self.known_cells)
            .field("body_position_m", &self.body_position_m)
            .finish_non_exhaustive()
    }
}

/// A map's identity read from its bytes without decoding the 0.5 MB: `(seq, published_ns)`,
/// its first two fields (native byte order, as every message travels); `None` when `bytes`
/// is shorter.
pub fn ids_of(bytes: &[u8]) -> Option<(u64, u64)> {
    const _: () = assert!(
        core::mem::offset_of!(TerrainMap, seq) == 0
            && core::mem::offset_of!(TerrainMap, published_ns) == 8
    );
    let word = |at: usize| {
        bytes
            .get(at..at + 8)
            .and_then(|b| b.try_into().ok())
            .map(u64::from_ne_bytes)
    };
    Some((word(0)?, word(8)?))
}

impl TerrainMap {
    /// Cells in use, `nx * ny`, at most [`MAX_CELLS`] whatever the header says.
    pub fn cells(&self) -> usize {
        (self.nx as usize).min(MAX_SIDE) * (self.ny as usize).min(MAX_SIDE)
    }
}
