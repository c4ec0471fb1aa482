//! Which foot is presumed not to slip (report section 4.1.1, leveling-math.md §6).
//!
//! Each strategy is a pure function of one stance. Feet out of ground contact are never
//! chosen; ties break on the lowest leg index (costs equal within [`TIE`]).

use crate::MAX_LEGS;
use crate::geometry::{Attitude, Geometry, Stance};
use crate::slopes::FootSlope;

/// Costs closer than this count as a tie.
pub const TIE: f64 = 1e-12;

minslip_names::named! {
    /// A non-slip foot prediction strategy.
    #[derive(Default)]
    pub enum Strategy: "non-slip strategy" {
        /// No force sensing: the leg whose length is closest to the mean of the contact legs.
        ClosestToMean = "closest-to-mean",
        /// Drop the longest and shortest contact legs, take the highest normal force (the
        /// report's recommended method; with fewer than three contacts, highest force of all).
        #[default]
        MaxForceTrimmed = "max-force-trimmed",
        /// Highest available traction `N (mu cos s - k sin s)`, `s` the local slope angle.
        MaxTraction = "max-traction",
        /// The foot nearest the axis about which the body neither rises nor falls.
        TiltAxis = "tilt-axis",
    }
}

/// Traction model for [`Strategy::MaxTraction`]: `T_max = N (mu cos s - slope_coeff sin s)`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Traction {
    /// Friction-like coefficient.
    pub mu: f64,
    /// Weight of the slope term (1 for the Coulomb form).
    pub slope_coeff: f64,
}

impl Default for Traction {
    fn default() -> Self {
        Self {
            mu: 0.6,
            slope_coeff: 1.0,
        }
    }
}

/// Why no foot could be chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NonSlipError {
    /// No foot touches the ground.
    #[error("no foot is in ground contact")]
    NoContact,
}

/// The choice and how it was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Choice {
    /// The foot presumed not to slip.
    pub foot: usize,
    /// True when the strategy could not apply as stated (e.g. max-force-trimmed with fewer
    /// than three contacts, tilt-axis with no rotation) and used its documented fall-back.
    pub fallback: bool,
}

/// Lowest-cost contact foot, ties to the lowest index. `cost` returns `None` to skip a foot.
fn argmin(stance: &Stance, mut cost: impl FnMut(usize) -> Option<f64>) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for i in 0..stance.n {
        if !stance.contact[i] {
            continue;
        }
        let Some(c) = cost(i) else { continue };
        let c = if c.is_finite() { c } else { f64::INFINITY };
        match best {
            Some((_, b)) if c >= b - TIE => {}
            _ => best = Some((i, c)),
        }
    }
    best.map(|(i, _)| i)
}

fn closest_to_mean(stance: &Stance) -> Option<usize> {
    let k = stance.contacts() as f64;
    let mean = (0..stance.n)
        .filter(|&i| stance.contact[i])
        .map(|i| stance.length_m[i])
        .sum::<f64>()
        / k;
    argmin(stance, |i| Some((stance.length_m[i] - mean).abs()))
}

fn max_force(stance: &Stance, skip: [Option<usize>; 2]) -> Option<usize> {
    argmin(stance, |i| {
        if skip.contains(&Some(i)) {
            None
        } else {
            Some(-stance.normal_force_n[i])
        }
    })
}

