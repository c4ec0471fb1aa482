//! The scanner and the grid it fuses into, without transport: the body's pose from a sensor
//! sample, a scan of rays cast on the rig's terrain, each return fused into its cell, and the
//! grid written into a [`TerrainMap`] where it lies.
//!
//! Pose: the attitude is the sample's (the IMU's); the body's height puts the contact feet,
//! at the sample's leg lengths (the hips where its drive puts them on a frame walker), on the
//! terrain; its horizontal position is the sample's leg odometry where it carries one, the
//! rig's initial one otherwise. The emulated scanner casts from that pose, so its returns carry
//! the sensors' noise as a real scanner's would carry the pose estimate's.
//!
//! Grid: world-aligned cells, first around the initial body position; it scrolls with the
//! walker by whole cells ([`Scanner::follow`]) once the body is more than a quarter of the
//! grid from its centre, the cells it keeps staying where they lie in the world and those
//! that come in unknown, so a traverse of any length is mapped around the body at the same
//! memory (the rig's `mapper.cells`, no second grid). A cell keeps a running mean
//! and variance of its returns' heights over its last [`CELL_MEMORY`] returns; a cell never
//! hit stays unknown (NaN in the map). Each scan's ray pattern is shifted by a random
//! fraction of the angular step (a dither), so repeated scans from a still body land on new
//! points of every cell instead of the same ones.

use minslip_math::elevation::{cell_index, ray_hit};
use minslip_math::slopes::ground_feet;
use minslip_math::{Geometry, MAX_LEGS, Terrain, rotation};
use minslip_messages::sensor_sample::SensorSample;
use minslip_messages::terrain_map::{MAX_CELLS, TerrainMap};
use minslip_node::convert::stance;
use minslip_rig::mapper::Mapper;
use minslip_rig::{FrameWalker, Rig};
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

minslip_node::counters! {
    /// The terrain mapper's counters: the scanner's own, as its heartbeats and statistics carry
    /// them.
    pub struct MapperCounters {
        /// Maps published.
        maps,
        /// Rays cast.
        rays,
        /// Returns that fell in the grid.
        hits,
        /// Scans skipped: no sensor sample (no pose) yet, or no foot in contact.
        no_pose,
        /// Known cells of the last map.
        known_cells,
        /// Times the grid scrolled to follow the walker.
        scrolls,
        /// Known cells the scrolls let go (they fell off the grid's trailing edge).
        cells_dropped,
    }
    gauges: [known_cells]
}

/// Returns a cell averages over at most (older ones fade out).
pub const CELL_MEMORY: u16 = 64;

/// The body's pose for one scan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// The tick of the sample it came from.
    pub seq: u64,
    /// Body to ground-frame rotation.
    pub rotation: Matrix3<f64>,
    /// World position of the body reference point, m.
    pub position_m: Vector3<f64>,
}

/// Why a scanner could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScannerError {
    /// The rig's grid exceeds the message's.
    #[error("mapper.cells {nx} x {ny} exceeds the map message's {MAX_CELLS} cells")]
    GridTooLarge {
        /// Columns.
        nx: usize,
        /// Rows.
        ny: usize,
    },
    /// The noise setting is not a distribution.
    #[error("mapper.noise_m {0}: not a valid standard deviation")]
    Noise(f64),
}

/// The emulated scanner and its grid.
#[derive(Debug)]
pub struct Scanner {
    cfg: Mapper,
    terrain: Terrain,
    /// The rig's geometry (the drive at 0).
    base: Geometry,
    /// The geometry with the hips where the newest sample's drive puts them.
    geometry: Geometry,
    frames: Option<FrameWalker>,
    body_xy: [f64; 2],
    nx: usize,
    ny: usize,
    corner: [f64; 2],
    mean: Vec<f32>,
    var: Vec<f32>,
    count: Vec<u16>,
    tan_u: Vec<f64>,
    tan_v: Vec<f64>,
    rng: ChaCha8Rng,
    noise: Normal<f64>,
    /// What it did.
    pub counters: MapperCounters,
}

