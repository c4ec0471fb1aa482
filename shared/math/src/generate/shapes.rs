//! The generators' shapes under their roughness, each a height and its slope in closed
//! form: the staircase, the boulders, the crater's profile.

use super::noise::{hash, unit};
use super::{Boulders, CraterRim, Steps};

/// The quintic smoothstep on [0, 1] and its derivative.
pub(super) fn smooth(t: f64) -> (f64, f64) {
    let t = t.clamp(0.0, 1.0);
    (
        t * t * t * (t * (t * 6.0 - 15.0) + 10.0),
        30.0 * t * t * (t * (t - 2.0) + 1.0),
    )
}

/// The staircase's height and slope at y.
pub(super) fn steps(s: &Steps, y: f64) -> (f64, f64) {
    let local = y - s.first_m;
    if local <= 0.0 {
        return (0.0, 0.0);
    }
    let k = (local / s.run_m).floor();
    if k >= f64::from(s.count) {
        return (s.height_m * f64::from(s.count), 0.0);
    }
    let into = local - k * s.run_m;
    let (r, dr) = smooth(into / s.edge_m);
    (
        s.height_m * (k + r),
        if into < s.edge_m {
            s.height_m * dr / s.edge_m
        } else {
            0.0
        },
    )
}

/// The boulders' height and gradient at (x, y): the highest of the blocks of this cell and
/// its eight neighbours (each within its own cell).
pub(super) fn boulders(b: &Boulders, seed: u64, x: f64, y: f64) -> (f64, f64, f64) {
    let (cx, cy) = (
        (x / b.spacing_m).floor() as i64,
        (y / b.spacing_m).floor() as i64,
    );
    let mut best = (0.0, 0.0, 0.0);
    for jy in cy - 1..=cy + 1 {
        for jx in cx - 1..=cx + 1 {
            let h = hash(seed ^ 0xB001_DE75, jx, jy);
            if unit(h) >= b.fill {
                continue;
            }
            let h2 = hash(h, 1, 2);
            let h3 = hash(h, 3, 4);
            let radius = b.radius_m * (0.6 + 0.4 * unit(h2));
            let height = b.height_m * (0.6 + 0.4 * unit(h3));
            // Its centre where it fits inside the cell.
            let room = b.spacing_m - 2.0 * radius;
            let ox = jx as f64 * b.spacing_m + radius + room * unit(hash(h, 5, 6));
            let oy = jy as f64 * b.spacing_m + radius + room * unit(hash(h, 7, 8));
            let (rx, ry) = (x - ox, y - oy);
            let s2 = (rx * rx + ry * ry) / (radius * radius);
            if s2 >= 1.0 {
                continue;
            }
            // A rounded block: (1 - s^4)^2, flat-topped, meeting the ground with zero slope.
            let w = 1.0 - s2 * s2;
            let z = height * w * w;
            if z > best.0 {
                // d/dx of (1 - s2^2)^2 = 2 w * (-2 s2) * 2 rx / r^2.
                let k = -8.0 * height * w * s2 / (radius * radius);
                best = (z, k * rx, k * ry);
            }
        }
    }
    best
}

/// The crater profile's height and slope at y: the slope runs from 0 to the climb's over the
/// half metre before y = 0, stays, turns to the descent's across the rim, stays, and eases to
/// the floor over 0.5 m; the height is its integral (piecewise quadratic, C1), 0 before the
/// climb.
pub(super) fn crater_profile(c: &CraterRim, y: f64) -> (f64, f64) {
    let (up, down) = (
        c.climb_deg.to_radians().tan(),
        -c.descent_deg.to_radians().tan(),
    );
    let ease = 0.5;
    let rim0 = c.climb_length_m - 0.5 * c.rim_width_m;
    let rim1 = c.climb_length_m + 0.5 * c.rim_width_m;
    let floor0 = rim1 + c.descent_length_m;
    // Knots of the slope (piecewise linear between them, constant outside).
    let knots = [
        (-ease, 0.0),
        (0.0, up),
        (rim0, up),
        (rim1, down),
        (floor0, down),
        (floor0 + ease, 0.0),
    ];
    let mut h = 0.0;
    let mut prev = knots[0];
    if y <= prev.0 {
        return (0.0, 0.0);
    }
    for &(ky, ks) in &knots[1..] {
        if y <= ky {
            let t = (y - prev.0) / (ky - prev.0).max(1e-12);
            let s = prev.1 + t * (ks - prev.1);
            return (h + 0.5 * (prev.1 + s) * (y - prev.0), s);
        }
        h += 0.5 * (prev.1 + ks) * (ky - prev.0);
        prev = (ky, ks);
    }
    (h, 0.0)
}
