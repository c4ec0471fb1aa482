//! Rig files for minslip: the walker and its world ([`walker`]: legs, body, terrain, contacts,
//! actuators, sensors, solver, emulator) and how the group runs it ([`deploy`]: loop,
//! transport, placement, supervision, hardware), read from TOML once and checked into domain
//! types.
//!
//! Every key, unit and default is listed in `rigs/README.md`. Parsing is strict: unknown keys
//! are errors (`deny_unknown_fields`), and every check names the file, the key and the value.
//! Parsing does no IO: [`Rig::load`] reads the file, bounded, and the files it names (a height
//! map's CSV) and hands them to [`Rig::parse_with`]. The rigs shipped in `rigs/` are embedded,
//! so `--rig dante` works without the checkout.
#![warn(missing_docs)]

pub mod builder;
mod check;
pub mod cost;
pub mod deploy;
pub mod frames;
pub mod ground;
pub mod mapper;
mod raw;
pub mod scenario;
pub mod snapshot;
pub mod walker;

pub use deploy::{
    Backend, Deployment, Hardware, Loop, Process, Processes, Restart, Sched, Supervision,
    TransportKind,
};
pub use frames::{BodyAttitude, FrameDrive, FrameName, FrameWalker, Gait};
pub use minslip_messages::{MAX_LEGS, ServiceId};
pub use walker::{
    ActuatorParams, Body, ContactParams, EmulatorParams, Initial, PlanarMode, SensorParams,
    SolverParams, Walker,
};

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

// The messages' per-leg arrays must fit the math's buffers.
const _: () = assert!(MAX_LEGS <= minslip_math::MAX_LEGS);

/// The rigs shipped in `rigs/`, embedded: (name, file name, text).
pub const EMBEDDED: [(&str, &str, &str); 5] = [
    (
        "dante",
        "dante.toml",
        include_str!("../../../rigs/dante.toml"),
    ),
    (
        "planar2",
        "planar2.toml",
        include_str!("../../../rigs/planar2.toml"),
    ),
    (
        "planar3-slope",
        "planar3-slope.toml",
        include_str!("../../../rigs/planar3-slope.toml"),
    ),
    (
        "ambler",
        "ambler.toml",
        include_str!("../../../rigs/ambler.toml"),
    ),
    (
        "dante-walk",
        "dante-walk.toml",
        include_str!("../../../rigs/dante-walk.toml"),
    ),
];

/// The default rig (Dante-like, mixed slopes).
pub const DEFAULT_RIG: &str = "dante";

/// Largest rig or scenario file read, bytes.
pub const MAX_RIG_BYTES: u64 = 1 << 20;

/// Largest file a rig names (a height map's CSV), bytes.
pub const MAX_ATTACHMENT_BYTES: u64 = 256 << 20;

/// Why a rig file was refused.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// The file could not be read.
    #[error("{file}: cannot read: {cause}")]
    Read {
        /// File.
        file: PathBuf,
        /// Cause.
        cause: std::io::Error,
    },
    /// Not valid TOML, an unknown key, or a value of the wrong type.
    #[error("{file}: {message}")]
    Parse {
        /// File.
        file: PathBuf,
        /// The parser's message (it names the key and the line).
        message: String,
    },
    /// A key has a value the rig cannot use.
    #[error("{file}: {key} = {value}: {problem}")]
    Invalid {
        /// File.
        file: PathBuf,
        /// Dotted key, e.g. `legs[2].stroke_m`.
        key: String,
        /// The value as written.
        value: String,
        /// What is wrong with it.
        problem: String,
    },
    /// An edited rig could not be written as rig text.
    #[error("{file}: writing the edited rig as TOML: {cause}")]
    Encode {
        /// The rig it was edited from.
        file: PathBuf,
        /// The encoder's error.
        cause: toml::ser::Error,
    },
}

/// The files a rig names, as the loader read them: name -> text, or why it could not be read.
pub type Attachments = BTreeMap<String, Result<String, String>>;

/// A checked rig.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Rig {
    /// Rig name.
    pub name: String,
    /// Free text.
    pub description: String,
    /// Where it was read from (or `<embedded>/NAME.toml`).
    pub source: PathBuf,
    /// The walker model.
    pub walker: Walker,
    /// How the group runs.
    pub deploy: Deployment,
    /// The files the rig text names, as read (name, text): a recorded log carries them.
    pub files: Vec<(String, String)>,
}