impl Scanner {
    /// A scanner for `rig`'s `[mapper]` over its terrain; every buffer is made here.
    pub fn new(rig: &Rig) -> Result<Self, ScannerError> {
        let cfg = rig.walker.mapper.clone();
        let [nx, ny] = cfg.cells;
        if nx * ny > MAX_CELLS {
            return Err(ScannerError::GridTooLarge { nx, ny });
        }
        let b = rig.walker.initial.body_position_m;
        let side = cfg.rays_per_side();
        Ok(Self {
            terrain: rig.walker.terrain.clone(),
            base: rig.walker.geometry.clone(),
            geometry: rig.walker.geometry.clone(),
            frames: rig.walker.frames.clone(),
            body_xy: [b.x, b.y],
            corner: [
                b.x - nx as f64 * cfg.cell_m / 2.0,
                b.y - ny as f64 * cfg.cell_m / 2.0,
            ],
            nx,
            ny,
            mean: vec![0.0; nx * ny],
            var: vec![0.0; nx * ny],
            count: vec![0; nx * ny],
            tan_u: vec![0.0; side],
            tan_v: vec![0.0; side],
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            noise: Normal::new(0.0, cfg.noise_m).map_err(|_| ScannerError::Noise(cfg.noise_m))?,
            cfg,
            counters: MapperCounters::default(),
        })
    }

    /// The body's pose a sample implies, if it has a foot in contact and valid readings.
    pub fn pose(&mut self, s: &SensorSample) -> Option<Pose> {
        if s.valid == 0 || s.n_legs as usize != self.geometry.len() {
            return None;
        }
        if let Some(f) = &self.frames {
            minslip_gait::place_hips(f, &self.base, s.drive_m, &mut self.geometry).ok()?;
        }
        let [bx, by] = if s.position_valid != 0 {
            [s.body_position_m[0], s.body_position_m[1]]
        } else {
            self.body_xy
        };
        let st = stance(s);
        let mut feet = [Vector3::zeros(); MAX_LEGS];
        ground_feet(&self.geometry, &st, &mut feet);
        let (mut z, mut n) = (0.0, 0.0);
        for i in 0..st.n {
            if st.contact[i] {
                let (x, y) = (bx + feet[i].x, by + feet[i].y);
                z += self.terrain.height_at(i, x, y) - feet[i].z;
                n += 1.0;
            }
        }
        let z = z / n;
        (n > 0.0 && z.is_finite()).then(|| Pose {
            seq: s.env.seq,
            rotation: rotation(st.attitude),
            position_m: Vector3::new(bx, by, z),
        })
    }

    /// Casts one scan from `pose` and fuses its returns. Allocation-free; returns the rays
    /// cast and the returns that fell in the grid.
    pub fn scan(&mut self, pose: &Pose) -> (u32, u32) {
        let (res, half) = (self.cfg.resolution_rad, self.cfg.fov_rad / 2.0);
        let (du, dv): (f64, f64) = (self.rng.random(), self.rng.random());
        for (k, t) in self.tan_u.iter_mut().enumerate() {
            *t = (-half + (k as f64 + du) * res).min(half).tan();
        }
        for (k, t) in self.tan_v.iter_mut().enumerate() {
            *t = (-half + (k as f64 + dv) * res).min(half).tan();
        }
        self.follow(pose.position_m.x, pose.position_m.y);
        let origin = pose.position_m + pose.rotation * self.cfg.mount_m;
        let (mut rays, mut hits) = (0u32, 0u32);
        for iu in 0..self.tan_u.len() {
            for iv in 0..self.tan_v.len() {
                let dir =
                    pose.rotation * Vector3::new(self.tan_u[iu], self.tan_v[iv], -1.0).normalize();
                rays += 1;
                let Some(d) = ray_hit(&self.terrain, origin, dir, self.cfg.range_m) else {
                    continue;
                };
                let p = origin + dir * (d + self.noise.sample(&mut self.rng));
                hits += u32::from(self.fuse(p));
            }
        }
        self.counters.rays += u64::from(rays);
        self.counters.hits += u64::from(hits);
        (rays, hits)
    }

