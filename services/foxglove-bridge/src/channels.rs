//! The channels a run shows in Foxglove, on one SDK context: one per recorded topic
//! (`/minslip/<topic>`), the live-only `/minslip/loop_status` and `/minslip/status/<service>`
//! (each service's heartbeats on a channel of its own, so each channel's log time is that
//! service's clock and never goes back), the
//! scene (`/tf`, `/minslip/scene`, decimated to [`SCENE_EVERY_NS`]), `/minslip/events`
//! (`foxglove.Log`: deadline misses, commands, faults, supervision events) and the terrain map
//! (`/minslip/terrain_map`, `foxglove.Grid`: fields `elevation` and `variance`, float32, in
//! the scene's `world` frame; unknown cells NaN).

use crate::msgs::{
    AttitudeCommandMsg, FaultMsg, FootEstimateMsg, LegTargetsMsg, LoopStatusMsg, RawFrameMsg,
    SensorSampleMsg, SetpointsMsg, StatusMsg,
};
use crate::scene::{Body, Pose3, Scene, Truth, stamp};
use foxglove::messages::{
    FrameTransform, Grid, Log, PackedElementField, Pose, Quaternion, SceneUpdate, Vector2, Vector3,
    log::Level, packed_element_field::NumericType,
};
use foxglove::{Channel, Context, Encode};
use minslip_math::Attitude;
use minslip_messages::attitude_command::{AttitudeCommand, source};
use minslip_messages::fault::{Fault, kind};
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::leg_targets::LegTargets;
use minslip_messages::loop_status::LoopStatus;
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::sensor_sample::SensorSample;
use minslip_messages::setpoints::Setpoints;
use minslip_messages::status::Status;
use minslip_messages::terrain_map::TerrainMap;
use minslip_messages::{MAX_LEGS, ServiceCode, ServiceId, TopicId};
use std::collections::BTreeMap;
use std::sync::Arc;

/// The scene and the transform are drawn at most this often (sample time), ns.
pub const SCENE_EVERY_NS: u64 = 20_000_000;

/// The channel of topic `t`.
pub fn topic_channel(t: TopicId) -> String {
    format!("/minslip/{}", t.name())
}

/// The heartbeat channel of service `id`.
pub fn status_channel(id: ServiceId) -> String {
    format!("/minslip/status/{}", id.name())
}

/// The transform channel.
pub const TF: &str = "/tf";
/// The scene channel.
pub const SCENE: &str = "/minslip/scene";
/// The events channel.
pub const EVENTS: &str = "/minslip/events";

struct Counted<T: Encode> {
    ch: Channel<T>,
    n: u64,
}

impl<T: Encode> Counted<T> {
    fn new(ctx: &Arc<Context>, topic: String) -> Self {
        Self {
            ch: ctx.channel_builder(topic).build::<T>(),
            n: 0,
        }
    }
    fn log(&mut self, m: &T, unix_ns: u64) {
        self.ch.log_with_time(m, unix_ns);
        self.n += 1;
    }
}

/// A frame's true state, where it carries one that is finite.
fn truth(f: &RawFrame, n: usize) -> Option<Truth> {
    let finite = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
    let usable = f.truth_valid != 0
        && f.truth_pitch_rad.is_finite()
        && f.truth_roll_rad.is_finite()
        && finite(&f.truth_body_position_m)
        && f.truth_foot_m[..n].iter().all(finite)
        && f.truth_slip_m[..n].iter().all(finite);
    if !usable {
        return None;
    }
    let mut t = Truth {
        body_m: f.truth_body_position_m.into(),
        attitude: Attitude {
            pitch_rad: f.truth_pitch_rad,
            roll_rad: f.truth_roll_rad,
        },
        foot_m: [nalgebra::Vector3::zeros(); MAX_LEGS],
        slip_m: [nalgebra::Vector3::zeros(); MAX_LEGS],
        contact: [false; MAX_LEGS],
    };
    for i in 0..n {
        t.foot_m[i] = f.truth_foot_m[i].into();
        t.slip_m[i] = f.truth_slip_m[i].into();
        t.contact[i] = f.truth_contact[i] != 0;
    }
    Some(t)
}

