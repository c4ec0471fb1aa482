//! The loop's latency over time as an HdrHistogram interval log (`latency.hlog`, the format
//! of Java's `HistogramLogWriter`: one line per status window and tag, the histogram V2
//! encoded and compressed), so HistogramLogAnalyzer or python-hdrh load a run's windows.
//!
//! The loop thread only copies each closed window into a slot taken from a small pool made at
//! start-up (reset and add: no allocation) and hands it over a bounded channel; a writer
//! thread at the default policy encodes and appends it, then returns the slot. When the
//! writer falls behind, the window is dropped and counted, never waited for.
//!
//! The writer stops (and says why) before the log would take the space kept free for the
//! run's statistics and report ([`minslip_outfile::RESERVE_BYTES`]).
//!
//! Tags: `e2e`, one per hop ([`Hop::name`]), `chain` and `jitter` (the tick's lateness);
//! in a run with probe windows ([`crate::windows`]) each tag ends in the kind of the
//! interval's ticks (`e2e.probes_on`, `e2e.probes_off`, `e2e.warmup`, `e2e.switch`,
//! `e2e.after`): the
//! status window closes whenever the kind changes, so no interval mixes two. Values (and the
//! `Interval_Max` column) in nanoseconds. Timestamps are seconds since `BaseTime`, the loop's tick 0; a
//! restarted incarnation appends to the same file against the same tick 0.

use crate::accounting::LoopWindow;
use crate::stats::{new_histogram, new_histograms};
use crate::windows::TickKind;
use crossbeam::channel::{Receiver, Sender, TrySendError, bounded};
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::{CreationError, Histogram};
use minslip_messages::Hop;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime};

/// The file's name in a report directory.
pub const FILE: &str = "latency.hlog";

/// Windows in flight to the writer at most.
const SLOTS: usize = 4;

/// One closed window.
struct Slot {
    start_ns: u64,
    end_ns: u64,
    kind: Option<TickKind>,
    e2e: Histogram<u64>,
    hops: [Histogram<u64>; Hop::COUNT],
    chain: Histogram<u64>,
    jitter: Histogram<u64>,
}

/// What the writer did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct HlogOutcome {
    /// Windows written.
    pub intervals: u64,
    /// Why writing stopped, if it did (the path and the OS error).
    pub error: Option<String>,
}

/// The interval log of one actuator-side process.
pub struct IntervalLog {
    free: Receiver<Box<Slot>>,
    full: Option<Sender<Box<Slot>>>,
    origin_ns: Arc<AtomicU64>,
    writer: Option<JoinHandle<HlogOutcome>>,
    /// Windows dropped because the writer was behind.
    pub dropped: u64,
}

impl std::fmt::Debug for IntervalLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("IntervalLog")
            .field("dropped", &self.dropped)
            .finish_non_exhaustive()
    }
}

/// Wall-clock time of monotonic instant `mono_ns`.
fn wall_of(mono_ns: u64) -> SystemTime {
    let unix_ns = minslip_transport::clock::WallAnchor::now().unix_of(mono_ns);
    SystemTime::UNIX_EPOCH + Duration::from_nanos(unix_ns)
}

impl IntervalLog {
    /// Opens `path` for appending (a new file gets the headers) and starts the writer; the
    /// pool is allocated here, before the loop.
    pub fn start(path: &Path) -> Result<Self, CreationError> {
        let (free_tx, free) = bounded::<Box<Slot>>(SLOTS);
        let (full, full_rx) = bounded::<Box<Slot>>(SLOTS);
        for _ in 0..SLOTS {
            let slot = Box::new(Slot {
                start_ns: 0,
                end_ns: 0,
                kind: None,
                e2e: new_histogram()?,
                hops: new_histograms()?,
                chain: new_histogram()?,
                jitter: new_histogram()?,
            });
            // The channel holds SLOTS: this cannot be full.
            let _ = free_tx.try_send(slot);
        }
        let origin_ns = Arc::new(AtomicU64::new(0));
        let origin = origin_ns.clone();
        let path = path.to_path_buf();
        let writer = std::thread::Builder::new()
            .name("minslip-hlog".into())
            .spawn(move || write_all(&path, &origin, &full_rx, &free_tx))
            .ok();
        Ok(Self {
            free,
            full: Some(full),
            origin_ns,
            writer,
            dropped: 0,
        })
    }

    /// The loop's tick 0 (monotonic ns): the intervals' time base.
    pub fn set_origin(&self, origin_ns: u64) {
        self.origin_ns.store(origin_ns, Ordering::Release);
    }

    /// Hands window `w`, ending at `now_ns`, to the writer (called before the window closes).
    pub fn offer(&mut self, w: &LoopWindow, now_ns: u64) {
        let Ok(mut slot) = self.free.try_recv() else {
            self.dropped += 1;
            return;
        };
        slot.start_ns = w.start_ns();
        slot.end_ns = now_ns;
        slot.kind = w.kind;
        // Same bounds: adding never resizes.
        let pairs = std::iter::once((&mut slot.e2e, &w.e2e))
            .chain(slot.hops.iter_mut().zip(&w.hops))
            .chain([(&mut slot.chain, &w.chain), (&mut slot.jitter, &w.jitter)]);
        for (d, s) in pairs {
            d.reset();
            let _ = d.add(s);
        }
        if let Some(full) = &self.full
            && let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = full.try_send(slot)
        {
            self.dropped += 1;
        }
    }

