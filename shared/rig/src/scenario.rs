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
    #[serde(default)]
    faults: Vec<RawFault>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFault {
    at_s: f64,
    kind: String,
    service: Option<String>,
    leg: Option<usize>,
    count: Option<u32>,
    field: Option<String>,
    delay_us: Option<f64>,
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

/// An injected fault (scenario `[[faults]]`).
#[derive(Debug, Clone, PartialEq)]
pub enum FaultKind {
    /// SIGKILL the service.
    Kill {
        /// Service name.
        service: &'static str,
    },
    /// SIGSTOP the service (it hangs: no heartbeat).
    Stop {
        /// Service name.
        service: &'static str,
    },
    /// Actuator `leg` stops moving.
    StallActuator {
        /// Leg index.
        leg: usize,
    },
    /// Actuator `leg` moves again.
    UnstallActuator {
        /// Leg index.
        leg: usize,
    },
    /// The emulator drops its next `count` frames.
    DropFrames {
        /// Frames.
        count: u32,
    },
    /// NaN in one field of the next `count` frames.
    Nan {
        /// 0 length, 1 force, 2 pitch.
        field: u32,
        /// Frames.
        count: u32,
    },
    /// A service delays its next `count` samples by `delay_us`.
    Delay {
        /// Service name.
        service: &'static str,
        /// Samples.
        count: u32,
        /// Delay, us.
        delay_us: f64,
    },
}

/// A fault at a time.
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    /// Time after the start, s.
    pub at_s: f64,
    /// What.
    pub kind: FaultKind,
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
    /// Faults in time order.
    pub faults: Vec<Fault>,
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
            faults: Vec::new(),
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
        let mut faults = Vec::with_capacity(raw.faults.len());
        let mut last = f64::NEG_INFINITY;
        for (i, f) in raw.faults.iter().enumerate() {
            let key = |k: &str| format!("faults[{i}].{k}");
            if !(f.at_s.is_finite() && f.at_s >= 0.0) {
                return Err(bad(
                    key("at_s"),
                    f.at_s.to_string(),
                    "must be a finite number >= 0",
                ));
            }
            if f.at_s < last {
                return Err(bad(
                    key("at_s"),
                    f.at_s.to_string(),
                    "faults must be in time order",
                ));
            }
            last = f.at_s;
            let service = || -> Result<&'static str, RigError> {
                let s = f.service.as_deref().ok_or_else(|| {
                    bad(
                        key("service"),
                        "(missing)".into(),
                        "this kind needs a service",
                    )
                })?;
                crate::SERVICES
                    .iter()
                    .chain(&[crate::HARDWARE_BRIDGE])
                    .copied()
                    .find(|n| *n == s)
                    .ok_or_else(|| bad(key("service"), format!("\"{s}\""), "expected one of actuator-emulator, hardware-bridge, sensor-ingest, foot-estimator, msza-solver, trajectory"))
            };
            let leg = || {
                f.leg.ok_or_else(|| {
                    bad(
                        key("leg"),
                        "(missing)".into(),
                        "this kind needs a leg index",
                    )
                })
            };
            let count = || match f.count {
                Some(c) if c > 0 => Ok(c),
                Some(c) => Err(bad(key("count"), c.to_string(), "must be at least 1")),
                None => Err(bad(
                    key("count"),
                    "(missing)".into(),
                    "this kind needs a count",
                )),
            };
            let kind = match f.kind.as_str() {
                "kill" => FaultKind::Kill {
                    service: service()?,
                },
                "stop" => FaultKind::Stop {
                    service: service()?,
                },
                "stall-actuator" => FaultKind::StallActuator { leg: leg()? },
                "unstall-actuator" => FaultKind::UnstallActuator { leg: leg()? },
                "drop-frames" => FaultKind::DropFrames { count: count()? },
                "nan" => {
                    let field = match f.field.as_deref() {
                        Some("length") => 0,
                        Some("force") => 1,
                        Some("pitch") => 2,
                        Some(o) => {
                            return Err(bad(
                                key("field"),
                                format!("\"{o}\""),
                                "expected length, force or pitch",
                            ));
                        }
                        None => {
                            return Err(bad(key("field"), "(missing)".into(), "nan needs a field"));
                        }
                    };
                    FaultKind::Nan {
                        field,
                        count: count()?,
                    }
                }
                "delay" => {
                    let d = f.delay_us.ok_or_else(|| {
                        bad(key("delay_us"), "(missing)".into(), "delay needs delay_us")
                    })?;
                    if !(d.is_finite() && d > 0.0 && d <= 1e6) {
                        return Err(bad(
                            key("delay_us"),
                            d.to_string(),
                            "must be in (0, 1e6] us",
                        ));
                    }
                    FaultKind::Delay {
                        service: service()?,
                        count: count()?,
                        delay_us: d,
                    }
                }
                o => {
                    return Err(bad(
                        key("kind"),
                        format!("\"{o}\""),
                        "expected kill, stop, stall-actuator, unstall-actuator, drop-frames, nan or delay",
                    ));
                }
            };
            faults.push(Fault { at_s: f.at_s, kind });
        }
        Ok(Scenario {
            name: raw.name,
            description: raw.description,
            source: file.to_path_buf(),
            duration_s: raw.duration_s,
            commands,
            faults,
        })
    }

    /// The command in force at time `t_s` (index into `commands`), if any.
    pub fn active(&self, t_s: f64) -> Option<usize> {
        self.commands.iter().rposition(|c| c.at_s <= t_s)
    }
}
