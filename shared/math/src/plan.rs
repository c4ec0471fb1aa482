//! The whole leveling computation for one sample: slopes, non-slip foot, method, altitude and
//! stroke, predicted slip (report section 4.4.2, Figure 13); slip limits and splitting a
//! maneuver into steps under a maximum slip (section 6).

use crate::altitude::{self, Altitude, StrokeError};
use crate::geometry::{Attitude, Geometry, Maneuver, Stance};
use crate::methods::{self, Method, MethodError};
use crate::nonslip::{self, Choice, NonSlipError, Strategy, Traction};
use crate::slip;
use crate::slopes::{FootSlope, SlopeContext, SlopeSource, foot_slopes, slopes_at_feet};
use crate::{LegBuf, MAX_LEGS};
use nalgebra::Vector3;

/// Solver settings (from the rig file's `[solver]` table).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SolverConfig {
    /// Leveling method.
    pub method: Method,
    /// Non-slip foot strategy.
    pub strategy: Strategy,
    /// Traction model for [`Strategy::MaxTraction`].
    pub traction: Traction,
    /// Preferred slope estimate.
    pub slope_source: SlopeSource,
    /// Horizontal separation below which Eq 9 / 31 count as dividing by zero, metres.
    pub degenerate_tol_m: f64,
    /// Nominal leg length for the altitude step; `None` = mid-stroke (Eq 49).
    pub nominal_length_m: Option<f64>,
}

impl Default for SolverConfig {
    fn default() -> Self {
        Self {
            method: Method::Msza,
            strategy: Strategy::MaxForceTrimmed,
            traction: Traction::default(),
            slope_source: SlopeSource::FootPositions,
            degenerate_tol_m: 0.01,
            nominal_length_m: None,
        }
    }
}

/// Why a maneuver could not be planned.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The stance has a different number of legs than the geometry.
    #[error("stance has {got} legs, the walker {want}")]
    LegCount {
        /// Legs in the stance.
        got: usize,
        /// Legs of the walker.
        want: usize,
    },
    /// A leg length is not a finite positive number.
    #[error("leg {leg}: length {value} m is not a finite positive number")]
    BadLength {
        /// Leg index.
        leg: usize,
        /// Offending value.
        value: f64,
    },
    /// A normal force is not finite.
    #[error("leg {leg}: normal force {value} N is not finite")]
    BadForce {
        /// Leg index.
        leg: usize,
        /// Offending value.
        value: f64,
    },
    /// An attitude is not finite or outside (-90 deg, 90 deg].
    #[error(
        "{which} attitude (pitch {pitch_deg} deg, roll {roll_deg} deg) is outside (-90, 90] deg or not finite"
    )]
    BadAttitude {
        /// "current" or "target".
        which: &'static str,
        /// Pitch, degrees.
        pitch_deg: f64,
        /// Roll, degrees.
        roll_deg: f64,
    },
    /// A requested non-slip foot does not exist.
    #[error("non-slip foot {foot} does not exist (the walker has {legs} legs)")]
    NoSuchFoot {
        /// Requested index.
        foot: usize,
        /// Legs of the walker.
        legs: usize,
    },
    /// A requested non-slip foot is not on the ground.
    #[error("non-slip foot {foot} is not in ground contact")]
    FootInAir {
        /// Requested index.
        foot: usize,
    },
    /// The slip limit is not a finite positive number.
    #[error("slip limit {value} m is not a finite positive number")]
    BadSlipLimit {
        /// Offending value.
        value: f64,
    },
    /// More than [`MAX_STEPS`] steps would be needed to stay under the slip limit.
    #[error("more than {max} steps would be needed to keep every step's slip under {limit_m} m")]
    TooManySteps {
        /// Largest step count.
        max: usize,
        /// The limit, metres.
        limit_m: f64,
    },
    /// The method failed.
    #[error(transparent)]
    Method(#[from] MethodError),
    /// No non-slip foot.
    #[error(transparent)]
    NonSlip(#[from] NonSlipError),
    /// Stroke or joint limits.
    #[error(transparent)]
    Stroke(#[from] StrokeError),
}

/// A planned maneuver: what to command and what it is predicted to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// Method used.
    pub method: Method,
    /// Number of legs.
    pub n: usize,
    /// Foot presumed not to slip.
    pub non_slip_foot: usize,
    /// The non-slip strategy used its fall-back (see [`Choice::fallback`]).
    pub nonslip_fallback: bool,
    /// Attitude at the start.
    pub start_attitude: Attitude,
    /// Commanded attitude.
    pub target_attitude: Attitude,
    /// Leg lengths at the start, metres.
    pub start_m: LegBuf,
    /// Commanded leg lengths, metres.
    pub target_m: LegBuf,
    /// Predicted slip magnitude per foot, metres.
    pub predicted_slip_m: LegBuf,
    /// Signed normal displacement the method asks of each foot, metres.
    pub off_terrain_m: LegBuf,
    /// Slope used at each foot.
    pub slopes: [FootSlope; MAX_LEGS],
    /// Altitude step (minimum-slip methods only).
    pub altitude: Option<Altitude>,
}

impl Plan {
    /// Commanded change of leg `i`, metres.
    pub fn delta_m(&self, i: usize) -> f64 {
        self.target_m[i] - self.start_m[i]
    }

    /// Largest predicted slip, metres.
    pub fn max_slip_m(&self) -> f64 {
        self.predicted_slip_m[..self.n]
            .iter()
            .fold(0.0, |a, b| a.max(*b))
    }
}

/// One planning question (the inputs of Figure 13): the walker, where it stands, the absolute
/// attitude asked of it, the solver's settings and what the slope estimate may use. Every
/// planning function takes one.
#[derive(Debug, Clone, Copy)]
pub struct Problem<'a> {
    /// The walker.
    pub geometry: &'a Geometry,
    /// Where it stands.
    pub stance: &'a Stance,
    /// The absolute attitude asked for.
    pub target: Attitude,
    /// Method, strategy and the rest of `[solver]`.
    pub config: &'a SolverConfig,
    /// What the slope estimate may use besides the stance.
    pub terrain: &'a SlopeContext<'a>,
}

