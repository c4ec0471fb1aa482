//! Record: every sample of every loop topic, with the time it was recorded, into a log file,
//! by a thread of the launcher that polls side subscribers (no listener: no publisher of the
//! loop wakes it, so it never sits in the loop's critical path).
//!
//! # Log format (version 1)
//!
//! - 8 bytes magic `MSLOG\0\0\x01`;
//! - `u32` little-endian length, then the [`Header`] encoded with bincode (standard config,
//!   serde): format version, minslip version, rig name and its full TOML text, scenario,
//!   transport, prefix, placement;
//! - records until the end: `u32` little-endian length, then a [`Record`] encoded with bincode:
//!   topic tag ([`TOPICS`] index), CLOCK_MONOTONIC ns when recorded, and the sample's bytes
//!   (the `#[repr(C)]` message as it travelled; every minslip message is plain data).
//!
//! Flush policy: a poller thread copies the samples out every [`POLL`] and hands them over a
//! bounded crossbeam channel to a writer thread, which flushes whenever the channel is empty,
//! so a crash of any service or of the launcher loses at most the last cycle; a record torn by the crash is
//! detected by its length and ignored by the reader, which reads up to the last complete one.

use anyhow::{Context, Result, bail};
use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::fault::Fault;
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::leg_targets::LegTargets;
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::sensor_sample::SensorSample;
use minslip_messages::setpoints::Setpoints;
use minslip_transport::clock::monotonic_ns;
use minslip_transport::{Subscribe, Topic, Transport, rt};
use serde::{Deserialize, Serialize};
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// File magic.
pub const MAGIC: [u8; 8] = *b"MSLOG\0\0\x01";

/// Format version.
pub const VERSION: u32 = 1;

/// Recorded topics, by tag.
pub const TOPICS: [&str; 7] = [
    "raw_frame",
    "sensor_sample",
    "foot_estimate",
    "leg_targets",
    "setpoints",
    "attitude_command",
    "fault",
];

/// Records queued between the poller and the writer at most (about 13 s of the loop).
pub const QUEUE: usize = 65_536;

/// How often the recorder polls (and flushes).
pub const POLL: Duration = Duration::from_millis(2);

/// The log's header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Format version ([`VERSION`]).
    pub version: u32,
    /// minslip version that wrote it.
    pub minslip: String,
    /// Rig name.
    pub rig: String,
    /// The rig's TOML text.
    pub rig_text: String,
    /// Scenario name.
    pub scenario: String,
    /// Transport.
    pub transport: String,
    /// iceoryx2 prefix of the run.
    pub prefix: String,
    /// Placement: (service, cpus, sched, priority).
    pub placement: Vec<(String, Vec<usize>, String, i32)>,
}

/// One recorded sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Index into [`TOPICS`].
    pub topic: u8,
    /// When the recorder read it, ns.
    pub recorded_ns: u64,
    /// The sample's bytes.
    pub payload: Vec<u8>,
}

/// The bytes of a plain-data sample.
pub fn bytes_of<T: Copy>(v: &T) -> &[u8] {
    // SAFETY: minslip messages are #[repr(C)] plain data with explicit padding fields; the
    // slice covers exactly the value and lives no longer than the borrow.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
}

/// A plain-data sample back from its bytes; `None` when the length does not match.
pub fn from_bytes<T: Topic>(b: &[u8]) -> Option<T> {
    if b.len() != std::mem::size_of::<T>() {
        return None;
    }
    // SAFETY: the length matches and every bit pattern is a valid minslip message (integers,
    // floats and arrays of them); read_unaligned copes with the Vec's alignment.
    Some(unsafe { std::ptr::read_unaligned(b.as_ptr().cast::<T>()) })
}

fn encode<S: Serialize>(w: &mut impl Write, v: &S) -> Result<()> {
    let bytes = bincode::serde::encode_to_vec(v, bincode::config::standard())?;
    w.write_all(&(bytes.len() as u32).to_le_bytes())?;
    w.write_all(&bytes)?;
    Ok(())
}

/// A running recorder thread.
#[derive(Debug)]
pub struct Recorder {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<Result<u64>>,
    /// The log file.
    pub path: PathBuf,
}

