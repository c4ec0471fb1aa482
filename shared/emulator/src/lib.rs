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
//! A frame walker (`minslip_rig::frames`: legs on two frames, a drive sliding one frame along
//! the body's +y) walks on the same model. What it assumes and what it checks:
//! - a foot above the terrain carries nothing and has no anchor; one lowered onto it makes
//!   contact at the terrain's height under it (within the normal spring's penetration) and
//!   its anchor is set where it touched (`touch_down`), on any terrain kind;
//! - the drive is an actuator like a leg (stroke, speed limit): it moves the hips of the
//!   frame it drives, and the centre of gravity by `moving_mass_fraction` of its travel; with
//!   that frame in the air it slides it over the ground, with it planted it moves the body;
//!   the planted feet stay where they are (the pose solve keeps their anchors);
//! - the motion is quasi-static: the body is always in static balance, so its stability
//!   margin (the centre of gravity's distance inside the support polygon of the feet in
//!   contact, [`Emulator::stability_margin_m`]) is never negative at a solved tick. A tick
//!   that would need otherwise (no pose converges while the centre of gravity is outside the
//!   polygon of the feet that held it, the body would turn by more than [`TIP_TURN_RAD`] onto
//!   other feet, or fewer feet than surround it carry it) is a tip-over,
//!   [`EmulatorError::TipOver`], and the emulator keeps the pose it had: never a wrong pose
//!   solved in silence;
//! - no dynamics: a tip-over ends the walk; what the body would do after it is not modelled.
//!
//! [`traverse`] walks a frame walker over its rig's terrain in-process with the gait planner
//! (`minslip_gait`) and a leveling method after every step (`minslip traverse`).
//!
//! Pure and allocation-free per tick: no IO, no clock (time is the tick count), a seeded RNG.
#![warn(missing_docs)]

mod contact;
pub mod evaluate;
mod frames;
mod pose;
pub mod traverse;

pub use contact::ContactState;
use frames::Drive;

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
    /// The centre of gravity left the support polygon of the feet in contact: the walker
    /// tips over. No static pose holds it, so the emulator keeps the last one it had.
    #[error(
        "tip-over: the centre of gravity left the support polygon of the {contacts} feet in contact (margin {margin_m:.4} m; the body would turn {turn_deg:.2} deg in one tick)"
    )]
    TipOver {
        /// Stability margin of the feet that held the body, m (negative outside; about 0 when
        /// the tick that crossed the edge is the one that tipped).
        margin_m: f64,
        /// Feet that held the body.
        contacts: usize,
        /// How far the body would have turned in the tick, deg.
        turn_deg: f64,
    },
}

/// A turn larger than this in one tick is no quasi-static motion: an actuator step of
/// `v_max dt` (0.08 mm at Dante's 0.08 m/s and 1 kHz) turns a body with feet 0.9 m apart by
/// about 0.005 deg; a body that turns by half a degree is falling onto other feet.
pub const TIP_TURN_RAD: f64 = 0.5 * std::f64::consts::PI / 180.0;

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
    /// Frame drive encoder position, m (0 on a walker without frames).
    pub drive_m: f64,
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
        out.extend_from_slice(&self.drive_m.to_le_bytes());
    }
}

