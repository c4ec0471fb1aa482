//! The gradient noise under every generator's roughness: a 64-bit hash of the seed and the
//! lattice cell picks each lattice point's gradient, blended by the quintic fade, with its
//! derivatives in closed form.

/// 2-D gradient noise with unit gradients is within this of 0 (`sqrt(2) / 2`, reached at a
/// cell's centre when the four gradients point at it).
pub(super) const PERLIN_MAX: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// A 64-bit mix (splitmix64's finalizer) of a seed and a lattice cell.
pub(super) fn hash(seed: u64, ix: i64, iy: i64) -> u64 {
    let mut z = seed
        ^ (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform value in [0, 1) from `h`'s top 53 bits.
pub(super) fn unit(h: u64) -> f64 {
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// The eight unit gradients a lattice point picks from (no trigonometry per point).
pub(super) const GRADIENTS: [(f64, f64); 8] = [
    (1.0, 0.0),
    (-1.0, 0.0),
    (0.0, 1.0),
    (0.0, -1.0),
    (
        std::f64::consts::FRAC_1_SQRT_2,
        std::f64::consts::FRAC_1_SQRT_2,
    ),
    (
        -std::f64::consts::FRAC_1_SQRT_2,
        std::f64::consts::FRAC_1_SQRT_2,
    ),
    (
        std::f64::consts::FRAC_1_SQRT_2,
        -std::f64::consts::FRAC_1_SQRT_2,
    ),
    (
        -std::f64::consts::FRAC_1_SQRT_2,
        -std::f64::consts::FRAC_1_SQRT_2,
    ),
];

/// The unit gradient of lattice point (ix, iy).
pub(super) fn gradient(seed: u64, ix: i64, iy: i64) -> (f64, f64) {
    GRADIENTS[(hash(seed, ix, iy) >> 61) as usize]
}

/// Gradient noise at (x, y) in lattice units and its derivatives `(n, dn/dx, dn/dy)`:
/// the four corners' gradients dotted with the offsets, blended by the quintic fade
/// `6t^5 - 15t^4 + 10t^3` (C2, so the surface's curvature is continuous too).
pub(super) fn perlin(seed: u64, x: f64, y: f64) -> (f64, f64, f64) {
    let (fx, fy) = (x.floor(), y.floor());
    let (ix, iy) = (fx as i64, fy as i64);
    let (dx, dy) = (x - fx, y - fy);
    let fade = |t: f64| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
    let dfade = |t: f64| 30.0 * t * t * (t * (t - 2.0) + 1.0);
    let (u, v) = (fade(dx), fade(dy));
    let (du, dv) = (dfade(dx), dfade(dy));
    let ga = gradient(seed, ix, iy);
    let gb = gradient(seed, ix + 1, iy);
    let gc = gradient(seed, ix, iy + 1);
    let gd = gradient(seed, ix + 1, iy + 1);
    let va = ga.0 * dx + ga.1 * dy;
    let vb = gb.0 * (dx - 1.0) + gb.1 * dy;
    let vc = gc.0 * dx + gc.1 * (dy - 1.0);
    let vd = gd.0 * (dx - 1.0) + gd.1 * (dy - 1.0);
    let k = va - vb - vc + vd;
    let n = va + u * (vb - va) + v * (vc - va) + u * v * k;
    let nx = ga.0
        + u * (gb.0 - ga.0)
        + v * (gc.0 - ga.0)
        + u * v * (ga.0 - gb.0 - gc.0 + gd.0)
        + du * (vb - va + v * k);
    let ny = ga.1
        + u * (gb.1 - ga.1)
        + v * (gc.1 - ga.1)
        + u * v * (ga.1 - gb.1 - gc.1 + gd.1)
        + dv * (vc - va + u * k);
    (n, nx, ny)
}

/// [`perlin`]'s value alone (what a ray march needs, for about half the work).
pub(super) fn perlin_height(seed: u64, x: f64, y: f64) -> f64 {
    let (fx, fy) = (x.floor(), y.floor());
    let (ix, iy) = (fx as i64, fy as i64);
    let (dx, dy) = (x - fx, y - fy);
    let fade = |t: f64| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
    let (u, v) = (fade(dx), fade(dy));
    let dot = |g: (f64, f64), ox: f64, oy: f64| g.0 * ox + g.1 * oy;
    let va = dot(gradient(seed, ix, iy), dx, dy);
    let vb = dot(gradient(seed, ix + 1, iy), dx - 1.0, dy);
    let vc = dot(gradient(seed, ix, iy + 1), dx, dy - 1.0);
    let vd = dot(gradient(seed, ix + 1, iy + 1), dx - 1.0, dy - 1.0);
    va + u * (vb - va) + v * (vc - va) + u * v * (va - vb - vc + vd)
}