impl Recorder {
    /// Starts recording into `path`; `open` builds the thread's own transport. The recorder's
    /// threads run on `cpus` (none: anywhere), the CPUs the loop does not use, so copying and
    /// writing the samples never competes with the loop for its core or its cache.
    pub fn start<T, F>(path: &Path, header: Header, cpus: &[usize], open: F) -> Result<Self>
    where
        T: Transport,
        F: FnOnce() -> Result<T> + Send + 'static,
    {
        let file = std::fs::File::create(path).with_context(|| format!("{}", path.display()))?;
        let mut w = BufWriter::new(file);
        w.write_all(&MAGIC)?;
        encode(&mut w, &header)?;
        w.flush()?;
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        // The poller only copies samples out of shared memory; the writer does the file IO, so
        // a slow disk never keeps the subscribers from being drained in time.
        let (tx, rx) = crossbeam::channel::bounded::<Record>(QUEUE);
        let (c1, c2) = (cpus.to_vec(), cpus.to_vec());
        let writer = std::thread::spawn(move || -> Result<u64> {
            // Best effort: a refused pin leaves the thread where the scheduler puts it.
            let _ = rt::set_affinity(&c1);
            let mut n = 0u64;
            while let Ok(r) = rx.recv() {
                encode(&mut w, &r)?;
                n += 1;
                // Flush whenever the queue is empty: at most one poll cycle is ever unwritten.
                if rx.is_empty() {
                    w.flush()?;
                }
            }
            w.flush()?;
            Ok(n)
        });
        let thread = std::thread::spawn(move || -> Result<u64> {
            let _ = rt::set_affinity(&c2);
            let t = open()?;
            let mut subs = (
                t.side_subscriber::<RawFrame>()?,
                t.side_subscriber::<SensorSample>()?,
                t.side_subscriber::<FootEstimate>()?,
                t.side_subscriber::<LegTargets>()?,
                t.side_subscriber::<Setpoints>()?,
                t.side_subscriber::<AttitudeCommand>()?,
                t.side_subscriber::<Fault>()?,
            );
            let _ = ready_tx.send(());
            loop {
                let last = s.load(Ordering::SeqCst);
                drain(&mut subs.0, 0, &tx)?;
                drain(&mut subs.1, 1, &tx)?;
                drain(&mut subs.2, 2, &tx)?;
                drain(&mut subs.3, 3, &tx)?;
                drain(&mut subs.4, 4, &tx)?;
                drain(&mut subs.5, 5, &tx)?;
                drain(&mut subs.6, 6, &tx)?;
                if last {
                    drop(tx);
                    return writer
                        .join()
                        .map_err(|_| anyhow::anyhow!("recorder writer panicked"))?;
                }
                std::thread::sleep(POLL);
            }
        });
        // The subscribers must exist before the loop starts, or its first samples are missed.
        ready_rx
            .recv_timeout(Duration::from_secs(10))
            .context("the recorder did not start")?;
        Ok(Self {
            stop,
            thread,
            path: path.to_path_buf(),
        })
    }

    /// Stops after a last poll; returns the number of records written.
    pub fn stop(self) -> Result<u64> {
        self.stop.store(true, Ordering::SeqCst);
        self.thread
            .join()
            .map_err(|_| anyhow::anyhow!("recorder thread panicked"))?
    }
}

fn drain<T: Topic, S: Subscribe<T>>(
    sub: &mut S,
    tag: u8,
    tx: &crossbeam::channel::Sender<Record>,
) -> Result<()> {
    while let Some(v) = sub.try_recv()? {
        tx.send(Record {
            topic: tag,
            recorded_ns: monotonic_ns(),
            payload: bytes_of(&v).to_vec(),
        })
        .map_err(|_| anyhow::anyhow!("recorder writer stopped"))?;
    }
    Ok(())
}

/// A log read back.
#[derive(Debug, Clone)]
pub struct Log {
    /// Header.
    pub header: Header,
    /// Complete records, in file order.
    pub records: Vec<Record>,
    /// Bytes after the last complete record (a record torn by a crash).
    pub torn_bytes: usize,
}

/// Reads a log, up to its last complete record.
pub fn read(path: &Path) -> Result<Log> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .with_context(|| format!("{}", path.display()))?
        .read_to_end(&mut bytes)?;
    if bytes.len() < 12 || bytes[..8] != MAGIC {
        bail!("{}: not a minslip log (bad magic)", path.display());
    }
    let mut at = 8;
    let next = |at: &mut usize| -> Option<&[u8]> {
        let len = u32::from_le_bytes(bytes.get(*at..*at + 4)?.try_into().ok()?) as usize;
        let body = bytes.get(*at + 4..*at + 4 + len)?;
        *at += 4 + len;
        Some(body)
    };
    let hb = next(&mut at).with_context(|| format!("{}: truncated header", path.display()))?;
    let (header, _): (Header, usize) =
        bincode::serde::decode_from_slice(hb, bincode::config::standard())
            .with_context(|| format!("{}: bad header", path.display()))?;
    if header.version != VERSION {
        bail!(
            "{}: log format version {} (this minslip reads {VERSION})",
            path.display(),
            header.version
        );
    }
    let mut records = Vec::new();
    let mut good = at;
    while let Some(rb) = next(&mut at) {
        match bincode::serde::decode_from_slice::<Record, _>(rb, bincode::config::standard()) {
            Ok((r, _)) => records.push(r),
            Err(_) => break,
        }
        good = at;
    }
    Ok(Log {
        header,
        records,
        torn_bytes: bytes.len() - good,
    })
}

impl Log {
    /// The samples of one topic, in file order.
    pub fn samples<T: Topic>(&self, tag: u8) -> Vec<T> {
        self.records
            .iter()
            .filter(|r| r.topic == tag)
            .filter_map(|r| from_bytes::<T>(&r.payload))
            .collect()
    }
}
