//! What every service process shares: the stop flag, real-time placement with a warning and
//! fall-back when not permitted, the heartbeat, and the statistics file each writes at stop.

use crate::{Clock, Publish, Transport, TransportError, rt};
use hdrhistogram::Histogram;
use hdrhistogram::serialization::{Deserializer, Serializer, V2Serializer};
use minslip_messages::loop_status::{LoopStatus, Quantiles};
use minslip_messages::status::{self, Status};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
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
/// given, locks memory if `lock_memory`; anything not permitted becomes a warning and a
/// fall-back.
pub fn apply_placement(cpus: &[usize], fifo_priority: Option<i32>, lock_memory: bool) -> Placement {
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
    if lock_memory {
        match rt::lock_memory() {
            Ok(()) => p.mlocked = true,
            Err(e) => p.warnings.push(format!(
                "cannot lock memory ({e}): page faults may add latency"
            )),
        }
    }
    p
}

/// `N` empty latency histograms (start-up only: they allocate).
pub fn new_histograms<const N: usize>() -> Result<[Histogram<u64>; N], ServiceError> {
    let v = (0..N)
        .map(|_| new_histogram())
        .collect::<Result<Vec<_>, _>>()?;
    v.try_into()
        .map_err(|_| ServiceError::Setup("histogram array".into()))
}

/// Reads every datagram waiting on the non-blocking `sock` into `buf` and hands each to `f`
/// with its sender, until none is left (the socket's descriptor is level-triggered in the
/// caller's epoll). An ICMP "port unreachable" left by an earlier send to a peer that is not
/// listening yet is skipped.
pub fn drain_udp(
    sock: &std::net::UdpSocket,
    buf: &mut [u8],
    mut f: impl FnMut(&[u8], std::net::SocketAddr) -> Result<(), ServiceError>,
) -> Result<(), ServiceError> {
    use std::io::ErrorKind;
    loop {
        match sock.recv_from(buf) {
            Ok((len, from)) => f(&buf[..len], from)?,
            Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
            Err(e) if e.kind() == ErrorKind::ConnectionRefused => {}
            Err(e) => {
                return Err(ServiceError::Os {
                    what: "udp recv",
                    source: e,
                });
            }
        }
    }
}

/// The loop's latency over the current window, for [`LoopStatus`] (histograms reset, not
/// reallocated, every window).
#[derive(Debug)]
pub struct LoopWindow {
    /// End to end.
    pub e2e: Histogram<u64>,
    /// Per hop, [`minslip_messages::loop_status::HOP_NAMES`] order.
    pub hops: [Histogram<u64>; 6],
    start_ns: u64,
}

impl LoopWindow {
    /// An empty window starting at `now_ns`.
    pub fn new(now_ns: u64) -> Result<Self, ServiceError> {
        Ok(Self {
            e2e: new_histogram()?,
            hops: new_histograms()?,
            start_ns: now_ns,
        })
    }

    /// Records the five hops of setpoints stamped `stamps`, received by the actuator side at
    /// `now_ns`, into the run's histograms `run` and this window (missing or out-of-order
    /// stamps are skipped).
    pub fn record_hops(
        &mut self,
        run: &mut [Histogram<u64>; 5],
        stamps: &minslip_messages::Stamps,
        now_ns: u64,
    ) {
        for ((h, wh), v) in run.iter_mut().zip(&mut self.hops).zip(stamps.hops(now_ns)) {
            if let Some(v) = v {
                let _ = h.record(v.max(1));
                let _ = wh.record(v.max(1));
            }
        }
    }

    /// Whether the window is over at `now_ns`.
    pub fn due(&self, now_ns: u64) -> bool {
        now_ns >= self.start_ns + LoopStatus::PERIOD_NS
    }

    /// Writes the window's percentiles into `out` and starts the next window.
    pub fn close(&mut self, now_ns: u64, out: &mut LoopStatus) {
        let q = |h: &Histogram<u64>| {
            if h.is_empty() {
                return Quantiles::default();
            }
            Quantiles {
                count: h.len(),
                p50_ns: h.value_at_quantile(0.5),
                p99_ns: h.value_at_quantile(0.99),
                p999_ns: h.value_at_quantile(0.999),
                max_ns: h.max(),
            }
        };
        out.now_ns = now_ns;
        out.window_ns = now_ns.saturating_sub(self.start_ns);
        out.e2e_ns = q(&self.e2e);
        for (o, h) in out.hop_ns.iter_mut().zip(&self.hops) {
            *o = q(h);
        }
        self.e2e.reset();
        for h in &mut self.hops {
            h.reset();
        }
        self.start_ns = now_ns;
    }
}

