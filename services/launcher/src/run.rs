//! `minslip run`: the launcher. Starts the five services as separate processes (each pins
//! itself and takes its scheduling from the rig), waits until all are ready, starts the loop
//! and plays the scenario, shows progress, stops everything on time or on Ctrl-C, gathers the
//! services' statistics and writes the report (JSON, `.hgrm` files, SVG plot).

use crate::cli::RunArgs;
use crate::floor::{self, FloorReport};
use crate::record::{Header, Recorder};
use crate::report::{Percentiles, plot, write_hgrm};
use anyhow::{Context, Result, anyhow, bail};
use hdrhistogram::Histogram;
use iceoryx2::prelude::ipc;
use minslip_messages::HOPS;
use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::control::{Control, command};
use minslip_messages::fault::Fault as FaultMsg;
use minslip_messages::status::{Status, state};
use minslip_rig::scenario::{FaultKind, Scenario};
use minslip_rig::{Restart, Rig, Sched, Transport as TransportKind};
use minslip_transport::clock::monotonic_ns;
use minslip_transport::iox::Iox;
use minslip_transport::service::ServiceStats;
use minslip_transport::uds::Uds;
use minslip_transport::{Publish, Subscribe, Transport};
use minslip_transport::{cleanup, rt};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Tag of every run's iceoryx2 prefix.
pub const PREFIX_TAG: &str = "minslip";

/// How often the launcher re-sends START and the command in force, ns.
pub const REFRESH_NS: u64 = 50_000_000;

/// A gap in the launcher's own supervision loop (it sleeps 2 ms) longer than this is a stall of
/// the launcher, and on this kind of machine usually of everything: the services resume from
/// it together with the launcher and need a moment to beat again, so the gap is not counted in
/// any heartbeat's age. (Without this, a 600 ms stall of the whole group was seen as all five
/// services hung and killed them.)
pub const STALL_NS: u64 = 20_000_000;

/// How long the services get to become ready.
pub const READY_TIMEOUT: Duration = Duration::from_secs(20);

/// One foot's leveling result.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FootReport {
    /// Leg index.
    pub index: usize,
    /// Leg name.
    pub name: String,
    /// Emulated net slip, m.
    pub slip_m: f64,
    /// Emulated slip along the path, m.
    pub slip_path_m: f64,
    /// Predicted slip summed over the plans, m.
    pub predicted_slip_m: f64,
}

/// Files the run wrote.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct Files {
    /// Report directory.
    pub dir: String,
    /// The JSON report.
    pub report_json: String,
    /// The SVG plot.
    pub plot_svg: String,
    /// Percentile distributions.
    pub hgrm: Vec<String>,
    /// Service logs.
    pub logs: Vec<String>,
    /// The recorded log of every sample (`minslip replay`, `minslip log`).
    pub log: Option<String>,
}

/// The loop's deadline accounting and end-to-end figures (flattened into the run and bench
/// reports: the keys are the documented JSON keys).
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Default)]
pub struct LoopFigures {
    /// Ticks whose deadline was checked.
    pub ticks: u64,
    /// Ticks whose setpoints arrived before the deadline.
    pub on_time: u64,
    /// Deadline, us.
    pub deadline_us: f64,
    /// Ticks whose setpoints missed the deadline.
    pub deadline_misses: u64,
    /// Ticks the actuators held.
    pub held_ticks: u64,
    /// Of the deadline misses, the periods the tick itself slept through (the emulator woke a
    /// period or more late, so no frame existed for the chain to answer): the platform's share.
    pub overrun_misses: u64,
    /// Wake-ups with at least one deadline miss: a stall of N periods counts once, as a floor
    /// probe's late wake-up does (compare with `floor.over_deadline_per_thread` in the bench).
    pub deadline_miss_events: u64,
    /// Samples lost in transport (sequence gaps not explained by injected drops or overruns).
    pub lost_samples: u64,
    /// End-to-end latency: tick due -> its setpoints at the emulator.
    pub e2e_us: Percentiles,
    /// The chain alone: raw frame published -> setpoints at the emulator (end to end without
    /// the tick's wake-up lateness).
    pub chain_us: Percentiles,
}

