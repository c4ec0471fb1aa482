//! Body altitude selection and stroke checks (report section 5, Eq 46-53).

use crate::LegBuf;
use crate::geometry::Geometry;

/// Why a set of lengths cannot be commanded.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StrokeError {
    /// The relative lengths span more than the stroke: infeasible at any altitude (section 5).
    #[error(
        "legs {low} ({low_m:.4} m) and {high} ({high_m:.4} m) span {span_m:.4} m, more than the stroke {stroke_m:.4} m: infeasible at any altitude"
    )]
    SpanExceedsStroke {
        /// Leg that limits from below.
        low: usize,
        /// Its length with `dl_j = 0`.
        low_m: f64,
        /// Leg that limits from above.
        high: usize,
        /// Its length with `dl_j = 0`.
        high_m: f64,
        /// `high_m - low_m`.
        span_m: f64,
        /// The usable stroke of that pair.
        stroke_m: f64,
    },
    /// A commanded length is outside its leg's stroke.
    #[error(
        "leg {leg}: commanded length {length_m:.4} m is outside its stroke [{l_min_m:.4}, {l_max_m:.4}] m"
    )]
    OutOfStroke {
        /// Leg index.
        leg: usize,
        /// Commanded length.
        length_m: f64,
        /// Shortest allowed.
        l_min_m: f64,
        /// Longest allowed.
        l_max_m: f64,
    },
}

/// What the altitude step chose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Altitude {
    /// Nominal length the extremes were centred on, metres.
    pub nominal_m: f64,
    /// Common shift added to every leg (`l_inc` of Eq 50), metres.
    pub shift_m: f64,
    /// True when Eq 50's shift violated a stroke and the nearest feasible shift was used
    /// (the report allows adjusting the altitude "to avoid joint motion limit constraints").
    pub limited: bool,
}

/// Eq 51: `inc = (2 l_nom - l_low - l_high) / 2`.
pub fn increment(l_nom: f64, l_low: f64, l_high: f64) -> f64 {
    (2.0 * l_nom - l_low - l_high) / 2.0
}

/// Sections 5 (Eq 48-50): `xi` holds `l_i^xi = l_i + dl_i` computed with `dl_j = 0`; shifts
/// them in place so the shortest and longest are equally far from `nominal_m` (default Eq 49,
/// mid-stroke), then checks every leg's stroke.
pub fn select(
    g: &Geometry,
    n: usize,
    xi: &mut LegBuf,
    nominal_m: Option<f64>,
) -> Result<Altitude, StrokeError> {
    let legs = g.legs();
    let (mut low, mut high) = (0, 0);
    // Feasible common shifts: [max(l_min - xi), min(l_max - xi)].
    let (mut lo_shift, mut lo_leg) = (f64::NEG_INFINITY, 0);
    let (mut hi_shift, mut hi_leg) = (f64::INFINITY, 0);
    for i in 0..n {
        if xi[i] < xi[low] {
            low = i;
        }
        if xi[i] > xi[high] {
            high = i;
        }
        if legs[i].l_min_m - xi[i] > lo_shift {
            lo_shift = legs[i].l_min_m - xi[i];
            lo_leg = i;
        }
        if legs[i].l_max_m - xi[i] < hi_shift {
            hi_shift = legs[i].l_max_m - xi[i];
            hi_leg = i;
        }
    }
    if lo_shift > hi_shift {
        return Err(StrokeError::SpanExceedsStroke {
            low: lo_leg,
            low_m: xi[lo_leg],
            high: hi_leg,
            high_m: xi[hi_leg],
            span_m: xi[hi_leg] - xi[lo_leg],
            stroke_m: legs[hi_leg].l_max_m - legs[lo_leg].l_min_m,
        });
    }
    let nominal_m = nominal_m.unwrap_or_else(|| g.mid_stroke_m());
    let inc = increment(nominal_m, xi[low], xi[high]);
    let shift_m = inc.clamp(lo_shift, hi_shift);
    for v in xi.iter_mut().take(n) {
        *v += shift_m;
    }
    check(g, n, xi)?;
    Ok(Altitude {
        nominal_m,
        shift_m,
        limited: shift_m != inc,
    })
}

/// Checks every commanded length against its leg's stroke (joint limits).
pub fn check(g: &Geometry, n: usize, lengths: &LegBuf) -> Result<(), StrokeError> {
    for (i, leg) in g.legs().iter().enumerate().take(n) {
        // A hair of tolerance for the shift's own rounding at the stroke ends.
        let tol = 1e-12;
        if !(lengths[i] >= leg.l_min_m - tol && lengths[i] <= leg.l_max_m + tol) {
            return Err(StrokeError::OutOfStroke {
                leg: i,
                length_m: lengths[i],
                l_min_m: leg.l_min_m,
                l_max_m: leg.l_max_m,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::MAX_LEGS;
    use crate::geometry::Leg;

    /// Leg lengths `l0`, `l1` in a per-leg buffer.
    fn two_lengths(l0: f64, l1: f64) -> [f64; MAX_LEGS] {
        let mut xi = [0.0; MAX_LEGS];
        xi[..2].copy_from_slice(&[l0, l1]);
        xi
    }

    fn two(l_min_m: f64, l_max_m: f64) -> Geometry {
        let leg = |name: &str| Leg {
            name: name.into(),
            x_m: 0.0,
            y_m: 0.0,
            l_min_m,
            l_max_m,
        };
        Geometry::new(vec![leg("a"), leg("b")]).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn eq51_to_53_example() {
        assert!((increment(0.7, 0.2, 0.5) - 0.35).abs() < 1e-15);
        let g = two(0.3, 1.1); // mid-stroke 0.7
        let mut xi = two_lengths(0.2, 0.5);
        let a = select(&g, 2, &mut xi, None).unwrap_or_else(|e| panic!("{e}"));
        assert!((a.shift_m - 0.35).abs() < 1e-12 && !a.limited);
        assert!((xi[0] - 0.55).abs() < 1e-12 && (xi[1] - 0.85).abs() < 1e-12);
        // Same with the nominal given explicitly on a different stroke.
        let g = two(0.1, 2.0);
        let mut xi = two_lengths(0.2, 0.5);
        select(&g, 2, &mut xi, Some(0.7)).unwrap_or_else(|e| panic!("{e}"));
        assert!((xi[0] - 0.55).abs() < 1e-12 && (xi[1] - 0.85).abs() < 1e-12);
    }

    #[test]
    fn span_beyond_stroke_names_both_legs() {
        let g = two(0.3, 0.6);
        let mut xi = two_lengths(0.2, 0.6);
        let e = select(&g, 2, &mut xi, None);
        assert!(
            matches!(
                e,
                Err(StrokeError::SpanExceedsStroke {
                    low: 0,
                    high: 1,
                    ..
                })
            ),
            "{e:?}"
        );
        let msg = e.map(|_| String::new()).unwrap_or_else(|e| e.to_string());
        assert!(
            msg.contains("span 0.4000 m, more than the stroke 0.3000 m"),
            "{msg}"
        );
    }

    #[test]
    fn nominal_override_is_moved_inside_the_stroke() {
        let g = two(0.3, 0.9);
        let mut xi = two_lengths(0.4, 0.6);
        let a = select(&g, 2, &mut xi, Some(0.85)).unwrap_or_else(|e| panic!("{e}"));
        assert!(a.limited);
        assert!((xi[1] - 0.9).abs() < 1e-12 && (xi[0] - 0.7).abs() < 1e-12);
    }
}
