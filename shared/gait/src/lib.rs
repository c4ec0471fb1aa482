//! The gait planner of a frame walker (Dante: two frames of four legs and a drive between
//! them, `minslip_rig::frames`): the step cycle, per frame, and the checks before each step.
//!
//! A step of frame F (the other frame S stands):
//! 1. **lift**: any foot of S that bears nothing extends until it touches; then F's legs
//!    retract until their feet are `gait.clearance_m` over the ground their path's profile
//!    asks for (the highest ground ahead that they could not rise over in time otherwise);
//! 2. **slide**: the drive moves F by the stride; F's feet in the air keep their distance
//!    from the terrain under them (the report's n-leg procedure, section 6: feet not in ground
//!    contact are moved so as to keep their distance from the terrain surface), rising ahead
//!    of an obstacle at [`RISE_SHARE`] of their legs' speed;
//! 3. **lower**: each of F's legs extends until its load cell reports contact, and holds;
//! 4. **altitude**: a common leg change brings the mean length back to the nominal one;
//! 5. **level**: with every foot down, the caller levels the body with the method under test
//!    (the solver in the live loop, `minslip traverse` in-process), then calls
//!    [`Planner::leveled`]; the next step is the other frame's.
//!
//! Before each step [`Planner::begin_step`] checks the next footholds against the legs'
//! stroke (the report's altitude section leaves that check to the gait planner), the terrain
//! under them, the clearance the slide needs and the stability margin S leaves the centre of
//! gravity over the whole slide. Where a leg's stroke is what fails, it first tries the step
//! with the body raised (or lowered) by a common leg change, as far as every leg's stroke
//! allows (the step then starts with that change, [`Phase::Altitude`]); else it shortens the
//! stride until the step passes, down to `gait.min_stride_m`, or stops the traverse with the
//! reason ([`StopReason`]). After the lowering a common change brings the mean leg length
//! back to the nominal one (the report's altitude selection, Eq 49, for every method alike).
//!
//! [`Odometry`] tracks the body's position from the planted feet, as the walker itself can.
//!
//! Pure: no IO, no clock (time is ticks of the rig's period), no allocation per tick. What it
//! knows of the world is an [`Observation`] (the sensors and the body's position estimate) and
//! a [`Ground`] (the rig's terrain, or the live terrain map).
#![warn(missing_docs)]

use minslip_math::slopes::contact_plane;
use minslip_math::{Attitude, Geometry, GeometryError, LegBuf, MAX_LEGS, Stance, support};
use minslip_rig::{BodyAttitude, FrameName, FrameWalker, Rig};
use nalgebra::{Matrix3, Vector3};

minslip_names::named! {
    /// Where a step is.
    pub enum Phase: "gait phase" {
        /// The stepping frame's legs retract.
        Lift = "lift",
        /// The drive moves the stepping frame.
        Slide = "slide",
        /// The stepping frame's legs extend to contact.
        Lower = "lower",
        /// Every leg moves by the same length, so the mean is at the nominal length: the
        /// body's altitude over its feet, for every method alike (a common change moves the
        /// body straight up or down and slips no foot).
        Altitude = "altitude",
        /// Every foot is down: the body is leveled.
        Level = "level",
    }
}

/// What the planner reads each tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Leg lengths, m.
    pub lengths_m: LegBuf,
    /// Load-cell contact per foot.
    pub contact: [bool; MAX_LEGS],
    /// Frame drive position, m.
    pub drive_m: f64,
    /// World position of the body reference point, m.
    pub position_m: Vector3<f64>,
    /// Body rotation (body to world).
    pub rotation: Matrix3<f64>,
}

/// One planned step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Step number, from 0.
    pub index: u32,
    /// The frame that steps.
    pub frame: FrameName,
    /// Drive position at the start, m.
    pub drive_from_m: f64,
    /// Drive position at the end, m.
    pub drive_to_m: f64,
    /// The stride taken, m (`|to - from|`).
    pub stride_m: f64,
    /// The stride the gait asked for, m.
    pub stride_planned_m: f64,
    /// Whether the checks shortened it.
    pub shortened: bool,
    /// The common leg change the step starts with, m (positive raises the body): where a
    /// leg's stroke would not reach the next foothold or lift its foot clear otherwise.
    pub raise_m: f64,
    /// The smallest stability margin the standing frame leaves over the slide, m.
    pub margin_m: f64,
}

