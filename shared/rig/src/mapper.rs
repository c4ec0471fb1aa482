//! `[mapper]`: the terrain mapper, an emulated scanning range sensor on the body fused into a
//! body-centred elevation grid (`minslip-terrain-mapper`), and how the estimator uses its
//! maps (`solver.slopes = "terrain-map"`).

use crate::RigError;
use crate::check::Ctx;
use minslip_math::Terrain;
use minslip_messages::terrain_map::MAX_SIDE;
use nalgebra::Vector3;
use serde::Deserialize;

/// `[mapper]` as written; every key optional.
#[derive(Debug, Clone, Default, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawMapper {
    pub enabled: Option<bool>,
    pub rate_hz: Option<f64>,
    pub range_m: Option<f64>,
    pub fov_deg: Option<f64>,
    pub resolution_deg: Option<f64>,
    pub noise_m: Option<f64>,
    pub mount_m: Option<Vec<f64>>,
    pub cells: Option<Vec<u32>>,
    pub cell_m: Option<f64>,
    pub max_age_ms: Option<f64>,
    pub fit_radius_m: Option<f64>,
    pub min_cells: Option<u32>,
    pub seed: Option<u64>,
}

/// The terrain mapper and the estimator's use of its maps.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Mapper {
    /// Whether the group runs it (default: on when the terrain is not one level plane).
    pub enabled: bool,
    /// Scans per second (default 10).
    pub rate_hz: f64,
    /// Longest range the sensor returns, m (default 6).
    pub range_m: f64,
    /// Full field of view about the body's down axis, both ways, rad (default 140 deg).
    pub fov_rad: f64,
    /// Angle between neighbouring rays, rad (default 0.5 deg).
    pub resolution_rad: f64,
    /// Standard deviation of the range noise, m (default 5 mm; 0: none).
    pub noise_m: f64,
    /// Where the sensor sits in the body frame, m (default the body reference point).
    pub mount_m: Vector3<f64>,
    /// Grid columns (x) and rows (y) (default 256 x 256, at most 256 each).
    pub cells: [usize; 2],
    /// Cell edge, m (default 0.02).
    pub cell_m: f64,
    /// A map older than this (counted in ticks from the sample whose pose it used) is stale:
    /// the estimator falls back to `foot-line` (default 500 ms).
    pub max_age_ms: f64,
    /// Radius of the window fitted around a foot, m (default 0.12).
    pub fit_radius_m: f64,
    /// Known cells a fit needs at least (default 24).
    pub min_cells: u32,
    /// Seed of the range noise and the scan's dither.
    pub seed: u64,
}

impl Mapper {
    /// Time between scans, ns.
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }

    /// Rays along each side of a scan's square pattern.
    pub fn rays_per_side(&self) -> usize {
        (self.fov_rad / self.resolution_rad).floor() as usize + 1
    }

    /// Rays one scan casts.
    pub fn rays_per_scan(&self) -> usize {
        self.rays_per_side().pow(2)
    }

    /// Grid cells the plane fit around one foot reads at most: its window, clipped by the
    /// grid.
    pub fn cells_per_fit(&self) -> usize {
        let window = std::f64::consts::PI * (self.fit_radius_m / self.cell_m).powi(2);
        (window.ceil() as usize).min(self.cells[0] * self.cells[1])
    }

    /// The staleness limit in ticks at `rate_hz`.
    pub fn max_age_ticks(&self, rate_hz: f64) -> u64 {
        (self.max_age_ms * 1e-3 * rate_hz).ceil() as u64
    }
}

/// `mapper.resolution_deg`'s default on a generated terrain (13,689 rays over the default
/// 140 deg field of view: 27 ms a scan measured on rough ground).
pub const GENERATED_RESOLUTION_DEG: f64 = 1.2;

fn uneven(t: &Terrain) -> bool {
    match t {
        Terrain::Plane(p) => p.normal.z < 1.0 - 1e-12,
        Terrain::PerFoot(_) | Terrain::HeightMap(_) | Terrain::Generated(_) => true,
    }
}

pub(crate) fn mapper(c: &Ctx<'_>, m: &RawMapper, terrain: &Terrain) -> Result<Mapper, RigError> {
    let cells = match &m.cells {
        None => [MAX_SIDE; 2],
        Some(v) if v.len() == 2 && v.iter().all(|n| (2..=MAX_SIDE as u32).contains(n)) => {
            [v[0] as usize, v[1] as usize]
        }
        Some(v) => {
            return Err(c.err(
                "mapper.cells",
                format!("{v:?}"),
                format!("needs two cell counts [columns, rows], each 2 to {MAX_SIDE}"),
            ));
        }
    };
    // A value, its default when not given, and its range.
    let val = |key: &str, v: Option<f64>, default: f64, lo: f64, hi: f64| {
        c.within(key, v.unwrap_or(default), lo, hi)
    };
    let fov_deg = val("mapper.fov_deg", m.fov_deg, 140.0, 1.0, 170.0)?;
    // A ray on a generated terrain marches an analytic field (`cost::GENERATED_RAY_NS`): the
    // default scanner there is coarser, so that its scan fits its period.
    let default_resolution = match terrain {
        Terrain::Generated(_) => GENERATED_RESOLUTION_DEG,
        _ => 0.5,
    };
    let resolution_deg = val(
        "mapper.resolution_deg",
        m.resolution_deg,
        default_resolution,
        0.05,
        10.0,
    )?;
    if fov_deg / resolution_deg > 2000.0 {
        return Err(c.err(
            "mapper.resolution_deg",
            resolution_deg,
            format!(
                "gives {:.0} rays per side over a {fov_deg} deg field of view: at most 2000",
                fov_deg / resolution_deg
            ),
        ));
    }
    let cell_m = val("mapper.cell_m", m.cell_m, 0.02, 0.001, 1.0)?;
    let fit_radius_m = val("mapper.fit_radius_m", m.fit_radius_m, 0.12, 0.005, 5.0)?;
    let min_cells = m.min_cells.unwrap_or(24);
    let window = std::f64::consts::PI * (fit_radius_m / cell_m).powi(2);
    if !(3..=100_000).contains(&min_cells) || f64::from(min_cells) > window {
        return Err(c.err(
            "mapper.min_cells",
            min_cells,
            format!(
                "must be 3 to 100000 and at most the {window:.0} cells a window of mapper.fit_radius_m {fit_radius_m} m holds at mapper.cell_m {cell_m} m"
            ),
        ));
    }
    Ok(Mapper {
        enabled: m.enabled.unwrap_or_else(|| uneven(terrain)),
        rate_hz: val("mapper.rate_hz", m.rate_hz, 10.0, 0.1, 100.0)?,
        range_m: c.distance("mapper.range_m", m.range_m.unwrap_or(6.0))?,
        fov_rad: fov_deg.to_radians(),
        resolution_rad: resolution_deg.to_radians(),
        noise_m: val("mapper.noise_m", m.noise_m, 0.005, 0.0, 1.0)?,
        mount_m: match &m.mount_m {
            Some(v) => c.vec3("mapper.mount_m", v)?,
            None => Vector3::zeros(),
        },
        cells,
        cell_m,
        max_age_ms: val("mapper.max_age_ms", m.max_age_ms, 500.0, 1.0, 60_000.0)?,
        fit_radius_m,
        min_cells,
        seed: m.seed.unwrap_or(0x6d61_7070),
    })
}
