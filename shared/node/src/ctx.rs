//! How a service process runs: which service it is, its stop flag, where it reports, and the
//! real-time placement it asked for and got.

use minslip_messages::ServiceId;
use minslip_transport::rt;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// A stop flag set by SIGINT/SIGTERM (installed once per process).
pub fn stop_flag() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    // A second install (e.g. several services in one test process) is not an error here: the
    // caller's flag then only moves by hand.
    let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
    flag
}

/// What placement a process actually got.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// CPUs it is pinned to (empty: any).
    pub cpus: Vec<usize>,
    /// Scheduling policy in force ("fifo" or "other").
    pub sched: String,
    /// SCHED_FIFO priority (0 when not FIFO).
    pub priority: i32,
    /// Whether memory is locked.
    pub mlocked: bool,
    /// What could not be applied, and the fall-back taken.
    pub warnings: Vec<String>,
}

/// Pins to `cpus` (those this machine has), switches to SCHED_FIFO at `fifo_priority` if
/// given, locks memory if `lock_memory` is given (`Some(true)`: every page at once, `Some(false)`:
/// the pages it touches, see [`rt::lock_memory`]); anything not permitted becomes a warning and
/// a fall-back.
pub fn apply_placement(
    cpus: &[usize],
    fifo_priority: Option<i32>,
    lock_memory: Option<bool>,
) -> Placement {
    let mut p = Placement::default();
    let online = rt::cpus_online();
    let usable: Vec<usize> = cpus.iter().copied().filter(|c| *c < online).collect();
    if usable.len() < cpus.len() {
        p.warnings.push(format!(
            "cpus {cpus:?} asked, this machine has {online}: using {usable:?}"
        ));
    }
    match rt::set_affinity(&usable) {
        Ok(()) => p.cpus = usable,
        Err(e) => p.warnings.push(format!(
            "cannot pin to cpus {usable:?} ({e}): running on any cpu"
        )),
    }
    if let Some(prio) = fifo_priority {
        match rt::set_fifo(prio) {
            Ok(()) => p.priority = prio,
            Err(e) => p.warnings.push(format!(
                "cannot use SCHED_FIFO priority {prio} ({e}): falling back to SCHED_OTHER"
            )),
        }
    }
    p.sched = rt::current_policy().to_string();
    if let Some(all_pages) = lock_memory {
        match rt::lock_memory(all_pages) {
            Ok(()) => p.mlocked = true,
            Err(e) => p.warnings.push(format!(
                "cannot lock memory ({e}): page faults may add latency"
            )),
        }
    }
    p
}

/// How a service process is run: which service, the stop flag, where it reports.
#[derive(Debug, Clone)]
pub struct ServiceCtx {
    /// Which service this process is.
    pub service: ServiceId,
    /// Set to stop the loop.
    pub stop: Arc<AtomicBool>,
    /// Run directory for statistics.
    pub report_dir: PathBuf,
    /// Placement applied so far (reported in the statistics): CPUs and locked memory from the
    /// process's start, SCHED_FIFO from [`ServiceCtx::enter_loop`].
    pub placement: Arc<Mutex<Placement>>,
    /// SCHED_FIFO priority the loop runs at (None: SCHED_OTHER).
    pub fifo_priority: Option<i32>,
    /// Start the loop without waiting for a launcher's START (onboard units; the actuator
    /// emulator arms its tick at once).
    pub autostart: bool,
    /// The actuator side writes its status windows to `<report_dir>/latency.hlog`.
    pub interval_log: bool,
    /// The group it runs in (its iceoryx2 prefix; empty in-process), written into its
    /// statistics so a reader never takes another run's for this one's.
    pub group: String,
    /// The actuator side files its figures under probe-on and probe-off windows (a run with
    /// the floor probes).
    pub probe_windows: Option<crate::windows::ProbeWindows>,
}

impl ServiceCtx {
    /// A context for `service` reporting into the temporary directory, nothing applied yet.
    pub fn new(service: ServiceId) -> Self {
        Self {
            service,
            stop: Arc::new(AtomicBool::new(false)),
            report_dir: std::env::temp_dir(),
            placement: Arc::default(),
            fifo_priority: None,
            autostart: false,
            interval_log: false,
            group: String::new(),
            probe_windows: None,
        }
    }

    /// The interval log of an actuator side, when asked for (started before the loop: it
    /// allocates). A log that cannot start is a warning, never a failure of the service.
    pub fn interval_log(&self) -> Option<crate::hlog::IntervalLog> {
        if !self.interval_log {
            return None;
        }
        crate::hlog::IntervalLog::start(&self.report_dir.join(crate::hlog::FILE)).ok()
    }

    /// Whether the service should stop.
    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// The placement in force.
    pub fn placement(&self) -> Placement {
        self.placement
            .lock()
            .map(|p| p.clone())
            .unwrap_or_else(|e| e.into_inner().clone())
    }

    /// Every loop calls this once set up, just before its READY beat: it takes the SCHED_FIFO
    /// priority, sets the thread's timer slack to nothing and starts counting the loop
    /// thread's heap allocations. Start-up (loading,
    /// opening ports, faulting in locked memory, allocating) runs at the default policy, so a
    /// service started or restarted beside a running loop cannot starve the loop's services
    /// of its priority on their shared core. A refusal becomes a warning (stderr and the
    /// statistics) and the loop runs SCHED_OTHER.
    pub fn enter_loop(&self) {
        crate::alloc::start_counting();
        // Timed waits end at their deadline (the emulator sleeps until each tick is due).
        let _ = rt::no_timer_slack();
        let Some(prio) = self.fifo_priority else {
            return;
        };
        let mut p = match self.placement.lock() {
            Ok(p) => p,
            Err(e) => e.into_inner(),
        };
        match rt::set_fifo(prio) {
            Ok(()) => p.priority = prio,
            Err(e) => {
                let w = format!(
                    "cannot use SCHED_FIFO priority {prio} ({e}): falling back to SCHED_OTHER"
                );
                let _ = writeln!(std::io::stderr(), "minslip service: warning: {w}");
                p.warnings.push(w);
            }
        }
        p.sched = rt::current_policy().to_string();
    }
}
