//! Attitude commands from outside the group (a zenoh ground station, a Foxglove client): the
//! payload's rules, the rate, and the reply every command gets, the same for both.
//!
//! A command is a JSON object with exactly `pitch_deg` and `roll_deg` (absolute, degrees,
//! finite, within ±[`MAX_COMMAND_DEG`]) and optionally `request_id` (an integer the reply
//! echoes). Anything else is refused with the reason: a payload over [`MAX_PAYLOAD`] bytes,
//! text that is not JSON, JSON that is not an object (an array `[3, -1]` is not a command),
//! a missing or unknown key, a value out of range.

use serde::{Deserialize, Serialize};

/// Command ids from a zenoh ground station start here (the launcher's scenario ids are
/// small).
pub const GROUND_COMMAND_BASE: u64 = 1 << 32;

/// Command ids from Foxglove clients start here.
pub const FOXGLOVE_COMMAND_BASE: u64 = 2 << 32;

/// Commands beyond this tilt are refused, deg.
pub const MAX_COMMAND_DEG: f64 = 45.0;

/// Longest command payload taken, bytes.
pub const MAX_PAYLOAD: usize = 1024;

/// Commands sent to the walker per second at most, over time (a joystick at 50 Hz fits; a
/// flood does not): the rest are refused with `refusal: "rate"`, each still replied to.
pub const RATE_HZ: f64 = 100.0;

/// Commands that may come at once, above the rate, before it applies.
pub const BURST: f64 = 100.0;

/// An attitude command from the ground.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CommandMsg {
    /// Absolute target pitch, deg.
    pub pitch_deg: f64,
    /// Absolute target roll, deg.
    pub roll_deg: f64,
    /// Echoed in the reply, so a client can match it to its command.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub request_id: Option<u64>,
}

/// Why a ground command was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// Longer than [`MAX_PAYLOAD`].
    #[error("payload of {0} bytes: at most {MAX_PAYLOAD}")]
    TooLarge(usize),
    /// Not JSON, or not the command's keys.
    #[error("not an attitude command: {0}")]
    Json(String),
    /// JSON, but not an object.
    #[error("not an attitude command: a JSON {0}, expected an object with pitch_deg and roll_deg")]
    NotObject(&'static str),
    /// Out of range.
    #[error("{key} = {value}: must be finite and within +-{MAX_COMMAND_DEG} deg")]
    Range {
        /// Key.
        key: &'static str,
        /// Value.
        value: f64,
    },
    /// Over the bridge's command rate.
    #[error("more than {RATE_HZ} commands/s (bursts of {BURST}): not sent to the walker")]
    Rate,
}

impl CommandError {
    /// A short, stable name of the reason (the reply's `refusal`).
    pub fn kind(&self) -> &'static str {
        match self {
            CommandError::TooLarge(_) => "too-large",
            CommandError::Json(_) => "not-a-command",
            CommandError::NotObject(_) => "not-an-object",
            CommandError::Range { .. } => "out-of-range",
            CommandError::Rate => "rate",
        }
    }
}

impl CommandMsg {
    /// The `request_id` a payload carries, if it is a JSON object of at most [`MAX_PAYLOAD`]
    /// bytes with one: so a refusal names the request it answers.
    pub fn request_id_of(b: &[u8]) -> Option<u64> {
        if b.len() > MAX_PAYLOAD {
            return None;
        }
        serde_json::from_slice::<serde_json::Value>(b)
            .ok()?
            .get("request_id")?
            .as_u64()
    }

    /// Parses and checks a command payload.
    pub fn parse(b: &[u8]) -> Result<Self, CommandError> {
        if b.len() > MAX_PAYLOAD {
            return Err(CommandError::TooLarge(b.len()));
        }
        let v: serde_json::Value =
            serde_json::from_slice(b).map_err(|e| CommandError::Json(e.to_string()))?;
        let kind = match &v {
            serde_json::Value::Object(_) => None,
            serde_json::Value::Array(_) => Some("array"),
            serde_json::Value::Null => Some("null"),
            serde_json::Value::Bool(_) => Some("boolean"),
            serde_json::Value::Number(_) => Some("number"),
            serde_json::Value::String(_) => Some("string"),
        };
        if let Some(k) = kind {
            return Err(CommandError::NotObject(k));
        }
        let c: CommandMsg =
            serde_json::from_value(v).map_err(|e| CommandError::Json(e.to_string()))?;
        for (k, v) in [("pitch_deg", c.pitch_deg), ("roll_deg", c.roll_deg)] {
            if !v.is_finite() || v.abs() > MAX_COMMAND_DEG {
                return Err(CommandError::Range { key: k, value: v });
            }
        }
        Ok(c)
    }
}

