//! One foot's contact: unilateral normal spring, tangential spring to a stick anchor capped
//! by Coulomb friction, and the anchor's return mapping (its motion is the foot's slip).

use minslip_math::terrain::Plane;
use minslip_math::{LegBuf, MAX_LEGS};
use nalgebra::{Matrix3, Vector3};

/// Contact parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Params {
    pub k_n: f64,
    pub k_t: f64,
    pub mu: LegBuf,
    pub threshold_n: f64,
    /// Viscoplastic regularization `beta`: a sliding foot's force is
    /// `mu N + beta (k_t s - mu N)`, `s` the trial offset. It gives sliding a small tangential
    /// stiffness `beta k_t`, so the static pose stays unique when several feet slide at once.
    pub beta: f64,
}

const _: () = assert!(MAX_LEGS >= 16);

/// The force a foot carries.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactForce {
    /// Normal force magnitude, N (never pulling).
    pub normal_n: f64,
    /// Unit terrain normal at the foot.
    pub normal: Vector3<f64>,
    /// Tangential force vector, N.
    pub tangential: Vector3<f64>,
}

impl ContactForce {
    /// Total force on the body through this foot, N.
    pub fn total(&self) -> Vector3<f64> {
        self.normal * self.normal_n + self.tangential
    }
}

/// A foot's contact state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactState {
    /// Stick anchor on the terrain, if the foot is down.
    pub anchor: Option<Vector3<f64>>,
    /// Where the anchor was when slip counting started (or at touch-down).
    pub origin: Option<Vector3<f64>>,
    /// Slip accumulated along the path, m.
    pub slip_path_m: f64,
    /// Force at the last solved pose.
    pub force: ContactForce,
    /// Whether the foot slid at the last tick.
    pub sliding: bool,
}

impl ContactState {
    /// Net anchor displacement since slip counting started, m.
    pub fn slip_net_m(&self) -> f64 {
        match (self.anchor, self.origin) {
            (Some(a), Some(o)) => (a - o).norm(),
            _ => 0.0,
        }
    }

    /// Net anchor displacement vector since slip counting started, m.
    pub fn slip_vector(&self) -> Vector3<f64> {
        match (self.anchor, self.origin) {
            (Some(a), Some(o)) => a - o,
            _ => Vector3::zeros(),
        }
    }

    pub(crate) fn reset_slip(&mut self) {
        self.slip_path_m = 0.0;
        self.origin = self.anchor;
    }
}

/// Force at foot point `q` on `plane` and its derivative `dF/dq`.
///
/// With `bilateral`, a foot that has an anchor (it was down at the last solved pose) keeps
/// its springs even when lifted, tension included: the predictor phase of the pose solve,
/// which keeps the previous contact set so Newton starts from a nearly linear problem.
pub(crate) fn force(
    p: &Params,
    i: usize,
    q: &Vector3<f64>,
    plane: &Plane,
    st: &ContactState,
    bilateral: bool,
) -> (ContactForce, Matrix3<f64>) {
    let n = plane.normal;
    let depth = n.dot(&(plane.point - q));
    if bilateral && st.anchor.is_some() {
        let nn = n * n.transpose();
        let proj = Matrix3::identity() - nn;
        let tangential = p.k_t * (proj * (st.anchor.unwrap_or(*q) - q));
        let k = -p.k_n * nn - p.k_t * proj;
        return (
            ContactForce {
                normal_n: p.k_n * depth,
                normal: n,
                tangential,
            },
            k,
        );
    }
    if depth <= 0.0 {
        return (
            ContactForce {
                normal_n: 0.0,
                normal: n,
                tangential: Vector3::zeros(),
            },
            Matrix3::zeros(),
        );
    }
    let normal_n = p.k_n * depth;
    let nn = n * n.transpose();
    let proj = Matrix3::identity() - nn;
    let mut k = -p.k_n * nn;
    let tangential = match st.anchor {
        None => Vector3::zeros(),
        Some(a) => {
            let e = proj * (a - q);
            let trial = p.k_t * e;
            let cap = p.mu[i] * normal_n;
            let s = e.norm();
            if trial.norm() <= cap || s < 1e-15 {
                k -= p.k_t * proj;
                trial
            } else {
                let u = e / s;
                let mag = cap + p.beta * (p.k_t * s - cap);
                // F_t = mag u with dN/dq = -k_n n^T, ds/dq = -u^T, du/dq = -(P - u u^T) / s.
                k += u
                    * (-(1.0 - p.beta) * p.mu[i] * p.k_n * n.transpose()
                        - p.beta * p.k_t * u.transpose())
                    - (mag / s) * (proj - u * u.transpose());
                mag * u
            }
        }
    };
    (
        ContactForce {
            normal_n,
            normal: n,
            tangential,
        },
        k,
    )
}

/// Return mapping after a solved tick: moves the anchor so the spring force sits on the
/// friction cap; returns the distance moved (slip this tick).
pub(crate) fn return_map(
    p: &Params,
    i: usize,
    q: &Vector3<f64>,
    plane: &Plane,
    st: &mut ContactState,
) -> f64 {
    let n = plane.normal;
    let depth = n.dot(&(plane.point - q));
    if depth <= 0.0 {
        // Lifted off: the next touch-down sets a new anchor.
        st.anchor = None;
        st.origin = None;
        st.sliding = false;
        return 0.0;
    }
    let foot_on_plane = q + depth * n;
    let Some(a) = st.anchor else {
        st.anchor = Some(foot_on_plane);
        st.origin = st.anchor;
        return 0.0;
    };
    let proj = Matrix3::identity() - n * n.transpose();
    let e = proj * (a - q);
    let s = e.norm();
    let cap = p.mu[i] * p.k_n * depth;
    if p.k_t * s <= cap * (1.0 + 1e-12) || s < 1e-15 {
        st.sliding = false;
        return 0.0;
    }
    let keep = (cap + p.beta * (p.k_t * s - cap)) / p.k_t;
    let moved = s - keep;
    st.anchor = Some(foot_on_plane + e * (keep / s));
    st.slip_path_m += moved;
    st.sliding = true;
    moved
}
