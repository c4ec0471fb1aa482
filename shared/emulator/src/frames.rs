//! The frame walker's side of the emulator: the drive (its state, its motion, where it puts
//! the driven frame's hips and the centre of gravity), the stability margin of the feet in
//! contact, and the state a tick saves to undo a tip-over.

use crate::{ContactState, Emulator};
use minslip_math::{LegBuf, MAX_LEGS};
use minslip_rig::PlanarMode;
use nalgebra::{Matrix3, Vector3};

/// What a tick changes, kept to undo one that tipped over (the hips and the centre of gravity
/// follow from the drive).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Saved {
    pub(crate) position: Vector3<f64>,
    pub(crate) rotation: Matrix3<f64>,
    pub(crate) contacts: [ContactState; MAX_LEGS],
    pub(crate) length: LegBuf,
    pub(crate) drive: Option<Drive>,
}

/// The frame walker's drive in the emulator (`minslip_rig::frames`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Drive {
    /// Legs on the frame the drive moves.
    pub(crate) moves: [bool; MAX_LEGS],
    pub(crate) stroke_m: [f64; 2],
    pub(crate) v_max_mps: f64,
    pub(crate) moving_mass_fraction: f64,
    pub(crate) position_m: f64,
    pub(crate) setpoint_m: f64,
}

impl Emulator {
    /// Whether the walker has a frame drive.
    pub fn has_drive(&self) -> bool {
        self.drive.is_some()
    }

    /// Sets the frame drive's setpoint, m; refused (false) when not finite or when the walker
    /// has no drive. The stroke limits it as it moves, like a leg's.
    pub fn set_drive_setpoint(&mut self, d: f64) -> bool {
        match &mut self.drive {
            Some(dr) if d.is_finite() => {
                if !self.faults.ignore_setpoints {
                    dr.setpoint_m = d;
                }
                true
            }
            _ => false,
        }
    }

    /// True frame drive position, m (0 without a drive).
    pub fn drive_m(&self) -> f64 {
        self.drive.map_or(0.0, |d| d.position_m)
    }

    /// Frame drive setpoint, m (0 without a drive).
    pub fn drive_setpoint_m(&self) -> f64 {
        self.drive.map_or(0.0, |d| d.setpoint_m)
    }

    /// Body-frame hip of leg `i` where the drive puts it now.
    pub fn hip(&self, i: usize) -> Vector3<f64> {
        self.hips[i]
    }

    /// World position of the centre of gravity, m.
    pub fn cog_world(&self) -> Vector3<f64> {
        self.position + self.rotation * self.cog_m
    }

    /// Stability margin at the last solved pose: the centre of gravity's distance inside the
    /// support polygon of the feet in contact, m (negative outside; `-inf` under fewer than
    /// three feet off one line).
    pub fn stability_margin_m(&self) -> f64 {
        self.margin_m
    }

    /// The margin of the feet carrying force now.
    pub(crate) fn support_margin(&self) -> f64 {
        self.margin_of(&self.position, &self.rotation, &self.contacts)
    }

    /// The margin of the feet that carry force in `contacts` at the pose `(p, r)`, against
    /// the centre of gravity the drive puts at `cog_m` now.
    pub(crate) fn margin_of(
        &self,
        p: &Vector3<f64>,
        r: &Matrix3<f64>,
        contacts: &[ContactState; MAX_LEGS],
    ) -> f64 {
        let mut pts = [(0.0, 0.0); MAX_LEGS];
        let mut k = 0;
        for i in 0..self.n {
            if contacts[i].force.normal_n > self.contact_params.threshold_n {
                let f = p + r * (self.hips[i] - Vector3::new(0.0, 0.0, self.length[i]));
                pts[k] = (f.x, f.y);
                k += 1;
            }
        }
        let c = p + r * self.cog_m;
        match self.planar {
            None => minslip_math::support::margin(&pts[..k], (c.x, c.y)),
            // Along the plane: the centre of gravity between the outermost feet.
            Some(mode) => {
                let along = |q: (f64, f64)| match mode {
                    PlanarMode::Yz => q.1,
                    PlanarMode::Xz => q.0,
                };
                let (lo, hi) = pts[..k]
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |a, q| {
                        (a.0.min(along(*q)), a.1.max(along(*q)))
                    });
                let cc = along((c.x, c.y));
                if k < 2 || hi - lo < 1e-9 {
                    f64::NEG_INFINITY
                } else {
                    (cc - lo).min(hi - cc)
                }
            }
        }
    }

    pub(crate) fn move_drive(&mut self) -> u32 {
        let Some(d) = &mut self.drive else { return 0 };
        let step = d.v_max_mps * self.dt_s;
        let mut p = d.position_m + (d.setpoint_m - d.position_m).clamp(-step, step);
        let mut stops = 0;
        if p < d.stroke_m[0] || p > d.stroke_m[1] {
            p = p.clamp(d.stroke_m[0], d.stroke_m[1]);
            stops = 1;
        }
        d.position_m = p;
        self.place_frames();
        stops
    }

    /// The hips and the centre of gravity where the drive's position puts them.
    fn place_frames(&mut self) {
        let Some(d) = &self.drive else { return };
        let shift = Vector3::new(0.0, d.position_m, 0.0);
        for i in 0..self.n {
            self.hips[i] = if d.moves[i] {
                self.hips0[i] + shift
            } else {
                self.hips0[i]
            };
        }
        self.cog_m = self.cog0_m + shift * d.moving_mass_fraction;
    }

    pub(crate) fn save(&self) -> Saved {
        Saved {
            position: self.position,
            rotation: self.rotation,
            contacts: self.contacts,
            length: self.length,
            drive: self.drive,
        }
    }

    pub(crate) fn restore(&mut self, s: &Saved) {
        self.position = s.position;
        self.rotation = s.rotation;
        self.contacts = s.contacts;
        self.length = s.length;
        self.drive = s.drive;
        self.place_frames();
    }
}
