//! Attitude commands from the ground: the payload's rules, and the reply every command gets.
//!
//! A command is a JSON object with exactly `pitch_deg` and `roll_deg` (absolute, degrees,
//! finite, within ±[`MAX_COMMAND_DEG`]) and optionally `request_id` (an integer the reply
//! echoes). Anything else is refused with the reason: a payload over [`MAX_PAYLOAD`] bytes,
//! text that is not JSON, JSON that is not an object (an array `[3, -1]` is not a command),
//! a missing or unknown key, a value out of range.

use serde::{Deserialize, Serialize};

/// Commands beyond this tilt are refused, deg.
pub const MAX_COMMAND_DEG: f64 = 45.0;

/// Longest command payload taken, bytes.
pub const MAX_PAYLOAD: usize = 1024;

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
}

impl CommandError {
    /// A short, stable name of the reason (the reply's `refusal`).
    pub fn kind(&self) -> &'static str {
        match self {
            CommandError::TooLarge(_) => "too-large",
            CommandError::Json(_) => "not-a-command",
            CommandError::NotObject(_) => "not-an-object",
            CommandError::Range { .. } => "out-of-range",
        }
    }
}

impl CommandMsg {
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

/// The answer to one command (on `minslip/<walker>/command/reply` for a put, or as the reply
/// to a query carrying the command).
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
    fn replies_say_why() {
        let r = CommandReply::refused(&CommandError::NotObject("array"));
        assert!(!r.accepted && r.command_id == 0);
        assert_eq!(r.refusal.as_deref(), Some("not-an-object"));
        let c = CommandMsg::parse(br#"{"pitch_deg": 1, "roll_deg": 2, "request_id": 9}"#);
        let a = CommandReply::accepted(&c.unwrap_or_else(|e| panic!("{e}")), 1 << 32);
        assert!(a.accepted && a.request_id == Some(9) && a.pitch_deg == Some(1.0));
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
