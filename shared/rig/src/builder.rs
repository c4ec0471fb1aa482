//! A typed rig builder: a rig's text read once, edited through typed setters (the rate, the
//! transport, the placement, the legs, the terrain, the initial pose, ...) and checked once
//! into a [`Rig`], as a file would be. `minslip bench` and `minslip compare` make their
//! variants with it; it also writes the edited rig back as rig text ([`RigBuilder::text`]),
//! the file a user can read and run again.

use crate::deploy::{Sched, TransportKind};
use crate::raw::{RawLeg, RawPlane, RawProcess, RawRig, RawTerrain};
use crate::{Attachments, Rig, RigError};
use minslip_messages::ServiceId;
use std::path::{Path, PathBuf};

/// One leg of a new leg set.
#[derive(Debug, Clone, PartialEq)]
pub struct LegSpec {
    /// Its name.
    pub name: String,
    /// Hip position in the body frame (x forward, y left), m.
    pub hip_m: [f64; 2],
    /// Stroke (shortest, longest), m.
    pub stroke_m: [f64; 2],
}

/// One terrain plane: through `point_m`, with its slopes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlaneSpec {
    /// A point of the plane (world frame), m.
    pub point_m: [f64; 3],
    /// Pitch-plane slope, deg.
    pub pitch_slope_deg: f64,
    /// Roll-plane slope, deg.
    pub roll_slope_deg: f64,
}

impl From<PlaneSpec> for RawPlane {
    fn from(p: PlaneSpec) -> Self {
        RawPlane {
            point_m: p.point_m.to_vec(),
            pitch_slope_deg: p.pitch_slope_deg,
            roll_slope_deg: p.roll_slope_deg,
        }
    }
}

/// A rig being edited: its text as read, the typed edits so far.
#[derive(Debug, Clone)]
pub struct RigBuilder {
    raw: RawRig,
    file: PathBuf,
    files: Attachments,
}

impl RigBuilder {
    /// Starts from `rig`'s own text (read once; its files as it read them).
    pub fn from_rig(rig: &Rig) -> Result<Self, RigError> {
        let files = rig
            .files
            .iter()
            .map(|(n, t)| (n.clone(), Ok(t.clone())))
            .collect();
        Ok(Self {
            raw: crate::from_toml(&rig.text()?, &rig.source)?,
            file: rig.source.clone(),
            files,
        })
    }

    /// Renames the edited rig.
    pub fn name(mut self, name: &str) -> Self {
        self.raw.name = name.to_string();
        self
    }

    /// Where the edited rig is said to come from (its errors name it; a run's report too):
    /// the file its text is written to.
    pub fn at(mut self, file: &Path) -> Self {
        self.file = file.to_path_buf();
        self
    }

    /// The loop's rate; its deadline becomes the default, one period.
    pub fn rate_hz(mut self, hz: f64) -> Self {
        self.raw.control_loop.rate_hz = hz;
        self.raw.control_loop.deadline_us = None;
        self
    }

    /// The loop's transport.
    pub fn transport(mut self, t: TransportKind) -> Self {
        self.raw.control_loop.transport = t;
        self
    }

    /// The services' scheduling class.
    pub fn sched(mut self, s: Sched) -> Self {
        self.raw.processes.sched = Some(s);
        self
    }

    /// Pins service `s` to `cpus` (its priority left to the default).
    pub fn cpus(mut self, s: ServiceId, cpus: Vec<usize>) -> Self {
        let p = RawProcess {
            cpus: Some(cpus),
            priority: None,
        };
        // A table of two optional integers always encodes.
        if let Ok(v) = toml::Value::try_from(p) {
            self.raw.processes.services.insert(s.name().to_string(), v);
        }
        self
    }

    /// A new set of legs (their initial lengths worked out from the terrain), on no frames:
    /// the frame walker's drive and gait go with the old legs.
    pub fn legs(mut self, legs: &[LegSpec]) -> Self {
        self.raw.frame_drive = None;
        self.raw.gait = None;
        self.raw.legs = legs
            .iter()
            .map(|l| RawLeg {
                name: l.name.clone(),
                hip_m: l.hip_m.to_vec(),
                stroke_m: l.stroke_m.to_vec(),
                initial_length_m: None,
                mu: None,
                v_max_mps: None,
                frame: None,
            })
            .collect();
        self
    }

    /// Friction coefficient `mu` under leg `i` (a leg the rig lacks is left for the check to
    /// refuse nothing: the edit is skipped).
    pub fn leg_mu(mut self, i: usize, mu: f64) -> Self {
        if let Some(l) = self.raw.legs.get_mut(i) {
            l.mu = Some(mu);
        }
        self
    }

    /// Every leg's initial length worked out from the terrain and the initial pose.
    pub fn initial_lengths_from_terrain(mut self) -> Self {
        for l in &mut self.raw.legs {
            l.initial_length_m = None;
        }
        self
    }