/// The embedded file that a `path` which could not be read names: `[rigs/]<name><suffixes>`
/// looked up by name in `table` (name, file, text); its text and the path it is known by
/// (`<embedded>/<file>`), or the read error `cause`.
pub(crate) fn embedded_file(
    path: &Path,
    suffixes: &[&str],
    table: &[(&str, &str, &'static str)],
    cause: std::io::Error,
) -> Result<(&'static str, PathBuf), RigError> {
    let name = path.to_string_lossy();
    let mut stem: &str = &name;
    for suffix in suffixes {
        stem = stem.strip_suffix(suffix).unwrap_or(stem);
    }
    let stem = stem.strip_prefix("rigs/").unwrap_or(stem);
    match table.iter().find(|(n, _, _)| *n == stem) {
        Some((_, file, text)) => Ok((text, Path::new("<embedded>").join(file))),
        None => Err(RigError::Read {
            file: path.to_path_buf(),
            cause,
        }),
    }
}

/// Reads at most `limit` bytes of `path` as text; a longer file, a directory or a FIFO that
/// never ends is refused by size, not read to its end.
pub fn read_bounded(path: &Path, limit: u64) -> std::io::Result<String> {
    let f = std::fs::File::open(path)?;
    if f.metadata()?.is_dir() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::IsADirectory,
            "is a directory",
        ));
    }
    let mut bytes = Vec::new();
    f.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("larger than {limit} bytes"),
        ));
    }
    String::from_utf8(bytes)
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidData, "not UTF-8 text"))
}

/// `text` read as `T`, or the error naming `file`, the dotted key serde stopped at
/// (`solver.method`) and toml's line, snippet and message, on one line.
pub(crate) fn from_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    file: &Path,
) -> Result<T, RigError> {
    serde_path_to_error::deserialize(toml::Deserializer::new(text)).map_err(|e| {
        let key = e.path().to_string();
        let message = e.into_inner().to_string().trim_end().replace('\n', " | ");
        RigError::Parse {
            file: file.to_path_buf(),
            message: if key.is_empty() || key == "." {
                message
            } else {
                format!("{key}: {message}")
            },
        }
    })
}

/// The files a rig as read names (a height map's `csv`).
fn attachment_names(r: &raw::RawRig) -> Vec<String> {
    match &r.terrain {
        raw::RawTerrain::HeightMap(raw::RawHeightMap { csv: Some(n), .. }) => vec![n.clone()],
        _ => Vec::new(),
    }
}

impl Rig {
    /// Reads and checks a rig file (and the files it names, beside it); a name of an embedded
    /// rig (e.g. `dante`) works too when no such file exists.
    pub fn load(path: &Path) -> Result<Self, RigError> {
        match read_bounded(path, MAX_RIG_BYTES) {
            Ok(text) => {
                let dir = path.parent().unwrap_or(Path::new("."));
                let r = Self::raw(&text, path)?;
                let files = attachment_names(&r)
                    .into_iter()
                    .map(|name| {
                        let p = dir.join(&name);
                        let r = read_bounded(&p, MAX_ATTACHMENT_BYTES)
                            .map_err(|e| format!("cannot read {}: {e}", p.display()));
                        (name, r)
                    })
                    .collect();
                Self::check(r, path, &files)
            }
            Err(e) => {
                let (text, known_as) = embedded_file(path, &[".toml"], &EMBEDDED, e)?;
                Self::parse(text, &known_as)
            }
        }
    }

    /// The embedded rig `name`.
    pub fn embedded(name: &str) -> Result<Self, RigError> {
        Self::load(Path::new(name))
    }

    /// The default rig.
    pub fn default_rig() -> Result<Self, RigError> {
        Self::embedded(DEFAULT_RIG)
    }

    fn raw(text: &str, file: &Path) -> Result<raw::RawRig, RigError> {
        from_toml(text, file)
    }

    /// The files rig text names (a height map's `csv`), for the loader to read.
    pub fn names_in(text: &str, file: &Path) -> Result<Vec<String>, RigError> {
        Ok(attachment_names(&Self::raw(text, file)?))
    }

    /// Parses and checks rig text that names no file; `file` names it in errors.
    pub fn parse(text: &str, file: &Path) -> Result<Self, RigError> {
        Self::parse_with(text, file, &Attachments::new())
    }

    /// Parses and checks rig text with the files it names (see [`Rig::names_in`]).
    pub fn parse_with(text: &str, file: &Path, files: &Attachments) -> Result<Self, RigError> {
        Self::check(Self::raw(text, file)?, file, files)
    }