impl<'a> Problem<'a> {
    /// The question of reaching `target` from `stance`.
    pub fn new(
        geometry: &'a Geometry,
        stance: &'a Stance,
        target: Attitude,
        config: &'a SolverConfig,
        terrain: &'a SlopeContext<'a>,
    ) -> Self {
        Self {
            geometry,
            stance,
            target,
            config,
            terrain,
        }
    }

    /// The same question from another stance towards another target.
    pub fn from_stance<'b>(&self, stance: &'b Stance, target: Attitude) -> Problem<'b>
    where
        'a: 'b,
    {
        Problem {
            stance,
            target,
            ..*self
        }
    }

    fn maneuver(&self) -> Maneuver<'a> {
        Maneuver {
            geometry: self.geometry,
            stance: self.stance,
            target: self.target,
        }
    }

    fn validate(&self) -> Result<(), PlanError> {
        let (g, stance) = (self.geometry, self.stance);
        if stance.n != g.len() {
            return Err(PlanError::LegCount {
                got: stance.n,
                want: g.len(),
            });
        }
        for i in 0..stance.n {
            let l = stance.length_m[i];
            if !(l.is_finite() && l > 0.0) {
                return Err(PlanError::BadLength { leg: i, value: l });
            }
            if !stance.normal_force_n[i].is_finite() {
                return Err(PlanError::BadForce {
                    leg: i,
                    value: stance.normal_force_n[i],
                });
            }
        }
        for (which, a) in [("current", stance.attitude), ("target", self.target)] {
            if !a.is_valid() {
                return Err(PlanError::BadAttitude {
                    which,
                    pitch_deg: a.pitch_rad.to_degrees(),
                    roll_deg: a.roll_rad.to_degrees(),
                });
            }
        }
        Ok(())
    }

    /// The slopes at every foot with `j` the non-slip foot (Eq 9 / 31, or as configured).
    pub fn slopes(&self, j: usize) -> [FootSlope; MAX_LEGS] {
        let mut slopes = [FootSlope::default(); MAX_LEGS];
        foot_slopes(self.geometry, self.stance, j, self.terrain, &mut slopes);
        slopes
    }

    /// [`Problem::slopes`] for the stance's feet already placed in the ground frame
    /// ([`crate::slopes::ground_feet`]).
    pub fn slopes_at(&self, feet: &[Vector3<f64>; MAX_LEGS], j: usize) -> [FootSlope; MAX_LEGS] {
        let mut slopes = [FootSlope::default(); MAX_LEGS];
        slopes_at_feet(feet, self.stance, j, self.terrain, &mut slopes);
        slopes
    }

    /// Length changes of the method with `dl_j = 0` for minimum-slip methods.
    fn deltas(&self, j: usize, slopes: &[FootSlope; MAX_LEGS]) -> Result<LegBuf, MethodError> {
        let (m, mut dl) = (self.maneuver(), [0.0; MAX_LEGS]);
        match self.config.method {
            Method::Sza => methods::sza(&m, &mut dl),
            Method::Iaza => methods::iaza(&m, &mut dl)?,
            Method::Msza => methods::msza(&m, j, slopes, &mut dl)?,
            Method::MszaExact => methods::msza_exact(&m, j, slopes, &mut dl)?,
        }
        Ok(dl)
    }

    /// Predicted slip and off-terrain motion of each foot for the lengths `l2` (Eq 20).
    fn predict(&self, j: usize, l2: &LegBuf, slopes: &[FootSlope; MAX_LEGS]) -> (LegBuf, LegBuf) {
        let (mut s, mut o) = ([0.0; MAX_LEGS], [0.0; MAX_LEGS]);
        let (g, st) = (self.geometry, self.stance);
        let (from, to) = ((st.attitude, &st.length_m), (self.target, l2));
        slip::predicted(g, st.n, j, from, to, slopes, &mut s, &mut o);
        (s, o)
    }
}

