//! Leg odometry: the body's position from the planted feet.

use crate::{MAX_LEGS, Observation, Planner};
use nalgebra::Vector3;

/// Leg odometry: the body's position from the feet that stay planted, as the walker itself
/// can know it (leg lengths, load-cell contacts, the IMU's attitude, the drive's encoder; on
/// hardware the same). A foot's world position is fixed while it bears: it is set at
/// touch-down from the estimate of the moment, and the body is where the planted feet say,
/// averaged over them. It drifts by what the feet slip.
#[derive(Debug, Clone, PartialEq)]
pub struct Odometry {
    n: usize,
    hips0: [Vector3<f64>; MAX_LEGS],
    moves: [bool; MAX_LEGS],
    anchors: [Option<Vector3<f64>>; MAX_LEGS],
    position: Vector3<f64>,
}

impl Odometry {
    /// Starts at `position` (the body's known start), with every foot in contact anchored;
    /// the walker's hips and drive are `planner`'s.
    pub fn new(planner: &Planner, obs: &Observation, position: Vector3<f64>) -> Self {
        let mut o = Self {
            n: planner.n,
            hips0: planner.hips0,
            moves: planner.moves,
            anchors: [None; MAX_LEGS],
            position,
        };
        o.anchor_new(obs);
        o
    }

    /// The estimate, m.
    pub fn position(&self) -> Vector3<f64> {
        self.position
    }

    /// Foot `i` from the body reference point, in world axes.
    fn foot(&self, obs: &Observation, i: usize) -> Vector3<f64> {
        let shift = if self.moves[i] { obs.drive_m } else { 0.0 };
        obs.rotation
            * (self.hips0[i] + Vector3::new(0.0, shift, 0.0)
                - Vector3::new(0.0, 0.0, obs.lengths_m[i]))
    }

    fn anchor_new(&mut self, obs: &Observation) {
        for i in 0..self.n {
            if !obs.contact[i] {
                self.anchors[i] = None;
            } else if self.anchors[i].is_none() {
                self.anchors[i] = Some(self.position + self.foot(obs, i));
            }
        }
    }

    /// One sample: the body where the feet that were and are planted put it, then the feet
    /// that left the ground forgotten and those that touched it anchored. Returns the estimate.
    pub fn update(&mut self, obs: &Observation) -> Vector3<f64> {
        let (mut sum, mut k) = (Vector3::zeros(), 0.0);
        for i in 0..self.n {
            if let (true, Some(a)) = (obs.contact[i], self.anchors[i]) {
                sum += a - self.foot(obs, i);
                k += 1.0;
            }
        }
        if k > 0.0 {
            self.position = sum / k;
        }
        self.anchor_new(obs);
        self.position
    }
}
