//! Scenario files: a timeline of absolute attitude commands for `minslip run`, and of faults
//! injected to test the group's reactions.
//!
//! ```toml
//! name = "level-then-tilt"
//! duration_s = 20.0
//! [[commands]]
//! at_s = 0.5
//! pitch_deg = 0.0
//! roll_deg = 0.0
//! ```

use crate::{MAX_RIG_BYTES, Rig, RigError, ServiceId, read_bounded};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The scenarios shipped in `rigs/`, embedded: (name, file name, text).
pub const EMBEDDED: [(&str, &str, &str); 3] = [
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
    (
        "traverse",
        "traverse.scenario.toml",
        include_str!("../../../rigs/traverse.scenario.toml"),
    ),
];

/// Commands beyond this tilt are refused, deg (the solver's and the ground's limit too).
pub const MAX_COMMAND_DEG: f64 = 60.0;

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
    #[serde(default)]
    steps: u32,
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
    /// Steps to walk (a frame walker; 0: stand), leveling to the rig's `gait.body` after
    /// each.
    pub steps: u32,
}

/// Most steps one command walks.
pub const MAX_STEPS: u32 = 10_000;

/// An injected fault (scenario `[[faults]]`).
#[derive(Debug, Clone, PartialEq)]
pub enum FaultKind {
    /// SIGKILL the service.
    Kill {
        /// Which.
        service: ServiceId,
    },
    /// SIGSTOP the service (it hangs: no heartbeat).
    Stop {
        /// Which.
        service: ServiceId,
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
        /// Which.
        service: ServiceId,
        /// Samples.
        count: u32,
        /// Delay, us.
        delay_us: f64,
    },
}

impl FaultKind {
    /// The service a fault aims at, if it aims at one.
    pub fn service(&self) -> Option<ServiceId> {
        match self {
            FaultKind::Kill { service }
            | FaultKind::Stop { service }
            | FaultKind::Delay { service, .. } => Some(*service),
            _ => None,
        }
    }

    /// The leg a fault aims at, if it aims at one.
    pub fn leg(&self) -> Option<usize> {
        match self {
            FaultKind::StallActuator { leg } | FaultKind::UnstallActuator { leg } => Some(*leg),
            _ => None,
        }
    }

    /// Its name (the scenario file's `kind`) and what it aims at, for reports.
    pub fn describe(&self) -> (&'static str, String) {
        match self {
            FaultKind::Kill { service } => ("kill", service.to_string()),
            FaultKind::Stop { service } => ("stop", service.to_string()),
            FaultKind::StallActuator { leg } => ("stall-actuator", format!("leg {leg}")),
            FaultKind::UnstallActuator { leg } => ("unstall-actuator", format!("leg {leg}")),
            FaultKind::DropFrames { count } => ("drop-frames", format!("{count} frames")),
            FaultKind::Nan { field, count } => ("nan", format!("field {field}, {count} frames")),
            FaultKind::Delay {
                service,
                count,
                delay_us,
            } => (
                "delay",
                format!("{service}: {count} samples by {delay_us} us"),
            ),
        }
    }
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

/// Checks every entry of a list whose entries must come in time order: `check` gets the
/// entry's index and the latest time so far.
fn in_time_order<R, T>(
    list: &[R],
    mut check: impl FnMut(usize, &R, &mut f64) -> Result<T, RigError>,
) -> Result<Vec<T>, RigError> {
    let mut last = f64::NEG_INFINITY;
    list.iter()
        .enumerate()
        .map(|(i, r)| check(i, r, &mut last))
        .collect()
}

/// Builds the refusals of one scenario file.
struct Bad<'a>(&'a Path);

impl Bad<'_> {
    fn at(&self, key: String, value: impl ToString, problem: &str) -> RigError {
        RigError::Invalid {
            file: self.0.to_path_buf(),
            key,
            value: value.to_string(),
            problem: problem.into(),
        }
    }

    /// `at_s` of item `i` of `list`: finite, >= 0 and not before the previous one.
    fn time(&self, list: &str, i: usize, at_s: f64, last: &mut f64) -> Result<f64, RigError> {
        let key = format!("{list}[{i}].at_s");
        if !(at_s.is_finite() && (0.0..=86_400.0).contains(&at_s)) {
            return Err(self.at(key, at_s, "must be a finite number >= 0 (at most 86400)"));
        }
        if at_s < *last {
            return Err(self.at(key, at_s, &format!("{list} must be in time order")));
        }
        *last = at_s;
        Ok(at_s)
    }
}