/// The answer to one command: over zenoh on `minslip/<walker>/command/reply` for a put, or as
/// the reply to a query carrying the command; to a Foxglove client, as the text of a status
/// message.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CommandReply {
    /// Whether the command was sent to the group.
    pub accepted: bool,
    /// Its id in the group (the run report's `target_command_id` when in force); 0 if refused.
    pub command_id: u64,
    /// The command's `request_id`, when it had one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub request_id: Option<u64>,
    /// The attitude taken, deg (accepted only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pitch_deg: Option<f64>,
    /// The attitude taken, deg (accepted only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roll_deg: Option<f64>,
    /// Why it was refused ([`CommandError::kind`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refusal: Option<String>,
    /// The refusal in words.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

impl CommandReply {
    /// The reply to an accepted command, sent to the group as `command_id`.
    pub fn accepted(c: &CommandMsg, command_id: u64) -> Self {
        Self {
            accepted: true,
            command_id,
            request_id: c.request_id,
            pitch_deg: Some(c.pitch_deg),
            roll_deg: Some(c.roll_deg),
            refusal: None,
            reason: None,
        }
    }

    /// The reply to a refused command.
    pub fn refused(e: &CommandError) -> Self {
        Self {
            accepted: false,
            command_id: 0,
            request_id: None,
            pitch_deg: None,
            roll_deg: None,
            refusal: Some(e.kind().to_string()),
            reason: Some(e.to_string()),
        }
    }
}

/// The command rate as a token bucket: [`BURST`] tokens, refilled at [`RATE_HZ`].
#[derive(Debug, Clone, Copy)]
pub struct RateLimit {
    tokens: f64,
    last_ns: u64,
}

impl Default for RateLimit {
    fn default() -> Self {
        Self {
            tokens: BURST,
            last_ns: 0,
        }
    }
}

