//! Static stability: the support polygon of the feet in contact (the convex hull of their
//! ground-plane projections) and the centre of gravity's signed distance to its edge, the
//! stability margin (positive inside). A statically stable walker keeps the margin positive;
//! a frame walker's gait checks it before it lifts a frame, the emulator at every tick.
//!
//! Fixed buffers of [`MAX_LEGS`] points, no allocation: it runs per tick.

use crate::MAX_LEGS;

/// A point in the ground plane, m.
pub type Point = (f64, f64);

/// The counter-clockwise convex hull of `pts` (monotone chain; collinear and repeated points
/// dropped) into `out`; returns its vertex count (fewer than 3: the points are on a line).
pub fn convex_hull(pts: &[Point], out: &mut [Point; 2 * MAX_LEGS]) -> usize {
    let n = pts.len().min(MAX_LEGS);
    let mut p = [(0.0, 0.0); MAX_LEGS];
    p[..n].copy_from_slice(&pts[..n]);
    let p = &mut p[..n];
    p.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut m = 0;
    for i in 0..n {
        if m == 0 || p[i] != p[m - 1] {
            p[m] = p[i];
            m += 1;
        }
    }
    let p = &p[..m];
    if m < 3 {
        out[..m].copy_from_slice(p);
        return m;
    }
    let cross =
        |o: Point, a: Point, b: Point| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
    let mut h = 0;
    for pass in 0..2 {
        let start = h;
        for k in 0..m {
            let q = if pass == 0 { p[k] } else { p[m - 1 - k] };
            while h >= start + 2 && cross(out[h - 2], out[h - 1], q) <= 1e-12 {
                h -= 1;
            }
            out[h] = q;
            h += 1;
        }
        h -= 1;
    }
    h
}

/// Signed distance from `c` to the edge of the convex hull of `pts`, m: positive inside,
/// negative outside, `-inf` when the hull has no area (fewer than three feet off one line:
/// no static support in 3-D).
pub fn margin(pts: &[Point], c: Point) -> f64 {
    let mut hull = [(0.0, 0.0); 2 * MAX_LEGS];
    let h = convex_hull(pts, &mut hull);
    if h < 3 {
        return f64::NEG_INFINITY;
    }
    let mut inside = f64::INFINITY;
    let mut outside: f64 = 0.0;
    let mut out = false;
    for i in 0..h {
        let (a, b) = (hull[i], hull[(i + 1) % h]);
        let (ex, ey) = (b.0 - a.0, b.1 - a.1);
        let len = ex.hypot(ey);
        // Left of a counter-clockwise edge is inside.
        let side = (ex * (c.1 - a.1) - ey * (c.0 - a.0)) / len;
        inside = inside.min(side);
        if side < 0.0 {
            out = true;
            // Distance to the segment, not the line: the nearest point may be a vertex.
            let t = (((c.0 - a.0) * ex + (c.1 - a.1) * ey) / (len * len)).clamp(0.0, 1.0);
            let d = (c.0 - a.0 - t * ex).hypot(c.1 - a.1 - t * ey);
            outside = if outside == 0.0 { d } else { outside.min(d) };
        }
    }
    if out { -outside } else { inside }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SQUARE: [Point; 4] = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)];

    #[test]
    fn margin_of_a_square() {
        assert!((margin(&SQUARE, (0.0, 0.0)) - 1.0).abs() < 1e-12);
        assert!((margin(&SQUARE, (0.25, 0.5)) - 0.5).abs() < 1e-12);
        // On the edge, then outside beside an edge and beyond a corner.
        assert!(margin(&SQUARE, (1.0, 0.0)).abs() < 1e-12);
        assert!((margin(&SQUARE, (1.5, 0.0)) + 0.5).abs() < 1e-12);
        assert!((margin(&SQUARE, (4.0, 5.0)) + 5.0).abs() < 1e-12);
    }

    #[test]
    fn interior_and_repeated_points_do_not_change_the_hull() {
        let pts = [
            (1.0, 1.0),
            (0.2, 0.1),
            (-1.0, 1.0),
            (-1.0, -1.0),
            (1.0, -1.0),
            (1.0, 1.0),
            (0.0, 1.0),
        ];
        let mut hull = [(0.0, 0.0); 2 * MAX_LEGS];
        assert_eq!(convex_hull(&pts, &mut hull), 4);
        assert_eq!(margin(&pts, (0.3, -0.2)), margin(&SQUARE, (0.3, -0.2)));
    }

    #[test]
    fn feet_on_a_line_give_no_support() {
        let line = [(0.0, -1.0), (0.0, 0.0), (0.0, 1.0)];
        assert_eq!(margin(&line, (0.0, 0.0)), f64::NEG_INFINITY);
        assert_eq!(margin(&line[..2], (0.0, 0.0)), f64::NEG_INFINITY);
    }

    #[test]
    fn margin_is_the_distance_to_the_nearest_edge_of_a_triangle() {
        // Right triangle (0,0), (3,0), (0,4): hypotenuse 5 long.
        let tri = [(0.0, 0.0), (3.0, 0.0), (0.0, 4.0)];
        let c = (0.5, 0.5);
        // Edges: y = 0 (0.5), x = 0 (0.5), 4x + 3y = 12 ((12 - 3.5) / 5 = 1.7).
        assert!((margin(&tri, c) - 0.5).abs() < 1e-12);
        let c = (1.0, 2.0);
        assert!((margin(&tri, c) - ((12.0 - 10.0) / 5.0_f64).min(1.0)).abs() < 1e-12);
    }
}
