//! zenoh bridge: carries selected topics of a running group to zenoh, and attitude commands
//! from zenoh into the group, so a ground station on another machine can find, watch and
//! command the walker. The control loop stays on iceoryx2: the bridge reads the status topics
//! and the foot estimate through side subscribers (no listener: nothing in the loop waits for
//! it or wakes it) and writes only attitude commands, as the launcher does.
//!
//! # Key expressions (every payload JSON, encoding `application/json`; README.md documents
//! the keys of each message)
//!
//! | key | kind | payload |
//! |---|---|---|
//! | `minslip/<walker>` | liveliness token | present from the first loop status the bridge hears (the group is up, its loop runs) until the bridge stops: `liveliness().get("minslip/*")` finds every walker |
//! | `minslip/<walker>/status/<index>` | put, and queryable | [`StatusMsg`], every heartbeat received (~100 Hz per service, decimated to [`STATUS_EVERY_NS`]) |
//! | `minslip/<walker>/loop` | put, and queryable | [`LoopMsg`], every loop status (2 Hz) |
//! | `minslip/<walker>/foot_estimate` | put, and queryable | [`FootMsg`], decimated to [`FOOT_EVERY_NS`] |
//! | `minslip/<walker>/command/attitude` | subscribed, and queryable | in: [`CommandMsg`]; a query carrying one is answered with its [`CommandReply`] |
//! | `minslip/<walker>/command/reply` | put | [`CommandReply`] to every command put on `command/attitude`, accepted or refused |
//!
//! The queryables answer a late joiner: `get("minslip/<walker>/**")` returns the latest status
//! of every service, the latest loop status and foot estimate.

pub mod bridge;
pub mod security;

/// The command rules, shared with the Foxglove view's.
pub use minslip_node::ground as command;

pub use bridge::{BridgeStats, run};
pub use command::{CommandError, CommandMsg, CommandReply, MAX_COMMAND_DEG};

use minslip_transport::TransportError;
use serde::{Deserialize, Serialize};
use zenoh::Wait;

/// Heartbeats forwarded per service at most this often, ns.
pub const STATUS_EVERY_NS: u64 = 100_000_000;
/// Foot estimates forwarded at most this often, ns.
pub const FOOT_EVERY_NS: u64 = 100_000_000;
pub use minslip_node::ground::GROUND_COMMAND_BASE;

/// The first chunk of every key.
pub const ROOT: &str = "minslip";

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
    /// The frame drive's position, m (null: no drive; absent from a bridge before the walk).
    #[serde(default)]
    pub drive_m: Option<f64>,
    /// The walk's phase (`codes::walk`'s names: `none` standing).
    #[serde(default)]
    pub walk: String,
    /// The step it is in (the steps done once over).
    #[serde(default)]
    pub step: u32,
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

/// Why the bridge stopped.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The group's transport.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// zenoh.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A zenoh configuration file that zenoh does not take.
    #[error("{}: {reason}", path.display())]
    Config {
        /// The file.
        path: std::path::PathBuf,
        /// What zenoh said.
        reason: String,
    },
    /// Encoding a message.
    #[error("json: {0}")]
    Json(serde_json::Error),
}

// The message carries the cause (no `source()` chain, so `{:#}` does not say it twice).
impl From<serde_json::Error> for BridgeError {
    fn from(e: serde_json::Error) -> Self {
        Self::Json(e)
    }
}

pub(crate) fn z(e: impl std::fmt::Display) -> BridgeError {
    BridgeError::Zenoh(e.to_string())
}

/// Why a walker name cannot be a zenoh key chunk.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("walker name {name:?}: {why}")]
pub struct WalkerNameError {
    /// The name.
    pub name: String,
    /// Why.
    pub why: &'static str,
}

/// Checks that `name` is one plain key chunk: ASCII letters, digits, `-`, `_` and `.`, 1 to
/// 64 of them. No `/` (it would nest keys), no zenoh wildcards or specials (`*`, `$`, `?`,
/// `#`), no whitespace or control characters.
pub fn check_walker(name: &str) -> Result<&str, WalkerNameError> {
    let err = |why| WalkerNameError {
        name: name.to_string(),
        why,
    };
    if name.is_empty() || name.len() > 64 {
        return Err(err("must be 1 to 64 characters"));
    }
    if !name
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.'))
    {
        return Err(err(
            "only ASCII letters, digits, '-', '_' and '.' (no '/', wildcards or spaces)",
        ));
    }
    Ok(name)
}

/// Key of `topic` for `walker`.
pub fn key(walker: &str, topic: &str) -> String {
    format!("{ROOT}/{walker}/{topic}")
}

/// The liveliness token's key of `walker`.
pub fn token_key(walker: &str) -> String {
    format!("{ROOT}/{walker}")
}

/// The walker named by a liveliness token's key (`minslip/<walker>`).
pub fn walker_of_token(key: &str) -> Option<&str> {
    key.strip_prefix(ROOT)?
        .strip_prefix('/')
        .filter(|w| check_walker(w).is_ok())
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
    /// A zenoh configuration file (zenoh's own json5 schema: authentication, TLS, access
    /// control, ...); the endpoints above replace its own when given.
    pub file: Option<std::path::PathBuf>,
}

impl ZenohConfig {
    /// Whether it names any peer at all: an endpoint, or multicast scouting.
    pub fn wanted(&self) -> bool {
        !self.listen.is_empty() || !self.connect.is_empty() || self.multicast
    }

    /// Every endpoint, after its kind: `"listen"` or `"connect"` (what the flags that take
    /// them are named after).
    pub fn endpoints(&self) -> impl Iterator<Item = (&'static str, &String)> {
        let listen = self.listen.iter().map(|e| ("listen", e));
        listen.chain(self.connect.iter().map(|e| ("connect", e)))
    }

    /// Checks every endpoint looks like `<protocol>/<address>`, with no white space or control
    /// characters in it.
    pub fn check(&self) -> Result<(), EndpointError> {
        for (kind, e) in self.endpoints() {
            let ok = e.split_once('/').is_some_and(|(p, a)| {
                !p.is_empty() && !a.is_empty() && p.chars().all(|c| c.is_ascii_alphanumeric())
            }) && !e.chars().any(|c| c.is_whitespace() || c.is_control());
            if !ok {
                return Err(EndpointError {
                    kind,
                    endpoint: e.clone(),
                });
            }
        }
        Ok(())
    }
}

/// An endpoint that is not one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "'{endpoint}': expected a zenoh endpoint like tcp/0.0.0.0:7447 (protocol/address, no spaces)"
)]
pub struct EndpointError {
    /// `"listen"` or `"connect"`.
    pub kind: &'static str,
    /// The endpoint as given.
    pub endpoint: String,
}

/// Opens a zenoh session of settings `c` ([`security::session_config`]).
pub fn open(c: &ZenohConfig) -> Result<zenoh::Session, BridgeError> {
    zenoh::open(security::session_config(c)?).wait().map_err(z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn walker_names_are_plain_key_chunks() {
        for ok in ["dante", "dante-2", "erebus_1.b"] {
            assert_eq!(check_walker(ok), Ok(ok));
        }
        for bad in [
            "", "a/b", "a/**/b", "*", "da$te", "why?", "a#b", "dan\nte", "a b", "dänte",
        ] {
            assert!(check_walker(bad).is_err(), "{bad:?} accepted");
        }
        assert!(check_walker(&"x".repeat(65)).is_err());
        assert_eq!(walker_of_token("minslip/dante"), Some("dante"));
        assert_eq!(walker_of_token("minslip/a/b"), None);
        assert_eq!(walker_of_token("other/dante"), None);
    }
}