    /// Scrolls the grid so the body at `(x, y)` is within a quarter of the grid of its centre
    /// along each axis: by whole cells, every kept cell at its world place, the cells coming
    /// in unknown (allocation-free: the cells move in place). True when it scrolled.
    pub fn follow(&mut self, x: f64, y: f64) -> bool {
        let c = self.cfg.cell_m;
        let shift = |body: f64, corner: f64, n: usize| -> i64 {
            let off = body - (corner + n as f64 * c / 2.0);
            if off.abs() > n as f64 * c / 4.0 && off.is_finite() {
                (off / c).round() as i64
            } else {
                0
            }
        };
        let (dx, dy) = (
            shift(x, self.corner[0], self.nx),
            shift(y, self.corner[1], self.ny),
        );
        if dx == 0 && dy == 0 {
            return false;
        }
        let (nx, ny) = (self.nx as i64, self.ny as i64);
        let mut dropped = 0u64;
        // Cells that leave the grid: counted before the move overwrites them.
        for iy in 0..ny {
            for ix in 0..nx {
                let keeps = (0..nx).contains(&(ix - dx)) && (0..ny).contains(&(iy - dy));
                if !keeps && self.count[(iy * nx + ix) as usize] > 0 {
                    dropped += 1;
                }
            }
        }
        // New cell (ix, iy) is old cell (ix + dx, iy + dy); walking in the shift's direction
        // reads every source before it is written.
        for jy in 0..ny {
            let iy = if dy >= 0 { jy } else { ny - 1 - jy };
            for jx in 0..nx {
                let ix = if dx >= 0 { jx } else { nx - 1 - jx };
                let k = (iy * nx + ix) as usize;
                let (sx, sy) = (ix + dx, iy + dy);
                if (0..nx).contains(&sx) && (0..ny).contains(&sy) {
                    let src = (sy * nx + sx) as usize;
                    self.mean[k] = self.mean[src];
                    self.var[k] = self.var[src];
                    self.count[k] = self.count[src];
                } else {
                    self.count[k] = 0;
                }
            }
        }
        self.corner[0] += dx as f64 * c;
        self.corner[1] += dy as f64 * c;
        self.counters.scrolls += 1;
        self.counters.cells_dropped += dropped;
        true
    }

    /// Fuses one return at world point `p`; false when it falls outside the grid.
    fn fuse(&mut self, p: Vector3<f64>) -> bool {
        let corner = (self.corner[0], self.corner[1]);
        let at = (p.x, p.y);
        let Some((ix, iy)) = cell_index(corner, self.cfg.cell_m, (self.nx, self.ny), at) else {
            return false;
        };
        let k = iy * self.nx + ix;
        let n = (self.count[k] + 1).min(CELL_MEMORY);
        let z = p.z as f32;
        if self.count[k] == 0 {
            self.mean[k] = z;
            self.var[k] = 0.0;
        } else {
            // Welford's update with a capped count: an exponential memory of the last returns.
            let delta = z - self.mean[k];
            self.mean[k] += delta / f32::from(n);
            self.var[k] += (delta * (z - self.mean[k]) - self.var[k]) / f32::from(n);
        }
        self.count[k] = n;
        true
    }

    /// Writes the grid into `out` (zeroed, in place) in the body ground frame of `pose`.
    pub fn write(&mut self, pose: &Pose, (rays, hits): (u32, u32), out: &mut TerrainMap) {
        let cells = self.nx * self.ny;
        out.seq = pose.seq;
        out.nx = self.nx as u32;
        out.ny = self.ny as u32;
        out.cell_m = self.cfg.cell_m;
        out.origin_x_m = self.corner[0] - pose.position_m.x;
        out.origin_y_m = self.corner[1] - pose.position_m.y;
        out.body_position_m = pose.position_m.into();
        out.pose_valid = 1;
        let floor = (self.cfg.noise_m * self.cfg.noise_m) as f32;
        let bz = pose.position_m.z as f32;
        let mut known = 0u32;
        for k in 0..cells {
            let n = self.count[k];
            if n == 0 {
                out.height_m[k] = f32::NAN;
                out.variance_m2[k] = f32::NAN;
            } else {
                known += 1;
                out.height_m[k] = self.mean[k] - bz;
                out.variance_m2[k] = self.var[k].max(floor) / f32::from(n);
            }
        }
        self.counters.maps += 1;
        self.counters.known_cells = u64::from(known);
        out.scans = self.counters.maps;
        out.known_cells = known;
        out.rays = rays;
        out.hits = hits;
    }
}