/// The planner's setpoints for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Leg setpoints, m.
    pub setpoints_m: LegBuf,
    /// Frame drive setpoint, m.
    pub drive_m: f64,
}

/// Longest a phase may take, s.
pub const PHASE_LIMIT_S: f64 = 120.0;

/// Shortened strides tried between the full and the shortest.
const SHORTEN_TRIES: u32 = 8;

/// The gait planner.
#[derive(Debug, Clone)]
pub struct Planner {
    n: usize,
    frames: FrameWalker,
    hips0: [Vector3<f64>; MAX_LEGS],
    moves: [bool; MAX_LEGS],
    l_min: LegBuf,
    l_max: LegBuf,
    v_max: LegBuf,
    nominal_m: f64,
    cog0: Vector3<f64>,
    dt_s: f64,
    // Step state.
    next: FrameName,
    steps: u32,
    step: Option<Step>,
    phase: Phase,
    phase_ticks: u64,
    hold: LegBuf,
    lowered: [bool; MAX_LEGS],
    /// Whether the standing frame's feet all bear (checked at the start of the lift).
    seated: bool,
    /// The stepping frame's feet's path profiles.
    profile: [Profile; MAX_LEGS],
    /// The altitude phase's common length change, m, and where it starts.
    altitude_m: f64,
    altitude_from: LegBuf,
    /// Whether the altitude phase in progress is the step's raise (the lift follows), not the
    /// one after the lowering.
    raising: bool,
}

impl Planner {
    /// The planner of `rig`'s frame walker; `None` for a rig without frames.
    pub fn new(rig: &Rig) -> Option<Self> {
        let frames = rig.walker.frames.clone()?;
        let n = rig.legs();
        let g = &rig.walker.geometry;
        let mut p = Planner {
            n,
            hips0: [Vector3::zeros(); MAX_LEGS],
            moves: [false; MAX_LEGS],
            l_min: [0.0; MAX_LEGS],
            l_max: [0.0; MAX_LEGS],
            v_max: [0.0; MAX_LEGS],
            nominal_m: rig
                .walker
                .solver
                .config
                .nominal_length_m
                .unwrap_or_else(|| g.mid_stroke_m()),
            cog0: rig.walker.body.cog_m,
            dt_s: rig.deploy.control_loop.period_s(),
            next: frames.gait.first,
            steps: 0,
            step: None,
            phase: Phase::Level,
            phase_ticks: 0,
            hold: [0.0; MAX_LEGS],
            lowered: [false; MAX_LEGS],
            seated: false,
            profile: [Profile::default(); MAX_LEGS],
            altitude_m: 0.0,
            altitude_from: [0.0; MAX_LEGS],
            raising: false,
            frames,
        };
        for i in 0..n {
            p.hips0[i] = g.hip(i);
            p.moves[i] = p.frames.moves_with_drive(i);
            p.l_min[i] = g.legs()[i].l_min_m;
            p.l_max[i] = g.legs()[i].l_max_m;
            p.v_max[i] = rig.walker.actuators.v_max_mps[i];
        }
        Some(p)
    }

    /// Back to the start of a walk: no step done, the rig's `gait.first` frame next (nothing
    /// allocated: a live stage keeps one planner for every walk it is asked for).
    pub fn reset(&mut self) {
        self.next = self.frames.gait.first;
        self.steps = 0;
        self.step = None;
        self.phase = Phase::Level;
        self.phase_ticks = 0;
    }

    /// The frame walker it plans for.
    pub fn frames(&self) -> &FrameWalker {
        &self.frames
    }

    /// Steps finished (leveled).
    pub fn steps_done(&self) -> u32 {
        self.steps
    }

    /// The step in progress.
    pub fn step(&self) -> Option<&Step> {
        self.step.as_ref()
    }