/// The JSON report of a run (keys documented in README.md, stable).
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct RunReport {
    /// Rig name.
    pub rig: String,
    /// Scenario name.
    pub scenario: String,
    /// Requested run length, s.
    pub duration_s: f64,
    /// Tick rate, Hz.
    pub rate_hz: f64,
    /// Deadline accounting and end-to-end latency.
    #[serde(flatten)]
    pub figures: LoopFigures,
    /// Per-hop latency, by topic.
    pub hops: BTreeMap<String, Percentiles>,
    /// Tick wake-up lateness.
    pub jitter_us: Percentiles,
    /// Per-service processing time per sample.
    pub busy_us: BTreeMap<String, Percentiles>,
    /// Final body pitch, deg.
    pub final_pitch_deg: f64,
    /// Final body roll, deg.
    pub final_roll_deg: f64,
    /// Last commanded pitch, deg.
    pub target_pitch_deg: f64,
    /// Last commanded roll, deg.
    pub target_roll_deg: f64,
    /// Final attitude error, deg.
    pub final_attitude_error_deg: f64,
    /// Per-foot slip.
    pub feet: Vec<FootReport>,
    /// Peak internal force, N.
    pub internal_force_n_max: f64,
    /// CPUs each service ran on.
    pub cpus: BTreeMap<String, Vec<usize>>,
    /// Scheduling policy each service ran with.
    pub sched: BTreeMap<String, String>,
    /// SCHED_FIFO priority each service ran with (0: not FIFO).
    pub priority: BTreeMap<String, i32>,
    /// Placement warnings and fall-backs.
    pub warnings: Vec<String>,
    /// Every service's counters.
    pub counters: BTreeMap<String, BTreeMap<String, u64>>,
    /// Notes from the services (planning errors, ...).
    pub notes: Vec<String>,
    /// Whether the run was stopped early by Ctrl-C.
    pub interrupted: bool,
    /// The platform floor in the loop's window (with `--floor`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub floor: Option<FloorReport>,
    /// The floor's wake-up latencies, ns (written as `floor.hgrm`, not part of the JSON).
    #[serde(skip)]
    pub floor_histogram: Option<Histogram<u64>>,
    /// The run's iceoryx2 prefix (its `/dev/shm` files start with it; none remain after stop).
    pub prefix: String,
    /// Transport used ("iceoryx2" or "uds").
    pub transport: String,
    /// Supervision: policy, restarts, events (deaths, hangs, restarts, injected faults).
    pub supervision: SupervisionReport,
    /// Records written to the log.
    pub records: u64,
    /// Files written.
    pub files: Files,
}

fn report_dir(a: &RunArgs) -> PathBuf {
    a.report_dir.clone().unwrap_or_else(|| {
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        PathBuf::from("minslip-reports").join(format!("run-{secs}-{}", std::process::id()))
    })
}

fn rig_arg(rig: &Rig) -> String {
    match rig.source.strip_prefix("<embedded>") {
        Ok(p) => p.to_string_lossy().trim_end_matches(".toml").to_string(),
        Err(_) => std::fs::canonicalize(&rig.source)
            .unwrap_or_else(|_| rig.source.clone())
            .to_string_lossy()
            .into_owned(),
    }
}

pub(crate) struct Group {
    pub(crate) children: Vec<(&'static str, Child)>,
}

impl Group {
    fn signal(&self, name: &str, sig: i32) {
        for (n, c) in &self.children {
            if *n == name {
                // SAFETY: sending a signal to our own child.
                unsafe { libc::kill(c.id() as libc::pid_t, sig) };
            }
        }
    }