/// Every channel, and the scene drawn on them.
pub struct Channels {
    raw_frame: Counted<RawFrameMsg>,
    sensor_sample: Counted<SensorSampleMsg>,
    foot_estimate: Counted<FootEstimateMsg>,
    leg_targets: Counted<LegTargetsMsg>,
    setpoints: Counted<SetpointsMsg>,
    attitude_command: Counted<AttitudeCommandMsg>,
    fault: Counted<FaultMsg>,
    loop_status: Counted<LoopStatusMsg>,
    /// Each service's heartbeats, in [`ServiceId::ALL`] order.
    status: Vec<Counted<StatusMsg>>,
    tf: Counted<FrameTransform>,
    scene: Counted<SceneUpdate>,
    events: Counted<Log>,
    terrain_map: Counted<Grid>,
    /// The body's position in the scene's world frame, last drawn (a map from before maps
    /// carried their scan's position is placed by it).
    body_at_m: nalgebra::Vector3<f64>,
    /// The body's world position by the newest sensor sample's odometry, m.
    odometry_m: Option<nalgebra::Vector3<f64>>,
    drawer: Scene,
    last_scene_ns: Option<u64>,
    actuator: ServiceId,
}

impl std::fmt::Debug for Channels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Channels")
            .field("counts", &self.counts())
            .finish_non_exhaustive()
    }
}

impl Channels {
    /// The channels of walker `body` on `ctx`.
    pub fn new(ctx: &Arc<Context>, body: Body) -> Self {
        let t = topic_channel;
        Self {
            raw_frame: Counted::new(ctx, t(TopicId::RawFrame)),
            sensor_sample: Counted::new(ctx, t(TopicId::SensorSample)),
            foot_estimate: Counted::new(ctx, t(TopicId::FootEstimate)),
            leg_targets: Counted::new(ctx, t(TopicId::LegTargets)),
            setpoints: Counted::new(ctx, t(TopicId::Setpoints)),
            attitude_command: Counted::new(ctx, t(TopicId::AttitudeCommand)),
            fault: Counted::new(ctx, t(TopicId::Fault)),
            loop_status: Counted::new(ctx, t(TopicId::LoopStatus)),
            status: ServiceId::ALL
                .iter()
                .map(|&id| Counted::new(ctx, status_channel(id)))
                .collect(),
            tf: Counted::new(ctx, TF.into()),
            scene: Counted::new(ctx, SCENE.into()),
            events: Counted::new(ctx, EVENTS.into()),
            terrain_map: Counted::new(ctx, t(TopicId::TerrainMap)),
            body_at_m: nalgebra::Vector3::zeros(),
            odometry_m: None,
            actuator: body.actuator,
            drawer: Scene::new(body),
            last_scene_ns: None,
        }
    }

    /// Messages logged per channel.
    pub fn counts(&self) -> BTreeMap<String, u64> {
        let t = topic_channel;
        [
            (t(TopicId::RawFrame), self.raw_frame.n),
            (t(TopicId::SensorSample), self.sensor_sample.n),
            (t(TopicId::FootEstimate), self.foot_estimate.n),
            (t(TopicId::LegTargets), self.leg_targets.n),
            (t(TopicId::Setpoints), self.setpoints.n),
            (t(TopicId::AttitudeCommand), self.attitude_command.n),
            (t(TopicId::Fault), self.fault.n),
            (t(TopicId::LoopStatus), self.loop_status.n),
            (TF.into(), self.tf.n),
            (SCENE.into(), self.scene.n),
            (EVENTS.into(), self.events.n),
            (t(TopicId::TerrainMap), self.terrain_map.n),
        ]
        .into_iter()
        .chain(
            ServiceId::ALL
                .iter()
                .zip(&self.status)
                .map(|(&id, c)| (status_channel(id), c.n)),
        )
        .collect()
    }

    /// A line on `/minslip/events`.
    pub fn event(&mut self, level: Level, name: &str, message: String, unix_ns: u64) {
        self.events.log(
            &Log {
                timestamp: Some(stamp(unix_ns)),
                level: level as i32,
                message,
                name: name.into(),
                file: String::new(),
                line: 0,
            },
            unix_ns,
        );
    }

