//! `minslip run`: one run of the group. Takes the report directory (locked for the run),
//! starts the recorder, the group ([`crate::group`]) and the floor probe, plays the scenario
//! ([`timeline`]), shows progress, stops on time or on Ctrl-C, gathers the services'
//! statistics and writes the report ([`report`], [`files`], [`summary`]): on every path that
//! ends a run, a failed one included.

pub mod files;
mod lock;
pub mod memory;
pub mod options;
pub mod pictures;
mod player;
pub mod probes;
pub mod recording;
pub mod report;
pub mod summary;
pub mod terrain;
pub mod timeline;
pub mod walk;
pub mod windows;
use lock::DirLock;
use player::Player;

pub use options::RunOptions;
pub use report::{LoopFigures, RunReport};

use crate::bench::floor::{self, FloorReport};
use crate::group::Supervisor;
use crate::group::spawn::{self, Spawner};
use crate::on_transport;
use anyhow::{Context, Result, bail};
use minslip_messages::ServiceId;
use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::control::{Control, command};
use minslip_messages::fault::Fault;
use minslip_messages::status::Status;
use minslip_node::ServiceStats;
use minslip_outfile::Rules;
use minslip_record::{Header, Recorder};
use minslip_rig::Rig;
use minslip_transport::clock::monotonic_ns;
use minslip_transport::{Connect, Publish, cleanup, rt};
use probes::Probes;
use report::{Outcome, Stats};
use std::io::Write;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use timeline::{Due, Timeline};

/// Tag of every run's iceoryx2 prefix.
pub const PREFIX_TAG: &str = "minslip";

/// How often the launcher re-sends START and the command in force, ns.
pub const REFRESH_NS: u64 = 50_000_000;

/// The run's log file in the report directory.
pub const LOG_FILE: &str = "run.mslog";

/// The run's log as MCAP (`run --mcap`), in the report directory.
pub const MCAP_FILE: &str = "run.mcap";

/// Exit code of a run (or `compare`) that finished but did not do what was asked: the command
/// in force was not reached, the walker was never heard, cases failed.
pub const EXIT_GOAL: u8 = 5;

/// `minslip run`.
pub fn main(a: &crate::cli::RunArgs) -> Result<u8> {
    let opts = RunOptions::from_args(a)?;
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::SeqCst))
        .context("installing the Ctrl-C handler")?;
    let report = run(&opts, &stop, true)?;
    crate::output::emit(a.json, &report, summary::summary)?;
    if let Some(e) = &report.report_error {
        let _ = writeln!(
            std::io::stderr(),
            "minslip: error: the run's report could not be written: {e}"
        );
    }
    if let Some(f) = &report.failure {
        let _ = writeln!(std::io::stderr(), "minslip: error: {f}");
        return Ok(1);
    }
    if report.report_error.is_some() {
        return Ok(1);
    }
    if !report.goal_met() {
        let _ = writeln!(
            std::io::stderr(),
            "minslip: the command in force was not reached ({}): ended {:.3} deg off (tolerance {:.2} deg)",
            report.goal.status,
            report.final_attitude_error_deg,
            report.goal.tolerance_deg
        );
        return Ok(EXIT_GOAL);
    }
    if let Some(t) = report.tip_over.as_ref().filter(|_| report.walk.is_none()) {
        let _ = writeln!(std::io::stderr(), "minslip: the walker tipped over: {t}");
        return Ok(EXIT_GOAL);
    }
    if let Some(why) = report.walk.as_ref().and_then(walk::WalkReport::unfinished) {
        let _ = writeln!(std::io::stderr(), "minslip: the walk was not done: {why}");
        return Ok(EXIT_GOAL);
    }
    Ok(0)
}

