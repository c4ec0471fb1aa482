//! Scenario files: a timeline of absolute attitude commands for `minslip run`.
//!
//! ```toml
//! name = "level-then-tilt"
//! duration_s = 20.0
//! [[commands]]
//! at_s = 0.5
//! pitch_deg = 0.0
//! roll_deg = 0.0
//! ```

use crate::RigError;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The scenarios shipped in `rigs/`, embedded: (name, file name, text).
pub const EMBEDDED: [(&str, &str, &str); 2] = [
    (
        "level-then-tilt",
        "level-then-tilt.scenario.toml",
        include_str!("../../../rigs/level-then-tilt.scenario.toml"),
    ),
    (
        "table1",
        "table1.scenario.toml",
        include_str!("../../../rigs/table1.scenario.toml"),
    ),
];

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: String,
    #[serde(default)]
    description: String,
    duration_s: Option<f64>,
    #[serde(default)]
    commands: Vec<RawCommand>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCommand {
    at_s: f64,
    pitch_deg: f64,
    roll_deg: f64,
}

/// One absolute attitude command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Time after the start, s.
    pub at_s: f64,
    /// Target pitch, rad.
    pub pitch_rad: f64,
    /// Target roll, rad.
    pub roll_rad: f64,
}

/// A checked scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// Free text.
    pub description: String,
    /// Where it was read from.
    pub source: PathBuf,
    /// Run length, s (`None`: the caller's default).
    pub duration_s: Option<f64>,
    /// Commands in time order.
    pub commands: Vec<Command>,
}

impl Scenario {
    /// Reads a scenario file (or an embedded scenario by name).
    pub fn load(path: &Path) -> Result<Self, RigError> {
        match std::fs::read_to_string(path) {
            Ok(t) => Self::parse(&t, path),
            Err(e) => {
                let name = path.to_string_lossy();
                let stem = name.trim_end_matches(".toml").trim_end_matches(".scenario");
                let stem = stem.strip_prefix("rigs/").unwrap_or(stem);
                match EMBEDDED.iter().find(|(n, _, _)| *n == stem) {
                    Some((_, file, text)) => Self::parse(text, &Path::new("<embedded>").join(file)),
                    None => Err(RigError::Read {
                        file: path.to_path_buf(),
                        source: e,
                    }),
                }
            }
        }
    }

    /// A scenario holding the rig's initial attitude, then commanding level at 0.5 s.
    pub fn level() -> Self {
        Scenario {
            name: "level".into(),
            description: "level the body".into(),
            source: PathBuf::from("<built-in>"),
            duration_s: None,
            commands: vec![Command {
                at_s: 0.5,
                pitch_rad: 0.0,
                roll_rad: 0.0,
            }],
        }
    }

    /// Parses and checks scenario text.
    pub fn parse(text: &str, file: &Path) -> Result<Self, RigError> {
        let raw: RawScenario = toml::from_str(text).map_err(|e| RigError::Parse {
            file: file.to_path_buf(),
            message: e.to_string().trim_end().replace('\n', " | "),
        })?;
        let bad = |key: String, value: String, problem: &str| RigError::Invalid {
            file: file.to_path_buf(),
            key,
            value,
            problem: problem.into(),
        };
        if let Some(d) = raw.duration_s
            && !(d.is_finite() && d > 0.0)
        {
            return Err(bad(
                "duration_s".into(),
                d.to_string(),
                "must be a finite number > 0",
            ));
        }
        let mut commands = Vec::with_capacity(raw.commands.len());
        let mut last = f64::NEG_INFINITY;
        for (i, c) in raw.commands.iter().enumerate() {
            if !(c.at_s.is_finite() && c.at_s >= 0.0) {
                return Err(bad(
                    format!("commands[{i}].at_s"),
                    c.at_s.to_string(),
                    "must be a finite number >= 0",
                ));
            }
            if c.at_s < last {
                return Err(bad(
                    format!("commands[{i}].at_s"),
                    c.at_s.to_string(),
                    "commands must be in time order",
                ));
            }
            last = c.at_s;
            for (k, v) in [("pitch_deg", c.pitch_deg), ("roll_deg", c.roll_deg)] {
                if !(v.is_finite() && v.abs() < 60.0) {
                    return Err(bad(
                        format!("commands[{i}].{k}"),
                        v.to_string(),
                        "must be a finite angle with |angle| < 60 deg",
                    ));
                }
            }
            commands.push(Command {
                at_s: c.at_s,
                pitch_rad: c.pitch_deg.to_radians(),
                roll_rad: c.roll_deg.to_radians(),
            });
        }
        Ok(Scenario {
            name: raw.name,
            description: raw.description,
            source: file.to_path_buf(),
            duration_s: raw.duration_s,
            commands,
        })
    }

    /// The command in force at time `t_s` (index into `commands`), if any.
    pub fn active(&self, t_s: f64) -> Option<usize> {
        self.commands.iter().rposition(|c| c.at_s <= t_s)
    }
}
