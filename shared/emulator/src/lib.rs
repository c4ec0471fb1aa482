//! The walker emulator: a quasi-static rigid body on compliant, frictional contacts, driven
//! by speed-limited vertical actuators, read through noisy, quantized sensors
//! (`emulator-model.md`).
//!
//! Each [`Emulator::tick`]: the actuators move towards their setpoints, the static pose that
//! balances gravity and the contact forces is found by Newton's method on the 6 pose variables
//! (3 in planar mode) warm-started from the last pose, then each foot's stick anchor is
//! updated by return mapping: where the tangential spring force exceeds `mu N` the anchor
//! moves, and that motion is the foot's slip. Feet therefore slip where friction gives out,
//! not where a leveling method predicted.
//!
//! Pure and allocation-free per tick: no IO, no clock (time is the tick count), a seeded RNG.
#![warn(missing_docs)]

mod contact;
pub mod evaluate;
mod pose;

pub use contact::ContactState;

use minslip_math::{Attitude, LegBuf, MAX_LEGS, Terrain};
use minslip_rig::{PlanarMode, Rig};
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Standard gravity, m/s^2.
pub const GRAVITY: f64 = 9.80665;

/// Why a tick failed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EmulatorError {
    /// Newton's method did not reach the force tolerance.
    #[error(
        "static pose did not converge in {iterations} iterations (residual {residual:.3e} of the weight)"
    )]
    NotConverged {
        /// Iterations used.
        iterations: u32,
        /// Relative residual left.
        residual: f64,
    },
    /// Too few feet touch the ground to hold the body.
    #[error("the body is not supported: {contacts} feet touch the ground")]
    Unsupported {
        /// Feet in contact.
        contacts: usize,
    },
}

/// A raw sensor frame as hardware gives it (before ingest's validation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Tick number since start.
    pub tick: u64,
    /// Legs in use.
    pub n: usize,
    /// Encoder leg lengths, m.
    pub length_m: LegBuf,
    /// Load-cell normal forces, N.
    pub normal_force_n: LegBuf,
    /// Contact switches.
    pub contact: [bool; MAX_LEGS],
    /// IMU pitch, rad.
    pub pitch_rad: f64,
    /// IMU roll, rad.
    pub roll_rad: f64,
}

impl Frame {
    /// Little-endian bytes of every field, for byte-identity checks.
    pub fn to_bytes(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.tick.to_le_bytes());
        for i in 0..self.n {
            out.extend_from_slice(&self.length_m[i].to_le_bytes());
            out.extend_from_slice(&self.normal_force_n[i].to_le_bytes());
            out.push(u8::from(self.contact[i]));
        }
        out.extend_from_slice(&self.pitch_rad.to_le_bytes());
        out.extend_from_slice(&self.roll_rad.to_le_bytes());
    }
}

/// What one tick did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickInfo {
    /// Newton iterations used.
    pub iterations: u32,
    /// Force residual relative to the weight.
    pub residual: f64,
    /// Legs that hit a stroke end this tick.
    pub stroke_stops: u32,
}

/// Injected faults (`emulator-model.md`: stuck actuator, lost setpoints; dropped or
/// corrupted frames).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Faults {
    /// Actuators that do not move.
    pub stuck: [bool; MAX_LEGS],
    /// Setpoints are ignored (the actuators hold).
    pub ignore_setpoints: bool,
    /// Frames still to drop.
    pub drop_frames: u32,
    /// Frames still to corrupt with a NaN.
    pub corrupt_frames: u32,
    /// Which field gets the NaN: 0 the first leg's length, 1 its normal force, 2 the pitch.
    pub corrupt_field: u32,
}

/// The emulated walker.
#[derive(Debug, Clone)]
pub struct Emulator {
    n: usize,
    dt_s: f64,
    hips: [Vector3<f64>; MAX_LEGS],
    l_min: LegBuf,
    l_max: LegBuf,
    v_max: LegBuf,
    lag_s: f64,
    mass_kg: f64,
    cog_m: Vector3<f64>,
    terrain: Terrain,
    planar: Option<PlanarMode>,
    max_iterations: u32,
    tolerance: f64,
    contact_params: contact::Params,
    sensors: minslip_rig::SensorParams,
    rng: ChaCha8Rng,
    // State.
    tick: u64,
    position: Vector3<f64>,
    rotation: Matrix3<f64>,
    length: LegBuf,
    setpoint: LegBuf,
    contacts: [ContactState; MAX_LEGS],
    faults: Faults,
}