/// Publishes the service's heartbeat.
#[derive(Debug)]
pub struct Heartbeat<P> {
    publisher: P,
    index: u32,
    beats: u64,
}

impl<P: Publish<Status>> Heartbeat<P> {
    /// A heartbeat for service `index`.
    pub fn new<T: Transport<Publisher<Status> = P>>(
        t: &T,
        index: u32,
    ) -> Result<Self, TransportError> {
        Ok(Self {
            publisher: t.publisher::<Status>()?,
            index,
            beats: 0,
        })
    }

    /// Sends one beat.
    pub fn beat(
        &mut self,
        clock: &impl Clock,
        state: u32,
        processed: u64,
        last_seq: u64,
    ) -> Result<(), TransportError> {
        self.beats += 1;
        let (index, beats) = (self.index, self.beats);
        let now = clock.now_ns();
        self.publisher.publish_with(|s| {
            *s = Status {
                service: index,
                state,
                pid: std::process::id(),
                _pad: 0,
                heartbeat: beats,
                now_ns: now,
                processed,
                last_seq,
            };
        })
    }

    /// Sends the READY beat.
    pub fn ready(&mut self, clock: &impl Clock) -> Result<(), TransportError> {
        self.beat(clock, status::state::READY, 0, 0)
    }
}

/// Why statistics could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum StatsError {
    /// File IO.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Encoding or decoding.
    #[error("{path}: {reason}")]
    Format {
        /// File.
        path: PathBuf,
        /// Cause.
        reason: String,
    },
}

/// A latency histogram of nanoseconds: 1 ns to 10 s at 3 significant digits, allocated once
/// at start-up (recording never allocates).
pub fn new_histogram() -> Result<Histogram<u64>, ServiceError> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3)
        .map_err(|e| ServiceError::Setup(format!("histogram: {e}")))
}

/// Everything one service reports at stop.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ServiceStats {
    /// Service name.
    pub service: String,
    /// Process id.
    pub pid: u32,
    /// Placement it ran with.
    pub placement: Placement,
    /// Counters.
    pub counters: BTreeMap<String, u64>,
    /// Scalar values.
    pub values: BTreeMap<String, f64>,
    /// Per-leg or other arrays.
    pub arrays: BTreeMap<String, Vec<f64>>,
    /// Histograms, V2-serialized.
    pub histograms: BTreeMap<String, Vec<u8>>,
    /// Free-text notes (last errors, fall-backs).
    pub notes: Vec<String>,
}

impl ServiceStats {
    /// Empty statistics of `service`, this process, with the placement in force.
    pub fn new(service: &str, ctx: &ServiceCtx) -> Self {
        Self {
            service: service.into(),
            pid: std::process::id(),
            placement: ctx.placement(),
            ..Default::default()
        }
    }

    /// The actuator side's loop histograms, under the keys the launcher's report reads:
    /// `e2e`, `chain`, `hop.<topic>` in [`minslip_messages::HOPS`] order, `jitter`.
    pub fn add_loop_histograms(
        &mut self,
        e2e: &Histogram<u64>,
        chain: &Histogram<u64>,
        hops: &[Histogram<u64>; 5],
        jitter: &Histogram<u64>,
    ) {
        self.add_histogram("e2e", e2e);
        self.add_histogram("chain", chain);
        for (name, h) in minslip_messages::HOPS.iter().zip(hops) {
            self.add_histogram(&format!("hop.{name}"), h);
        }
        self.add_histogram("jitter", jitter);
    }

    /// Adds counters by name.
    pub fn add_counters(&mut self, counters: &[(&str, u64)]) {
        for (k, v) in counters {
            self.counters.insert((*k).to_string(), *v);
        }
    }

    /// Adds a histogram.
    pub fn add_histogram(&mut self, name: &str, h: &Histogram<u64>) {
        let mut buf = Vec::new();
        if V2Serializer::new().serialize(h, &mut buf).is_ok() {
            self.histograms.insert(name.to_string(), buf);
        }
    }

    /// Decodes a histogram.
    pub fn histogram(&self, name: &str) -> Option<Histogram<u64>> {
        let bytes = self.histograms.get(name)?;
        Deserializer::new().deserialize(&mut bytes.as_slice()).ok()
    }

    /// File name of a service's statistics in the run directory.
    pub fn path(dir: &Path, service: &str) -> PathBuf {
        dir.join(format!("{service}.stats"))
    }