fn log_header(opts: &RunOptions, prefix: &str) -> Result<Header> {
    Ok(Header {
        version: minslip_record::VERSION,
        minslip: env!("CARGO_PKG_VERSION").to_string(),
        rig: opts.rig.name.clone(),
        rig_text: opts.rig.text()?,
        scenario: opts.scenario.name.clone(),
        transport: opts.transport,
        prefix: prefix.to_string(),
        placement: opts
            .rig
            .deploy
            .processes
            .list
            .iter()
            .map(|p| minslip_record::Placement {
                service: p.service,
                cpus: p.cpus.clone(),
                sched: opts.rig.deploy.processes.sched_of(p.service),
                priority: p.priority,
            })
            .collect(),
        rig_files: opts.rig.files.clone(),
        wall_anchor: Some(minslip_record::WallAnchor::now()),
        rig_snapshot: Some(opts.rig.to_snapshot()?),
    })
}

/// Runs the group; `stop` ends it early. Writes the report files and returns the report,
/// whether the run succeeded, failed or could not start (`report.failure` says); fails only
/// when the report directory cannot be had: it cannot be made, another run holds it, or it
/// holds a run already and `--force` was not given (its files are then left as they are).
pub fn run(opts: &RunOptions, stop: &AtomicBool, show_progress: bool) -> Result<RunReport> {
    let dir = &opts.report_dir;
    std::fs::create_dir_all(dir.join("logs"))
        .with_context(|| format!("creating {}", dir.display()))?;
    let rules = Rules::force(opts.force);
    let _lock = match DirLock::take(dir) {
        Ok(l) => l,
        // Another run's directory: nothing of this run goes into it.
        Err(e) => return Ok(not_started(opts, &e, None)),
    };
    let checked = files::check_outputs(dir, opts, &rules).and_then(|()| match &opts.foxglove {
        Some(listen) => crate::onboard::foxglove::check_listen("--foxglove", listen),
        None => Ok(()),
    });
    if let Err(e) = checked {
        return Ok(not_started(opts, &e, Some(&rules)));
    }
    let stale = cleanup::remove_stale_runs(PREFIX_TAG);
    if !stale.is_empty() {
        let _ = writeln!(
            std::io::stderr(),
            "minslip run: removed stale shared memory of {} dead run(s)",
            stale.len()
        );
    }
    let prefix = cleanup::run_prefix(PREFIX_TAG, std::process::id(), monotonic_ns());
    // Written first, so iceoryx2's tools can watch the group while it runs.
    let iox2_config = if opts.transport == minslip_rig::TransportKind::Uds {
        Ok(None)
    } else {
        files::write_iceoryx2_config(dir, &prefix, &rules).map(Some)
    };
    // From here every failure is the run's: its report is written whatever happens.
    let g = start_group(opts, stop, show_progress, &prefix, &rules)
        .unwrap_or_else(|e| GroupRun::failed(&e));
    // Whatever happened, the run's shared memory goes (the processes are gone by now).
    let _ = cleanup::remove_dead_nodes(&prefix);
    cleanup::remove_shm_files(&prefix);
    if opts.transport == minslip_rig::TransportKind::Uds {
        cleanup::remove_uds_root(&prefix);
    }
    let mut outcome = g.outcome;
    let stats = gather(&opts.rig, dir, &prefix, &mut outcome);
    let mut r = RunReport::build(
        &opts.rig,
        &opts.scenario.name,
        opts.duration_s,
        &stats,
        &outcome,
    );
    r.prefix = prefix;
    r.notes.extend(opts.notes.iter().cloned());
    match iox2_config {
        Ok(p) => r.files.iceoryx2_config = p.map(|p| p.display().to_string()),
        Err(e) => r.notes.push(format!("not written: {e:#}")),
    }
    let hlog = dir.join(minslip_node::hlog::FILE);
    r.files.hlog = hlog.exists().then(|| hlog.display().to_string());
    r.transport = opts.transport.as_str().to_string();
    r.floor = g
        .floor
        .as_ref()
        .map(|f| FloorReport::of(f, opts.rig.deploy.control_loop.deadline_us));
    r.floor_histogram = g.floor.map(|f| f.histogram);
    r.floor_ratios();
    r.files.logs = opts
        .rig
        .group()
        .into_iter()
        .map(|s| spawn::log_path(dir, s).display().to_string())
        .collect();
    match outcome.view.take() {
        Some(Ok(v)) => r.foxglove = Some(v),
        Some(Err(e)) => r.notes.push(format!("foxglove live view: {e}")),
        None => {}
    }
    let mut traces = None;
    if let Some(rec) = g.recording {
        let log = dir.join(LOG_FILE);
        r.records = rec.records;
        if let Some(why) = &rec.stopped {
            r.notes.push(format!(
                "recording stopped early: {why} ({} records kept, {} not recorded)",
                rec.records, rec.dropped
            ));
        } else if rec.dropped > 0 {
            r.notes.push(format!(
                "recording: {} samples not recorded (the writer fell behind)",
                rec.dropped
            ));
        }
        r.files.log = Some(log.display().to_string());
        let mut account = recording::RecordingReport::of(
            &rec,
            &log,
            &r,
            outcome.launcher_published,
            opts.rig.actuator(),
        );
        // Read back once, whole: what the log holds is what was counted, and the pictures.
        match pictures::read(&log, opts.rig.legs()) {
            Ok(pass) => {
                account.verified = Some(pass.damage.is_empty() && pass.records == rec.records);
                if pass.records != rec.records {
                    r.notes.push(format!(
                        "recording {}: {} records read back of {} written",
                        log.display(),
                        pass.records,
                        rec.records
                    ));
                }
                for d in &pass.damage {
                    r.notes.push(format!("recording {}: {d}", log.display()));
                }
                traces = Some(pass.traces);
            }
            Err(e) => {
                account.verified = Some(false);
                r.notes
                    .push(format!("recording {} not read back: {e}", log.display()));
            }
        }
        r.warnings.extend(account.warnings());
        if r.failure.is_none() {
            r.failure = account.failure();
        }
        r.recording = Some(account);
        if opts.mcap {
            mcap(dir, &outcome, &mut r, &rules);
        }
    }
    // A report that cannot be written (a full disk) is still returned, to be shown.
    if let Err(e) = files::write(dir, &opts.rig, &stats, &mut r, &rules, traces.as_ref()) {
        r.report_error = Some(format!("{e:#}"));
    }
    Ok(r)
}