    /// Checks the rig as read (TOML parsed once) into domain types.
    pub(crate) fn check(
        r: raw::RawRig,
        file: &Path,
        files: &Attachments,
    ) -> Result<Self, RigError> {
        let names = attachment_names(&r);
        let c = check::Ctx { file };
        if r.name.trim().is_empty() {
            return Err(c.err("name", "\"\"", "must not be empty"));
        }
        // It goes into reports, unit files and zenoh keys: one printable line.
        if r.name.chars().any(char::is_control) || r.name.len() > 128 {
            return Err(c.err(
                "name",
                format!("{:?}", r.name),
                "must be one line of at most 128 printable characters",
            ));
        }
        let legs = walker::legs(&c, &r)?;
        let body = walker::body(&c, &r.body)?;
        let emulator = walker::emulator(&c, &r.emulator, &legs.geometry)?;
        walker::stability(&c, &legs.geometry, body.cog_m, emulator.planar)?;
        let terrain = ground::terrain(&c, &r.terrain, legs.geometry.len(), files)?;
        let initial = ground::initial(&c, &r, &legs.geometry, &terrain)?;
        let frames = frames::frames(&c, &r, &legs.geometry, emulator.planar)?;
        let walker = Walker {
            frames,
            body,
            initial,
            contact: walker::contact(&c, &r.contact, legs.mu)?,
            actuators: walker::actuators(&c, &r.actuators, legs.v_max_mps)?,
            sensors: walker::sensors(&c, &r.sensors)?,
            solver: walker::solver(&c, &r.solver)?,
            emulator,
            mapper: mapper::mapper(&c, &r.mapper, &terrain)?,
            terrain,
            geometry: legs.geometry,
        };
        let deploy = deploy::deployment(&c, &r, walker.mapper.enabled)?;
        cost::check(
            &c,
            &walker.mapper,
            &walker.terrain,
            &deploy,
            walker.geometry.len(),
        )?;
        let files = names
            .into_iter()
            .filter_map(|n| match files.get(&n) {
                Some(Ok(t)) => Some((n, t.clone())),
                _ => None,
            })
            .collect();
        Ok(Rig {
            name: r.name,
            description: r.description,
            source: file.to_path_buf(),
            walker,
            deploy,
            files,
        })
    }

    /// Parses rig text with the files it was recorded with (a log's header).
    pub fn parse_recorded(
        text: &str,
        file: &Path,
        files: &[(String, String)],
    ) -> Result<Self, RigError> {
        let a: Attachments = files
            .iter()
            .map(|(n, t)| (n.clone(), Ok(t.clone())))
            .collect();
        Self::parse_with(text, file, &a)
    }

    /// The group's services, in data-flow order (the actuator side first).
    pub fn group(&self) -> Vec<ServiceId> {
        self.deploy.processes.members().collect()
    }

    /// How long `id` may go without a heartbeat before it is hung, ns. A loop service: the
    /// deployment's timeout (ticks at the loop's period). The terrain mapper beats between
    /// scans at its own rate, so its timeout is also at least two of its periods: a scan
    /// within its period (checked at load, [`cost`]) is never taken for a hang, whatever the
    /// loop's rate.
    pub fn heartbeat_timeout_ns_of(&self, id: ServiceId) -> u64 {
        let ns = self.deploy.heartbeat_timeout_ns();
        if id.is_realtime() {
            return ns;
        }
        ns.max(2 * self.walker.mapper.period_ns())
    }

    /// The actuator side this rig runs.
    pub fn actuator(&self) -> ServiceId {
        self.deploy.hardware.backend.service()
    }

    /// Number of legs.
    pub fn legs(&self) -> usize {
        self.walker.geometry.len()
    }

    /// The rig's own text: the embedded text, or the file's (bounded).
    pub fn text(&self) -> Result<String, RigError> {
        match self.source.strip_prefix("<embedded>") {
            Ok(f) => Ok(EMBEDDED
                .iter()
                .find(|(_, file, _)| Path::new(file) == f)
                .map(|(_, _, t)| t.to_string())
                .unwrap_or_default()),
            Err(_) => read_bounded(&self.source, MAX_RIG_BYTES).map_err(|cause| RigError::Read {
                file: self.source.clone(),
                cause,
            }),
        }
    }
}

#[cfg(test)]
mod tests;
