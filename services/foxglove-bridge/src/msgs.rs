//! The loop's samples as Foxglove messages: one message type per recorded topic, with the
//! sample's fields (units in the names, angles in degrees, codes beside their names, each hop
//! by name), so Foxglove's Plot and Raw Messages panels read them without a schema of their
//! own. Encoded as JSON with a JSON Schema made from these types' doc comments (`schemars`),
//! so the schema a channel carries says each field's units and meaning; each schema is named
//! `minslip.<Topic>`.

use minslip_messages::attitude_command::{AttitudeCommand, source};
use minslip_messages::fault::{Fault, kind as fault_kind};
use minslip_messages::foot_estimate::{FootEstimate, origin};
use minslip_messages::leg_targets::{LegTargets, refusal};
use minslip_messages::loop_status::LoopStatus;
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::sensor_sample::{SensorSample, reject};
use minslip_messages::setpoints::Setpoints;
use minslip_messages::status::{Status, state};
use minslip_messages::{Hop, MAX_LEGS};
use schemars::JsonSchema;
use serde::Serialize;

/// Makes `$ty` a Foxglove message: JSON, with its JSON Schema (draft 7, subschemas inlined:
/// Foxglove follows no references) titled and named `$name`.
macro_rules! json_message {
    ($ty:ty, $name:literal) => {
        impl foxglove::Encode for $ty {
            type Error = serde_json::Error;

            fn get_schema() -> Option<foxglove::Schema> {
                let mut schema = schemars::generate::SchemaSettings::draft07()
                    .with(|o| o.inline_subschemas = true)
                    .into_generator()
                    .into_root_schema_for::<$ty>();
                schema.insert("title".into(), $name.into());
                let data = serde_json::to_vec(&schema).ok()?;
                Some(foxglove::Schema::new($name, "jsonschema", data))
            }

            fn get_message_encoding() -> String {
                "json".into()
            }

            fn encode(&self, buf: &mut impl bytes::BufMut) -> Result<(), Self::Error> {
                serde_json::to_writer(bytes::BufMut::writer(buf), self)
            }
        }
    };
}

/// One figure per hop of the loop, us, each by the topic it carries (`null`: none for this
/// hop here).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, JsonSchema)]
pub struct HopsUs {
    /// Actuator side -> sensor ingest (`raw_frame`), us.
    pub raw_frame_us: Option<f64>,
    /// Sensor ingest -> foot estimator (`sensor_sample`), us.
    pub sensor_sample_us: Option<f64>,
    /// Foot estimator -> solver (`foot_estimate`), us.
    pub foot_estimate_us: Option<f64>,
    /// Solver -> trajectory (`leg_targets`), us.
    pub leg_targets_us: Option<f64>,
    /// Trajectory -> actuator side (`setpoints`), us.
    pub setpoints_us: Option<f64>,
    /// The UDP round trip to the walker's controllers (hardware backend only), us.
    pub udp_us: Option<f64>,
}

impl HopsUs {
    /// Each hop's figure by `of`.
    pub fn by(of: impl Fn(Hop) -> Option<f64>) -> Self {
        Self {
            raw_frame_us: of(Hop::RawFrame),
            sensor_sample_us: of(Hop::SensorSample),
            foot_estimate_us: of(Hop::FootEstimate),
            leg_targets_us: of(Hop::LegTargets),
            setpoints_us: of(Hop::Setpoints),
            udp_us: of(Hop::Udp),
        }
    }
}

fn legs<T: Copy>(v: &[T], n: u32) -> Vec<T> {
    v[..(n as usize).min(MAX_LEGS)].to_vec()
}

fn deg(v: &[f64], n: u32) -> Vec<f64> {
    legs(v, n).into_iter().map(f64::to_degrees).collect()
}

fn flags(v: &[u8], n: u32) -> Vec<bool> {
    legs(v, n).into_iter().map(|c| c != 0).collect()
}

