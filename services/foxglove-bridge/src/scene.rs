//! The walker as a 3-D scene: `/tf` (world -> body) and `/minslip/scene` (the body, each leg
//! from hip to foot, the feet, green in contact and orange in the air, the non-slipping foot
//! ringed in blue, the terrain plane under each foot as the foot estimate gives it, each
//! planted foot's slip as an arrow from where it stood to where it stands, labelled in mm; a
//! frame walker's moving frame where its drive puts it).
//!
//! What it is drawn from: the emulated walker's true state where the frames carry it
//! (`raw_frame.truth_*`: the body's pose, every foot, every foot's net slip since slip counting
//! began, the run's start or its touchdown, so an arrow is the report's `slip_m`); from
//! hardware, which has no truth, the estimate (the attitude the IMU reads, the position the leg
//! odometry gives, the feet where the leg lengths put them, slip since each touchdown),
//! labelled so in the scene (entity `source`). Frames: `world` (the rig's world frame, z up,
//! moved in the ground plane so its origin is under the body's start) and `body` (the rig's
//! body frame: x forward, y left, z up; hips at z = 0).

use foxglove::messages::{
    ArrowPrimitive, Color, CubePrimitive, FrameTransform, KeyValuePair, LinePrimitive, Point3,
    Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, TextPrimitive, Timestamp, Vector3,
};
use minslip_math::{Attitude, Geometry, rotation};
use minslip_messages::MAX_LEGS;
use minslip_rig::FrameWalker;
use nalgebra::{Matrix3, UnitQuaternion, Vector3 as V3};

/// A Foxglove timestamp of `unix_ns`.
pub fn stamp(unix_ns: u64) -> Timestamp {
    Timestamp::new(
        (unix_ns / 1_000_000_000).min(u64::from(u32::MAX)) as u32,
        (unix_ns % 1_000_000_000) as u32,
    )
}