impl Emulator {
    /// Builds the emulator for `rig` at its tick rate and settles it on the terrain.
    pub fn new(rig: &Rig) -> Result<Self, EmulatorError> {
        let n = rig.legs();
        let mut hips = [Vector3::zeros(); MAX_LEGS];
        let (mut l_min, mut l_max, mut v_max) = ([0.0; MAX_LEGS], [0.0; MAX_LEGS], [0.0; MAX_LEGS]);
        let mut mu = [0.0; MAX_LEGS];
        for i in 0..n {
            hips[i] = rig.walker.geometry.hip(i);
            l_min[i] = rig.walker.geometry.legs()[i].l_min_m;
            l_max[i] = rig.walker.geometry.legs()[i].l_max_m;
            v_max[i] = rig.walker.actuators.v_max_mps[i];
            mu[i] = rig.walker.contact.mu[i];
        }
        let mut length = [0.0; MAX_LEGS];
        length[..n].copy_from_slice(&rig.walker.initial.lengths_m);
        let contact_params = contact::Params {
            k_n: rig.walker.contact.normal_stiffness_n_per_m,
            k_t: rig.walker.contact.tangential_stiffness_n_per_m,
            mu,
            threshold_n: rig.walker.contact.contact_threshold_n,
            beta: rig.walker.contact.slip_regularization,
        };
        let weight = rig.walker.body.mass_kg * GRAVITY;
        // Start a little sunk in, so the feet carry the weight from the first iteration.
        let sink = weight / (n as f64 * contact_params.k_n);
        let mut e = Emulator {
            n,
            dt_s: rig.deploy.control_loop.period_s(),
            hips,
            l_min,
            l_max,
            v_max,
            lag_s: rig.walker.actuators.lag_s,
            mass_kg: rig.walker.body.mass_kg,
            cog_m: rig.walker.body.cog_m,
            terrain: rig.walker.terrain.clone(),
            planar: rig.walker.emulator.planar,
            max_iterations: rig.walker.emulator.max_iterations,
            tolerance: rig.walker.emulator.force_tolerance,
            contact_params,
            sensors: rig.walker.sensors,
            rng: ChaCha8Rng::seed_from_u64(rig.walker.sensors.seed),
            tick: 0,
            position: rig.walker.initial.body_position_m - Vector3::new(0.0, 0.0, sink),
            rotation: minslip_math::rotation(rig.walker.initial.attitude),
            length,
            setpoint: length,
            contacts: [ContactState::default(); MAX_LEGS],
            faults: Faults::default(),
        };
        // Settle: anchors where the feet stand, solve, let any overloaded foot slide, repeat;
        // then forget the settling slip.
        e.touch_down();
        for _ in 0..5 {
            e.solve_pose()?;
            e.update_anchors();
        }
        for c in e.contacts.iter_mut() {
            c.reset_slip();
        }
        Ok(e)
    }

    /// Number of legs.
    pub fn legs(&self) -> usize {
        self.n
    }

    /// Tick period, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Ticks done.
    pub fn ticks(&self) -> u64 {
        self.tick
    }

    /// Sets the actuator setpoints (first `n` entries), m.
    ///
    /// Setpoints that are not all finite are refused whole (false): the actuators keep the
    /// setpoints they had, so a NaN never reaches the physics.
    pub fn set_setpoints(&mut self, sp: &LegBuf) -> bool {
        if !sp[..self.n].iter().all(|v| v.is_finite()) {
            return false;
        }
        if !self.faults.ignore_setpoints {
            self.setpoint[..self.n].copy_from_slice(&sp[..self.n]);
        }
        true
    }

    /// Current setpoints, m.
    pub fn setpoints(&self) -> &LegBuf {
        &self.setpoint
    }

    /// Holds every actuator where it is (setpoint := current length).
    pub fn hold(&mut self) {
        self.setpoint = self.length;
    }

    /// The fault hooks in force.
    pub fn faults(&self) -> &Faults {
        &self.faults
    }

    /// Mutable access to the fault hooks.
    pub fn faults_mut(&mut self) -> &mut Faults {
        &mut self.faults
    }

    /// True leg lengths, m.
    pub fn lengths(&self) -> &LegBuf {
        &self.length
    }

    /// True body attitude.
    pub fn attitude(&self) -> Attitude {
        Attitude::from_matrix(&self.rotation)
    }

    /// True body position, m.
    pub fn position(&self) -> Vector3<f64> {
        self.position
    }

    /// Body rotation matrix.
    pub fn rotation(&self) -> &Matrix3<f64> {
        &self.rotation
    }

    /// Contact state of foot `i`.
    pub fn contact(&self, i: usize) -> &ContactState {
        &self.contacts[i]
    }