    /// A raw frame (and, when due, the scene). Every deadline-miss event is an event: a frame
    /// whose tick held (no setpoints in time), or that follows periods its tick slept through
    /// (an overrun stall, with its length), as the actuator side counts them
    /// (`deadline_miss_events`).
    pub fn raw_frame(&mut self, f: &RawFrame, unix_ns: u64, sample_ns: u64) {
        self.raw_frame.log(&RawFrameMsg::from(f), unix_ns);
        let held = f.held != 0;
        if held || f.overran_periods > 0 {
            let what = match (f.overran_periods, held) {
                (0, _) => "no setpoints in time, held".to_string(),
                (n, held) => format!(
                    "the tick overran {n} period{} ({n} deadline miss{}){}",
                    if n == 1 { "" } else { "s" },
                    if n == 1 { "" } else { "es" },
                    if held { ", then held" } else { "" }
                ),
            };
            self.event(
                Level::Warning,
                self.actuator.name(),
                format!("tick {}: deadline miss: {what}", f.env.seq),
                unix_ns,
            );
        }
        if self
            .last_scene_ns
            .is_some_and(|t| sample_ns < t.saturating_add(SCENE_EVERY_NS))
        {
            return;
        }
        self.last_scene_ns = Some(sample_ns);
        let n = (f.n_legs as usize).min(MAX_LEGS);
        let mut contact = [false; MAX_LEGS];
        for (c, v) in contact.iter_mut().zip(&f.contact[..n]) {
            *c = *v != 0;
        }
        let (tf, scene) = self.drawer.draw(
            &Pose3 {
                n,
                length_m: f.length_m,
                contact,
                attitude: Attitude {
                    pitch_rad: f.pitch_rad,
                    roll_rad: f.roll_rad,
                },
                drive_m: if f.has_drive != 0 { f.drive_m } else { 0.0 },
                odometry_m: self.odometry_m,
                truth: truth(f, n),
            },
            unix_ns,
        );
        self.body_at_m = tf
            .translation
            .as_ref()
            .map_or(nalgebra::Vector3::zeros(), |t| {
                nalgebra::Vector3::new(t.x, t.y, t.z)
            });
        self.tf.log(&tf, unix_ns);
        self.scene.log(&scene, unix_ns);
    }

    /// A terrain map, as a grid of elevation and variance in the world frame.
    pub fn terrain_map(&mut self, m: &TerrainMap, unix_ns: u64) {
        let grid = self.grid(m, unix_ns);
        self.terrain_map.log(&grid, unix_ns);
    }