    /// One plane under every foot.
    pub fn terrain_plane(mut self, p: PlaneSpec) -> Self {
        self.raw.terrain = RawTerrain::Plane(p.into());
        self
    }

    /// One plane per foot, in leg order.
    pub fn terrain_per_foot(mut self, feet: &[PlaneSpec]) -> Self {
        self.raw.terrain = RawTerrain::PerFoot {
            feet: feet.iter().map(|&p| p.into()).collect(),
        };
        self
    }

    /// A seeded generator's ground (its parameters as the builder writes them: every one).
    pub fn terrain_generated(mut self, g: &minslip_math::generate::Generator, seed: u64) -> Self {
        self.raw.terrain = RawTerrain::Generated(crate::raw::RawGenerated {
            generator: g.kind(),
            seed,
            params: g
                .params()
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
        });
        self
    }

    /// The initial attitude (deg) and body height (m; `None`: mid-stroke over the ground).
    pub fn initial(mut self, pitch_deg: f64, roll_deg: f64, body_height_m: Option<f64>) -> Self {
        self.raw.initial.pitch_deg = pitch_deg;
        self.raw.initial.roll_deg = roll_deg;
        self.raw.initial.body_height_m = body_height_m;
        self
    }

    /// The body height alone (the attitude kept).
    pub fn body_height_m(mut self, h: f64) -> Self {
        self.raw.initial.body_height_m = Some(h);
        self
    }

    /// The edited rig as rig text (what [`RigBuilder::build`] checks).
    pub fn text(&self) -> Result<String, RigError> {
        toml::to_string(&self.raw).map_err(|e| RigError::Encode {
            file: self.file.clone(),
            cause: e,
        })
    }

    /// Checks the edited rig, once, as a file is checked.
    pub fn build(self) -> Result<Rig, RigError> {
        Rig::check(self.raw, &self.file, &self.files)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edits_are_checked_once_and_written_back_as_the_same_rig() {
        let base = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
        let b = RigBuilder::from_rig(&base)
            .unwrap_or_else(|e| panic!("{e}"))
            .rate_hz(500.0)
            .transport(TransportKind::Uds)
            .sched(Sched::Other)
            .cpus(ServiceId::MszaSolver, vec![0]);
        let text = b.text().unwrap_or_else(|e| panic!("{e}"));
        let rig = b.build().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(rig.deploy.control_loop.rate_hz, 500.0);
        assert_eq!(rig.deploy.control_loop.deadline_us, 2000.0);
        assert_eq!(rig.deploy.control_loop.transport, TransportKind::Uds);
        assert_eq!(rig.deploy.processes.sched, Sched::Other);
        let solver = rig
            .deploy
            .processes
            .list
            .iter()
            .find(|p| p.service == ServiceId::MszaSolver)
            .map(|p| p.cpus.clone());
        assert_eq!(solver, Some(vec![0]));
        // What it writes is the rig it built: parsed again, the same walker and deployment.
        let again =
            Rig::parse_recorded(&text, &base.source, &base.files).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((again.walker, again.deploy), (rig.walker, rig.deploy));
    }

    #[test]
    fn a_bad_edit_is_refused_by_the_check_naming_the_key() {
        let base = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
        let e = RigBuilder::from_rig(&base)
            .unwrap_or_else(|e| panic!("{e}"))
            .rate_hz(5.0)
            .build()
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            e.contains("loop.rate_hz") && e.contains("between 10 and 20000"),
            "{e}"
        );
    }

    #[test]
    fn new_legs_and_terrain_stand_on_the_ground() {
        let base = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
        let legs: Vec<LegSpec> = (0..6)
            .map(|i| LegSpec {
                name: format!("leg{i}"),
                hip_m: [-1.0 + (i / 2) as f64, if i % 2 == 0 { 0.8 } else { -0.8 }],
                stroke_m: [0.3, 1.5],
            })
            .collect();
        let rig = RigBuilder::from_rig(&base)
            .unwrap_or_else(|e| panic!("{e}"))
            .legs(&legs)
            .terrain_plane(PlaneSpec {
                pitch_slope_deg: 5.0,
                ..PlaneSpec::default()
            })
            .initial(0.0, 0.0, Some(0.9))
            .build()
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(rig.legs(), 6);
        // Every foot on the plane rising 5 deg along y (the pitch plane is Y-Z): the legs on
        // the high side (y = 0.8) shorter by 1.6 m * tan 5 deg, equal along x.
        let l = &rig.walker.initial.lengths_m;
        let rise = 1.6 * 5f64.to_radians().tan();
        assert!((l[1] - l[0] - rise).abs() < 1e-6, "{l:?}");
        assert!(
            (l[0] - l[2]).abs() < 1e-9 && (l[0] - l[4]).abs() < 1e-9,
            "{l:?}"
        );
    }
}