/// `/minslip/raw_frame`: the actuator side's readings.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct RawFrameMsg {
    /// Tick.
    pub seq: u64,
    /// The actuators held this tick (a deadline miss).
    pub held: bool,
    /// IMU pitch, deg.
    pub pitch_deg: f64,
    /// IMU roll, deg.
    pub roll_deg: f64,
    /// Encoder leg lengths, m.
    pub length_m: Vec<f64>,
    /// Load-cell normal forces, N.
    pub normal_force_n: Vec<f64>,
    /// Contact switches.
    pub contact: Vec<bool>,
    /// Periods the actuator side's tick slept through before this one (each a deadline miss).
    pub overran_periods: u32,
    /// The frame drive's encoder, m (`null`: no drive).
    pub drive_m: Option<f64>,
    /// The emulated body's true world position, m (`null` from hardware).
    pub truth_body_position_m: Option<[f64; 3]>,
    /// The emulated body's true pitch, deg (`null` from hardware).
    pub truth_pitch_deg: Option<f64>,
    /// The emulated body's true roll, deg (`null` from hardware).
    pub truth_roll_deg: Option<f64>,
}

impl From<&RawFrame> for RawFrameMsg {
    fn from(f: &RawFrame) -> Self {
        Self {
            seq: f.env.seq,
            held: f.held != 0,
            pitch_deg: f.pitch_rad.to_degrees(),
            roll_deg: f.roll_rad.to_degrees(),
            length_m: legs(&f.length_m, f.n_legs),
            normal_force_n: legs(&f.normal_force_n, f.n_legs),
            contact: flags(&f.contact, f.n_legs),
            overran_periods: f.overran_periods,
            drive_m: (f.has_drive != 0).then_some(f.drive_m),
            truth_body_position_m: (f.truth_valid != 0).then_some(f.truth_body_position_m),
            truth_pitch_deg: (f.truth_valid != 0).then_some(f.truth_pitch_rad.to_degrees()),
            truth_roll_deg: (f.truth_valid != 0).then_some(f.truth_roll_rad.to_degrees()),
        }
    }
}

/// `/minslip/sensor_sample`: ingest's checked readings.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct SensorSampleMsg {
    /// Tick.
    pub seq: u64,
    /// Passed every check.
    pub valid: bool,
    /// Why not, by name (`not_finite+too_old`; `none`).
    pub reject: String,
    /// Frames lost before this one.
    pub lost: u32,
    /// Pitch, deg.
    pub pitch_deg: f64,
    /// Roll, deg.
    pub roll_deg: f64,
    /// Leg lengths, m.
    pub length_m: Vec<f64>,
    /// Normal forces, N.
    pub normal_force_n: Vec<f64>,
    /// Contacts.
    pub contact: Vec<bool>,
}

impl From<&SensorSample> for SensorSampleMsg {
    fn from(s: &SensorSample) -> Self {
        let names: Vec<&str> = reject::names(s.reject).collect();
        Self {
            seq: s.env.seq,
            valid: s.valid != 0,
            reject: if names.is_empty() {
                "none".into()
            } else {
                names.join("+")
            },
            lost: s.lost,
            pitch_deg: s.pitch_rad.to_degrees(),
            roll_deg: s.roll_rad.to_degrees(),
            length_m: legs(&s.length_m, s.n_legs),
            normal_force_n: legs(&s.normal_force_n, s.n_legs),
            contact: flags(&s.contact, s.n_legs),
        }
    }
}

/// `/minslip/foot_estimate`: slopes at the feet and the non-slipping foot.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct FootEstimateMsg {
    /// Tick.
    pub seq: u64,
    /// Computed from a valid sample.
    pub valid: bool,
    /// The non-slip foot came from the strategy's fall-back.
    pub fallback: bool,
    /// Foot presumed not to slip.
    pub non_slip_foot: u32,
    /// The command in force when it was made.
    pub command_id: u64,
    /// Pitch-plane slope per foot, deg.
    pub pitch_slope_deg: Vec<f64>,
    /// Roll-plane slope per foot, deg.
    pub roll_slope_deg: Vec<f64>,
    /// Where each foot's pitch slope came from.
    pub pitch_slope_origin: Vec<String>,
    /// Where each foot's roll slope came from.
    pub roll_slope_origin: Vec<String>,
}

