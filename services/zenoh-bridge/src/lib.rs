//! zenoh bridge: carries selected topics of a running group to zenoh, and attitude commands
//! from zenoh into the group, so a ground station on another machine can watch and command
//! the walker. The control loop stays on iceoryx2: the bridge reads the status topics and the
//! foot estimate through side subscribers (no listener: nothing in the loop waits for it or
//! wakes it) and writes only attitude commands, as the launcher does.
//!
//! # Key expressions (JSON payloads, keys documented in README.md)
//!
//! | key | direction | payload |
//! |---|---|---|
//! | `minslip/<walker>/status/<index>` | out | [`StatusMsg`], every heartbeat received (~100 Hz per service, decimated to [`STATUS_EVERY_NS`]) |
//! | `minslip/<walker>/loop` | out | [`LoopMsg`], every loop status (2 Hz) |
//! | `minslip/<walker>/foot_estimate` | out | [`FootMsg`], decimated to [`FOOT_EVERY_NS`] |
//! | `minslip/<walker>/command/attitude` | in | [`CommandMsg`]: absolute pitch and roll, degrees |

use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::loop_status::LoopStatus;
use minslip_messages::status::Status;
use minslip_transport::{Clock, Publish, Subscribe, Transport, TransportError};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use zenoh::Wait;

/// Heartbeats forwarded per service at most this often, ns.
pub const STATUS_EVERY_NS: u64 = 100_000_000;
/// Foot estimates forwarded at most this often, ns.
pub const FOOT_EVERY_NS: u64 = 100_000_000;
/// Command ids from the ground start here (the launcher's scenario ids are small).
pub const GROUND_COMMAND_BASE: u64 = 1 << 32;

/// A service heartbeat, as published to zenoh.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StatusMsg {
    /// The service's code on the wire.
    pub service: u32,
    /// Its name.
    pub name: String,
    /// State code (1 ready, 2 running, 3 stopped, 4 failed).
    pub state: u32,
    /// State name.
    pub state_name: String,
    /// Process id.
    pub pid: u32,
    /// Samples processed.
    pub processed: u64,
    /// Last tick seen.
    pub last_seq: u64,
}

/// The loop's state, as published to zenoh.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct LoopMsg {
    /// The actuator side: "actuator-emulator" or "hardware-bridge".
    pub actuator: String,
    /// Ticks so far.
    pub ticks: u64,
    /// Deadline misses so far.
    pub deadline_misses: u64,
    /// Held ticks so far.
    pub held_ticks: u64,
    /// Lost samples so far.
    pub lost_samples: u64,
    /// End-to-end median over the last window, us.
    pub e2e_p50_us: f64,
    /// End-to-end 99th percentile over the last window, us.
    pub e2e_p99_us: f64,
    /// End-to-end maximum over the last window, us.
    pub e2e_max_us: f64,
    /// Body pitch, deg.
    pub pitch_deg: f64,
    /// Body roll, deg.
    pub roll_deg: f64,
    /// Leg lengths, m.
    pub length_m: Vec<f64>,
    /// The ground's command in force at the solver, as its leg targets show it (0: the
    /// command in force is not a ground command).
    pub ground_command_id: u64,
}

/// A foot estimate, as published to zenoh.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FootMsg {
    /// Tick.
    pub seq: u64,
    /// Computed from a valid sample.
    pub valid: bool,
    /// Foot presumed not to slip.
    pub non_slip_foot: u32,
    /// Pitch-plane slope per foot, deg.
    pub pitch_slope_deg: Vec<f64>,
    /// Roll-plane slope per foot, deg.
    pub roll_slope_deg: Vec<f64>,
}

/// An attitude command from the ground.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CommandMsg {
    /// Absolute target pitch, deg.
    pub pitch_deg: f64,
    /// Absolute target roll, deg.
    pub roll_deg: f64,
}

/// Commands beyond this tilt are refused, deg.
pub const MAX_COMMAND_DEG: f64 = 45.0;

