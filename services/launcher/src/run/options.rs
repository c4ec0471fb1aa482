//! `minslip run`'s flags, checked into the options of one run.

use crate::cli::RunArgs;
use anyhow::{Context, Result, bail};
use minslip_rig::scenario::Scenario;
use minslip_rig::{Rig, TransportKind};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Options of one run, checked.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The rig.
    pub rig: Rig,
    /// The scenario.
    pub scenario: Scenario,
    /// Run length, s.
    pub duration_s: f64,
    /// Report directory.
    pub report_dir: PathBuf,
    /// Transport of the samples.
    pub transport: TransportKind,
    /// Record every sample into the report directory's log.
    pub record: bool,
    /// Most bytes the log may take, MB (recording stops cleanly at it).
    pub record_max_mb: f64,
    /// Measure the platform floor in the loop's window (`--floor`).
    pub floor: bool,
    /// Write the log as MCAP too (`--mcap`).
    pub mcap: bool,
    /// Serve the run live to Foxglove on this HOST:PORT (`--foxglove`).
    pub foxglove: Option<String>,
    /// What the live view's clients may cost it (checked; passed on to the view).
    pub foxglove_limits: crate::cli::FoxgloveLimitArgs,
    /// What the options changed and the report should say (the mapper left out).
    pub notes: Vec<String>,
    /// Replace the files of a report directory that already holds a run (`--force`).
    pub force: bool,
}

/// The rig without its terrain mapper: when `--no-mapper` asks, or when the transport cannot
/// carry a map (UDS SOCK_SEQPACKET packets stop far below a map's 0.5 MB); why, if it did.
pub fn without_mapper(rig: &mut Rig, asked: bool, transport: TransportKind) -> Option<String> {
    use minslip_messages::ServiceId;
    let list = &mut rig.deploy.processes.list;
    if !list.iter().any(|p| p.service == ServiceId::TerrainMapper) {
        return None;
    }
    let why = if asked {
        "terrain mapper left out (--no-mapper)".to_string()
    } else if transport == TransportKind::Uds {
        format!(
            "terrain mapper left out: the uds transport cannot carry its {} KB maps (one SOCK_SEQPACKET packet each); run it on iceoryx2",
            size_of::<minslip_messages::terrain_map::TerrainMap>() / 1024
        )
    } else {
        return None;
    };
    list.retain(|p| p.service != ServiceId::TerrainMapper);
    Some(format!(
        "{why}; the estimator's live-map slopes fall back to foot-line (no_map)"
    ))
}

/// The report directory of a `kind` of command (`run`, `bench`, `compare`), created: the
/// one `flag` names (it may exist: the command then checks each file it would replace), else
/// a new `minslip-reports/<kind>-<time>-<pid>[-<n>]`, never one that exists.
pub fn report_dir(flag: Option<&Path>, kind: &str) -> Result<PathBuf> {
    if let Some(d) = flag {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        return Ok(d.to_path_buf());
    }
    let root = Path::new("minslip-reports");
    std::fs::create_dir_all(root).with_context(|| format!("creating {}", root.display()))?;
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let stem = format!("{kind}-{secs}-{}", std::process::id());
    for n in 1u32.. {
        let d = if n == 1 {
            root.join(&stem)
        } else {
            root.join(format!("{stem}-{n}"))
        };
        match std::fs::create_dir(&d) {
            Ok(()) => return Ok(d),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && n < 1000 => {}
            Err(e) => return Err(e).with_context(|| format!("creating {}", d.display())),
        }
    }
    bail!("no new directory could be made under {}", root.display())
}

/// The transport a `--transport` flag names (None: the rig's).
pub fn transport_flag(flag: Option<TransportKind>, rig: &Rig) -> TransportKind {
    flag.unwrap_or(rig.deploy.control_loop.transport)
}

impl RunOptions {
    /// With `--floor`, the probe windows the probes keep and the actuator side files its
    /// figures by.
    pub fn probe_windows(&self) -> Option<minslip_node::windows::ProbeWindows> {
        self.floor.then(|| {
            minslip_node::windows::ProbeWindows::for_run(
                self.rig.deploy.control_loop.period_ns(),
                self.duration_s,
            )
        })
    }

    /// Checks the flags.
    pub fn from_args(a: &RunArgs) -> Result<Self> {
        let rig = match &a.rig {
            Some(p) => Rig::load(p)?,
            None => Rig::default_rig()?,
        };
        let scenario = match &a.scenario {
            Some(p) => Scenario::load(p)?,
            None if rig.name == minslip_rig::DEFAULT_RIG => {
                Scenario::load(Path::new("level-then-tilt"))?
            }
            None => Scenario::level(),
        };
        scenario.check_against(&rig)?;
        let duration_s = a.duration_s.or(scenario.duration_s).unwrap_or(20.0);
        if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= 86_400.0) {
            bail!("--duration-s {duration_s}: must be a finite number of seconds in (0, 86400]");
        }
        if a.mcap && a.no_record {
            bail!("--mcap with --no-record: the MCAP file is written from the run's log");
        }
        let record_max_mb = a.record_max_mb.unwrap_or(DEFAULT_RECORD_MAX_MB);
        if !(record_max_mb.is_finite() && record_max_mb >= 1.0) {
            bail!("--record-max-mb {record_max_mb}: must be a number of megabytes >= 1");
        }
        let transport = transport_flag(a.transport, &rig);
        let mut rig = rig;
        let mut notes: Vec<String> = without_mapper(&mut rig, a.no_mapper, transport)
            .into_iter()
            .collect();
        let foxglove = match a.foxglove.as_deref() {
            Some(f) => {
                let (host, _) = crate::onboard::foxglove::parse_listen("--foxglove", f)?;
                crate::onboard::foxglove::check_commands(
                    "--foxglove",
                    f,
                    &host,
                    a.foxglove_limits.foxglove_commands,
                )?;
                if let Some(w) = crate::onboard::foxglove::listen_warning("--foxglove", f, &host) {
                    let _ = writeln!(std::io::stderr(), "minslip run: warning: {w}");
                    notes.push(w);
                }
                Some(f.to_string())
            }
            None => None,
        };
        crate::onboard::foxglove::limits(&a.foxglove_limits)?;
        if a.foxglove_limits.foxglove_commands && foxglove.is_none() {
            bail!(
                "--foxglove-commands without --foxglove: the commands come through the live view"
            );
        }
        Ok(Self {
            transport,
            rig,
            notes,
            scenario,
            duration_s,
            // Last: a flag refused above leaves no directory behind.
            report_dir: report_dir(a.report_dir.as_deref(), "run")?,
            force: a.force,
            record: !a.no_record,
            record_max_mb,
            floor: a.floor,
            mcap: a.mcap,
            foxglove,
            foxglove_limits: a.foxglove_limits.clone(),
        })
    }
}

/// The log's size limit when `--record-max-mb` is not given, MB.
pub const DEFAULT_RECORD_MAX_MB: f64 = 2048.0;