impl From<&FootEstimate> for FootEstimateMsg {
    fn from(e: &FootEstimate) -> Self {
        let names = |v: &[u8]| {
            legs(v, e.n_legs)
                .into_iter()
                .map(|c| origin::name(c).to_string())
                .collect()
        };
        Self {
            seq: e.env.seq,
            valid: e.valid != 0,
            fallback: e.fallback != 0,
            non_slip_foot: e.non_slip_foot,
            command_id: e.command_id,
            pitch_slope_deg: deg(&e.pitch_slope_rad, e.n_legs),
            roll_slope_deg: deg(&e.roll_slope_rad, e.n_legs),
            pitch_slope_origin: names(&e.pitch_slope_origin),
            roll_slope_origin: names(&e.roll_slope_origin),
        }
    }
}

/// `/minslip/leg_targets`: the maneuver the solver planned.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct LegTargetsMsg {
    /// Tick.
    pub seq: u64,
    /// A plan is in force.
    pub valid: bool,
    /// Why not, by name.
    pub refusal: String,
    /// The plan's id.
    pub plan_id: u64,
    /// The command it answers.
    pub command_id: u64,
    /// Its non-slip foot.
    pub non_slip_foot: u32,
    /// Target pitch, deg.
    pub target_pitch_deg: f64,
    /// Target roll, deg.
    pub target_roll_deg: f64,
    /// Start lengths, m.
    pub start_m: Vec<f64>,
    /// Target lengths, m.
    pub target_m: Vec<f64>,
    /// Predicted slip per foot, m.
    pub predicted_slip_m: Vec<f64>,
}

impl From<&LegTargets> for LegTargetsMsg {
    fn from(t: &LegTargets) -> Self {
        Self {
            seq: t.env.seq,
            valid: t.valid != 0,
            refusal: refusal::name(t.refusal).into(),
            plan_id: t.plan_id,
            command_id: t.command_id,
            non_slip_foot: t.non_slip_foot,
            target_pitch_deg: t.target_pitch_rad.to_degrees(),
            target_roll_deg: t.target_roll_rad.to_degrees(),
            start_m: legs(&t.start_m, t.n_legs),
            target_m: legs(&t.target_m, t.n_legs),
            predicted_slip_m: legs(&t.predicted_slip_m, t.n_legs),
        }
    }
}

/// `/minslip/setpoints`: the tick's leg setpoints.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct SetpointsMsg {
    /// Tick.
    pub seq: u64,
    /// Move (false: hold).
    pub valid: bool,
    /// Setpoints, m.
    pub length_m: Vec<f64>,
    /// The hops so far, us: up to the trajectory's publish (the `setpoints` hop ends at the
    /// actuator side, after this sample was made).
    pub hop_us: HopsUs,
}

impl From<&Setpoints> for SetpointsMsg {
    fn from(s: &Setpoints) -> Self {
        // No actuator receive time yet: the `setpoints` hop comes out `null`.
        let hops = s.env.stamps.hops(0);
        Self {
            seq: s.env.seq,
            valid: s.valid != 0,
            length_m: legs(&s.length_m, s.n_legs),
            hop_us: HopsUs::by(|h| {
                hops.get(h.index())
                    .copied()
                    .flatten()
                    .map(|ns| ns as f64 / 1e3)
            }),
        }
    }
}

/// `/minslip/attitude_command`: a command, and who gave it.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct AttitudeCommandMsg {
    /// Its id.
    pub command_id: u64,
    /// "scenario", "ground", "replay".
    pub source: String,
    /// Target pitch, deg.
    pub pitch_deg: f64,
    /// Target roll, deg.
    pub roll_deg: f64,
}