    /// Writes to `<dir>/<service>.stats` (atomically: temp file then rename).
    pub fn write(&self, dir: &Path) -> Result<PathBuf, StatsError> {
        let path = Self::path(dir, &self.service);
        let bytes =
            bincode::serde::encode_to_vec(self, bincode::config::standard()).map_err(|e| {
                StatsError::Format {
                    path: path.clone(),
                    reason: e.to_string(),
                }
            })?;
        let tmp = path.with_extension("stats.tmp");
        std::fs::write(&tmp, bytes).map_err(|source| StatsError::Io {
            path: tmp.clone(),
            source,
        })?;
        std::fs::rename(&tmp, &path).map_err(|source| StatsError::Io {
            path: path.clone(),
            source,
        })?;
        Ok(path)
    }

    /// Reads `<dir>/<service>.stats`.
    pub fn read(dir: &Path, service: &str) -> Result<Self, StatsError> {
        let path = Self::path(dir, service);
        let bytes = std::fs::read(&path).map_err(|source| StatsError::Io {
            path: path.clone(),
            source,
        })?;
        let (s, _) = bincode::serde::decode_from_slice(&bytes, bincode::config::standard())
            .map_err(|e| StatsError::Format {
                path: path.clone(),
                reason: e.to_string(),
            })?;
        Ok(s)
    }
}

/// How a service process is run: its index in the group, the stop flag, where it reports.
#[derive(Debug, Clone, Default)]
pub struct ServiceCtx {
    /// Index in [`minslip_messages`]' service list order (the launcher's).
    pub index: u32,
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
}

impl ServiceCtx {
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
    /// priority. Start-up (loading, opening ports, faulting in locked memory, allocating) runs
    /// at the default policy, so a service started or restarted beside a running loop cannot
    /// starve the loop's services of its priority on their shared core. A refusal becomes a
    /// warning (stderr and the statistics) and the loop runs SCHED_OTHER.
    pub fn enter_loop(&self) {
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

/// Why a service stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// Transport failure.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// OS call failure.
    #[error("{what}: {source}")]
    Os {
        /// What was attempted.
        what: &'static str,
        /// Cause.
        source: std::io::Error,
    },
    /// Set-up failure (emulator, histogram, ...).
    #[error("{0}")]
    Setup(String),
}

/// Heartbeat period, ns.
pub const HEARTBEAT_NS: u64 = 10_000_000;

/// How long a service blocks waiting for input before it looks at its stop flag, faults and
/// heartbeat.
pub const WAIT: std::time::Duration = std::time::Duration::from_millis(5);

/// Applies the faults the launcher injects (scenario `[[faults]]`): the delay fault itself
/// (this service sleeps before publishing), the others are handed to the caller.
#[derive(Debug)]
pub struct Injector<S> {
    sub: S,
    index: u32,
    seen: u64,
    delay_left: u32,
    delay: std::time::Duration,
    /// Samples delayed so far.
    pub delayed: u64,
}

impl<S: crate::Subscribe<minslip_messages::fault::Fault>> Injector<S> {
    /// An injector for service `index`; faults already published before it started (the
    /// topic keeps the last one for late joiners) are ignored, so a restarted service does
    /// not re-apply them.
    pub fn new(mut sub: S, index: u32) -> Result<Self, TransportError> {
        let mut seen = 0;
        while let Some(f) = sub.try_recv()? {
            seen = seen.max(f.fault_id);
        }
        Ok(Self {
            sub,
            index,
            seen,
            delay_left: 0,
            delay: std::time::Duration::ZERO,
            delayed: 0,
        })
    }

    /// Takes new faults: applies a delay aimed at this service, returns the others.
    pub fn poll(&mut self) -> Result<Option<minslip_messages::fault::Fault>, TransportError> {
        use minslip_messages::fault::kind;
        while let Some(f) = self.sub.try_recv()? {
            if f.fault_id <= self.seen {
                continue;
            }
            self.seen = f.fault_id;
            if f.kind == kind::DELAY {
                if f.target == self.index {
                    self.delay_left = f.count;
                    self.delay = std::time::Duration::from_secs_f64(f.value.max(0.0) / 1e6);
                }
                continue;
            }
            return Ok(Some(f));
        }
        Ok(None)
    }

    /// Call before publishing a sample: sleeps while a delay fault is in force.
    pub fn before_publish(&mut self) {
        if self.delay_left > 0 {
            self.delay_left -= 1;
            self.delayed += 1;
            std::thread::sleep(self.delay);
        }
    }
}

/// The logic of one stage of the chain: one input that wakes it, one output per input.
pub trait StageLogic<In, Out> {
    /// Called before each input is read: poll side inputs here.
    fn before_input(&mut self) -> Result<(), TransportError> {
        Ok(())
    }