    /// The phase of the step in progress ([`Phase::Level`] between steps).
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Body-frame hip of leg `i` with the drive at `d`.
    pub fn hip(&self, i: usize, d: f64) -> Vector3<f64> {
        if self.moves[i] {
            self.hips0[i] + Vector3::new(0.0, d, 0.0)
        } else {
            self.hips0[i]
        }
    }

    fn frame_of(&self, i: usize) -> FrameName {
        self.frames.leg_frame[i]
    }

    /// Plans the next step from where the walker stands: the stride the checks allow and the
    /// margin it leaves. The phase becomes [`Phase::Lift`].
    pub fn begin_step(
        &mut self,
        obs: &Observation,
        ground: &dyn Ground,
    ) -> Result<Step, StopReason> {
        let f = self.next;
        let half = self.frames.gait.stride_m / 2.0;
        let target = if f == self.frames.drive.moves {
            half
        } else {
            -half
        };
        let from = obs.drive_m;
        let full = (target - from).abs();
        let dir = if target >= from { 1.0 } else { -1.0 };
        let min = self.frames.gait.min_stride_m.min(full);
        let mut last = None;
        for k in 0..=SHORTEN_TRIES {
            let s = full - f64::from(k) * (full - min) / f64::from(SHORTEN_TRIES);
            match self.check_raised(obs, ground, f, from, from + dir * s) {
                Ok((margin_m, raise_m)) => {
                    let step = Step {
                        index: self.steps,
                        frame: f,
                        drive_from_m: from,
                        drive_to_m: from + dir * s,
                        stride_m: s,
                        stride_planned_m: full,
                        shortened: k > 0,
                        raise_m,
                        margin_m,
                    };
                    self.step = Some(step);
                    self.phase_ticks = 0;
                    self.hold = obs.lengths_m;
                    self.lowered = [false; MAX_LEGS];
                    self.seated = false;
                    self.phase = Phase::Lift;
                    if raise_m != 0.0 {
                        self.altitude_from = obs.lengths_m;
                        self.altitude_m = raise_m;
                        self.raising = true;
                        self.phase = Phase::Altitude;
                    }
                    return Ok(step);
                }
                Err(e) => last = Some(e),
            }
            if full - min < 1e-9 {
                break;
            }
        }
        Err(last.unwrap_or(StopReason::Stalled {
            phase: Phase::Lift,
            limit_s: 0.0,
        }))
    }

    /// The length that puts foot `i` at world height `z` with the body at `(p, r)` and the
    /// drive at `d`.
    fn length_for(&self, p: &Vector3<f64>, r: &Matrix3<f64>, i: usize, d: f64, z: f64) -> f64 {
        ((p + r * self.hip(i, d)).z - z) / r[(2, 2)]
    }

    fn foot(&self, p: &Vector3<f64>, r: &Matrix3<f64>, i: usize, d: f64, l: f64) -> Vector3<f64> {
        p + r * (self.hip(i, d) - Vector3::new(0.0, 0.0, l))
    }

    /// The length a lifted foot `i` keeps: its profile's height where the slide has got to.
    fn lifted_length(&self, obs: &Observation, step: &Step, i: usize) -> f64 {
        let pr = &self.profile[i];
        let span = step.drive_to_m - step.drive_from_m;
        let u = if span.abs() < 1e-12 {
            1.0
        } else {
            ((obs.drive_m - step.drive_from_m) / span).clamp(0.0, 1.0)
        };
        let k = ((u * pr.to_k as f64).floor() as usize).min(pr.len.saturating_sub(1));
        let l = self.length_for(&obs.position_m, &obs.rotation, i, obs.drive_m, pr.need[k]);
        l.clamp(self.l_min[i], self.l_max[i])
    }