/// Picks the non-slip foot: the override when given (checked), else the strategy.
pub fn non_slip_foot(p: &Problem<'_>, non_slip: Option<usize>) -> Result<Choice, PlanError> {
    let stance = p.stance;
    if let Some(foot) = non_slip {
        if foot >= stance.n {
            return Err(PlanError::NoSuchFoot {
                foot,
                legs: stance.n,
            });
        }
        if !stance.contact[foot] {
            return Err(PlanError::FootInAir { foot });
        }
        return Ok(Choice {
            foot,
            fallback: false,
        });
    }
    let cfg = p.config;
    let pre = if cfg.strategy == Strategy::MaxTraction {
        // Slopes independent of the (unknown) non-slip foot: map or least-squares plane.
        p.slopes(usize::MAX)
    } else {
        [FootSlope::default(); MAX_LEGS]
    };
    let (g, target) = (p.geometry, p.target);
    Ok(nonslip::choose(
        g,
        stance,
        cfg.strategy,
        cfg.traction,
        &pre,
        target,
    )?)
}

/// Plans one maneuver to the problem's absolute attitude (Figure 13): slopes, non-slip foot
/// (`non_slip` overrides the strategy), length changes, altitude and stroke, predicted slip.
/// Allocation-free.
pub fn solve(p: &Problem<'_>, non_slip: Option<usize>) -> Result<Plan, PlanError> {
    p.validate()?;
    let choice = non_slip_foot(p, non_slip)?;
    let slopes = p.slopes(choice.foot);
    solve_given(p, choice, &slopes)
}

/// [`solve`] with the non-slip foot and the slopes already estimated (by the foot-estimator
/// service): length changes, altitude and stroke, predicted slip. Allocation-free.
pub fn solve_given(
    p: &Problem<'_>,
    choice: Choice,
    slopes: &[FootSlope; MAX_LEGS],
) -> Result<Plan, PlanError> {
    p.validate()?;
    let (g, stance, cfg) = (p.geometry, p.stance, p.config);
    let j = choice.foot;
    if j >= stance.n {
        return Err(PlanError::NoSuchFoot {
            foot: j,
            legs: stance.n,
        });
    }
    let dl = p.deltas(j, slopes)?;
    let mut target_m = [0.0; MAX_LEGS];
    for i in 0..stance.n {
        target_m[i] = stance.length_m[i] + dl[i];
    }
    let altitude = if cfg.method.is_minimum_slip() {
        Some(altitude::select(
            g,
            stance.n,
            &mut target_m,
            cfg.nominal_length_m,
        )?)
    } else {
        altitude::check(g, stance.n, &target_m)?;
        None
    };
    let (predicted_slip_m, off_terrain_m) = p.predict(j, &target_m, slopes);
    Ok(Plan {
        method: cfg.method,
        n: stance.n,
        non_slip_foot: j,
        nonslip_fallback: choice.fallback,
        start_attitude: stance.attitude,
        target_attitude: p.target,
        start_m: stance.length_m,
        target_m,
        predicted_slip_m,
        off_terrain_m,
        slopes: *slopes,
        altitude,
    })
}