/// What one tick did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickInfo {
    /// Newton iterations used.
    pub iterations: u32,
    /// Force residual relative to the weight.
    pub residual: f64,
    /// Legs (and the frame drive) that hit a stroke end this tick.
    pub stroke_stops: u32,
    /// Stability margin of the feet in contact at the solved pose, m.
    pub margin_m: f64,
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
    /// Hips as the rig writes them (drive at 0).
    hips0: [Vector3<f64>; MAX_LEGS],
    /// Hips where the drive puts them now.
    hips: [Vector3<f64>; MAX_LEGS],
    l_min: LegBuf,
    l_max: LegBuf,
    v_max: LegBuf,
    lag_s: f64,
    mass_kg: f64,
    /// Centre of gravity with the drive at 0.
    cog0_m: Vector3<f64>,
    /// Centre of gravity where the drive puts it now.
    cog_m: Vector3<f64>,
    drive: Option<Drive>,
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
    margin_m: f64,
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
        let drive = rig.walker.frames.as_ref().map(|f| {
            let mut moves = [false; MAX_LEGS];
            for (i, m) in moves.iter_mut().enumerate().take(n) {
                *m = f.moves_with_drive(i);
            }
            Drive {
                moves,
                stroke_m: f.drive.stroke_m,
                v_max_mps: f.drive.v_max_mps,
                moving_mass_fraction: f.drive.moving_mass_fraction,
                position_m: 0.0,
                setpoint_m: 0.0,
            }
        });
        let mut e = Emulator {
            n,
            dt_s: rig.deploy.control_loop.period_s(),
            hips0: hips,
            hips,
            l_min,
            l_max,
            v_max,
            lag_s: rig.walker.actuators.lag_s,
            mass_kg: rig.walker.body.mass_kg,
            cog0_m: rig.walker.body.cog_m,
            cog_m: rig.walker.body.cog_m,
            drive,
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
            margin_m: f64::NEG_INFINITY,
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
        e.margin_m = e.support_margin();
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

    /// Holds every actuator where it is (setpoint := current length), the drive too.
    pub fn hold(&mut self) {
        self.setpoint = self.length;
        if let Some(d) = &mut self.drive {
            d.setpoint_m = d.position_m;
        }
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

    /// Advances one tick: actuators and the drive, static pose, anchors, stability margin.
    ///
    /// A tick whose static pose would leave the support polygon (no pose converges while the
    /// centre of gravity is outside it, or the body turns by more than [`TIP_TURN_RAD`] onto
    /// other feet) is a [`EmulatorError::TipOver`]: the pose, the contacts and the actuators
    /// stay as they were before the tick.
    pub fn tick(&mut self) -> Result<TickInfo, EmulatorError> {
        let before = self.save();
        let mut stroke_stops = self.move_actuators();
        stroke_stops += self.move_drive();
        self.touch_down();
        let solved = self.solve_pose();
        let turn = (before.rotation.transpose() * self.rotation).trace();
        let turn_rad = ((turn - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
        // The feet that held the body before the tick, against the centre of gravity where
        // this tick's actuators put it: worked out only when the tick looks like a fall.
        // A solved pose whose feet in contact do not surround the centre of gravity (two feet
        // carrying it at the instant it passes over their line) is one too.
        let solved_margin = if solved.is_ok() {
            self.support_margin()
        } else {
            f64::NEG_INFINITY
        };
        let suspect = solved.is_err() || turn_rad > TIP_TURN_RAD || solved_margin < -1e-9;
        let held_margin = if suspect {
            self.margin_of(&before.position, &before.rotation, &before.contacts)
        } else {
            f64::INFINITY
        };
        let tipped = match solved {
            Ok(_) => suspect,
            Err(_) => held_margin < 0.0,
        };
        if tipped {
            let held = before.contacts[..self.n]
                .iter()
                .filter(|b| b.force.normal_n > self.contact_params.threshold_n)
                .count();
            self.restore(&before);
            return Err(EmulatorError::TipOver {
                margin_m: if solved_margin.is_finite() {
                    solved_margin.min(held_margin)
                } else {
                    held_margin
                },
                contacts: held,
                turn_deg: turn_rad.to_degrees(),
            });
        }
        let (iterations, residual) = solved?;
        self.update_anchors();
        let margin = solved_margin;
        self.margin_m = margin;
        self.tick += 1;
        Ok(TickInfo {
            iterations,
            residual,
            stroke_stops,
            margin_m: margin,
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
            drive_m: self.drive_m(),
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
#[cfg(test)]
mod walk_tests;
