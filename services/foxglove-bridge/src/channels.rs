//! The channels a run shows in Foxglove, on one SDK context: one per recorded topic
//! (`/minslip/<topic>`), the live-only `/minslip/loop_status` and `/minslip/status`, the
//! scene (`/tf`, `/minslip/scene`, decimated to [`SCENE_EVERY_NS`]), `/minslip/events`
//! (`foxglove.Log`: deadline misses, commands, faults, supervision events) and the terrain map
//! (`/minslip/terrain_map`, `foxglove.Grid`: fields `elevation` and `variance`, float32, in
//! the scene's `world` frame; unknown cells NaN).

use crate::msgs::{
    AttitudeCommandMsg, FaultMsg, FootEstimateMsg, LegTargetsMsg, LoopStatusMsg, RawFrameMsg,
    SensorSampleMsg, SetpointsMsg, StatusMsg,
};
use crate::scene::{Body, Pose3, Scene, stamp};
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
use minslip_messages::{MAX_LEGS, TopicId};
use std::collections::BTreeMap;
use std::sync::Arc;

/// The scene and the transform are drawn at most this often (sample time), ns.
pub const SCENE_EVERY_NS: u64 = 20_000_000;

/// The channel of topic `t`.
pub fn topic_channel(t: TopicId) -> String {
    format!("/minslip/{}", t.name())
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
    status: Counted<StatusMsg>,
    tf: Counted<FrameTransform>,
    scene: Counted<SceneUpdate>,
    events: Counted<Log>,
    terrain_map: Counted<Grid>,
    /// The body's height in the scene's world frame, last drawn (the map's heights are the
    /// body's).
    body_z_m: f64,
    /// The body's position in the ground plane from its start, by the newest sample's
    /// odometry, m.
    body_xy_m: [f64; 2],
    start_xy_m: [f64; 2],
    drawer: Scene,
    last_scene_ns: Option<u64>,
    held: bool,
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
            status: Counted::new(ctx, t(TopicId::Status)),
            tf: Counted::new(ctx, TF.into()),
            scene: Counted::new(ctx, SCENE.into()),
            events: Counted::new(ctx, EVENTS.into()),
            terrain_map: Counted::new(ctx, t(TopicId::TerrainMap)),
            body_z_m: 0.0,
            body_xy_m: [0.0; 2],
            start_xy_m: body.start_xy_m,
            drawer: Scene::new(body),
            last_scene_ns: None,
            held: false,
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
            (t(TopicId::Status), self.status.n),
            (TF.into(), self.tf.n),
            (SCENE.into(), self.scene.n),
            (EVENTS.into(), self.events.n),
            (t(TopicId::TerrainMap), self.terrain_map.n),
        ]
        .into_iter()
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

    /// A raw frame (and, when due, the scene); a run of held ticks starts an event.
    pub fn raw_frame(&mut self, f: &RawFrame, unix_ns: u64, sample_ns: u64) {
        self.raw_frame.log(&RawFrameMsg::from(f), unix_ns);
        let held = f.held != 0;
        if held && !self.held {
            self.event(
                Level::Warning,
                "actuator",
                format!("tick {}: held (deadline miss)", f.env.seq),
                unix_ns,
            );
        }
        self.held = held;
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
                body_xy_m: self.body_xy_m,
            },
            unix_ns,
        );
        self.body_z_m = tf.translation.as_ref().map_or(0.0, |t| t.z);
        self.tf.log(&tf, unix_ns);
        self.scene.log(&scene, unix_ns);
    }

    /// A terrain map, as a grid of elevation and variance in the world frame.
    pub fn terrain_map(&mut self, m: &TerrainMap, unix_ns: u64) {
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
        let grid = Grid {
            timestamp: Some(stamp(unix_ns)),
            frame_id: "world".into(),
            pose: Some(Pose {
                // The map's origin is relative to the body in the ground plane; the world
                // frame's origin is under the body's start.
                position: Some(Vector3 {
                    x: m.origin_x_m + self.body_xy_m[0],
                    y: m.origin_y_m + self.body_xy_m[1],
                    z: self.body_z_m,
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
        };
        self.terrain_map.log(&grid, unix_ns);
    }

    /// A sensor sample.
    pub fn sensor_sample(&mut self, s: &SensorSample, unix_ns: u64) {
        if s.position_valid != 0 && s.body_position_m.iter().all(|v| v.is_finite()) {
            self.body_xy_m = [
                s.body_position_m[0] - self.start_xy_m[0],
                s.body_position_m[1] - self.start_xy_m[1],
            ];
        }
        self.sensor_sample.log(&SensorSampleMsg::from(s), unix_ns);
    }

    /// A foot estimate (its slopes go into the scene).
    pub fn foot_estimate(&mut self, e: &FootEstimate, unix_ns: u64) {
        let n = (e.n_legs as usize).min(MAX_LEGS);
        self.drawer
            .set_slopes(&e.pitch_slope_rad[..n], &e.roll_slope_rad[..n]);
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
        self.event(
            Level::Warning,
            "fault",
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
        self.status.log(&StatusMsg::from(s), unix_ns);
    }
}