    /// Map `m` as a `foxglove.Grid` in the scene's world frame: placed where its scan was cast
    /// from, so a cell's elevation plus the grid's height is its world height.
    pub fn grid(&self, m: &TerrainMap, unix_ns: u64) -> Grid {
        let cells = m.cells();
        let mut data = Vec::with_capacity(cells * 8);
        for k in 0..cells {
            data.extend_from_slice(&m.height_m[k].to_le_bytes());
            data.extend_from_slice(&m.variance_m2[k].to_le_bytes());
        }
        let field = |name: &str, offset| PackedElementField {
            name: name.into(),
            offset,
            r#type: NumericType::Float32 as i32,
        };
        // The grid's origin and heights are relative to the body at the scan: placed where
        // the scan was cast from, each cell is drawn at its world height.
        let scan = if m.pose_valid != 0 && m.body_position_m.iter().all(|v| v.is_finite()) {
            self.drawer.world(m.body_position_m.into())
        } else {
            self.body_at_m
        };
        Grid {
            timestamp: Some(stamp(unix_ns)),
            frame_id: "world".into(),
            pose: Some(Pose {
                position: Some(Vector3 {
                    x: m.origin_x_m + scan.x,
                    y: m.origin_y_m + scan.y,
                    z: scan.z,
                }),
                orientation: Some(Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                }),
            }),
            column_count: m.nx,
            cell_size: Some(Vector2 {
                x: m.cell_m,
                y: m.cell_m,
            }),
            row_stride: m.nx * 8,
            cell_stride: 8,
            fields: vec![field("elevation", 0), field("variance", 4)],
            data: data.into(),
        }
    }

    /// A sensor sample.
    pub fn sensor_sample(&mut self, s: &SensorSample, unix_ns: u64) {
        if s.position_valid != 0 && s.body_position_m.iter().all(|v| v.is_finite()) {
            self.odometry_m = Some(s.body_position_m.into());
        }
        self.sensor_sample.log(&SensorSampleMsg::from(s), unix_ns);
    }

    /// A foot estimate (its slopes go into the scene).
    pub fn foot_estimate(&mut self, e: &FootEstimate, unix_ns: u64) {
        let n = (e.n_legs as usize).min(MAX_LEGS);
        self.drawer
            .set_slopes(&e.pitch_slope_rad[..n], &e.roll_slope_rad[..n]);
        self.drawer
            .set_non_slip(((e.non_slip_foot as usize) < n).then_some(e.non_slip_foot as usize));
        self.foot_estimate.log(&FootEstimateMsg::from(e), unix_ns);
    }

    /// Leg targets.
    pub fn leg_targets(&mut self, t: &LegTargets, unix_ns: u64) {
        self.leg_targets.log(&LegTargetsMsg::from(t), unix_ns);
    }

    /// Setpoints.
    pub fn setpoints(&mut self, s: &Setpoints, unix_ns: u64) {
        self.setpoints.log(&SetpointsMsg::from(s), unix_ns);
    }

    /// A command (and its event).
    pub fn attitude_command(&mut self, c: &AttitudeCommand, unix_ns: u64, first: bool) {
        self.attitude_command
            .log(&AttitudeCommandMsg::from(c), unix_ns);
        if first {
            self.event(
                Level::Info,
                "command",
                format!(
                    "command {} from {}: pitch {:.3} deg, roll {:.3} deg",
                    c.command_id,
                    source::name(c.source),
                    c.pitch_rad.to_degrees(),
                    c.roll_rad.to_degrees()
                ),
                unix_ns,
            );
        }
    }

    /// A fault (and its event).
    pub fn fault(&mut self, f: &Fault, unix_ns: u64) {
        self.fault.log(&FaultMsg::from(f), unix_ns);
        // The node that applies it: the service a delay names, else the actuator side.
        let node = match f.kind {
            kind::DELAY => ServiceCode(f.target)
                .id()
                .map_or("unknown", ServiceId::name),
            _ => self.actuator.name(),
        };
        self.event(
            Level::Warning,
            node,
            format!(
                "fault {}: {} (target {}, count {})",
                f.fault_id,
                kind::name(f.kind),
                f.target,
                f.count
            ),
            unix_ns,
        );
    }

    /// A loop status (live).
    pub fn loop_status(&mut self, l: &LoopStatus, unix_ns: u64) {
        self.loop_status.log(&LoopStatusMsg::from(l), unix_ns);
    }

    /// A heartbeat (live).
    pub fn status(&mut self, s: &Status, unix_ns: u64) {
        let ch = s
            .service
            .id()
            .and_then(|id| ServiceId::ALL.iter().position(|&k| k == id))
            .and_then(|k| self.status.get_mut(k));
        if let Some(ch) = ch {
            ch.log(&StatusMsg::from(s), unix_ns);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The map's grid sits where its scan was cast from: a cell's elevation (relative to the
    /// body at the scan) plus the grid's height is the ground's height in the world frame
    /// (the rig's, its origin moved under the body's start).
    #[test]
    fn the_terrain_grid_is_drawn_at_its_world_height() {
        let rig = minslip_rig::Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
        let body = Body::of(&rig);
        let start = body.start_xy_m;
        let ch = Channels::new(&Context::new(), body);
        let mut m = Box::<TerrainMap>::default();
        (m.nx, m.ny, m.cell_m) = (2, 1, 0.5);
        (m.origin_x_m, m.origin_y_m) = (-0.5, -0.25);
        m.body_position_m = [start[0] + 2.0, start[1] + 1.0, 1.5];
        m.pose_valid = 1;
        // Ground at world heights 0.0 and 0.5 under a body at 1.5.
        m.height_m[0] = -1.5;
        m.height_m[1] = -1.0;
        let g = ch.grid(&m, 7);
        let at = g.pose.and_then(|p| p.position).unwrap_or_default();
        assert_eq!((at.x, at.y, at.z), (1.5, 0.75, 1.5));
        let elevation = |k: usize| {
            let b = &g.data[k * 8..k * 8 + 4];
            f32::from_le_bytes([b[0], b[1], b[2], b[3]])
        };
        assert_eq!(
            (
                at.z + f64::from(elevation(0)),
                at.z + f64::from(elevation(1))
            ),
            (0.0, 0.5)
        );
        assert_eq!((g.column_count, g.frame_id.as_str()), (2, "world"));
    }
}
