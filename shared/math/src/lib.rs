//! Pure leveling mathematics for minslip: the attitude control methods of Nagy's 1992 CMU
//! report (CMU-RI-TR-92-07) for statically stable walkers that level with vertical leg
//! actuators only, plus the project's additions.
//!
//! Conventions (see `leveling-math.md` §1): body frame x forward, y left, z up; hip `i` at
//! `(x_i, y_i, 0)`, foot at `(x_i, y_i, -l_i)`; pitch `theta` about body x, roll `gamma` about
//! body y; both together rotate by `R = Rx(theta) * Ry(gamma)` ([`rotation`]). SI units.
//!
//! What is here:
//! - [`methods`]: SZA (Eq 1-3), IAZA (Eq 4-8), MSZA planar superposition (Eq 9-17, 31-39,
//!   43-45) and the closed-form 3-D `msza-exact`;
//! - [`slopes`]: terrain slope at each foot from foot positions (Eq 9, 31), a terrain map or a
//!   least-squares plane, with clean fall-backs for the divide-by-zero cases;
//! - [`elevation`]: a foot's local plane from a live elevation grid, and the rays a range
//!   sensor casts on the terrain;
//! - [`nonslip`]: the four non-slip foot strategies of section 4.1.1;
//! - [`altitude`]: altitude selection and stroke checks (Eq 46-53);
//! - [`slip`]: predicted slip (Eq 20, vector form), rigid planar outcome (Eq 60) and slip
//!   limits (Eq 54-59 and the exact bound);
//! - [`plan`]: the whole pipeline, and splitting a maneuver into steps under a slip limit;
//! - [`trajectory`]: synchronized leg motion (end of section 4.4.2);
//! - [`support`]: the support polygon of the feet in contact and the stability margin.
//!
//! The crate is pure: no IO, no clock, no IPC, and no heap allocation on any per-tick path
//! (fixed arrays of [`MAX_LEGS`]). No NaN leaves it: every entry point validates its inputs
//! and returns a typed error instead.
#![warn(missing_docs)]

pub mod altitude;
pub mod elevation;
pub mod generate;
pub mod geometry;
pub mod methods;
pub mod nonslip;
pub mod plan;
pub mod slip;
pub mod slopes;
pub mod support;
pub mod terrain;
pub mod trajectory;

pub use geometry::{Attitude, Geometry, GeometryError, Leg, Maneuver, Stance, rotation};
pub use methods::Method;
pub use nonslip::Strategy;
pub use plan::{Plan, PlanError, Problem, SolverConfig, solve, solve_given};
pub use slopes::SlopeSource;
pub use terrain::{Terrain, TerrainError};
pub use trajectory::{Profile, Trajectory, TrajectoryError};

/// The most legs any function of this crate handles (fixed-size buffers, no allocation).
pub const MAX_LEGS: usize = 32;

/// A per-leg buffer of `f64`, the unit given by the name that holds it.
pub type LegBuf = [f64; MAX_LEGS];

/// Tolerance below which a denominator counts as zero.
pub(crate) const EPS: f64 = 1e-9;