/// The sensor sample of the rig's initial stance (every foot in contact) at tick `seq`.
pub fn initial_sample(rig: &Rig, seq: u64) -> SensorSample {
    let mut s = SensorSample {
        n_legs: rig.legs() as u32,
        valid: 1,
        pitch_rad: rig.walker.initial.attitude.pitch_rad,
        roll_rad: rig.walker.initial.attitude.roll_rad,
        ..Default::default()
    };
    s.env.seq = seq;
    for i in 0..rig.legs() {
        s.length_m[i] = rig.walker.initial.lengths_m[i];
        s.contact[i] = 1;
        s.normal_force_n[i] = 500.0;
    }
    s
}

/// The map `scans` scans from the rig's initial stance make (the pose's tick: 1000), on the
/// heap; `None` when the stance gives no pose.
pub fn initial_map(rig: &Rig, scans: usize) -> Result<Option<Box<TerrainMap>>, ScannerError> {
    let mut sc = Scanner::new(rig)?;
    let Some(pose) = sc.pose(&initial_sample(rig, 1000)) else {
        return Ok(None);
    };
    let mut map = Box::<TerrainMap>::default();
    for _ in 0..scans {
        let cast = sc.scan(&pose);
        sc.write(&pose, cast, &mut map);
    }
    Ok(Some(map))
}

#[cfg(test)]
mod tests {
    use super::*;
    use minslip_foot_estimator::Estimator;
    use minslip_math::SlopeSource;
    use minslip_math::slopes::Dir;
    use minslip_messages::foot_estimate::{FootEstimate, map_fallback, origin};

    fn rig(name: &str) -> Rig {
        let mut rig = Rig::load(std::path::Path::new(name)).unwrap_or_else(|e| panic!("{e}"));
        rig.walker.solver.config.slope_source = SlopeSource::TerrainMap;
        rig.walker.mapper.enabled = true;
        rig
    }

    fn map_of(rig: &Rig, scans: usize) -> Box<TerrainMap> {
        let map = initial_map(rig, scans)
            .unwrap_or_else(|e| panic!("{e}"))
            .unwrap_or_else(|| panic!("no pose"));
        assert!(map.hits > map.rays / 4, "{map:?}");
        map
    }

    #[test]
    fn live_map_slopes_match_the_true_planes_under_the_feet() {
        // The shipped rigs with sloped ground, noise on (5 mm): every foot within 0.3 deg.
        for name in ["dante", "ambler", "planar3-slope"] {
            let rig = rig(name);
            let map = map_of(&rig, 10);
            assert!(
                map.known_cells as usize > map.cells() / 2,
                "{name}: {map:?}"
            );
            let mut est = Estimator::new(&rig);
            assert!(est.uses_live_map());
            let mut out = FootEstimate::default();
            est.on_sample(&initial_sample(&rig, 1010), Some(&map), &mut out);
            assert_eq!(out.valid, 1, "{name}");
            assert_eq!(out.map_published_ns, map.published_ns);
            assert_eq!(out.map_age_ticks, 10);
            let b = rig.walker.initial.body_position_m;
            let mut worst: f64 = 0.0;
            for i in 0..rig.legs() {
                assert_eq!(out.map_fallback[i], map_fallback::NONE, "{name} foot {i}");
                assert_eq!(out.pitch_slope_origin[i], origin::TERRAIN_MAP);
                assert!(
                    out.map_cells[i] >= 24,
                    "{name} foot {i}: {}",
                    out.map_cells[i]
                );
                // The true plane under the foot.
                let st = stance(&initial_sample(&rig, 0));
                let mut feet = [Vector3::zeros(); MAX_LEGS];
                ground_feet(&rig.walker.geometry, &st, &mut feet);
                let n = rig
                    .walker
                    .terrain
                    .normal_at(i, b.x + feet[i].x, b.y + feet[i].y);
                let pitch = Dir::from_rise_run(-n.y, n.z).angle();
                let roll = Dir::from_rise_run(n.x, n.z).angle();
                let e = (out.pitch_slope_rad[i] - pitch)
                    .abs()
                    .max((out.roll_slope_rad[i] - roll).abs())
                    .to_degrees();
                worst = worst.max(e);
                assert!(e < 0.3, "{name} foot {i}: {e:.3} deg off");
            }
            assert!(worst > 0.0, "{name}: noise on, yet exact");
            // Planning with foot-line, the estimate carries the same map planes beside.
            let mut fl = rig.clone();
            fl.walker.solver.config.slope_source = SlopeSource::FootLine;
            let mut est = Estimator::new(&fl);
            assert!(est.reads_map() && !est.uses_live_map());
            let mut beside = FootEstimate::default();
            est.on_sample(&initial_sample(&fl, 1010), Some(&map), &mut beside);
            assert_eq!(
                beside.map_pitch_slope_rad, out.map_pitch_slope_rad,
                "{name}"
            );
            assert_eq!(beside.map_roll_slope_rad, out.map_roll_slope_rad, "{name}");
            let j = beside.non_slip_foot as usize;
            for i in (0..rig.legs()).filter(|i| *i != j) {
                assert_eq!(
                    beside.pitch_slope_origin[i],
                    origin::FOOT_LINE,
                    "{name} {i}"
                );
            }
        }
    }