    /// Stops the writer after the windows handed over; what it wrote.
    pub fn finish(mut self) -> HlogOutcome {
        drop(self.full.take());
        self.writer
            .take()
            .and_then(|w| w.join().ok())
            .unwrap_or_else(|| HlogOutcome {
                intervals: 0,
                error: Some("the interval log's writer did not run".into()),
            })
    }
}

/// Finishes `log` (if any), noting in `notes` what went wrong: a write error, windows
/// dropped because the writer was behind.
pub fn finish_into(log: Option<IntervalLog>, notes: &mut Vec<String>) {
    let Some(log) = log else { return };
    let dropped = log.dropped;
    let out = log.finish();
    if let Some(e) = out.error {
        notes.push(format!(
            "interval log: {e} ({} intervals written)",
            out.intervals
        ));
    }
    if dropped > 0 {
        notes.push(format!(
            "interval log: {dropped} windows dropped (its writer fell behind)"
        ));
    }
}

fn write_all(
    path: &PathBuf,
    origin: &AtomicU64,
    full: &Receiver<Box<Slot>>,
    free: &Sender<Box<Slot>>,
) -> HlogOutcome {
    let mut out = HlogOutcome::default();
    let fresh = std::fs::metadata(path).map_or(true, |m| m.len() == 0);
    let opened = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path);
    let mut file = match opened {
        Ok(f) => Some(f),
        Err(e) => {
            out.error = Some(format!("{}: {e}", path.display()));
            None
        }
    };
    let mut serializer = V2DeflateSerializer::new();
    let mut sink = Vec::new();
    let mut base_ns = None;
    while let Ok(slot) = full.recv() {
        let o = origin.load(Ordering::Acquire);
        // Windows before tick 0 (the wait for START) are not the loop's; after an error
        // the windows are only taken back, so the loop never sees a full channel.
        let Some(f) = file.as_mut().filter(|_| o != 0 && slot.end_ns > o) else {
            let _ = free.try_send(slot);
            continue;
        };
        let base = *base_ns.get_or_insert(o);
        sink.clear();
        let res = encode(
            &slot,
            base,
            fresh && out.intervals == 0,
            &mut sink,
            &mut serializer,
        );
        let _ = free.try_send(slot);
        // The space kept for the run's statistics and report is not the interval log's.
        let room = minslip_outfile::room_for(path, sink.len() as u64).map_err(|free| {
            format!(
                "its file system has {} KB free, under the {} MB kept for the run's statistics and report: the interval log stopped",
                free / 1024,
                minslip_outfile::RESERVE_BYTES >> 20
            )
        });
        match res
            .and(room)
            .and_then(|()| f.write_all(&sink).map_err(|e| e.to_string()))
        {
            Ok(()) => out.intervals += 1,
            Err(e) => {
                out.error = Some(format!("{}: {e}", path.display()));
                file = None;
            }
        }
    }
    out
}

/// The lines of one window (after the log's headers when `headers`) into `sink`.
fn encode(
    slot: &Slot,
    base_ns: u64,
    headers: bool,
    sink: &mut Vec<u8>,
    serializer: &mut V2DeflateSerializer,
) -> Result<(), String> {
    if headers {
        // As Java's HistogramLogWriter starts a log: version, times, the column legend.
        let wall = wall_of(base_ns);
        sink.extend_from_slice(b"#[Histogram log format version 1.3]\n");
        IntervalLogWriterBuilder::new()
            .add_comment("minslip loop latency: one interval per status window, values in ns")
            .with_start_time(wall)
            .with_base_time(wall)
            .begin_log_with(sink, serializer)
            .map_err(|e| e.to_string())?;
        sink.extend_from_slice(
            b"\"StartTimestamp\",\"Interval_Length\",\"Interval_Max\",\"Interval_Compressed_Histogram\"\n",
        );
    }
    let mut w = IntervalLogWriterBuilder::new()
        .begin_log_with(sink, serializer)
        .map_err(|e| e.to_string())?;
    let from = slot.start_ns.max(base_ns);
    let start = Duration::from_nanos(from - base_ns);
    let len = Duration::from_nanos(slot.end_ns.saturating_sub(from));
    let tagged = std::iter::once(("e2e", &slot.e2e))
        .chain(Hop::ALL.iter().map(|h| h.name()).zip(&slot.hops))
        .chain([("chain", &slot.chain), ("jitter", &slot.jitter)])
        .filter(|(name, h)| *name == "e2e" || !h.is_empty());
    for (name, h) in tagged {
        let tag = tag_of(name, slot.kind);
        w.write_histogram(h, start, len, Tag::new(&tag))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// A line's tag: the histogram's name, and in a run with probe windows the kind of the
/// interval's ticks after a dot (`e2e.probes_on`).
fn tag_of(name: &str, kind: Option<TickKind>) -> String {
    match kind {
        Some(k) => format!("{name}.{}", k.name()),
        None => name.to_string(),
    }
}