impl From<&AttitudeCommand> for AttitudeCommandMsg {
    fn from(c: &AttitudeCommand) -> Self {
        Self {
            command_id: c.command_id,
            source: source::name(c.source).into(),
            pitch_deg: c.pitch_rad.to_degrees(),
            roll_deg: c.roll_rad.to_degrees(),
        }
    }
}

/// `/minslip/fault`: an injected fault.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct FaultMsg {
    /// Its id.
    pub fault_id: u64,
    /// Kind, by name.
    pub kind: String,
    /// Target (leg or field).
    pub target: u32,
    /// Count.
    pub count: u32,
    /// Value.
    pub value: f64,
}

impl From<&Fault> for FaultMsg {
    fn from(f: &Fault) -> Self {
        Self {
            fault_id: f.fault_id,
            kind: fault_kind::name(f.kind).into(),
            target: f.target,
            count: f.count,
            value: f.value,
        }
    }
}

/// `/minslip/loop_status` (live only): the actuator side's window.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct LoopStatusMsg {
    /// Ticks so far.
    pub ticks: u64,
    /// Deadline misses so far.
    pub deadline_misses: u64,
    /// Held ticks so far.
    pub held_ticks: u64,
    /// Lost samples so far.
    pub lost_samples: u64,
    /// End to end over the window, us: p50.
    pub e2e_p50_us: f64,
    /// p99.
    pub e2e_p99_us: f64,
    /// Largest.
    pub e2e_max_us: f64,
    /// Each hop's p50 over the window, us (`null`: no sample of it in the window; `udp_us`
    /// with the hardware backend only).
    pub hop_p50_us: HopsUs,
    /// Pitch, deg.
    pub pitch_deg: f64,
    /// Roll, deg.
    pub roll_deg: f64,
}

impl From<&LoopStatus> for LoopStatusMsg {
    fn from(l: &LoopStatus) -> Self {
        Self {
            ticks: l.ticks,
            deadline_misses: l.deadline_misses,
            held_ticks: l.held_ticks,
            lost_samples: l.lost_samples,
            e2e_p50_us: l.e2e_ns.p50_ns as f64 / 1e3,
            e2e_p99_us: l.e2e_ns.p99_ns as f64 / 1e3,
            e2e_max_us: l.e2e_ns.max_ns as f64 / 1e3,
            hop_p50_us: HopsUs::by(|h| {
                l.hop_ns
                    .get(h.index())
                    .filter(|q| q.count > 0)
                    .map(|q| q.p50_ns as f64 / 1e3)
            }),
            pitch_deg: l.pitch_rad.to_degrees(),
            roll_deg: l.roll_rad.to_degrees(),
        }
    }
}

/// `/minslip/status/<service>` (live only): a heartbeat.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct StatusMsg {
    /// The service, by name.
    pub service: String,
    /// Its state, by name.
    pub state: String,
    /// Process id.
    pub pid: u32,
    /// Samples processed.
    pub processed: u64,
    /// Last tick seen.
    pub last_seq: u64,
}

impl From<&Status> for StatusMsg {
    fn from(s: &Status) -> Self {
        Self {
            service: s.service.id().map_or("unknown", |i| i.name()).into(),
            state: state::name(s.state).into(),
            pid: s.pid,
            processed: s.processed,
            last_seq: s.last_seq,
        }
    }
}

json_message!(RawFrameMsg, "minslip.RawFrame");
json_message!(SensorSampleMsg, "minslip.SensorSample");
json_message!(FootEstimateMsg, "minslip.FootEstimate");
json_message!(LegTargetsMsg, "minslip.LegTargets");
json_message!(SetpointsMsg, "minslip.Setpoints");
json_message!(AttitudeCommandMsg, "minslip.AttitudeCommand");
json_message!(FaultMsg, "minslip.Fault");
json_message!(LoopStatusMsg, "minslip.LoopStatus");
json_message!(StatusMsg, "minslip.Status");