    #[test]
    fn stale_outside_and_sparse_maps_fall_back_to_foot_line_by_reason() {
        let rig = rig("dante");
        let map = map_of(&rig, 3);
        let s = initial_sample(&rig, 1000);
        let check = |map: Option<&TerrainMap>, seq: u64, want: u8| {
            let mut est = Estimator::new(&rig);
            let mut out = FootEstimate::default();
            let mut s = s;
            s.env.seq = seq;
            est.on_sample(&s, map, &mut out);
            assert_eq!(out.valid, 1);
            for i in 0..rig.legs() {
                assert_eq!(out.map_fallback[i], want, "foot {i}");
                if want != map_fallback::NONE {
                    assert_ne!(out.pitch_slope_origin[i], origin::TERRAIN_MAP, "foot {i}");
                }
            }
            let c = est.counters;
            let n = rig.legs() as u64;
            let counted = c.map_count(want);
            assert_eq!(counted, n, "{want}: {c:?}");
        };
        check(Some(&map), 1000, map_fallback::NONE);
        check(None, 1000, map_fallback::NO_MAP);
        // 500 ms at 1 kHz: 500 ticks is still fresh, 501 is stale.
        check(Some(&map), 1500, map_fallback::NONE);
        check(Some(&map), 1501, map_fallback::STALE);
        // A map shifted away from the walker: every foot outside it.
        let mut far = map.clone();
        far.origin_x_m += 100.0;
        check(Some(&far), 1000, map_fallback::OUTSIDE);
        // A map that knows nothing.
        let mut blank = map.clone();
        blank.height_m.fill(f32::NAN);
        check(Some(&blank), 1000, map_fallback::TOO_FEW_CELLS);
    }

    #[test]
    fn pose_follows_the_samples_odometry_and_drive() {
        // A walker moved 0.4 m along +x, its drive out 0.25 m: the pose is where the sample's
        // odometry puts the body, and its height puts the drive-placed feet on the terrain.
        let rig = Rig::load(std::path::Path::new("dante-walk")).unwrap_or_else(|e| panic!("{e}"));
        let mut sc = Scanner::new(&rig).unwrap_or_else(|e| panic!("{e}"));
        let still = sc
            .pose(&initial_sample(&rig, 1))
            .unwrap_or_else(|| panic!("no pose"));
        let b = rig.walker.initial.body_position_m;
        assert_eq!([still.position_m.x, still.position_m.y], [b.x, b.y]);
        let mut s = initial_sample(&rig, 2);
        s.position_valid = 1;
        s.body_position_m = [b.x + 0.4, b.y, b.z];
        s.drive_m = 0.25;
        s.has_drive = 1;
        let moved = sc.pose(&s).unwrap_or_else(|| panic!("no pose"));
        assert_eq!([moved.position_m.x, moved.position_m.y], [b.x + 0.4, b.y]);
        // The height: the mean over the contact feet of terrain minus the foot's depth, with the
        // hips the drive moved.
        let frames = rig
            .walker
            .frames
            .clone()
            .unwrap_or_else(|| panic!("no frames"));
        let mut g = rig.walker.geometry.clone();
        minslip_gait::place_hips(&frames, &rig.walker.geometry, 0.25, &mut g)
            .unwrap_or_else(|e| panic!("{e}"));
        let moved_legs = (0..rig.legs())
            .filter(|&i| frames.moves_with_drive(i))
            .count();
        assert!(moved_legs > 0 && moved_legs < rig.legs());
        for i in 0..rig.legs() {
            let dy = g.hip(i).y - rig.walker.geometry.hip(i).y;
            let want = if frames.moves_with_drive(i) {
                0.25
            } else {
                0.0
            };
            assert!((dy - want).abs() < 1e-12, "leg {i}: {dy}");
        }
        let st = stance(&s);
        let mut feet = [Vector3::zeros(); MAX_LEGS];
        ground_feet(&g, &st, &mut feet);
        let n = rig.legs() as f64;
        let z: f64 = (0..rig.legs())
            .map(|i| {
                rig.walker
                    .terrain
                    .height_at(i, b.x + 0.4 + feet[i].x, b.y + feet[i].y)
                    - feet[i].z
            })
            .sum::<f64>()
            / n;
        assert!(
            (moved.position_m.z - z).abs() < 1e-12,
            "{} vs {z}",
            moved.position_m.z
        );
    }