/// The report of a run refused before it started, for `why`: written as `report.json` under
/// `rules` when that replaces nothing it may not (a directory that holds a run keeps its
/// report), else only returned, to be shown.
fn not_started(opts: &RunOptions, why: &anyhow::Error, rules: Option<&Rules>) -> RunReport {
    let outcome = Outcome {
        failure: Some(format!("{why:#}")),
        ..Outcome::default()
    };
    let mut r = RunReport::build(
        &opts.rig,
        &opts.scenario.name,
        opts.duration_s,
        &Stats::new(),
        &outcome,
    );
    r.transport = opts.transport.as_str().to_string();
    r.report_error = match rules {
        Some(rules) => files::write_json(&opts.report_dir, &mut r, rules)
            .err()
            .map(|e| format!("{e:#}")),
        None => Some(format!(
            "not written into {}: the directory is another run's",
            opts.report_dir.display()
        )),
    };
    r
}

/// Creates what the services write into (their logs, the interval log), then runs the group
/// with its recorder on the run's transport. An error here is a run that could not start.
fn start_group(
    opts: &RunOptions,
    stop: &AtomicBool,
    show_progress: bool,
    prefix: &str,
    rules: &Rules,
) -> Result<GroupRun> {
    let dir = &opts.report_dir;
    let mut spawner = Spawner::new(
        &opts.rig,
        prefix,
        opts.transport,
        dir,
        &opts.rig.group(),
        rules,
    )?;
    // With the floor probes, which run in every other window, the loop's figures are split by
    // window.
    spawner.probe_windows = opts.probe_windows();
    // The actuator side appends its windows to it, every incarnation: made here, once.
    rules.stream(&dir.join(minslip_node::hlog::FILE))?;
    on_transport!(
        opts.transport,
        run_recorded(opts, stop, show_progress, &spawner, rules)
    )
}