/// Where a split takes each step's slopes from.
#[derive(Debug, Clone, Copy)]
enum Given<'s> {
    /// Worked out from each step's stance and the problem's slope context.
    FromStance,
    /// Estimated once, for the whole maneuver (the foot estimate's, live map included).
    Fixed(&'s [FootSlope; MAX_LEGS]),
}

impl Given<'_> {
    fn at(self, p: &Problem<'_>, j: usize) -> [FootSlope; MAX_LEGS] {
        match self {
            Given::FromStance => p.slopes(j),
            Given::Fixed(s) => *s,
        }
    }
}

/// Largest predicted slip of the method from the stance to `target` with foot `j` fixed,
/// ignoring the altitude step (a common shift does not change relative foot motion).
/// Infinite when the method cannot reach `target`.
fn max_slip_to(p: &Problem<'_>, target: Attitude, j: usize, given: Given<'_>) -> f64 {
    let p = p.from_stance(p.stance, target);
    let slopes = given.at(&p, j);
    let Ok(dl) = p.deltas(j, &slopes) else {
        return f64::INFINITY;
    };
    let mut l2 = p.stance.length_m;
    for i in 0..p.stance.n {
        l2[i] += dl[i];
    }
    let (s, _) = p.predict(j, &l2, &slopes);
    s[..p.stance.n].iter().fold(0.0, |a, b| a.max(*b))
}

/// Largest fraction `s` of the way from the stance's attitude towards the target (up to
/// `s_max`) whose predicted slip stays within `c`; `None` if even `s_max` stays within.
fn largest_fraction(
    p: &Problem<'_>,
    j: usize,
    c: f64,
    s_max: f64,
    given: Given<'_>,
) -> Option<f64> {
    let f = |s: f64| max_slip_to(p, p.stance.attitude.lerp(p.target, s), j, given);
    // Scan for the first crossing, then bisect it.
    const SCAN: usize = 64;
    let mut lo = 0.0;
    let mut hi = None;
    for k in 1..=SCAN {
        let s = s_max * k as f64 / SCAN as f64;
        if f(s) > c {
            hi = Some(s);
            break;
        }
        lo = s;
    }
    let mut hi = hi?;
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > c { hi = mid } else { lo = mid }
    }
    Some(lo)
}

/// The largest tilt change (radians, along the maneuver's direction) whose predicted slip
/// stays under `c`: the report's small-angle bound (Eq 58/59) and the exact one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlipLimits {
    /// Eq 58/59: `c / max |l_i - l_j|`; `None` when all lengths equal (Eq 58 divides by zero).
    pub small_angle_rad: Option<f64>,
    /// Exact: from the method's own slip along the maneuver; `None` if no attitude within
    /// (-90 deg, 90 deg) along that direction reaches the limit.
    pub exact_rad: Option<f64>,
}

/// Slip limits for the maneuver from `stance` towards `target` with foot `j` fixed.
pub fn slip_limits(p: &Problem<'_>, j: usize, c: f64) -> Result<SlipLimits, PlanError> {
    p.validate()?;
    let (stance, target) = (p.stance, p.target);
    if !(c.is_finite() && c > 0.0) {
        return Err(PlanError::BadSlipLimit { value: c });
    }
    let lj = stance.length_m[j];
    let small = (0..stance.n)
        .filter(|&i| i != j)
        .filter_map(|i| slip::small_angle_bound(c, lj, stance.length_m[i]))
        .fold(None, |a: Option<f64>, b| Some(a.map_or(b, |a| a.min(b))));
    let dp = target.pitch_rad - stance.attitude.pitch_rad;
    let dr = target.roll_rad - stance.attitude.roll_rad;
    let mag = dp.hypot(dr);
    if mag < 1e-12 {
        return Ok(SlipLimits {
            small_angle_rad: small,
            exact_rad: None,
        });
    }
    // Go along the direction until an angle would leave (-89.9 deg, 89.9 deg).
    let lim = 89.9f64.to_radians();
    let reach = |a: f64, d: f64| {
        if d.abs() < 1e-15 {
            f64::INFINITY
        } else {
            ((lim * d.signum()) - a) / d
        }
    };
    let s_max = reach(stance.attitude.pitch_rad, dp).min(reach(stance.attitude.roll_rad, dr));
    let exact = largest_fraction(p, j, c, s_max, Given::FromStance).map(|s| s * mag);
    Ok(SlipLimits {
        small_angle_rad: small,
        exact_rad: exact,
    })
}