/// Predicts the non-slipping foot.
///
/// `slopes` are the local slopes (for max-traction), `target` the attitude the maneuver goes
/// to (for tilt-axis).
pub fn choose(
    g: &Geometry,
    stance: &Stance,
    strategy: Strategy,
    traction: Traction,
    slopes: &[FootSlope; MAX_LEGS],
    target: Attitude,
) -> Result<Choice, NonSlipError> {
    let contacts = stance.contacts();
    if contacts == 0 {
        return Err(NonSlipError::NoContact);
    }
    let done = |foot: Option<usize>, fallback| {
        foot.map(|foot| Choice { foot, fallback })
            .ok_or(NonSlipError::NoContact)
    };
    match strategy {
        Strategy::ClosestToMean => done(closest_to_mean(stance), false),
        Strategy::MaxForceTrimmed => {
            if contacts < 3 {
                return done(max_force(stance, [None, None]), true);
            }
            // The shortest and longest contact legs (lowest index among equals).
            let shortest = argmin(stance, |i| Some(stance.length_m[i]));
            let longest = argmin(stance, |i| Some(-stance.length_m[i]));
            match max_force(stance, [shortest, longest]) {
                Some(f) => done(Some(f), false),
                // All contact legs of equal length: both picks fell on one leg; use the rest.
                None => done(max_force(stance, [None, None]), true),
            }
        }
        Strategy::MaxTraction => done(
            argmin(stance, |i| {
                let n = slopes[i].normal();
                let (cs, ss) = (n.z, (n.x * n.x + n.y * n.y).sqrt());
                Some(-stance.normal_force_n[i] * (traction.mu * cs - traction.slope_coeff * ss))
            }),
            false,
        ),
        Strategy::TiltAxis => {
            let dt = target.pitch_rad - stance.attitude.pitch_rad;
            let dg = target.roll_rad - stance.attitude.roll_rad;
            if dt.hypot(dg) < 1e-12 {
                return done(closest_to_mean(stance), true);
            }
            // Vertical motion of each hip for the rotation (SZA's small-angle form, Eq 3); the
            // altitude rule (Eq 50) centres the extremes, so the body neither rises nor falls
            // where the motion equals the mid-range of the contact feet.
            let dz = |i: usize| g.legs()[i].y_m * dt.sin() - g.legs()[i].x_m * dg.sin();
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for i in (0..stance.n).filter(|&i| stance.contact[i]) {
                lo = lo.min(dz(i));
                hi = hi.max(dz(i));
            }
            let mid = 0.5 * (lo + hi);
            done(argmin(stance, |i| Some((dz(i) - mid).abs())), false)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::NonSlipError::NoContact;
    use super::Strategy::{ClosestToMean, MaxForceTrimmed, MaxTraction, TiltAxis};
    use super::*;
    use crate::geometry::Leg;
    use crate::slopes::Dir;

    fn square() -> Geometry {
        let leg = |x_m, y_m| Leg::new(format!("{x_m},{y_m}"), (x_m, y_m), (0.1, 2.0));
        Geometry::new(vec![
            leg(0.5, 0.5),
            leg(0.5, -0.5),
            leg(-0.5, 0.5),
            leg(-0.5, -0.5),
            leg(0.0, 0.0),
        ])
        .unwrap_or_else(|e| panic!("{e}"))
    }

    /// Name, strategy, lengths, forces, contacts, target (pitch, roll deg), pitch slope
    /// tangents, the choice.
    type Case = (
        &'static str,
        Strategy,
        [f64; 5],
        [f64; 5],
        [bool; 5],
        (f64, f64),
        [f64; 5],
        Result<(usize, bool), NonSlipError>,
    );

    fn check(&(name, strategy, lengths, forces, contact, target, tangents, want): &Case) {
        let g = square();
        let mut st = Stance::uniform(&lengths, Attitude::default());
        st.normal_force_n[..5].copy_from_slice(&forces);
        st.contact[..5].copy_from_slice(&contact);
        let mut slopes = [FootSlope::default(); MAX_LEGS];
        for (s, t) in slopes.iter_mut().zip(tangents) {
            s.pitch = Dir::from_tan(t);
        }
        let target = Attitude::from_deg(target.0, target.1);
        let got = choose(&g, &st, strategy, Traction::default(), &slopes, target);
        assert_eq!(got.map(|ch| (ch.foot, ch.fallback)), want, "case {name}");
    }

    const ALL_IN: [bool; 5] = [true; 5];
    const FLAT: [f64; 5] = [0.0; 5];

    /// Crafted samples with the foot each strategy must choose.
    #[rustfmt::skip]
    const CRAFTED: &[Case] = &[
        ("mean: leg 4 is the mean", ClosestToMean, [0.8, 1.2, 0.9, 1.1, 1.0], [1.0; 5], ALL_IN, (5.0, 0.0), FLAT, Ok((4, false))),
        ("mean: mean leg in the air is skipped", ClosestToMean, [0.8, 1.2, 0.95, 1.1, 1.0], [1.0; 5], [true, true, true, true, false], (5.0, 0.0), FLAT, Ok((2, false))),
        ("mean: tie breaks low", ClosestToMean, [0.9, 1.1, 0.9, 1.1, 5.0], [1.0; 5], [true, true, true, true, false], (5.0, 0.0), FLAT, Ok((0, false))),
        ("trimmed: heaviest is the longest, dropped", MaxForceTrimmed, [0.8, 1.2, 0.9, 1.1, 1.0], [100.0, 500.0, 200.0, 300.0, 250.0], ALL_IN, (5.0, 0.0), FLAT, Ok((3, false))),
        ("trimmed: shortest dropped too", MaxForceTrimmed, [0.8, 1.2, 0.9, 1.1, 1.0], [900.0, 500.0, 200.0, 300.0, 250.0], ALL_IN, (5.0, 0.0), FLAT, Ok((3, false))),
        ("trimmed: two contacts fall back to max force", MaxForceTrimmed, [0.8, 1.2, 0.9, 1.1, 1.0], [100.0, 500.0, 900.0, 300.0, 250.0], [true, true, false, false, false], (5.0, 0.0), FLAT, Ok((1, true))),
        ("trimmed: one contact", MaxForceTrimmed, [0.8, 1.2, 0.9, 1.1, 1.0], [100.0, 500.0, 900.0, 300.0, 250.0], [false, false, false, true, false], (5.0, 0.0), FLAT, Ok((3, true))),
        ("trimmed: no contact", MaxForceTrimmed, [1.0; 5], [1.0; 5], [false; 5], (5.0, 0.0), FLAT, Err(NoContact)),
        ("trimmed: equal force ties low", MaxForceTrimmed, [0.8, 1.2, 0.9, 1.1, 1.0], [1.0; 5], ALL_IN, (5.0, 0.0), FLAT, Ok((2, false))),
        ("traction: steep heavy foot loses to a flat lighter one", MaxTraction, [1.0; 5], [300.0, 250.0, 100.0, 100.0, 100.0], ALL_IN, (5.0, 0.0), [0.5, 0.0, 0.0, 0.0, 0.0], Ok((1, false))),
        ("traction: air foot never chosen", MaxTraction, [1.0; 5], [300.0, 250.0, 100.0, 100.0, 900.0], [true, true, true, true, false], (5.0, 0.0), FLAT, Ok((0, false))),
        ("tilt-axis: pitch turns about the x axis through the middle", TiltAxis, [1.0; 5], [1.0; 5], ALL_IN, (5.0, 0.0), FLAT, Ok((4, false))),
        ("tilt-axis: centre foot lifted, ties break low", TiltAxis, [1.0; 5], [1.0; 5], [true, true, true, true, false], (0.0, 5.0), FLAT, Ok((0, false))),
        ("tilt-axis: no rotation falls back to closest-to-mean", TiltAxis, [0.8, 1.2, 0.9, 1.1, 1.0], [1.0; 5], ALL_IN, (0.0, 0.0), FLAT, Ok((4, true))),
    ];

    #[test]
    fn strategies_on_crafted_samples() {
        for c in CRAFTED {
            check(c);
        }
    }
}