impl Scenario {
    /// Reads a scenario file (bounded), or an embedded scenario by name.
    pub fn load(path: &Path) -> Result<Self, RigError> {
        match read_bounded(path, MAX_RIG_BYTES) {
            Ok(t) => Self::parse(&t, path),
            Err(e) => {
                let (text, known_as) =
                    crate::embedded_file(path, &[".toml", ".scenario"], &EMBEDDED, e)?;
                Self::parse(text, &known_as)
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
                steps: 0,
            }],
            faults: Vec::new(),
        }
    }

    /// Parses and checks scenario text.
    pub fn parse(text: &str, file: &Path) -> Result<Self, RigError> {
        let raw: RawScenario = crate::from_toml(text, file)?;
        let bad = Bad(file);
        if let Some(d) = raw.duration_s
            && !(d.is_finite() && d > 0.0 && d <= 86_400.0)
        {
            return Err(bad.at(
                "duration_s".into(),
                d,
                "must be a finite number > 0 (at most 86400)",
            ));
        }
        let commands = in_time_order(&raw.commands, |i, c, last| command(&bad, i, c, last))?;
        let faults = in_time_order(&raw.faults, |i, f, last| fault(&bad, i, f, last))?;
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

    /// Checks the scenario against the rig it runs on: every fault aims at a member of the
    /// rig's group and at one of its legs.
    pub fn check_against(&self, rig: &Rig) -> Result<(), RigError> {
        let bad = Bad(&self.source);
        if let Some(i) = self.commands.iter().position(|c| c.steps > 0)
            && rig.walker.frames.is_none()
        {
            return Err(bad.at(
                format!("commands[{i}].steps"),
                self.commands[i].steps,
                &format!(
                    "rig {} is no frame walker (legs[].frame, [frame_drive]): it cannot walk",
                    rig.name
                ),
            ));
        }
        let group = rig.group();
        for (i, f) in self.faults.iter().enumerate() {
            if let Some(s) = f.kind.service()
                && !group.contains(&s)
            {
                let names: Vec<&str> = group.iter().map(|s| s.name()).collect();
                return Err(bad.at(
                    format!("faults[{i}].service"),
                    format!("\"{s}\""),
                    &format!(
                        "rig {} (backend {}) runs {}",
                        rig.name,
                        rig.deploy.hardware.backend.as_str(),
                        names.join(", ")
                    ),
                ));
            }
            if let Some(leg) = f.kind.leg()
                && leg >= rig.legs()
            {
                return Err(bad.at(
                    format!("faults[{i}].leg"),
                    leg,
                    &format!("rig {} has legs 0 to {}", rig.name, rig.legs() - 1),
                ));
            }
        }
        Ok(())
    }
}

fn command(bad: &Bad<'_>, i: usize, c: &RawCommand, last: &mut f64) -> Result<Command, RigError> {
    let at_s = bad.time("commands", i, c.at_s, last)?;
    for (k, v) in [("pitch_deg", c.pitch_deg), ("roll_deg", c.roll_deg)] {
        if !(v.is_finite() && v.abs() < MAX_COMMAND_DEG) {
            return Err(bad.at(
                format!("commands[{i}].{k}"),
                v,
                &format!("must be a finite angle with |angle| < {MAX_COMMAND_DEG} deg"),
            ));
        }
    }
    if c.steps > MAX_STEPS {
        return Err(bad.at(
            format!("commands[{i}].steps"),
            c.steps,
            &format!("at most {MAX_STEPS} steps"),
        ));
    }
    Ok(Command {
        at_s,
        pitch_rad: c.pitch_deg.to_radians(),
        roll_rad: c.roll_deg.to_radians(),
        steps: c.steps,
    })
}

fn fault(bad: &Bad<'_>, i: usize, f: &RawFault, last: &mut f64) -> Result<Fault, RigError> {
    let at_s = bad.time("faults", i, f.at_s, last)?;
    let key = |k: &str| format!("faults[{i}].{k}");
    let missing = |k: &str, why: &str| bad.at(key(k), "(missing)", why);
    let service = || -> Result<ServiceId, RigError> {
        let s = f
            .service
            .as_deref()
            .ok_or_else(|| missing("service", "this kind needs a service"))?;
        ServiceId::parse(s).ok_or_else(|| {
            bad.at(
                key("service"),
                format!("\"{s}\""),
                &format!("expected one of {}", ServiceId::names()),
            )
        })
    };
    let leg = || {
        f.leg
            .ok_or_else(|| missing("leg", "this kind needs a leg index"))
    };
    let count = || match f.count {
        Some(c) if c > 0 => Ok(c),
        Some(c) => Err(bad.at(key("count"), c, "must be at least 1")),
        None => Err(missing("count", "this kind needs a count")),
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
                    return Err(bad.at(
                        key("field"),
                        format!("\"{o}\""),
                        "expected length, force or pitch",
                    ));
                }
                None => return Err(missing("field", "nan needs a field")),
            };
            FaultKind::Nan {
                field,
                count: count()?,
            }
        }
        "delay" => {
            let d = f
                .delay_us
                .ok_or_else(|| missing("delay_us", "delay needs delay_us"))?;
            if !(d.is_finite() && d > 0.0 && d <= 1e6) {
                return Err(bad.at(key("delay_us"), d, "must be in (0, 1e6] us"));
            }
            FaultKind::Delay {
                service: service()?,
                count: count()?,
                delay_us: d,
            }
        }
        o => {
            return Err(bad.at(
                key("kind"),
                format!("\"{o}\""),
                "expected kill, stop, stall-actuator, unstall-actuator, drop-frames, nan or delay",
            ));
        }
    };
    Ok(Fault { at_s, kind })
}