/// Writes the run's log as MCAP beside it, with the supervision events; a failure is a note.
fn mcap(dir: &Path, outcome: &Outcome, r: &mut RunReport, rules: &Rules) {
    let log_path = dir.join(LOG_FILE);
    let out = dir.join(MCAP_FILE);
    let written = minslip_record::LogReader::open(&log_path)
        .with_context(|| format!("reading {}", log_path.display()))
        .and_then(|(header, _)| {
            let anchor = header.wall_anchor;
            let events = outcome
                .supervision
                .events
                .iter()
                .map(|e| {
                    let at = outcome.start_ns as i64 + (e.at_s * 1e9) as i64;
                    minslip_foxglove_bridge::export::Event {
                        unix_ns: anchor.map_or(0, |a| a.unix_of(at.max(0) as u64)),
                        error: e.event.is_error(),
                        name: e.service.clone(),
                        message: format!("{}: {}", e.event, e.detail),
                    }
                })
                .collect::<Vec<_>>();
            crate::replay::mcap::write(&log_path, &out, &events, &rules.clone().input(&log_path))
        });
    match written {
        Ok(_) => r.files.mcap = Some(out.display().to_string()),
        Err(e) => r.notes.push(format!("mcap not written: {e:#}")),
    }
}

/// The statistics of every member; a missing or unreadable file, or one another run wrote,
/// is a note (and a failure of the run, unless the run already failed for a reason that
/// explains it).
fn gather(rig: &Rig, dir: &Path, prefix: &str, o: &mut Outcome) -> Stats {
    let mut stats = Stats::new();
    for id in rig.group() {
        let read = ServiceStats::read(dir, id)
            .map_err(anyhow::Error::from)
            .and_then(|s| {
                if s.group == prefix {
                    Ok(s)
                } else {
                    bail!(
                        "{} is of another run (group {}), not this one's",
                        ServiceStats::path(dir, id).display(),
                        s.group
                    )
                }
            });
        match read {
            Ok(s) => {
                stats.insert(id, s);
            }
            // Given up on during the run (said in the supervision events): no statistics to
            // miss; what it counted came with its heartbeats.
            Err(_) if o.retired.contains(&id) => {}
            Err(e) => {
                let full = minslip_outfile::free_bytes(dir)
                    .filter(|&f| f < 1 << 20)
                    .map(|f| {
                        format!(
                            " (its file system has {f} bytes free: the service could not write them)"
                        )
                    })
                    .unwrap_or_default();
                // The error names the file and the OS error once.
                let why = format!(
                    "service {id} left no statistics: {e:#}{full}; its log: {}",
                    crate::group::spawn::log_tail(&spawn::log_path(dir, id))
                );
                if o.failure.is_none() {
                    o.failure = Some(why);
                }
            }
        }
    }
    stats
}

/// What a group run gives the report.
struct GroupRun {
    outcome: Outcome,
    floor: Option<floor::Floor>,
    recording: Option<minslip_record::RecordOutcome>,
}

impl GroupRun {
    /// A run that could not start, for `e`.
    fn failed(e: &anyhow::Error) -> Self {
        Self {
            outcome: Outcome {
                failure: Some(format!("the run could not start: {e:#}")),
                ..Outcome::default()
            },
            floor: None,
            recording: None,
        }
    }
}