    /// Turns one input, received at `now_ns`, into the output to publish.
    fn on_input(&mut self, input: &In, now_ns: u64, out: &mut Out);
}

/// What the stage loop measured.
#[derive(Debug)]
pub struct StageStats {
    /// Inputs handled (each published one output).
    pub processed: u64,
    /// Samples delayed by an injected fault.
    pub delayed: u64,
    /// Receive -> publish time per sample, ns.
    pub busy: Histogram<u64>,
}

/// Runs a stage until stopped: blocks on its input, reads every pending sample in place,
/// publishes one output per input (stamped with this stage's receive and publish times),
/// applies injected delays, and beats its heartbeat. Allocation-free per sample.
pub fn run_stage<T, C, In, Out, L>(
    t: &T,
    clock: &C,
    ctx: &ServiceCtx,
    stage: minslip_messages::Stage,
    logic: &mut L,
) -> Result<StageStats, ServiceError>
where
    T: Transport,
    C: Clock,
    In: crate::Topic + minslip_messages::LoopSample,
    Out: crate::Topic + minslip_messages::LoopSample,
    L: StageLogic<In, Out>,
{
    use crate::Subscribe;
    let mut sub = t.subscriber::<In>()?;
    let mut publ = t.publisher::<Out>()?;
    let mut hb = Heartbeat::new(t, ctx.index)?;
    let mut faults = Injector::new(
        t.side_subscriber::<minslip_messages::fault::Fault>()?,
        ctx.index,
    )?;
    let mut stats = StageStats {
        processed: 0,
        delayed: 0,
        busy: new_histogram()?,
    };
    ctx.enter_loop();
    hb.ready(clock)?;
    let mut next_beat = clock.now_ns() + HEARTBEAT_NS;
    let mut out = Out::default();
    let mut last_seq = 0;
    while !ctx.stopping() {
        sub.wait(WAIT)?;
        let _ = faults.poll()?;
        loop {
            logic.before_input()?;
            let got = sub.recv_with(|i| {
                let now = clock.now_ns();
                // Every output starts blank: what the logic does not write is zero, never a
                // left-over of the previous sample (replays must see the same bytes).
                out = Out::default();
                logic.on_input(i, now, &mut out);
                *out.stamps_mut().recv_mut(stage) = now;
            })?;
            if got.is_none() {
                break;
            }
            faults.before_publish();
            publ.publish_with(|o| {
                *o = out;
                *o.stamps_mut().pub_mut(stage) = clock.now_ns();
            })?;
            let recv = *out.stamps_mut().recv_mut(stage);
            let _ = stats
                .busy
                .record(clock.now_ns().saturating_sub(recv).max(1));
            stats.processed += 1;
            last_seq = out.seq();
        }
        let now = clock.now_ns();
        if now >= next_beat {
            hb.beat(
                clock,
                minslip_messages::status::state::RUNNING,
                stats.processed,
                last_seq,
            )?;
            next_beat = now + HEARTBEAT_NS;
        }
    }
    stats.delayed = faults.delayed;
    Ok(stats)
}

impl StageStats {
    /// Puts the common figures into the service's statistics.
    pub fn into_stats(self, service: &str, ctx: &ServiceCtx, processed_key: &str) -> ServiceStats {
        let mut st = ServiceStats::new(service, ctx);
        st.add_counters(&[
            (processed_key, self.processed),
            ("delayed_by_fault", self.delayed),
        ]);
        st.add_histogram("busy", &self.busy);
        st
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hops_go_into_the_run_and_the_window_and_missing_stamps_are_skipped() {
        let mut w = LoopWindow::new(0).unwrap_or_else(|e| panic!("{e}"));
        let mut run = new_histograms::<5>().unwrap_or_else(|e| panic!("{e}"));
        let stamps = minslip_messages::Stamps {
            tick_ns: 1_000,
            emulator_pub_ns: 2_000,
            ingest_recv_ns: 9_000,
            ingest_pub_ns: 10_000,
            // The estimator's receive stamp is missing: hop 1 is not recorded.
            estimator_recv_ns: 0,
            estimator_pub_ns: 20_000,
            solver_recv_ns: 26_000,
            solver_pub_ns: 30_000,
            trajectory_recv_ns: 34_000,
            trajectory_pub_ns: 40_000,
        };
        w.record_hops(&mut run, &stamps, 45_000);
        let counts: Vec<u64> = run.iter().map(|h| h.len()).collect();
        assert_eq!(counts, [1, 0, 1, 1, 1]);
        let window: Vec<u64> = w.hops[..5].iter().map(|h| h.len()).collect();
        assert_eq!(window, counts);
        assert!(run[0].equivalent(run[0].max(), 7_000));
        assert!(run[4].equivalent(run[4].max(), 5_000));
        // The window's sixth slot (the wire) is not a loop hop.
        assert!(w.hops[5].is_empty());
    }
}