    #[test]
    fn the_grid_scrolls_with_the_walker_keeping_what_it_knew_in_place() {
        let rig = rig("dante-walk");
        let mut sc = Scanner::new(&rig).unwrap_or_else(|e| panic!("{e}"));
        let pose = sc
            .pose(&initial_sample(&rig, 1))
            .unwrap_or_else(|| panic!("no pose"));
        let _ = sc.scan(&pose);
        let (c, [nx, ny]) = (rig.walker.mapper.cell_m, rig.walker.mapper.cells);
        let corner0 = sc.corner;
        // Inside a quarter of the grid from its centre: no scroll.
        let b = pose.position_m;
        assert!(!sc.follow(b.x, b.y + ny as f64 * c / 4.0 - c));
        assert_eq!(sc.corner, corner0);
        // A known cell near the body, by its world centre.
        let k = (0..nx * ny)
            .filter(|&k| sc.count[k] > 0 && (k / nx) > ny / 2)
            .max_by_key(|&k| k / nx)
            .unwrap_or_else(|| panic!("nothing known"));
        let world = |sc: &Scanner, k: usize| {
            (
                sc.corner[0] + ((k % nx) as f64 + 0.5) * c,
                sc.corner[1] + ((k / nx) as f64 + 0.5) * c,
            )
        };
        let (wx, wy) = world(&sc, k);
        let (mean, count) = (sc.mean[k], sc.count[k]);
        let known = sc.count.iter().filter(|&&n| n > 0).count() as u64;
        // The body 2 m along +y: the grid follows by whole cells to centre it.
        assert!(sc.follow(b.x, b.y + 2.0));
        let dy = ((sc.corner[1] - corner0[1]) / c).round();
        assert_eq!(dy, (2.0 / c).round());
        assert_eq!(sc.corner[0], corner0[0]);
        let centre = sc.corner[1] + ny as f64 * c / 2.0;
        assert!((centre - (b.y + 2.0)).abs() <= c / 2.0 + 1e-9, "{centre}");
        // The cell keeps its height at its world place.
        let kx = ((wx - sc.corner[0]) / c) as usize;
        let ky = ((wy - sc.corner[1]) / c) as usize;
        let k2 = ky * nx + kx;
        assert_eq!((sc.mean[k2], sc.count[k2]), (mean, count));
        // What fell off is counted; what came in is unknown.
        let still = sc.count.iter().filter(|&&n| n > 0).count() as u64;
        assert_eq!(still + sc.counters.cells_dropped, known);
        assert!(sc.counters.cells_dropped > 0);
        let top = (ny - dy as usize)..ny;
        assert!(
            top.clone()
                .all(|iy| (0..nx).all(|ix| sc.count[iy * nx + ix] == 0))
        );
        assert_eq!(sc.counters.scrolls, 1);
        // Back by 3 m along -y and 0.5 m along -x: both axes scroll, the other way.
        assert!(sc.follow(b.x - 1.5, b.y - 1.0));
        assert_eq!(sc.counters.scrolls, 2);
        let cx = sc.corner[0] + nx as f64 * c / 2.0;
        assert!((cx - (b.x - 1.5)).abs() <= c / 2.0 + 1e-9, "{cx}");
    }
}