/// The group run with its recorder (when recording) on transport `T`; the recorder is stopped
/// whatever the group did.
fn run_recorded<T: Connect>(
    opts: &RunOptions,
    stop: &AtomicBool,
    show_progress: bool,
    spawner: &Spawner,
    rules: &Rules,
) -> Result<GroupRun> {
    let rec = if opts.record {
        let header = log_header(opts, &spawner.prefix)?;
        let spare = opts.rig.deploy.processes.spare_cpus(rt::cpus_online());
        let p = spawner.prefix.clone();
        let log = opts.report_dir.join(LOG_FILE);
        Some(
            Recorder::start(
                &log,
                &header,
                &spare,
                (opts.record_max_mb * 1e6) as u64,
                rules,
                move || T::connect("minslip-recorder", &p),
            )
            .with_context(|| format!("starting the recorder of {}", log.display()))?,
        )
    } else {
        None
    };
    let g = T::connect("minslip-launcher", &spawner.prefix)
        .map_err(anyhow::Error::from)
        .and_then(|t| run_group(&t, opts, stop, show_progress, spawner, rules));
    let recording = rec.map(Recorder::stop).transpose();
    let (mut outcome, floor) = g?;
    let recording = match recording {
        Ok(r) => r,
        Err(e) => {
            if outcome.failure.is_none() {
                outcome.failure = Some(format!("the recorder failed: {e}"));
            }
            None
        }
    };
    Ok(GroupRun {
        outcome,
        floor,
        recording,
    })
}

/// Starts the group, plays the scenario, supervises, stops it. A failure during the run is
/// the outcome's, not an error: the report is still written.
fn run_group<T: Connect>(
    t: &T,
    opts: &RunOptions,
    stop: &AtomicBool,
    show_progress: bool,
    spawner: &Spawner,
    rules: &Rules,
) -> Result<(Outcome, Option<floor::Floor>)> {
    let rig = &opts.rig;
    let mut status = t.subscriber::<Status>()?;
    let sv = rig.deploy.supervision;
    let timeout_ns = |id| rig.heartbeat_timeout_ns_of(id);
    let mut sup = Supervisor::start(spawner.clone(), &rig.group(), sv, timeout_ns)?;
    let mut outcome = Outcome::default();
    if let Err(e) = sup.wait_ready(&mut status, stop) {
        outcome.interrupted = stop.load(Ordering::SeqCst);
        outcome.failure = Some(format!("{e:#}"));
        sup.stop();
        outcome.supervision = std::mem::take(&mut sup.report);
        return Ok((outcome, None));
    }
    // Start the loop 20 ms from now; play the scenario against the same origin.
    let start_ns = monotonic_ns() + 20_000_000;
    outcome.start_ns = start_ns;
    let view = opts.foxglove.as_ref().map(|listen| {
        crate::onboard::foxglove::spawn(
            listen,
            &spawner.prefix,
            opts.transport,
            &spawner.snapshot,
            &rig.deploy.processes.spare_cpus(rt::cpus_online()),
            &opts.report_dir,
            rules,
            &opts.foxglove_limits,
        )
    });
    let probes = match opts.probe_windows() {
        Some(w) => Some(Probes::start(rig, &w, start_ns)?),
        None => None,
    };
    let mut player = Player {
        t,
        opts,
        stop,
        show_progress,
        start_ns,
    };
    let played = player.play(&mut sup, &mut status, &mut outcome);
    sup.stop();
    outcome.view = view.map(|v| v.and_then(|v| v.stop()).map_err(|e| format!("{e:#}")));
    // The loop ran: what goes wrong from here is the run's failure, in its report.
    let failure = match played {
        Ok(f) => f.map(|f| f.message),
        Err(e) => Some(format!("the launcher's loop failed: {e:#}")),
    };
    let ok = failure.is_none() && !outcome.interrupted;
    let floor = match probes.map(|p| p.finish(ok)).transpose() {
        Ok(f) => f.flatten(),
        Err(e) => {
            outcome
                .failure
                .get_or_insert_with(|| format!("the floor probes failed: {e:#}"));
            None
        }
    };
    if failure.is_some() {
        outcome.failure = failure;
    }
    outcome.retired = sup.retired();
    outcome.dead = sup
        .members()
        .iter()
        .filter(|m| !m.dead.is_empty())
        .map(|m| (m.id, m.dead.clone()))
        .collect();
    outcome.supervision = std::mem::take(&mut sup.report);
    Ok((outcome, floor))
}

/// The group's members' names, for messages.
pub fn names(services: &[ServiceId]) -> String {
    services
        .iter()
        .map(|s| s.name())
        .collect::<Vec<_>>()
        .join(", ")
}