    /// Stops the actuator side first (no new ticks), lets the chain drain, then the rest.
    pub(crate) fn stop(&mut self) {
        let first = self.children.first().map(|(n, _)| *n);
        if let Some(n) = first {
            self.signal(n, libc::SIGTERM);
        }
        std::thread::sleep(Duration::from_millis(30));
        for (n, _) in &self.children {
            if Some(*n) != first {
                self.signal(n, libc::SIGTERM);
            }
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        for (_, c) in self.children.iter_mut() {
            loop {
                if matches!(c.try_wait(), Ok(Some(_))) {
                    break;
                }
                if Instant::now() > deadline {
                    let _ = c.kill();
                    let _ = c.wait();
                    break;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
    }

    fn exited(&mut self) -> Option<(&'static str, String)> {
        for (n, c) in self.children.iter_mut() {
            if let Ok(Some(st)) = c.try_wait() {
                return Some((n, st.to_string()));
            }
        }
        None
    }
}

impl Drop for Group {
    fn drop(&mut self) {
        for (_, c) in self.children.iter_mut() {
            if matches!(c.try_wait(), Ok(None)) {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}

fn log_tail(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(5)..].join(" | ")
}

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
    /// Measure the platform floor in the loop's window (`--floor`).
    pub floor: bool,
}

impl RunOptions {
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
        let names = rig.service_names();
        for (i, f) in scenario.faults.iter().enumerate() {
            let target = match &f.kind {
                FaultKind::Kill { service }
                | FaultKind::Stop { service }
                | FaultKind::Delay { service, .. } => *service,
                _ => continue,
            };
            if !names.contains(&target) {
                bail!(
                    "scenario {}: faults[{i}].service = \"{target}\": rig {} (backend {}) runs {}",
                    scenario.name,
                    rig.name,
                    rig.hardware.backend.as_str(),
                    names.join(", ")
                );
            }
        }
        let duration_s = a.duration_s.or(scenario.duration_s).unwrap_or(20.0);
        if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= 86_400.0) {
            bail!("--duration-s {duration_s}: must be a finite number of seconds in (0, 86400]");
        }
        let transport = match &a.transport {
            Some(t) => TransportKind::parse(t)
                .with_context(|| format!("--transport '{t}': expected iceoryx2 or uds"))?,
            None => rig.control_loop.transport,
        };
        Ok(Self {
            rig,
            scenario,
            duration_s,
            report_dir: report_dir(a),
            record: !a.no_record,
            floor: a.floor,
            transport,
        })
    }
}

/// `minslip run`.
pub fn main(a: &RunArgs) -> Result<u8> {
    let opts = RunOptions::from_args(a)?;
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::SeqCst))
        .context("installing the Ctrl-C handler")?;
    let report = run(&opts, &stop, true)?;
    let mut out = std::io::stdout().lock();
    if a.json {
        crate::report::write_json(&mut out, &report)?;
    } else {
        summary(&mut out, &report)?;
    }
    Ok(0)
}

fn progress(
    w: &mut impl Write,
    tty: bool,
    elapsed: f64,
    total: f64,
    status: &[Status; 5],
) -> std::io::Result<()> {
    let ticks = status[0].processed;
    let alive: Vec<&str> = status
        .iter()
        .map(|s| if s.state == state::RUNNING { "+" } else { "." })
        .collect();
    let line = format!(
        "[{elapsed:6.1} / {total:.1} s] ticks {ticks:>7}  services {}",
        alive.join("")
    );
    if tty {
        write!(w, "\r{line}")
    } else {
        writeln!(w, "{line}")
    }?;
    w.flush()
}

/// Runs the group; `stop` ends it early. Writes the report files and returns the report.
pub fn run(opts: &RunOptions, stop: &AtomicBool, show_progress: bool) -> Result<RunReport> {
    let dir = &opts.report_dir;
    std::fs::create_dir_all(dir.join("logs"))
        .with_context(|| format!("creating {}", dir.display()))?;
    for svc in opts.rig.service_names() {
        let _ = std::fs::remove_file(ServiceStats::path(dir, svc));
    }
    let stale = cleanup::remove_stale_runs(PREFIX_TAG);
    // Not locked: other threads (the recorder, iceoryx2's logging in them) write to stderr too.
    let mut err = std::io::stderr();
    if !stale.is_empty() {
        writeln!(
            err,
            "minslip run: removed stale shared memory of {} dead run(s)",
            stale.len()
        )?;
    }
    let prefix = cleanup::run_prefix(PREFIX_TAG, std::process::id(), monotonic_ns());
    let log = opts.report_dir.join(LOG_FILE);
    let header = log_header(opts, &prefix)?;
    let spare = opts.rig.processes.spare_cpus(rt::cpus_online());
    let result = match opts.transport {
        TransportKind::Iceoryx2 => {
            let rec = if opts.record {
                let p = prefix.clone();
                Some(Recorder::start(&log, header, &spare, move || {
                    Ok(Iox::<ipc::Service>::new("minslip-recorder", &p)?)
                })?)
            } else {
                None
            };
            let r = Iox::<ipc::Service>::new("minslip-launcher", &prefix)
                .map_err(anyhow::Error::from)
                .and_then(|t| run_group(&t, opts, stop, show_progress, &prefix, &mut err));
            finish_recording(r, rec)
        }
        TransportKind::Uds => {
            let root = Uds::root_for(&prefix);
            let rec = if opts.record {
                let r2 = root.clone();
                Some(Recorder::start(&log, header, &spare, move || {
                    Ok(Uds::new(&r2)?)
                })?)
            } else {
                None
            };
            let r = Uds::new(&root)
                .map_err(anyhow::Error::from)
                .and_then(|t| run_group(&t, opts, stop, show_progress, &prefix, &mut err));
            let r = finish_recording(r, rec);
            let _ = std::fs::remove_dir_all(&root);
            r
        }
    };
    // Whatever happened, the run's shared memory goes (the processes are gone by now).
    let _ = cleanup::remove_dead_nodes(&prefix);
    cleanup::remove_shm_files(&prefix);
    result
}

/// The run's log file in the report directory.
pub const LOG_FILE: &str = "run.mslog";

pub(crate) fn rig_text(rig: &Rig) -> Result<String> {
    match rig.source.strip_prefix("<embedded>") {
        Ok(f) => minslip_rig::EMBEDDED
            .iter()
            .find(|(_, file, _)| Path::new(file) == f)
            .map(|(_, _, t)| t.to_string())
            .context("embedded rig text"),
        Err(_) => std::fs::read_to_string(&rig.source)
            .with_context(|| format!("{}", rig.source.display())),
    }
}

fn log_header(opts: &RunOptions, prefix: &str) -> Result<Header> {
    Ok(Header {
        version: crate::record::VERSION,
        minslip: env!("CARGO_PKG_VERSION").to_string(),
        rig: opts.rig.name.clone(),
        rig_text: rig_text(&opts.rig)?,
        scenario: opts.scenario.name.clone(),
        transport: opts.transport.as_str().to_string(),
        prefix: prefix.to_string(),
        placement: opts
            .rig
            .processes
            .list
            .iter()
            .map(|p| {
                (
                    p.name.to_string(),
                    p.cpus.clone(),
                    opts.rig.processes.sched.as_str().to_string(),
                    p.priority,
                )
            })
            .collect(),
    })
}

/// Stops the recorder and notes the log in the report (and rewrites the report file).
fn finish_recording(r: Result<RunReport>, rec: Option<Recorder>) -> Result<RunReport> {
    let Some(rec) = rec else { return r };
    let path = rec.path.clone();
    let n = rec.stop()?;
    let mut r = r?;
    r.files.log = Some(path.display().to_string());
    r.records = n;
    if !r.files.report_json.is_empty() {
        std::fs::write(
            &r.files.report_json,
            serde_json::to_string_pretty(&r)? + "\n",
        )
        .with_context(|| r.files.report_json.clone())?;
    }
    Ok(r)
}

/// One supervision event (JSON `supervision.events[]`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Event {
    /// Seconds after the loop's start.
    pub at_s: f64,
    /// Service.
    pub service: String,
    /// "died", "hung", "restarted", "gave-up", or a fault: "fault:<kind>".
    pub event: String,
    /// Details (exit status, heartbeat age, ...).
    pub detail: String,
}

/// Supervision summary (JSON `supervision`).
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct SupervisionReport {
    /// Restart policy.
    pub restart: String,
    /// Heartbeat timeout, ms.
    pub heartbeat_timeout_ms: f64,
    /// Restarts per service.
    pub restarts: BTreeMap<String, u32>,
    /// Everything that happened, in order.
    pub events: Vec<Event>,
    /// Times the launcher itself did not run for more than [`STALL_NS`] (the machine stalled):
    /// heartbeat ages do not count such a gap against the services.
    pub stalls: u64,
    /// The longest such gap, ms.
    pub stall_max_ms: f64,
}

pub(crate) fn spawn_service(
    exe: &Path,
    name: &str,
    opts: &RunOptions,
    prefix: &str,
    log: &Path,
) -> Result<Child> {
    use std::os::unix::process::CommandExt;
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .with_context(|| format!("{}", log.display()))?;
    let mut cmd = Command::new(exe);
    cmd.args([
        "service",
        name,
        "--rig",
        &rig_arg(&opts.rig),
        "--prefix",
        prefix,
        "--transport",
        opts.transport.as_str(),
        "--report-dir",
    ])
    .arg(&opts.report_dir)
    .stdin(Stdio::null())
    .stdout(Stdio::null())
    .stderr(Stdio::from(file));
    // SAFETY: prctl is async-signal-safe; it makes the service stop (SIGTERM) if the launcher
    // dies, even by SIGKILL, so no service outlives its launcher.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    cmd.spawn()
        .with_context(|| format!("starting service {name}"))
}

/// The fault message for `k`, targets named by their index in the group `services` (checked
/// against the group when the scenario was loaded).
fn fault_message(k: &FaultKind, services: &[&str]) -> Option<(u32, u32, u32, f64)> {
    use minslip_messages::fault::kind;
    let idx = |s: &str| services.iter().position(|n| *n == s).unwrap_or(0) as u32;
    match k {
        FaultKind::StallActuator { leg } => Some((kind::STALL_ACTUATOR, *leg as u32, 0, 0.0)),
        FaultKind::UnstallActuator { leg } => Some((kind::UNSTALL, *leg as u32, 0, 0.0)),
        FaultKind::DropFrames { count } => Some((kind::DROP_FRAMES, 0, *count, 0.0)),
        FaultKind::Nan { field, count } => Some((kind::NAN_FIELD, *field, *count, 0.0)),
        FaultKind::Delay {
            service,
            count,
            delay_us,
        } => Some((kind::DELAY, idx(service), *count, *delay_us)),
        FaultKind::Kill { .. } | FaultKind::Stop { .. } => None,
    }
}

fn fault_name(k: &FaultKind) -> (&'static str, String) {
    match k {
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

fn run_group<T: Transport>(
    t: &T,
    opts: &RunOptions,
    stop: &AtomicBool,
    show_progress: bool,
    prefix: &str,
    err: &mut impl Write,
) -> Result<RunReport> {
    let rig = &opts.rig;
    let services = rig.service_names();
    let dir = &opts.report_dir;
    let exe = std::env::current_exe().context("locating the minslip executable")?;
    let mut status_sub = t.subscriber::<Status>()?;
    let mut commands = t.publisher::<AttitudeCommand>()?;
    let mut control = t.publisher::<Control>()?;
    let mut fault_pub = t.publisher::<FaultMsg>()?;
    let mut group = Group {
        children: Vec::new(),
    };
    let logs: Vec<PathBuf> = services
        .iter()
        .map(|n| dir.join("logs").join(format!("{n}.log")))
        .collect();
    for (name, log) in services.iter().zip(&logs) {
        let _ = std::fs::remove_file(log);
        group
            .children
            .push((name, spawn_service(&exe, name, opts, prefix, log)?));
    }
    // Wait until every service says READY.
    let t0 = Instant::now();
    let mut status = [Status::default(); 5];
    let mut ready = [false; 5];
    while !ready.iter().all(|r| *r) {
        if let Some((name, how)) = group.exited() {
            let i = services.iter().position(|s| *s == name).unwrap_or(0);
            bail!(
                "service {name} exited before it was ready ({how}): {}",
                log_tail(&logs[i])
            );
        }
        if t0.elapsed() > READY_TIMEOUT {
            let missing: Vec<&str> = services
                .iter()
                .zip(ready)
                .filter(|(_, r)| !r)
                .map(|(s, _)| *s)
                .collect();
            bail!(
                "services not ready after {} s: {}",
                READY_TIMEOUT.as_secs(),
                missing.join(", ")
            );
        }
        if stop.load(Ordering::SeqCst) {
            bail!("interrupted while starting");
        }
        status_sub.wait(Duration::from_millis(10))?;
        while let Some(s) = status_sub.try_recv()? {
            if (s.service as usize) < 5 {
                status[s.service as usize] = s;
                ready[s.service as usize] = true;
            }
        }
    }
    // Start the loop 20 ms from now; play the scenario against the same origin.
    let start_ns = monotonic_ns() + 20_000_000;
    // The floor probe, in the loop's window at the tick's scheduling.
    let probe = if opts.floor {
        let prio = (rig.processes.sched == Sched::Fifo).then_some(rig.processes.list[0].priority);
        let cpus: Vec<usize> = (0..rt::cpus_online()).collect();
        Some(floor::start(
            // The loop's length (cyclictest rounds it up to whole seconds).
            opts.duration_s,
            &cpus,
            prio,
            rig.control_loop.period_ns(),
            true,
        )?)
    } else {
        None
    };
    control.publish(&Control {
        command: command::START,
        _pad: 0,
        at_ns: start_ns,
    })?;
    let tty = show_progress && {
        // SAFETY: isatty on our own stderr.
        unsafe { libc::isatty(2) == 1 }
    };
    let sv = rig.supervision;
    let timeout_ns =
        (sv.heartbeat_timeout_ticks as u64 * rig.control_loop.period_ns()).max(30_000_000);
    let mut sup = SupervisionReport {
        restart: match sv.restart {
            Restart::Never => "never".into(),
            Restart::OnFailure => "on-failure".into(),
        },
        heartbeat_timeout_ms: timeout_ns as f64 / 1e6,
        ..Default::default()
    };
    let mut last_beat = [monotonic_ns(); 5];
    let mut pending: [Option<u64>; 5] = [None; 5];
    let mut restarts = [0u32; 5];
    let total = opts.duration_s;
    let (mut next_cmd, mut next_fault, mut fault_id) = (0, 0, 0u64);
    let mut target = (
        rig.initial.attitude.pitch_rad,
        rig.initial.attitude.roll_rad,
    );
    let mut last_progress = 0.0;
    let mut interrupted = false;
    let mut failure = None;
    let mut last_command = None;
    let mut next_refresh = 0u64;
    let mut prev_now = monotonic_ns();
    loop {
        let now = monotonic_ns();
        let gap = now.saturating_sub(prev_now);
        prev_now = now;
        if gap > STALL_NS {
            // Nobody could be seen beating while the launcher did not run.
            for b in &mut last_beat {
                *b = b.saturating_add(gap);
            }
            sup.stalls += 1;
            sup.stall_max_ms = sup.stall_max_ms.max(gap as f64 / 1e6);
        }
        // Late joiners (restarted services) get START and the command in force: the topics
        // keep their last sample, delivered when the publisher next sends.
        if now >= next_refresh {
            control.publish(&Control {
                command: command::START,
                _pad: 0,
                at_ns: start_ns,
            })?;
            if let Some(c) = &last_command {
                commands.publish(c)?;
            }
            next_refresh = now + REFRESH_NS;
        }
        let elapsed = now.saturating_sub(start_ns) as f64 / 1e9;
        if now >= start_ns && elapsed >= total {
            break;
        }
        if stop.load(Ordering::SeqCst) {
            interrupted = true;
            break;
        }
        while next_cmd < opts.scenario.commands.len()
            && opts.scenario.commands[next_cmd].at_s <= elapsed
        {
            let c = opts.scenario.commands[next_cmd];
            let cmd = AttitudeCommand {
                command_id: next_cmd as u64 + 1,
                issued_ns: now,
                pitch_rad: c.pitch_rad,
                roll_rad: c.roll_rad,
            };
            commands.publish(&cmd)?;
            last_command = Some(cmd);
            target = (c.pitch_rad, c.roll_rad);
            next_cmd += 1;
        }
        while next_fault < opts.scenario.faults.len()
            && opts.scenario.faults[next_fault].at_s <= elapsed
        {
            let f = &opts.scenario.faults[next_fault];
            let (kind, what) = fault_name(&f.kind);
            match &f.kind {
                FaultKind::Kill { service } => group.signal(service, libc::SIGKILL),
                FaultKind::Stop { service } => group.signal(service, libc::SIGSTOP),
                k => {
                    if let Some((kind, target, count, value)) = fault_message(k, &services) {
                        fault_id += 1;
                        fault_pub.publish(&FaultMsg {
                            fault_id,
                            kind,
                            target,
                            count,
                            _pad: 0,
                            value,
                        })?;
                    }
                }
            }
            sup.events.push(Event {
                at_s: elapsed,
                service: what.clone(),
                event: format!("fault:{kind}"),
                detail: what,
            });
            next_fault += 1;
        }
        while let Some(s) = status_sub.try_recv()? {
            if (s.service as usize) < 5 {
                status[s.service as usize] = s;
                last_beat[s.service as usize] = now;
            }
        }
        // Supervision: dead (waitpid) or hung (no heartbeat) services.
        for i in 0..5 {
            let name = services[i];
            if pending[i].is_some() {
                continue;
            }
            let (_, child) = &mut group.children[i];
            let exited = match child.try_wait() {
                Ok(Some(st)) => Some(("died", st.to_string())),
                _ if now.saturating_sub(last_beat[i]) > timeout_ns => {
                    let age = now.saturating_sub(last_beat[i]) as f64 / 1e6;
                    let _ = child.kill();
                    let _ = child.wait();
                    Some((
                        "hung",
                        format!(
                            "no heartbeat for {age:.0} ms (timeout {:.0} ms); killed",
                            timeout_ns as f64 / 1e6
                        ),
                    ))
                }
                _ => None,
            };
            let Some((event, detail)) = exited else {
                continue;
            };
            sup.events.push(Event {
                at_s: elapsed,
                service: name.into(),
                event: event.into(),
                detail: detail.clone(),
            });
            if sv.restart == Restart::OnFailure && restarts[i] < sv.max_restarts {
                pending[i] = Some(now + (sv.backoff_ms * 1e6) as u64);
            } else {
                sup.events.push(Event {
                    at_s: elapsed,
                    service: name.into(),
                    event: "gave-up".into(),
                    detail: format!("restart policy {}", sup.restart),
                });
                failure = Some(format!("service {name} {event} during the run ({detail})"));
            }
        }
        if failure.is_some() {
            break;
        }
        for i in 0..5 {
            if pending[i].is_some_and(|at| now >= at) {
                pending[i] = None;
                // What the dead process left (iceoryx2 detects it by its file locks).
                let cleaned = cleanup::remove_dead_nodes(prefix).unwrap_or(0);
                let child = spawn_service(&exe, services[i], opts, prefix, &logs[i])?;
                group.children[i].1 = child;
                restarts[i] += 1;
                // The newcomer gets the start-up allowance before heartbeats count.
                last_beat[i] = now + READY_TIMEOUT.as_nanos() as u64 / 4;
                sup.events.push(Event {
                    at_s: elapsed,
                    service: services[i].into(),
                    event: "restarted".into(),
                    detail: format!(
                        "restart {} of {}, {cleaned} dead node(s) cleaned",
                        restarts[i], sv.max_restarts
                    ),
                });
            }
        }
        if show_progress && elapsed - last_progress >= if tty { 0.25 } else { 5.0 } {
            progress(err, tty, elapsed.max(0.0), total, &status)?;
            last_progress = elapsed;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    if tty {
        writeln!(err)?;
    }
    group.stop();
    let floor = match probe {
        Some(p) if failure.is_none() && !interrupted => Some(floor::finish(p)?),
        Some(p) => {
            p.abort();
            None
        }
        None => None,
    };
    for (i, name) in services.iter().enumerate() {
        sup.restarts.insert(name.to_string(), restarts[i]);
    }
    if let Some(f) = failure {
        let logs: Vec<String> = services
            .iter()
            .zip(&logs)
            .map(|(s, l)| format!("{s}: {}", log_tail(l)))
            .collect();
        return Err(anyhow!("{f}; logs: {}", logs.join("; ")));
    }
    let mut stats = BTreeMap::new();
    for (name, log) in services.iter().zip(&logs) {
        let s = ServiceStats::read(dir, name).map_err(|e| {
            anyhow!(
                "service {name} left no statistics ({e}); log: {}",
                log_tail(log)
            )
        })?;
        stats.insert(name.to_string(), s);
    }
    let mut report = build_report(opts, &stats, target, interrupted)?;
    report.prefix = prefix.to_string();
    report.transport = opts.transport.as_str().to_string();
    report.supervision = sup;
    report.floor = floor
        .as_ref()
        .map(|f| FloorReport::of(f, rig.control_loop.deadline_us));
    report.floor_histogram = floor.map(|f| f.histogram);
    report.files.logs = logs.iter().map(|l| l.display().to_string()).collect();
    write_files(opts, &stats, &mut report)?;
    Ok(report)
}

fn counter(stats: &BTreeMap<String, ServiceStats>, svc: &str, key: &str) -> u64 {
    stats
        .get(svc)
        .and_then(|s| s.counters.get(key))
        .copied()
        .unwrap_or(0)
}

fn build_report(
    opts: &RunOptions,
    stats: &BTreeMap<String, ServiceStats>,
    target: (f64, f64),
    interrupted: bool,
) -> Result<RunReport> {
    let rig = &opts.rig;
    let actuator = rig.service_names()[0];
    let emu = stats
        .get(actuator)
        .with_context(|| format!("no {actuator} statistics"))?;
    let solver = stats.get("msza-solver").context("no solver statistics")?;
    let h = |name: &str| {
        emu.histogram(name)
            .map(|h| Percentiles::of(&h))
            .unwrap_or_default()
    };
    let mut r = RunReport {
        rig: rig.name.clone(),
        scenario: opts.scenario.name.clone(),
        duration_s: opts.duration_s,
        rate_hz: rig.control_loop.rate_hz,
        figures: LoopFigures {
            ticks: counter(stats, actuator, "ticks"),
            on_time: counter(stats, actuator, "on_time"),
            deadline_us: rig.control_loop.deadline_us,
            deadline_misses: counter(stats, actuator, "deadline_misses"),
            held_ticks: counter(stats, actuator, "held_ticks"),
            overrun_misses: counter(stats, actuator, "overruns"),
            deadline_miss_events: counter(stats, actuator, "miss_events"),
            // Each actuator side counts its own losses (the emulator's `Counters::lost_samples`,
            // the bridge's sequence gaps on the wire).
            lost_samples: counter(stats, actuator, "lost_samples"),
            e2e_us: h("e2e"),
            chain_us: h("chain"),
        },
        jitter_us: h("jitter"),
        interrupted,
        ..Default::default()
    };
    for name in HOPS {
        r.hops.insert(name.to_string(), h(&format!("hop.{name}")));
    }
    if emu.histogram("hop.udp").is_some() {
        r.hops.insert("udp".into(), h("hop.udp"));
    }
    for (name, s) in stats {
        if let Some(b) = s.histogram("busy") {
            r.busy_us.insert(name.clone(), Percentiles::of(&b));
        }
        r.cpus.insert(name.clone(), s.placement.cpus.clone());
        r.sched.insert(name.clone(), s.placement.sched.clone());
        r.priority.insert(name.clone(), s.placement.priority);
        r.warnings
            .extend(s.placement.warnings.iter().map(|w| format!("{name}: {w}")));
        r.counters.insert(name.clone(), s.counters.clone());
        r.notes
            .extend(s.notes.iter().map(|n| format!("{name}: {n}")));
    }
    if let Some(b) = emu.histogram("physics") {
        r.busy_us.insert(actuator.into(), Percentiles::of(&b));
    }
    let v = |k: &str| emu.values.get(k).copied().unwrap_or(f64::NAN);
    let (fp, fr) = (v("final_pitch_rad"), v("final_roll_rad"));
    r.final_pitch_deg = fp.to_degrees();
    r.final_roll_deg = fr.to_degrees();
    r.target_pitch_deg = target.0.to_degrees();
    r.target_roll_deg = target.1.to_degrees();
    r.final_attitude_error_deg = (fp - target.0).hypot(fr - target.1).to_degrees();
    r.internal_force_n_max = v("internal_force_n_max");
    let empty = Vec::new();
    let slip = emu.arrays.get("slip_m").unwrap_or(&empty);
    let path = emu.arrays.get("slip_path_m").unwrap_or(&empty);
    let pred = solver.arrays.get("predicted_slip_m").unwrap_or(&empty);
    r.feet = (0..rig.legs())
        .map(|i| FootReport {
            index: i,
            name: rig.geometry.name(i).to_string(),
            slip_m: slip.get(i).copied().unwrap_or(f64::NAN),
            slip_path_m: path.get(i).copied().unwrap_or(f64::NAN),
            predicted_slip_m: pred.get(i).copied().unwrap_or(f64::NAN),
        })
        .collect();
    Ok(r)
}

fn write_files(
    opts: &RunOptions,
    stats: &BTreeMap<String, ServiceStats>,
    r: &mut RunReport,
) -> Result<()> {
    let dir = &opts.report_dir;
    let mut curves = BTreeMap::new();
    if let Some(emu) = stats.get(opts.rig.service_names()[0]) {
        for (name, key) in [("e2e", "e2e"), ("chain", "chain")]
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .chain(
                HOPS.iter()
                    .chain(&["udp"])
                    .map(|h| (format!("hop-{h}"), format!("hop.{h}"))),
            )
            .chain(std::iter::once((
                "jitter".to_string(),
                "jitter".to_string(),
            )))
        {
            if let Some(h) = emu.histogram(&key) {
                let path = dir.join(format!("{name}.hgrm"));
                write_hgrm(&path, &h)?;
                r.files.hgrm.push(path.display().to_string());
                curves.insert(name, h);
            }
        }
    }
    if let Some(h) = &r.floor_histogram {
        let path = dir.join("floor.hgrm");
        write_hgrm(&path, h)?;
        r.files.hgrm.push(path.display().to_string());
        curves.insert(
            format!("floor ({})", r.floor.as_ref().map_or("probe", |f| f.source)),
            h.clone(),
        );
    }
    let svg = dir.join("latency.svg");
    let title = format!(
        "minslip {} on {}: loop latency, {} ticks at {} Hz",
        r.scenario, r.rig, r.figures.ticks, r.rate_hz
    );
    let curves: BTreeMap<String, Histogram<u64>> = curves;
    plot(&svg, &title, &curves, r.figures.deadline_us)
        .with_context(|| format!("plotting {}", svg.display()))?;
    r.files.plot_svg = svg.display().to_string();
    let json = dir.join("report.json");
    r.files.report_json = json.display().to_string();
    r.files.dir = dir.display().to_string();
    let text = serde_json::to_string_pretty(r)?;
    std::fs::write(&json, text + "\n").with_context(|| format!("{}", json.display()))?;
    Ok(())
}

fn row(w: &mut impl Write, name: &str, p: &Percentiles) -> std::io::Result<()> {
    writeln!(
        w,
        "  {name:<16} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9}",
        p.p50, p.p90, p.p99, p.p999, p.p9999, p.max, p.count
    )
}

/// Prints the human summary of a run.
pub fn summary(w: &mut impl Write, r: &RunReport) -> std::io::Result<()> {
    writeln!(
        w,
        "minslip run: rig {}, scenario {}, {:.1} s at {} Hz{}",
        r.rig,
        r.scenario,
        r.duration_s,
        r.rate_hz,
        if r.interrupted { " (interrupted)" } else { "" }
    )?;
    writeln!(w)?;
    writeln!(
        w,
        "leveling: final pitch {:.3} deg, roll {:.3} deg (command {:.3}, {:.3}); error {:.4} deg",
        r.final_pitch_deg,
        r.final_roll_deg,
        r.target_pitch_deg,
        r.target_roll_deg,
        r.final_attitude_error_deg
    )?;
    writeln!(
        w,
        "  {:>3} {:<10} {:>12} {:>14} {:>17}",
        "#", "foot", "slip_m", "slip_path_m", "predicted_slip_m"
    )?;
    for f in &r.feet {
        writeln!(
            w,
            "  {:>3} {:<10} {:>12.5} {:>14.5} {:>17.5}",
            f.index, f.name, f.slip_m, f.slip_path_m, f.predicted_slip_m
        )?;
    }
    writeln!(w, "  peak internal force {:.1} N", r.internal_force_n_max)?;
    writeln!(w)?;
    writeln!(
        w,
        "latency (us)         {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "p50", "p90", "p99", "p99.9", "p99.99", "max", "count"
    )?;
    row(w, "end-to-end", &r.figures.e2e_us)?;
    row(w, "chain (no wake)", &r.figures.chain_us)?;
    for name in HOPS.iter().chain(&["udp"]) {
        if let Some(p) = r.hops.get(*name) {
            row(w, name, p)?;
        }
    }
    row(w, "tick jitter", &r.jitter_us)?;
    writeln!(w)?;
    let accounted = r.figures.on_time + r.figures.deadline_misses;
    writeln!(
        w,
        "ticks {} (on time {}, deadline misses {}: {}), deadline {:.0} us, held ticks {}, lost samples {}",
        r.figures.ticks,
        r.figures.on_time,
        r.figures.deadline_misses,
        if accounted == r.figures.ticks {
            "all accounted"
        } else {
            "NOT all accounted"
        },
        r.figures.deadline_us,
        r.figures.held_ticks,
        r.figures.lost_samples
    )?;
    if r.figures.deadline_misses > 0 {
        writeln!(
            w,
            "  misses: {} wake-ups with a miss (a stall of N periods counts once); {} periods the tick itself overran, {} the chain was late for",
            r.figures.deadline_miss_events,
            r.figures.overrun_misses,
            r.figures
                .deadline_misses
                .saturating_sub(r.figures.overrun_misses)
        )?;
    }
    if let Some(f) = &r.floor {
        writeln!(
            w,
            "floor ({}, same window, {} thread(s) every {:.0} us): p50 {:.1}, p99 {:.1}, p99.9 {:.1}, max {:.1} us; per thread {:.1} wake-ups > deadline (loop: {} miss events), {:.1} periods slept through (loop: {} misses, {} overrun)",
            f.source,
            f.threads,
            f.period_us,
            f.wakeup_us.p50,
            f.wakeup_us.p99,
            f.wakeup_us.p999,
            f.wakeup_us.max,
            f.over_deadline_per_thread,
            r.figures.deadline_miss_events,
            f.missed_periods_per_thread,
            r.figures.deadline_misses,
            r.figures.overrun_misses
        )?;
    }
    let sv = &r.supervision;
    if !sv.events.is_empty() || sv.stalls > 0 {
        writeln!(
            w,
            "supervision: restart {}, heartbeat timeout {:.0} ms, {} launcher stall(s) (longest {:.0} ms, not counted against heartbeats)",
            sv.restart, sv.heartbeat_timeout_ms, sv.stalls, sv.stall_max_ms
        )?;
        for e in &sv.events {
            writeln!(
                w,
                "  {:>7.3} s  {:<18} {:<14} {}",
                e.at_s, e.service, e.event, e.detail
            )?;
        }
    }
    for svc in r.cpus.keys() {
        writeln!(
            w,
            "  {svc:<18} cpus {:?} sched {} prio {}",
            r.cpus.get(svc).cloned().unwrap_or_default(),
            r.sched.get(svc).cloned().unwrap_or_default(),
            r.priority.get(svc).copied().unwrap_or(0)
        )?;
    }
    for wn in &r.warnings {
        writeln!(w, "  warning: {wn}")?;
    }
    for n in &r.notes {
        writeln!(w, "  note: {n}")?;
    }
    writeln!(
        w,
        "report: {} (plot {}, {} .hgrm files)",
        r.files.report_json,
        r.files.plot_svg,
        r.files.hgrm.len()
    )?;
    if let Some(l) = &r.files.log {
        writeln!(
            w,
            "log: {l} ({} records; `minslip replay {l}` checks it)",
            r.records
        )?;
    }
    Ok(())
}