    /// One tick of the step in progress: the setpoints for the legs and the drive, and the
    /// phase after this tick. At [`Phase::Level`] the caller levels, then calls
    /// [`Planner::leveled`].
    pub fn tick(&mut self, obs: &Observation, cmd: &mut Command) -> Result<Phase, StopReason> {
        let Some(step) = self.step else {
            cmd.setpoints_m = obs.lengths_m;
            cmd.drive_m = obs.drive_m;
            return Ok(Phase::Level);
        };
        self.phase_ticks += 1;
        if self.phase != Phase::Level && self.phase_ticks as f64 * self.dt_s > PHASE_LIMIT_S {
            return Err(StopReason::Stalled {
                phase: self.phase,
                limit_s: PHASE_LIMIT_S,
            });
        }
        cmd.setpoints_m = self.hold;
        cmd.drive_m = step.drive_from_m;
        let f = step.frame;
        match self.phase {
            Phase::Lift => {
                if !self.seated {
                    // First the standing frame's feet all bear: one a leveling left unloaded
                    // extends until it touches, as in the lowering.
                    // The holds only grow: a foot that touches and so rocks another off the
                    // ground keeps its length, and the other extends in turn.
                    let mut seated = true;
                    for j in 0..self.n {
                        if self.frame_of(j) == f {
                            continue;
                        }
                        self.hold[j] = self.hold[j].max(obs.lengths_m[j]);
                        cmd.setpoints_m[j] = self.hold[j];
                        if !obs.contact[j] {
                            seated = false;
                            cmd.setpoints_m[j] = self.extend(obs, j)?;
                        }
                    }
                    if !seated {
                        return Ok(self.phase);
                    }
                    self.seated = true;
                }
                let mut up = true;
                for i in (0..self.n).filter(|&i| self.frame_of(i) == f) {
                    let l = self.lifted_length(obs, &step, i);
                    cmd.setpoints_m[i] = l;
                    up &= !obs.contact[i] && (obs.lengths_m[i] - l).abs() < 1e-3;
                }
                if up {
                    self.enter(Phase::Slide);
                }
            }
            Phase::Slide => {
                cmd.drive_m = step.drive_to_m;
                for i in (0..self.n).filter(|&i| self.frame_of(i) == f) {
                    cmd.setpoints_m[i] = self.lifted_length(obs, &step, i);
                }
                if (obs.drive_m - step.drive_to_m).abs() < 1e-4 {
                    self.enter(Phase::Lower);
                }
            }
            Phase::Lower => {
                cmd.drive_m = step.drive_to_m;
                let mut down = true;
                for i in 0..self.n {
                    if self.frame_of(i) != f {
                        continue;
                    }
                    if !self.lowered[i] && obs.contact[i] {
                        self.lowered[i] = true;
                        self.hold[i] = obs.lengths_m[i];
                    }
                    if self.lowered[i] {
                        cmd.setpoints_m[i] = self.hold[i];
                        continue;
                    }
                    down = false;
                    cmd.setpoints_m[i] = self.extend(obs, i)?;
                }
                if down {
                    self.begin_altitude(obs);
                }
            }
            Phase::Altitude => {
                cmd.drive_m = if self.raising {
                    step.drive_from_m
                } else {
                    step.drive_to_m
                };
                let dl = self.altitude_m;
                let v = (0..self.n)
                    .map(|i| self.v_max[i])
                    .fold(f64::INFINITY, f64::min);
                let frac = (self.phase_ticks as f64 * self.dt_s * v / dl.abs()).min(1.0);
                let mut there = frac >= 1.0;
                for i in 0..self.n {
                    cmd.setpoints_m[i] = self.altitude_from[i] + dl * frac;
                    there &= (obs.lengths_m[i] - cmd.setpoints_m[i]).abs() < 5e-4;
                }
                if there {
                    self.hold = cmd.setpoints_m;
                    if self.raising {
                        self.raising = false;
                        self.enter(Phase::Lift);
                    } else {
                        self.enter(Phase::Level);
                    }
                }
            }
            Phase::Level => {
                cmd.setpoints_m = obs.lengths_m;
                cmd.drive_m = step.drive_to_m;
            }
        }
        Ok(self.phase)
    }

