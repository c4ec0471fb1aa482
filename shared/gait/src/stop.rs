//! Why a walk stops: the reasons the gait planner gives, each naming what it is about.

use crate::Phase;
use minslip_rig::FrameName;

/// Why the walk cannot go on.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StopReason {
    /// A leg cannot reach its next foothold, or cannot lift its foot clear of the terrain.
    #[error("leg {leg} would need {need_m:.3} m to {what}, outside its stroke [{min_m}, {max_m}]")]
    Stroke {
        /// Leg index.
        leg: usize,
        /// The length it would need, m.
        need_m: f64,
        /// Stroke minimum, m.
        min_m: f64,
        /// Stroke maximum, m.
        max_m: f64,
        /// What for.
        what: &'static str,
    },
    /// Lifting the frame (or sliding it) would leave too small a stability margin.
    #[error(
        "lifting the {frame} frame leaves a stability margin of {margin_m:.3} m, below gait.min_margin_m ({min_m} m)"
    )]
    Stability {
        /// The frame that would lift.
        frame: FrameName,
        /// The smallest margin over the slide, m.
        margin_m: f64,
        /// The gait's minimum, m.
        min_m: f64,
    },
    /// A foothold is steeper than the gait allows (the edge of a step, the flank of a
    /// boulder): the foot would slide off it.
    #[error(
        "leg {leg}'s next foothold ({x_m:.3}, {y_m:.3}) is inclined {slope_deg:.1} deg, steeper than gait.max_foothold_slope_deg ({max_deg:.1} deg)"
    )]
    Foothold {
        /// Leg index.
        leg: usize,
        /// World x, m.
        x_m: f64,
        /// World y, m.
        y_m: f64,
        /// The ground's inclination there, deg.
        slope_deg: f64,
        /// The gait's limit, deg.
        max_deg: f64,
    },
    /// A foothold (or the path to it) is where the ground is not known.
    #[error("leg {leg}'s path to its next foothold crosses ({x_m:.3}, {y_m:.3}), off the terrain")]
    OffTerrain {
        /// Leg index.
        leg: usize,
        /// World x, m.
        x_m: f64,
        /// World y, m.
        y_m: f64,
    },
    /// A lowered leg reached its stroke's end without touching the ground.
    #[error("leg {leg} reached the end of its stroke ({max_m} m) without touching the ground")]
    NoGround {
        /// Leg index.
        leg: usize,
        /// Stroke maximum, m.
        max_m: f64,
    },
    /// The feet in contact do not span a plane to level the body parallel to.
    #[error("the feet in contact do not span a plane (gait.body = \"terrain\")")]
    NoPlane,
    /// A phase did not finish in time (an actuator that does not move, say).
    #[error("the {phase} phase did not finish in {limit_s} s")]
    Stalled {
        /// The phase.
        phase: Phase,
        /// The limit, s.
        limit_s: f64,
    },
}

impl StopReason {
    /// The leg it is about, if one.
    pub fn leg(&self) -> Option<usize> {
        match *self {
            Self::Stroke { leg, .. }
            | Self::Foothold { leg, .. }
            | Self::OffTerrain { leg, .. }
            | Self::NoGround { leg, .. } => Some(leg),
            Self::Stability { .. } | Self::NoPlane | Self::Stalled { .. } => None,
        }
    }
}