fn v3(v: V3<f64>) -> Vector3 {
    Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn quat(r: &Matrix3<f64>) -> Quaternion {
    let q = UnitQuaternion::from_matrix(r);
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

fn pose(at: V3<f64>, r: &Matrix3<f64>) -> Option<Pose> {
    Some(Pose {
        position: Some(v3(at)),
        orientation: Some(quat(r)),
    })
}

fn point(v: V3<f64>) -> Point3 {
    Point3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

/// Where [`Scene::draw`] puts the walker.
struct Placed {
    at: V3<f64>,
    r: Matrix3<f64>,
    feet: [V3<f64>; MAX_LEGS],
    slip: [Option<V3<f64>>; MAX_LEGS],
    /// Which feet stand (the truth's, else the contact switches).
    contact: [bool; MAX_LEGS],
    source: &'static str,
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

/// The emulated walker's true state (a frame's `truth_*`), world frame of the rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// The body reference point, m.
    pub body_m: V3<f64>,
    /// The body's attitude.
    pub attitude: Attitude,
    /// Each foot, m.
    pub foot_m: [V3<f64>; MAX_LEGS],
    /// Each foot's net slip since slip counting began, m (zero in the air).
    pub slip_m: [V3<f64>; MAX_LEGS],
    /// Whether each foot stands on the ground.
    pub contact: [bool; MAX_LEGS],
}

/// The state the scene is drawn from: one frame (its sensor readings and, from the emulator,
/// the truth) and the newest estimates.
#[derive(Debug, Clone, Copy)]
pub struct Pose3 {
    /// Legs in use.
    pub n: usize,
    /// Leg lengths, m.
    pub length_m: [f64; MAX_LEGS],
    /// Contacts.
    pub contact: [bool; MAX_LEGS],
    /// Attitude, as the IMU reads it.
    pub attitude: Attitude,
    /// The frame drive's position, m (0 without a drive).
    pub drive_m: f64,
    /// The body's world position by its odometry (the newest sensor sample's), m.
    pub odometry_m: Option<V3<f64>>,
    /// The true state, where the frame carries it.
    pub truth: Option<Truth>,
}

/// What the scene draws: the walker's legs and, for a frame walker, its frames.
#[derive(Debug, Clone)]
pub struct Body {
    /// The legs (the drive at 0).
    pub geometry: Geometry,
    /// The frames and the drive, for a frame walker.
    pub frames: Option<FrameWalker>,
    /// The body's initial position in the ground plane (the world frame's origin), m.
    pub start_xy_m: [f64; 2],
    /// The service at the actuator end (the emulator, or the bridge to the hardware): the
    /// node the frames' events are about.
    pub actuator: minslip_messages::ServiceId,
}

impl Body {
    /// The walker of a rig.
    pub fn of(rig: &minslip_rig::Rig) -> Self {
        let w = &rig.walker;
        Self {
            geometry: w.geometry.clone(),
            frames: w.frames.clone(),
            start_xy_m: [w.initial.body_position_m.x, w.initial.body_position_m.y],
            actuator: rig.actuator(),
        }
    }
}

/// Draws the walker of one rig.
#[derive(Debug, Clone)]
pub struct Scene {
    body: Body,
    /// The legs with the hips where the latest drive puts them.
    g: Geometry,
    /// Without truth or odometry: the body's height, its first frame's mean leg length.
    height_m: Option<f64>,
    /// Without truth: each planted foot's world position when it touched down.
    anchor: [Option<V3<f64>>; MAX_LEGS],
    /// Pitch and roll slope per foot, rad (the latest estimate).
    slopes: [(f64, f64); MAX_LEGS],
    /// The foot the latest estimate presumes not to slip.
    non_slip: Option<usize>,
}

impl Scene {
    /// The scene of walker `body`.
    pub fn new(body: Body) -> Self {
        Self {
            g: body.geometry.clone(),
            body,
            height_m: None,
            anchor: [None; MAX_LEGS],
            slopes: [(0.0, 0.0); MAX_LEGS],
            non_slip: None,
        }
    }

    /// The rig's world position `p` in the scene's `world` frame.
    pub fn world(&self, p: V3<f64>) -> V3<f64> {
        p - V3::new(self.body.start_xy_m[0], self.body.start_xy_m[1], 0.0)
    }

    /// Takes the latest estimate's non-slipping foot.
    pub fn set_non_slip(&mut self, foot: Option<usize>) {
        self.non_slip = foot;
    }

    /// Takes the latest estimate's slopes (pitch, roll per foot, rad).
    pub fn set_slopes(&mut self, pitch_rad: &[f64], roll_rad: &[f64]) {
        for (i, s) in self.slopes.iter_mut().enumerate() {
            *s = (
                pitch_rad.get(i).copied().unwrap_or(0.0),
                roll_rad.get(i).copied().unwrap_or(0.0),
            );
        }
    }

    fn feet(&self, p: &Pose3, at: V3<f64>, r: &Matrix3<f64>) -> [V3<f64>; MAX_LEGS] {
        let mut out = [V3::zeros(); MAX_LEGS];
        for (i, o) in out.iter_mut().enumerate().take(p.n.min(self.g.len())) {
            let hip = self.g.hip(i);
            *o = r * V3::new(hip.x, hip.y, -p.length_m[i]) + at;
        }
        out
    }

    /// Where the body is (scene world frame), its rotation, each foot, each planted foot's
    /// slip vector, and what they were taken from.
    fn placed(&mut self, p: &Pose3, n: usize) -> Placed {
        if let Some(t) = &p.truth {
            let mut feet = [V3::zeros(); MAX_LEGS];
            let mut slip = [None; MAX_LEGS];
            for i in 0..n {
                feet[i] = self.world(t.foot_m[i]);
                slip[i] = t.contact[i].then_some(t.slip_m[i]);
            }
            return Placed {
                at: self.world(t.body_m),
                r: rotation(t.attitude),
                feet,
                slip,
                contact: t.contact,
                source: "emulator truth",
            };
        }
        let r = rotation(p.attitude);
        let (at, source) = match p.odometry_m {
            Some(o) => (self.world(o), "estimate: IMU attitude, leg odometry"),
            None => {
                let h = *self
                    .height_m
                    .get_or_insert_with(|| p.length_m[..n].iter().sum::<f64>() / n.max(1) as f64);
                (V3::new(0.0, 0.0, h), "estimate: IMU attitude, no odometry")
            }
        };
        let feet = self.feet(p, at, &r);
        let mut slip = [None; MAX_LEGS];
        for i in 0..n {
            // A foot's foothold: where it touched down; none while it is in the air.
            self.anchor[i] = match (p.contact[i], self.anchor[i]) {
                (true, Some(a)) => Some(a),
                (true, None) => Some(feet[i]),
                (false, _) => None,
            };
            slip[i] = self
                .anchor
                .get(i)
                .copied()
                .flatten()
                .map(|a| V3::new(feet[i].x - a.x, feet[i].y - a.y, 0.0));
        }
        Placed {
            at,
            r,
            feet,
            slip,
            contact: p.contact,
            source,
        }
    }

    /// The transform and the scene of `p` at `unix_ns`.
    pub fn draw(&mut self, p: &Pose3, unix_ns: u64) -> (FrameTransform, SceneUpdate) {
        if let Some(f) = &self.body.frames {
            // A drive that is not finite leaves the hips where the last one put them.
            let _ = minslip_gait::place_hips(f, &self.body.geometry, p.drive_m, &mut self.g);
        }
        let n = p.n.min(self.g.len());
        let Placed {
            at,
            r,
            feet,
            slip,
            contact,
            source,
        } = self.placed(p, n);
        let ts = Some(stamp(unix_ns));
        let tf = FrameTransform {
            timestamp: ts,
            parent_frame_id: "world".into(),
            child_frame_id: "body".into(),
            translation: Some(v3(at)),
            rotation: Some(quat(&r)),
        };
        let (span_x, span_y) = (0..n).fold((0.2f64, 0.2f64), |(x, y), i| {
            let hip = self.g.hip(i);
            (x.max(2.0 * hip.x.abs()), y.max(2.0 * hip.y.abs()))
        });
        let eye = Matrix3::identity();
        // Each leg from its hip to its foot (the body frame: the foot's world position taken
        // back through the body's pose, so a true foot is drawn where it is).
        let r_inv = r.transpose();
        let body = SceneEntity {
            timestamp: ts,
            frame_id: "body".into(),
            id: "body".into(),
            cubes: vec![CubePrimitive {
                pose: pose(V3::new(0.0, 0.0, 0.05), &eye),
                size: Some(v3(V3::new(span_x, span_y, 0.1))),
                color: rgba(0.3, 0.45, 0.7, 0.6),
            }],
            lines: vec![LinePrimitive {
                r#type: foxglove::messages::line_primitive::Type::LineList as i32,
                pose: pose(V3::zeros(), &eye),
                thickness: 0.03,
                scale_invariant: false,
                points: (0..n)
                    .flat_map(|i| {
                        let hip = self.g.hip(i);
                        let foot = r_inv * (feet[i] - at);
                        [point(hip), point(foot)]
                    })
                    .collect(),
                color: rgba(0.1, 0.1, 0.1, 1.0),
                ..Default::default()
            }],
            ..Default::default()
        };
        let mut ground = SceneEntity {
            timestamp: ts,
            frame_id: "world".into(),
            id: "feet".into(),
            ..Default::default()
        };
        for i in 0..n {
            let f = feet[i];
            let color = if contact[i] {
                rgba(0.1, 0.6, 0.1, 1.0)
            } else {
                rgba(0.8, 0.3, 0.1, 1.0)
            };
            ground.spheres.push(SpherePrimitive {
                pose: pose(f, &eye),
                size: Some(v3(V3::new(0.08, 0.08, 0.08))),
                color,
            });
            // The terrain plane under the foot: tilted by the estimate's slopes.
            let (sp, sr) = self.slopes[i];
            let plane = rotation(Attitude {
                pitch_rad: -sp,
                roll_rad: sr,
            });
            ground.cubes.push(CubePrimitive {
                pose: pose(f - V3::new(0.0, 0.0, 0.01), &plane),
                size: Some(v3(V3::new(0.35, 0.35, 0.01))),
                color: rgba(0.55, 0.45, 0.3, 0.5),
            });
            // Each foot's slip as the report gives it (0 in the air, where nothing anchors it).
            let len = slip[i].map_or(0.0, |d| d.norm());
            ground.metadata.push(KeyValuePair {
                key: format!("slip_m/{i}"),
                value: format!("{len:.6}"),
            });
            let Some(d) = slip[i] else {
                continue;
            };
            ground.texts.push(TextPrimitive {
                pose: pose(f + V3::new(0.0, 0.0, 0.12), &eye),
                billboard: true,
                font_size: 12.0,
                scale_invariant: true,
                color: rgba(0.9, 0.1, 0.1, 1.0),
                text: format!("{} slip {:.2} mm", self.g.name(i), len * 1e3),
            });
            // The foothold it slipped from, and the slip as an arrow to where it stands.
            let start = f - d;
            ground.cubes.push(CubePrimitive {
                pose: pose(start - V3::new(0.0, 0.0, 0.005), &eye),
                size: Some(v3(V3::new(0.12, 0.12, 0.005))),
                color: rgba(0.2, 0.2, 0.2, 0.8),
            });
            if len > 1e-5 {
                let dir = UnitQuaternion::rotation_between(&V3::x(), &d)
                    .unwrap_or_else(UnitQuaternion::identity);
                ground.arrows.push(ArrowPrimitive {
                    pose: Some(Pose {
                        position: Some(v3(start)),
                        orientation: Some(Quaternion {
                            x: dir.i,
                            y: dir.j,
                            z: dir.k,
                            w: dir.w,
                        }),
                    }),
                    shaft_length: len * 0.7,
                    shaft_diameter: 0.01,
                    head_length: len * 0.3,
                    head_diameter: 0.03,
                    color: rgba(0.9, 0.1, 0.1, 1.0),
                });
            }
        }
        if let Some(k) = self.non_slip.filter(|&k| k < n) {
            ground.metadata.push(KeyValuePair {
                key: "non_slip_foot".into(),
                value: k.to_string(),
            });
            ground.spheres.push(SpherePrimitive {
                pose: pose(feet[k], &eye),
                size: Some(v3(V3::new(0.16, 0.16, 0.16))),
                color: rgba(0.1, 0.3, 0.9, 0.35),
            });
        }
        let label = SceneEntity {
            timestamp: ts,
            frame_id: "body".into(),
            id: "source".into(),
            metadata: vec![KeyValuePair {
                key: "pose".into(),
                value: source.into(),
            }],
            texts: vec![TextPrimitive {
                pose: pose(V3::new(0.0, 0.0, 0.4), &eye),
                billboard: true,
                font_size: 12.0,
                scale_invariant: true,
                color: rgba(0.1, 0.1, 0.1, 1.0),
                text: format!("pose: {source}"),
            }],
            ..Default::default()
        };
        let mut entities = vec![body, ground, label];
        if let Some(fw) = &self.body.frames {
            entities.push(self.moving_frame(fw, n, ts));
        }
        (
            tf,
            SceneUpdate {
                deletions: Vec::new(),
                entities,
            },
        )
    }

    /// The frame the drive moves, in the body frame: a plate over its hips, where the drive
    /// puts them.
    fn moving_frame(&self, fw: &FrameWalker, n: usize, ts: Option<Timestamp>) -> SceneEntity {
        let hips: Vec<V3<f64>> = (0..n)
            .filter(|&i| fw.moves_with_drive(i))
            .map(|i| self.g.hip(i))
            .collect();
        let k = hips.len().max(1) as f64;
        let c = hips.iter().fold(V3::zeros(), |a, h| a + h) / k;
        let (sx, sy) = hips.iter().fold((0.1f64, 0.1f64), |(x, y), h| {
            (
                x.max(2.0 * (h.x - c.x).abs()),
                y.max(2.0 * (h.y - c.y).abs()),
            )
        });
        SceneEntity {
            timestamp: ts,
            frame_id: "body".into(),
            id: "drive".into(),
            cubes: vec![CubePrimitive {
                pose: pose(V3::new(c.x, c.y, 0.12), &Matrix3::identity()),
                size: Some(v3(V3::new(sx, sy, 0.04))),
                color: rgba(0.85, 0.6, 0.1, 0.7),
            }],
            ..Default::default()
        }
    }
}

#[cfg(test)]
mod tests;