    /// Starts the altitude phase: the common change that brings the mean leg length to the
    /// nominal one, as far as every leg's stroke allows (none below 1 mm).
    fn begin_altitude(&mut self, obs: &Observation) {
        let n = self.n as f64;
        let mean = obs.lengths_m[..self.n].iter().sum::<f64>() / n;
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for i in 0..self.n {
            lo = lo.max(self.l_min[i] - obs.lengths_m[i]);
            hi = hi.min(self.l_max[i] - obs.lengths_m[i]);
        }
        let dl = if lo <= hi {
            (self.nominal_m - mean).clamp(lo, hi)
        } else {
            0.0
        };
        self.altitude_from = obs.lengths_m;
        self.altitude_m = dl;
        if dl.abs() < 1e-3 {
            self.hold = obs.lengths_m;
            self.enter(Phase::Level);
        } else {
            self.enter(Phase::Altitude);
        }
    }

    /// The setpoint that extends leg `i` towards the ground at its speed limit.
    fn extend(&self, obs: &Observation, i: usize) -> Result<f64, StopReason> {
        if obs.lengths_m[i] >= self.l_max[i] - 1e-6 {
            return Err(StopReason::NoGround {
                leg: i,
                max_m: self.l_max[i],
            });
        }
        Ok((obs.lengths_m[i] + 2.0 * self.v_max[i] * self.dt_s).min(self.l_max[i]))
    }

    fn enter(&mut self, phase: Phase) {
        self.phase = phase;
        self.phase_ticks = 0;
    }

    /// The attitude to level to after a step (`gait.body`): level, or parallel to the plane
    /// fitted through the feet in contact (`None` when they do not span one).
    ///
    /// With the plane `z = a x + b y + c`, the body's z axis along its normal `(-a, -b, 1)`:
    /// `R e_z = (sin g, -sin t cos g, cos t cos g)` for `R = Rx(t) Ry(g)`, so `t = atan b`
    /// and `g = asin(-a / |n|)`.
    pub fn target(&self, obs: &Observation) -> Option<Attitude> {
        match self.frames.gait.body {
            BodyAttitude::Level => Some(Attitude::default()),
            BodyAttitude::Terrain => {
                let mut feet = [Vector3::zeros(); MAX_LEGS];
                for (i, f) in feet.iter_mut().enumerate().take(self.n) {
                    *f = self.foot(
                        &obs.position_m,
                        &obs.rotation,
                        i,
                        obs.drive_m,
                        obs.lengths_m[i],
                    );
                }
                let st = Stance {
                    n: self.n,
                    length_m: obs.lengths_m,
                    contact: obs.contact,
                    normal_force_n: [0.0; MAX_LEGS],
                    attitude: Attitude::default(),
                };
                let (a, b) = contact_plane(&feet, &st)?;
                let norm = (1.0 + a * a + b * b).sqrt();
                Some(Attitude {
                    pitch_rad: b.atan(),
                    roll_rad: (-a / norm).asin(),
                })
            }
        }
    }

    /// The caller has leveled after the step: the step is done, the next is the other frame's.
    pub fn leveled(&mut self) {
        if let Some(s) = self.step.take() {
            self.steps += 1;
            self.next = s.frame.other();
        }
        self.phase = Phase::Level;
    }
}

/// The walker's geometry with the drive at `drive_m`: `base` (the rig's, the drive at 0) with
/// the hips of the frame the drive moves shifted along the body's +y, written into `out` (the
/// same legs; nothing allocated): what a stage plans and places the feet with while the
/// frames are apart.
pub fn place_hips(
    frames: &FrameWalker,
    base: &Geometry,
    drive_m: f64,
    out: &mut Geometry,
) -> Result<(), GeometryError> {
    for (i, leg) in base.legs().iter().enumerate() {
        let d = if frames.moves_with_drive(i) {
            drive_m
        } else {
            0.0
        };
        out.set_hip(i, (leg.x_m, leg.y_m + d))?;
    }
    Ok(())
}

mod checks;
mod ground;
mod odometry;
mod stop;

use checks::Profile;
pub use checks::{PROFILE_LEN, RISE_SHARE};
pub use ground::{Ground, MapGround};
pub use odometry::Odometry;
pub use stop::StopReason;

#[cfg(test)]
mod tests;