impl CommandMsg {
    /// Parses and checks a command payload.
    pub fn parse(b: &[u8]) -> Result<Self, CommandError> {
        let c: CommandMsg =
            serde_json::from_slice(b).map_err(|e| CommandError::Json(e.to_string()))?;
        for (k, v) in [("pitch_deg", c.pitch_deg), ("roll_deg", c.roll_deg)] {
            if !v.is_finite() || v.abs() > MAX_COMMAND_DEG {
                return Err(CommandError::Range { key: k, value: v });
            }
        }
        Ok(c)
    }
}

/// Why a ground command was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// Not the command's JSON.
    #[error("not an attitude command: {0}")]
    Json(String),
    /// Out of range.
    #[error("{key} = {value}: must be finite and within +-{MAX_COMMAND_DEG} deg")]
    Range {
        /// Key.
        key: &'static str,
        /// Value.
        value: f64,
    },
}

/// Why the bridge stopped.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The group's transport.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// zenoh.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// Encoding a message.
    #[error("json: {0}")]
    Json(#[from] serde_json::Error),
}

fn z(e: impl std::fmt::Display) -> BridgeError {
    BridgeError::Zenoh(e.to_string())
}

/// zenoh session settings.
#[derive(Debug, Clone, Default)]
pub struct ZenohConfig {
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447`.
    pub listen: Vec<String>,
    /// Endpoints of peers or routers to connect to.
    pub connect: Vec<String>,
    /// Multicast scouting (finding peers on the LAN by themselves).
    pub multicast: bool,
}

/// Opens a zenoh peer session.
pub fn open(c: &ZenohConfig) -> Result<zenoh::Session, BridgeError> {
    let mut cfg = zenoh::Config::default();
    let list = |v: &[String]| serde_json::to_string(v);
    cfg.insert_json5("mode", "\"peer\"").map_err(z)?;
    cfg.insert_json5("listen/endpoints", &list(&c.listen)?)
        .map_err(z)?;
    cfg.insert_json5("connect/endpoints", &list(&c.connect)?)
        .map_err(z)?;
    cfg.insert_json5(
        "scouting/multicast/enabled",
        if c.multicast { "true" } else { "false" },
    )
    .map_err(z)?;
    zenoh::open(cfg).wait().map_err(z)
}

/// What the bridge did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct BridgeStats {
    /// Heartbeats published to zenoh.
    pub status_out: u64,
    /// Loop statuses published.
    pub loop_out: u64,
    /// Foot estimates published.
    pub foot_out: u64,
    /// Attitude commands taken in and sent to the group.
    pub commands_in: u64,
    /// Commands refused (bad JSON, out of range).
    pub commands_refused: u64,
}

/// Key of `topic` for `walker`.
pub fn key(walker: &str, topic: &str) -> String {
    format!("minslip/{walker}/{topic}")
}

/// Runs the bridge between group `t` and zenoh `session` until `stop`.
pub fn run<T: Transport, C: Clock>(
    t: &T,
    clock: &C,
    session: &zenoh::Session,
    walker: &str,
    stop: &AtomicBool,
    mut on_refused: impl FnMut(&CommandError),
) -> Result<BridgeStats, BridgeError> {
    let mut status = t.side_subscriber::<Status>()?;
    let mut loops = t.side_subscriber::<LoopStatus>()?;
    let mut feet = t.side_subscriber::<FootEstimate>()?;
    let mut targets = t.side_subscriber::<minslip_messages::leg_targets::LegTargets>()?;
    let mut commands = t.publisher::<AttitudeCommand>()?;
    let loop_pub = session
        .declare_publisher(key(walker, "loop"))
        .wait()
        .map_err(z)?;
    let foot_pub = session
        .declare_publisher(key(walker, "foot_estimate"))
        .wait()
        .map_err(z)?;
    let cmd_sub = session
        .declare_subscriber(key(walker, "command/attitude"))
        .wait()
        .map_err(z)?;
    let mut st = BridgeStats::default();
    let mut last_status = [0u64; 8];
    let mut last_foot = 0u64;
    let mut in_force = 0u64;
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(20));
        let now = clock.now_ns();
        while let Some(c) = targets.recv_with(|l| l.command_id)? {
            in_force = c;
        }
        while let Some(s) = status.try_recv()? {
            let Some(id) = s.service.id() else { continue };
            let i = (id as usize).min(last_status.len() - 1);
            if now.saturating_sub(last_status[i]) < STATUS_EVERY_NS {
                continue;
            }
            last_status[i] = now;
            let m = StatusMsg {
                service: s.service.0,
                name: id.name().to_string(),
                state: s.state,
                state_name: minslip_messages::status::state::name(s.state).to_string(),
                pid: s.pid,
                processed: s.processed,
                last_seq: s.last_seq,
            };
            session
                .put(
                    key(walker, &format!("status/{}", s.service.0)),
                    serde_json::to_vec(&m)?,
                )
                .wait()
                .map_err(z)?;
            st.status_out += 1;
        }
        while let Some(l) = loops.try_recv()? {
            let n = (l.n_legs as usize).min(l.length_m.len());
            let m = LoopMsg {
                actuator: l.service.id().map_or("unknown", |s| s.name()).to_string(),
                ticks: l.ticks,
                deadline_misses: l.deadline_misses,
                held_ticks: l.held_ticks,
                lost_samples: l.lost_samples,
                e2e_p50_us: l.e2e_ns.p50_ns as f64 / 1e3,
                e2e_p99_us: l.e2e_ns.p99_ns as f64 / 1e3,
                e2e_max_us: l.e2e_ns.max_ns as f64 / 1e3,
                pitch_deg: l.pitch_rad.to_degrees(),
                roll_deg: l.roll_rad.to_degrees(),
                length_m: l.length_m[..n].to_vec(),
                ground_command_id: if in_force >= GROUND_COMMAND_BASE {
                    in_force
                } else {
                    0
                },
            };
            loop_pub.put(serde_json::to_vec(&m)?).wait().map_err(z)?;
            st.loop_out += 1;
        }
        // Only the newest estimate matters: drain, keep the last.
        let mut newest = None;
        while let Some(f) = feet.try_recv()? {
            newest = Some(f);
        }
        if let Some(f) = newest
            && now.saturating_sub(last_foot) >= FOOT_EVERY_NS
        {
            last_foot = now;
            let n = (f.n_legs as usize).min(f.pitch_slope_rad.len());
            let m = FootMsg {
                seq: f.env.seq,
                valid: f.valid != 0,
                non_slip_foot: f.non_slip_foot,
                pitch_slope_deg: f.pitch_slope_rad[..n]
                    .iter()
                    .map(|x| x.to_degrees())
                    .collect(),
                roll_slope_deg: f.roll_slope_rad[..n]
                    .iter()
                    .map(|x| x.to_degrees())
                    .collect(),
            };
            foot_pub.put(serde_json::to_vec(&m)?).wait().map_err(z)?;
            st.foot_out += 1;
        }
        while let Some(sample) = cmd_sub.try_recv().map_err(z)? {
            match CommandMsg::parse(&sample.payload().to_bytes()) {
                Ok(c) => {
                    commands.publish(&AttitudeCommand {
                        command_id: GROUND_COMMAND_BASE + st.commands_in,
                        issued_ns: clock.now_ns(),
                        pitch_rad: c.pitch_deg.to_radians(),
                        roll_rad: c.roll_deg.to_radians(),
                        source: minslip_messages::attitude_command::source::GROUND,
                        _pad: 0,
                    })?;
                    st.commands_in += 1;
                }
                Err(e) => {
                    st.commands_refused += 1;
                    on_refused(&e);
                }
            }
        }
    }
    Ok(st)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ground_commands_are_checked() {
        let ok = CommandMsg::parse(br#"{"pitch_deg": 2.5, "roll_deg": -1}"#);
        assert_eq!(
            ok,
            Ok(CommandMsg {
                pitch_deg: 2.5,
                roll_deg: -1.0
            })
        );
        assert_eq!(
            CommandMsg::parse(br#"{"pitch_deg": 90, "roll_deg": 0}"#),
            Err(CommandError::Range {
                key: "pitch_deg",
                value: 90.0
            })
        );
        assert!(matches!(
            CommandMsg::parse(br#"{"pitch_deg": 1, "roll_deg": 0, "yaw_deg": 3}"#),
            Err(CommandError::Json(m)) if m.contains("yaw_deg")
        ));
        assert!(matches!(
            CommandMsg::parse(b"level please"),
            Err(CommandError::Json(_))
        ));
    }
}
