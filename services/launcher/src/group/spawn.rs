//! Starting one service of the group as its own process: `minslip service NAME` with the
//! run's checked rig (the snapshot written once into the report directory: every incarnation
//! runs what the launcher checked), prefix, transport and report directory, its stderr into
//! the service's log, and a parent-death signal so no service outlives its launcher.

use crate::child::ChildArgs;
use crate::cli::ServiceArgs;
use anyhow::{Context, Result};
use minslip_messages::ServiceId;
use minslip_outfile::Rules;
use minslip_rig::{Rig, TransportKind};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;

/// What every service of one group is started with.
#[derive(Debug, Clone)]
pub struct Spawner {
    /// Each service's log, created once for the group: every incarnation appends to it.
    logs: Arc<Vec<(ServiceId, std::fs::File)>>,
    /// The minslip executable.
    pub exe: PathBuf,
    /// The checked rig's snapshot, as the services load it.
    pub snapshot: PathBuf,
    /// The run's iceoryx2 prefix.
    pub prefix: String,
    /// The transport.
    pub transport: TransportKind,
    /// Where the services write their statistics and logs.
    pub report_dir: PathBuf,
    /// The actuator side splits its figures by these probe windows (`run --floor`).
    pub probe_windows: Option<minslip_node::windows::ProbeWindows>,
}

impl Spawner {
    /// For `services` of `rig` under `prefix`, reporting into `report_dir`: writes the rig's
    /// snapshot there and creates their logs, under `rules` (a previous run's only replaced
    /// when the rules say so).
    pub fn new(
        rig: &Rig,
        prefix: &str,
        transport: TransportKind,
        report_dir: &Path,
        services: &[ServiceId],
        rules: &Rules,
    ) -> Result<Self> {
        let logs = services
            .iter()
            .map(|&s| Ok((s, rules.stream(&log_path(report_dir, s))?)))
            .collect::<Result<Vec<_>>>()?;
        let snapshot = rules.write(
            &report_dir.join(minslip_rig::snapshot::FILE_NAME),
            &rig.to_snapshot()?,
        )?;
        let snapshot = std::path::absolute(&snapshot)
            .with_context(|| format!("locating {}", snapshot.display()))?;
        Ok(Self {
            logs: Arc::new(logs),
            exe: std::env::current_exe().context("locating the minslip executable")?,
            snapshot,
            prefix: prefix.to_string(),
            transport,
            report_dir: report_dir.to_path_buf(),
            probe_windows: None,
        })
    }

    /// The log file of `service`.
    pub fn log(&self, service: ServiceId) -> PathBuf {
        log_path(&self.report_dir, service)
    }

    /// Starts `service`, appending its stderr to its log.
    pub fn spawn(&self, service: ServiceId) -> Result<Child> {
        let log = self.log(service);
        let file = self
            .logs
            .iter()
            .find(|(s, _)| *s == service)
            .with_context(|| format!("service {service} is not of this group"))?
            .1
            .try_clone()
            .with_context(|| format!("{}", log.display()))?;
        let mut cmd = ServiceArgs {
            name: service,
            rig: None,
            snapshot: Some(self.snapshot.clone()),
            prefix: self.prefix.clone(),
            report_dir: self.report_dir.clone(),
            transport: Some(self.transport),
            autostart: false,
            probe_window_ticks: self.probe_windows.map(|w| w.window_ticks),
            probe_run_ticks: self.probe_windows.map(|w| w.run_ticks),
        }
        .command(&self.exe);
        cmd.stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::from(file));
        cmd.spawn()
            .with_context(|| format!("starting service {service} ({})", self.exe.display()))
    }
}

/// The log file of `service` in `report_dir`.
pub fn log_path(report_dir: &Path, service: ServiceId) -> PathBuf {
    report_dir
        .join("logs")
        .join(format!("{}.log", service.name()))
}

/// Makes the process `cmd` starts stop (SIGTERM) when the launcher dies, even by SIGKILL, so
/// no child of the launcher outlives it (a parent-death signal, set between fork and exec).
pub fn stop_with_launcher(cmd: &mut Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: the closure runs in the child between fork and exec and calls only prctl,
    // which is async-signal-safe.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// The last lines of a service's log, joined (for error messages): only its last 64 KiB are
/// read, however long it grew.
pub fn log_tail(path: &Path) -> String {
    use std::io::{Read, Seek, SeekFrom};
    let mut bytes = Vec::new();
    if let Ok(mut f) = std::fs::File::open(path) {
        let len = f.metadata().map_or(0, |m| m.len());
        let _ = f.seek(SeekFrom::Start(len.saturating_sub(64 << 10)));
        let _ = f.take(64 << 10).read_to_end(&mut bytes);
    }
    let text = String::from_utf8_lossy(&bytes);
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let tail = lines[lines.len().saturating_sub(5)..].join(" | ");
    if tail.is_empty() {
        "(empty log)".into()
    } else {
        tail
    }
}