    /// Sum of |tangential force| over the feet (the report's internal link force), N.
    pub fn internal_force_n(&self) -> f64 {
        self.contacts[..self.n]
            .iter()
            .map(|c| c.force.tangential.norm())
            .sum()
    }

    /// Total contact force, N (balances the weight at every solved tick).
    pub fn total_contact_force(&self) -> Vector3<f64> {
        self.contacts[..self.n]
            .iter()
            .map(|c| c.force.total())
            .sum()
    }

    /// Body weight, N.
    pub fn weight_n(&self) -> f64 {
        self.mass_kg * GRAVITY
    }

    /// World position of foot `i`.
    pub fn foot(&self, i: usize) -> Vector3<f64> {
        self.position + self.rotation * (self.hips[i] - Vector3::new(0.0, 0.0, self.length[i]))
    }

    fn move_actuators(&mut self) -> u32 {
        let mut stops = 0;
        for i in 0..self.n {
            if self.faults.stuck[i] {
                continue;
            }
            let err = self.setpoint[i] - self.length[i];
            let want = if self.lag_s > 0.0 {
                err * (1.0 - (-self.dt_s / self.lag_s).exp())
            } else {
                err
            };
            let step = self.v_max[i] * self.dt_s;
            let mut l = self.length[i] + want.clamp(-step, step);
            if l < self.l_min[i] || l > self.l_max[i] {
                l = l.clamp(self.l_min[i], self.l_max[i]);
                stops += 1;
            }
            self.length[i] = l;
        }
        stops
    }

    /// Advances one tick: actuators, static pose, anchors.
    pub fn tick(&mut self) -> Result<TickInfo, EmulatorError> {
        let stroke_stops = self.move_actuators();
        self.touch_down();
        let (iterations, residual) = self.solve_pose()?;
        self.update_anchors();
        self.tick += 1;
        Ok(TickInfo {
            iterations,
            residual,
            stroke_stops,
        })
    }

    /// The true stance (no sensor noise): lengths, contacts, normal forces, attitude.
    pub fn true_stance(&self) -> minslip_math::Stance {
        let mut st = minslip_math::Stance {
            n: self.n,
            length_m: self.length,
            contact: [false; MAX_LEGS],
            normal_force_n: [0.0; MAX_LEGS],
            attitude: self.attitude(),
        };
        for i in 0..self.n {
            let nf = self.contacts[i].force.normal_n;
            st.normal_force_n[i] = nf;
            st.contact[i] = nf > self.contact_params.threshold_n;
        }
        st
    }

    /// Reads the sensors: `None` when a dropped-frame fault swallows the frame.
    pub fn frame(&mut self) -> Option<Frame> {
        let s = self.sensors;
        let att = self.attitude();
        let mut f = Frame {
            tick: self.tick,
            n: self.n,
            length_m: [0.0; MAX_LEGS],
            normal_force_n: [0.0; MAX_LEGS],
            contact: [false; MAX_LEGS],
            pitch_rad: 0.0,
            roll_rad: 0.0,
        };
        for i in 0..self.n {
            let nf = self.contacts[i].force.normal_n;
            f.length_m[i] = sense(
                &mut self.rng,
                self.length[i],
                s.length_noise_m,
                s.length_quantum_m,
            );
            f.normal_force_n[i] =
                sense(&mut self.rng, nf, s.force_noise_n, s.force_quantum_n).max(0.0);
            f.contact[i] = nf > self.contact_params.threshold_n;
        }
        f.pitch_rad = sense(
            &mut self.rng,
            att.pitch_rad,
            s.attitude_noise_rad,
            s.attitude_quantum_rad,
        );
        f.roll_rad = sense(
            &mut self.rng,
            att.roll_rad,
            s.attitude_noise_rad,
            s.attitude_quantum_rad,
        );
        if self.faults.drop_frames > 0 {
            self.faults.drop_frames -= 1;
            return None;
        }
        if self.faults.corrupt_frames > 0 {
            self.faults.corrupt_frames -= 1;
            match self.faults.corrupt_field {
                1 => f.normal_force_n[0] = f64::NAN,
                2 => f.pitch_rad = f64::NAN,
                _ => f.length_m[0] = f64::NAN,
            }
        }
        Some(f)
    }
}

/// Adds seeded Gaussian noise of std dev `sigma`, then quantizes to `quantum` (0: off).
fn sense(rng: &mut ChaCha8Rng, v: f64, sigma: f64, quantum: f64) -> f64 {
    let mut x = v;
    if sigma > 0.0 {
        let z: f64 = StandardNormal.sample(rng);
        x += sigma * z;
    }
    if quantum > 0.0 {
        x = (x / quantum).round() * quantum;
    }
    x
}

#[cfg(test)]
mod tests;