impl RateLimit {
    /// Whether one more command may go at `now_ns` (it takes a token if so).
    pub fn take(&mut self, now_ns: u64) -> bool {
        let dt = now_ns.saturating_sub(self.last_ns) as f64 / 1e9;
        self.last_ns = now_ns.max(self.last_ns);
        self.tokens = (self.tokens + dt * RATE_HZ).min(BURST);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

/// Refused commands, said at most once per [`RefusalLog::EVERY_NS`]: a flood of bad commands
/// is one line a second with its count, never a line per command.
#[derive(Debug, Default)]
pub struct RefusalLog {
    kinds: std::collections::BTreeMap<&'static str, u64>,
    last: String,
    next_ns: u64,
}

impl RefusalLog {
    /// How often a summary is said at most, ns.
    pub const EVERY_NS: u64 = 1_000_000_000;

    /// Counts refusal `e` at `now_ns`; the line to say now, if one is due.
    pub fn refused(&mut self, e: &CommandError, now_ns: u64) -> Option<String> {
        *self.kinds.entry(e.kind()).or_insert(0) += 1;
        self.last = e.to_string();
        self.due(now_ns)
    }

    /// The line to say at `now_ns` for what was counted since the last, if one is due.
    pub fn due(&mut self, now_ns: u64) -> Option<String> {
        if self.kinds.is_empty() || now_ns < self.next_ns {
            return None;
        }
        self.next_ns = now_ns.saturating_add(Self::EVERY_NS);
        let n: u64 = self.kinds.values().sum();
        let kinds: Vec<String> = self.kinds.iter().map(|(k, v)| format!("{v} {k}")).collect();
        self.kinds.clear();
        Some(format!(
            "{n} command(s) refused ({}); the last: {}",
            kinds.join(", "),
            self.last
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn check(payload: &str, want: Result<(f64, f64), &str>) {
        let got = CommandMsg::parse(payload.as_bytes());
        match (got, want) {
            (Ok(c), Ok((p, r))) => assert_eq!((c.pitch_deg, c.roll_deg), (p, r), "{payload}"),
            (Err(e), Err(kind)) => assert_eq!(e.kind(), kind, "{payload}: {e}"),
            (got, want) => panic!("{payload}: got {got:?}, want {want:?}"),
        }
    }

    #[test]
    fn ground_commands_are_checked() {
        check(r#"{"pitch_deg": 2.5, "roll_deg": -1}"#, Ok((2.5, -1.0)));
        check(
            r#"{"pitch_deg": 2.5, "roll_deg": -1, "request_id": 7}"#,
            Ok((2.5, -1.0)),
        );
        check(r#"{"pitch_deg": 90, "roll_deg": 0}"#, Err("out-of-range"));
        check(
            r#"{"pitch_deg": -45.5, "roll_deg": 0}"#,
            Err("out-of-range"),
        );
        check(
            r#"{"pitch_deg": 1e400, "roll_deg": 0}"#,
            Err("not-a-command"),
        );
        check(
            r#"{"pitch_deg": 1, "roll_deg": 0, "yaw_deg": 3}"#,
            Err("not-a-command"),
        );
        check(r#"{"pitch_deg": 1}"#, Err("not-a-command"));
        check(r#"{"pitch_deg": "1", "roll_deg": 0}"#, Err("not-a-command"));
        check(
            r#"{"pitch_deg": 1, "roll_deg": 0, "request_id": -1}"#,
            Err("not-a-command"),
        );
        check("[3, -1]", Err("not-an-object"));
        check("[3, -1, 5]", Err("not-an-object"));
        check("null", Err("not-an-object"));
        check("3", Err("not-an-object"));
        check("\"level\"", Err("not-an-object"));
        check("level please", Err("not-a-command"));
        check("", Err("not-a-command"));
        check(&" ".repeat(MAX_PAYLOAD + 1), Err("too-large"));
        let e = CommandMsg::parse(br#"{"pitch_deg": 1, "roll_deg": 0, "yaw_deg": 3}"#);
        assert!(matches!(e, Err(CommandError::Json(m)) if m.contains("yaw_deg")));
    }

    #[test]
    fn a_refusal_names_its_request() {
        assert_eq!(
            CommandMsg::request_id_of(br#"{"pitch_deg": 99, "roll_deg": 0, "request_id": 12}"#),
            Some(12)
        );
        assert_eq!(CommandMsg::request_id_of(b"[1, 2]"), None);
        assert_eq!(CommandMsg::request_id_of(&[b' '; MAX_PAYLOAD + 1]), None);
    }

    #[test]
    fn replies_say_why() {
        let r = CommandReply::refused(&CommandError::NotObject("array"));
        assert!(!r.accepted && r.command_id == 0);
        assert_eq!(r.refusal.as_deref(), Some("not-an-object"));
        let c = CommandMsg::parse(br#"{"pitch_deg": 1, "roll_deg": 2, "request_id": 9}"#);
        let a = CommandReply::accepted(&c.unwrap_or_else(|e| panic!("{e}")), 1 << 32);
        assert!(a.accepted && a.request_id == Some(9) && a.pitch_deg == Some(1.0));
    }

    #[test]
    fn a_flood_is_held_to_the_rate_and_said_once_a_second() {
        let mut r = RateLimit::default();
        // A burst at once, then nothing until time passes.
        let t0 = 5_000_000_000;
        let taken = (0..1000).filter(|_| r.take(t0)).count();
        assert_eq!(taken, BURST as usize);
        assert!(!r.take(t0 + 1_000_000));
        // One second later: the rate's worth again, never more than the burst.
        let later = (0..1000).filter(|_| r.take(t0 + 1_000_000_000)).count();
        assert_eq!(later, RATE_HZ.min(BURST) as usize);
        let mut log = RefusalLog::default();
        let lines: Vec<String> = (0..5000u64)
            .filter_map(|i| log.refused(&CommandError::Rate, t0 + i * 200_000))
            .collect();
        // 5000 refusals within one second: one line at the first; the rest in the next.
        assert_eq!(lines.len(), 1, "{lines:?}");
        let next = log.due(t0 + 2_000_000_000).unwrap_or_default();
        assert!(
            next.starts_with("4999 command(s) refused (4999 rate)"),
            "{next}"
        );
        assert!(log.due(t0 + 4_000_000_000).is_none());
    }

    proptest! {
        // Any bytes: parsed or refused, never a panic; whatever is accepted is in range.
        #[test]
        fn any_payload_is_parsed_or_refused(b in proptest::collection::vec(any::<u8>(), 0..2048)) {
            if let Ok(c) = CommandMsg::parse(&b) {
                prop_assert!(c.pitch_deg.abs() <= MAX_COMMAND_DEG && c.roll_deg.abs() <= MAX_COMMAND_DEG);
            }
        }

        // Commands of any numbers: accepted exactly when both are finite and in range.
        #[test]
        fn numbers_decide_acceptance(p in -1e6f64..1e6, r in -1e6f64..1e6) {
            let text = format!("{{\"pitch_deg\": {p}, \"roll_deg\": {r}}}");
            let ok = p.abs() <= MAX_COMMAND_DEG && r.abs() <= MAX_COMMAND_DEG;
            match CommandMsg::parse(text.as_bytes()) {
                Ok(c) => prop_assert!(
                    ok && (c.pitch_deg - p).abs() <= 1e-12 * p.abs().max(1.0)
                        && (c.roll_deg - r).abs() <= 1e-12 * r.abs().max(1.0)
                ),
                Err(e) => prop_assert!(!ok && e.kind() == "out-of-range", "{e}"),
            }
        }
    }
}