/// Most steps a maneuver may be split into.
pub const MAX_STEPS: usize = 64;

/// A maneuver split into steps that each stay under a slip limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Steps {
    /// Number of steps (1 when the whole maneuver stays under the limit).
    pub count: usize,
    /// Attitude at the end of each step; the last is the target.
    pub end: [Attitude; MAX_STEPS],
    /// Predicted largest slip of each step, metres.
    pub max_slip_m: [f64; MAX_STEPS],
    /// Commanded lengths at the end of the last step, metres.
    pub final_m: LegBuf,
}

/// Splits the maneuver into the fewest steps, greedily taking the largest step whose
/// predicted slip stays within `c` from where the previous step ends (the report's slip limit,
/// Eq 58/59, applied exactly). The non-slip foot is chosen once, on the initial stance (or
/// given); each step's slopes are worked out from its stance and the problem's slope context.
pub fn split(p: &Problem<'_>, non_slip: Option<usize>, c: f64) -> Result<Steps, PlanError> {
    p.validate()?;
    let j = non_slip_foot(p, non_slip)?.foot;
    split_steps(p, j, c, Given::FromStance)
}

/// [`split`] with the non-slip foot and the slopes already estimated (by the foot-estimator
/// service, from its configured source: the live terrain map included), used for every step:
/// the split predicts the slip of the very plans [`solve_given`] will make.
pub fn split_given(
    p: &Problem<'_>,
    choice: Choice,
    slopes: &[FootSlope; MAX_LEGS],
    c: f64,
) -> Result<Steps, PlanError> {
    p.validate()?;
    if choice.foot >= p.stance.n {
        return Err(PlanError::NoSuchFoot {
            foot: choice.foot,
            legs: p.stance.n,
        });
    }
    split_steps(p, choice.foot, c, Given::Fixed(slopes))
}

fn split_steps(p: &Problem<'_>, j: usize, c: f64, given: Given<'_>) -> Result<Steps, PlanError> {
    let (stance, target) = (p.stance, p.target);
    if !(c.is_finite() && c > 0.0) {
        return Err(PlanError::BadSlipLimit { value: c });
    }
    let mut steps = Steps {
        count: 0,
        end: [Attitude::default(); MAX_STEPS],
        max_slip_m: [0.0; MAX_STEPS],
        final_m: [0.0; MAX_LEGS],
    };
    let mut cur = *stance;
    while steps.count < MAX_STEPS {
        let plan_to = |end: Attitude| {
            let q = p.from_stance(&cur, end);
            let choice = Choice {
                foot: j,
                fallback: false,
            };
            solve_given(&q, choice, &given.at(&q, j))
        };
        let full = plan_to(target)?;
        let (end, plan) = if full.max_slip_m() <= c {
            (target, full)
        } else {
            let s = largest_fraction(&p.from_stance(&cur, target), j, c, 1.0, given).unwrap_or(1.0);
            if s <= 1e-9 {
                return Err(PlanError::TooManySteps {
                    max: MAX_STEPS,
                    limit_m: c,
                });
            }
            let end = cur.attitude.lerp(target, s);
            (end, plan_to(end)?)
        };
        steps.end[steps.count] = end;
        steps.max_slip_m[steps.count] = plan.max_slip_m();
        steps.count += 1;
        cur.length_m = plan.target_m;
        cur.attitude = end;
        if end == target {
            steps.final_m = plan.target_m;
            return Ok(steps);
        }
    }
    Err(PlanError::TooManySteps {
        max: MAX_STEPS,
        limit_m: c,
    })
}
