//! Writing a log, and the recorder: a poller thread drains listener-less subscribers of every
//! recorded topic (no publisher of the loop wakes it, so it never sits in the loop's critical
//! path) and hands the samples over a bounded queue to a writer thread, which packs them into
//! checksummed zstd chunks. Both run on the CPUs the loop does not use.
//!
//! A full disk, a write error or the size limit stops the recording cleanly: the log keeps
//! every chunk written, the reason (with the path and the OS error) is reported once, and
//! the run goes on.

use crate::{
    CHUNK_HEADER, CHUNK_MAGIC, DELTA, Header, KEY_EVERY, LogError, MAGIC, Record, record_crc,
    shuffle4,
};
use minslip_messages::{Topic, TopicId};
use minslip_outfile::Rules;
use minslip_transport::clock::monotonic_ns;
use minslip_transport::{Subscribe, Transport, rt};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// A chunk is written once it holds this many bytes of records.
pub const CHUNK_BYTES: usize = 1 << 20;

/// ... or once this long has passed since the last chunk (what a crash may lose at most).
pub const CHUNK_NS: u64 = 50_000_000;

/// Records queued between the poller and the writer at most (about 13 s of the loop).
pub const QUEUE: usize = 65_536;

/// How often the recorder polls.
pub const POLL: Duration = Duration::from_millis(2);

/// zstd level: 1 compresses a run's samples about 7:1 at a few percent of one core.
pub const LEVEL: i32 = 1;

/// A log being written.
#[derive(Debug)]
pub struct LogWriter {
    w: BufWriter<std::fs::File>,
    path: PathBuf,
    chunk: Vec<u8>,
    in_chunk: u32,
    last_chunk_ns: u64,
    /// Bytes written so far.
    pub bytes: u64,
    /// Records in written chunks.
    pub records: u64,
    /// Of those, per topic ([`TopicId::RECORDED`] order).
    pub topic_records: PerTopic,
    /// Records per topic in the chunk being filled.
    pending: PerTopic,
    /// The last terrain map written, and how many were written: the next is stored as its
    /// change from it ([`DELTA`]) unless it is a whole one's turn ([`KEY_EVERY`]).
    last_map: Vec<u8>,
    maps: u64,
    /// Where a map's change is made, and its byte planes.
    delta: Vec<u8>,
    planes: Vec<u8>,
    max_bytes: u64,
}

/// A count per recorded topic, in [`TopicId::RECORDED`] order.
pub type PerTopic = [u64; TopicId::RECORDED.len()];

/// The slot of the topic tagged `tag` in a [`PerTopic`].
pub fn slot_of(tag: u8) -> Option<usize> {
    TopicId::RECORDED.iter().position(|t| t.tag() == tag)
}

impl LogWriter {
    /// Creates `path` under `rules` (in place, readable while it grows and after a crash) and
    /// writes the magic and `header`; the file may grow to `max_bytes`.
    pub fn create(
        path: &Path,
        header: &Header,
        max_bytes: u64,
        rules: &Rules,
    ) -> Result<Self, LogError> {
        let io = |cause| LogError::Io {
            path: path.to_path_buf(),
            cause,
        };
        let f = rules.stream(path)?;
        let enc = |cause| LogError::Encode {
            path: path.to_path_buf(),
            cause,
        };
        let mut hb =
            bincode::serde::encode_to_vec(header, bincode::config::standard()).map_err(enc)?;
        // The extensions, in order: the wall anchor, then the rig snapshot (only after it).
        if let Some(a) = &header.wall_anchor {
            hb.extend(bincode::serde::encode_to_vec(a, bincode::config::standard()).map_err(enc)?);
            if let Some(s) = &header.rig_snapshot {
                hb.extend(
                    bincode::serde::encode_to_vec(s, bincode::config::standard()).map_err(enc)?,
                );
            }
        } else if header.rig_snapshot.is_some() {
            return Err(LogError::Header {
                path: path.to_path_buf(),
                problem: "a header's rig snapshot needs its wall anchor",
            });
        }
        let mut w = BufWriter::with_capacity(1 << 20, f);
        w.write_all(&MAGIC).map_err(io)?;
        w.write_all(&(hb.len() as u32).to_le_bytes()).map_err(io)?;
        w.write_all(&hb).map_err(io)?;
        w.write_all(&crc32fast::hash(&hb).to_le_bytes())
            .map_err(io)?;
        w.flush().map_err(io)?;
        Ok(Self {
            w,
            path: path.to_path_buf(),
            chunk: Vec::with_capacity(CHUNK_BYTES + (64 << 10)),
            in_chunk: 0,
            last_chunk_ns: monotonic_ns(),
            bytes: (8 + 4 + hb.len() + 4) as u64,
            records: 0,
            topic_records: PerTopic::default(),
            pending: PerTopic::default(),
            last_map: Vec::new(),
            maps: 0,
            delta: Vec::new(),
            planes: Vec::new(),
            max_bytes,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Adds one record (a chunk is written when it is full); a terrain map as its change from
    /// the last one, unless it is a whole one's turn.
    pub fn push(&mut self, r: &Record) -> Result<(), LogError> {
        let (tag, payload) = if r.topic == TopicId::TerrainMap.tag() {
            let delta =
                !self.maps.is_multiple_of(KEY_EVERY) && self.last_map.len() == r.payload.len();
            self.maps += 1;
            self.delta.clear();
            if delta {
                self.delta
                    .extend(r.payload.iter().zip(&self.last_map).map(|(a, b)| a ^ b));
            } else {
                self.delta.extend_from_slice(&r.payload);
            }
            shuffle4(&self.delta, &mut self.planes);
            self.last_map.clear();
            self.last_map.extend_from_slice(&r.payload);
            (r.topic | if delta { DELTA } else { 0 }, &self.planes[..])
        } else {
            (r.topic, &r.payload[..])
        };
        self.chunk.push(tag);
        self.chunk.extend_from_slice(&r.recorded_ns.to_le_bytes());
        self.chunk
            .extend_from_slice(&(payload.len() as u32).to_le_bytes());
        self.chunk.extend_from_slice(payload);
        let crc = record_crc(tag, r.recorded_ns, payload);
        self.chunk.extend_from_slice(&crc.to_le_bytes());
        self.in_chunk += 1;
        if let Some(i) = slot_of(r.topic) {
            self.pending[i] += 1;
        }
        if self.chunk.len() >= CHUNK_BYTES {
            self.write_chunk()?;
        }
        Ok(())
    }

    /// Writes the pending records as a chunk if `CHUNK_NS` have passed since the last one.
    pub fn tick(&mut self) -> Result<(), LogError> {
        if self.in_chunk > 0 && monotonic_ns().saturating_sub(self.last_chunk_ns) >= CHUNK_NS {
            self.write_chunk()?;
        }
        Ok(())
    }

    /// Writes the pending records as a chunk and flushes the file.
    pub fn write_chunk(&mut self) -> Result<(), LogError> {
        self.last_chunk_ns = monotonic_ns();
        if self.in_chunk == 0 {
            return Ok(());
        }
        let io = |cause| LogError::Io {
            path: self.path.clone(),
            cause,
        };
        let comp = zstd::bulk::compress(&self.chunk, LEVEL).map_err(io)?;
        let total = (CHUNK_HEADER + comp.len()) as u64;
        if self.bytes + total > self.max_bytes {
            return Err(LogError::SizeLimit {
                path: self.path.clone(),
                max_mb: self.max_bytes / 1_000_000,
            });
        }
        if let Err(free_bytes) = minslip_outfile::room_for(&self.path, total) {
            return Err(LogError::NoRoom {
                path: self.path.clone(),
                free_bytes,
            });
        }
        let mut h = [0u8; CHUNK_HEADER];
        h[..4].copy_from_slice(&CHUNK_MAGIC);
        h[4..8].copy_from_slice(&(self.chunk.len() as u32).to_le_bytes());
        h[8..12].copy_from_slice(&(comp.len() as u32).to_le_bytes());
        h[12..16].copy_from_slice(&self.in_chunk.to_le_bytes());
        h[16..20].copy_from_slice(&crc32fast::hash(&comp).to_le_bytes());
        let head_crc = crc32fast::hash(&h[..20]);
        h[20..24].copy_from_slice(&head_crc.to_le_bytes());
        self.w.write_all(&h).map_err(io)?;
        self.w.write_all(&comp).map_err(io)?;
        self.w.flush().map_err(io)?;
        self.bytes += total;
        self.records += u64::from(self.in_chunk);
        for (r, p) in self.topic_records.iter_mut().zip(&mut self.pending) {
            *r += std::mem::take(p);
        }
        self.chunk.clear();
        self.in_chunk = 0;
        Ok(())
    }
}

/// What a recording did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordOutcome {
    /// Records written.
    pub records: u64,
    /// Bytes of the log.
    pub bytes: u64,
    /// Why recording stopped before the run's end (full disk, size limit, write error).
    pub stopped: Option<String>,
    /// Records the loop published that the log does not have: after recording stopped, or
    /// when the queue to the writer was full.
    pub dropped: u64,
    /// Records written per topic ([`TopicId::RECORDED`] order); `records` is their sum.
    pub topic_records: PerTopic,
    /// Records received but not written per topic (the queue was full, or recording had
    /// stopped); `dropped` is their sum. What the recorder never received is not here: the
    /// publishers' counts against `topic_records` say it.
    pub topic_dropped: PerTopic,
    /// Connections between the recorder's subscribers and a publisher that iceoryx2 could
    /// not make ([`Transport::failed_connections`]).
    pub failed_connections: u64,
    /// Times the recorder reopened its subscribers after such a failure, to be connected
    /// again.
    pub reopened: u64,
}

/// A running recorder.
#[derive(Debug)]
pub struct Recorder {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<Result<RecordOutcome, LogError>>,
    /// The log file.
    pub path: PathBuf,
}

/// One subscriber per recorded topic.
struct Subs<T: Transport> {
    raw: T::Subscriber<minslip_messages::raw_frame::RawFrame>,
    sample: T::Subscriber<minslip_messages::sensor_sample::SensorSample>,
    estimate: T::Subscriber<minslip_messages::foot_estimate::FootEstimate>,
    targets: T::Subscriber<minslip_messages::leg_targets::LegTargets>,
    setpoints: T::Subscriber<minslip_messages::setpoints::Setpoints>,
    command: T::Subscriber<minslip_messages::attitude_command::AttitudeCommand>,
    fault: T::Subscriber<minslip_messages::fault::Fault>,
    map: T::Subscriber<minslip_messages::terrain_map::TerrainMap>,
}

impl<T: Transport> Subs<T> {
    fn open(t: &T) -> Result<Self, minslip_transport::TransportError> {
        // One line per entry of `TopicId::RECORDED` (checked by `drain_all`'s match).
        Ok(Self {
            raw: t.side_subscriber()?,
            sample: t.side_subscriber()?,
            estimate: t.side_subscriber()?,
            targets: t.side_subscriber()?,
            setpoints: t.side_subscriber()?,
            command: t.side_subscriber()?,
            fault: t.side_subscriber()?,
            map: t.side_subscriber()?,
        })
    }

    fn drain_all(&mut self, q: &Queue) -> Result<(), minslip_transport::TransportError> {
        for id in TopicId::RECORDED {
            match id {
                TopicId::RawFrame => drain(&mut self.raw, q)?,
                TopicId::SensorSample => drain(&mut self.sample, q)?,
                TopicId::FootEstimate => drain(&mut self.estimate, q)?,
                TopicId::LegTargets => drain(&mut self.targets, q)?,
                TopicId::Setpoints => drain(&mut self.setpoints, q)?,
                TopicId::AttitudeCommand => drain(&mut self.command, q)?,
                TopicId::Fault => drain(&mut self.fault, q)?,
                TopicId::TerrainMap => drain(&mut self.map, q)?,
                TopicId::Status | TopicId::LoopStatus | TopicId::Control => {}
            }
        }
        Ok(())
    }
}

/// The poller's end of the queue to the writer, and what it counts per topic.
struct Queue {
    tx: crossbeam::channel::Sender<Record>,
    /// Records the queue had no room for.
    full: std::cell::Cell<PerTopic>,
    /// The CRC of each topic's last record, and whether its subscriber was just reopened:
    /// a reopened subscriber is first handed the topic's last sample again (iceoryx2's
    /// history for late joiners), which is recorded already.
    last_crc: std::cell::Cell<[Option<u32>; TopicId::RECORDED.len()]>,
    reopened: std::cell::Cell<[bool; TopicId::RECORDED.len()]>,
}

impl Queue {
    /// Hands `r` to the writer, unless it is a reopened subscriber's copy of the last record.
    fn offer(&self, r: Record) {
        let Some(i) = slot_of(r.topic) else {
            return;
        };
        let crc = record_crc(r.topic, 0, &r.payload);
        let (mut last, mut reopened) = (self.last_crc.get(), self.reopened.get());
        let again = std::mem::take(&mut reopened[i]) && last[i] == Some(crc);
        self.reopened.set(reopened);
        if again {
            return;
        }
        last[i] = Some(crc);
        self.last_crc.set(last);
        if self.tx.try_send(r).is_err() {
            let mut full = self.full.get();
            full[i] += 1;
            self.full.set(full);
        }
    }
}

fn drain<T: Topic, S: Subscribe<T>>(
    sub: &mut S,
    q: &Queue,
) -> Result<(), minslip_transport::TransportError> {
    // Read in place: a terrain map (0.5 MB) is copied once, into its record.
    while let Some(payload) = sub.recv_with(|v| crate::bytes_of(v).to_vec())? {
        q.offer(Record {
            topic: T::ID.tag(),
            recorded_ns: monotonic_ns(),
            payload,
        });
    }
    Ok(())
}

impl Recorder {
    /// Starts recording into `path` (at most `max_bytes`, created under `rules`); `open` builds
    /// the poller's own transport. Both threads run on `cpus` (none: anywhere), the CPUs the
    /// loop does not use.
    pub fn start<T, F>(
        path: &Path,
        header: &Header,
        cpus: &[usize],
        max_bytes: u64,
        rules: &Rules,
        open: F,
    ) -> Result<Self, LogError>
    where
        T: Transport,
        F: FnOnce() -> Result<T, minslip_transport::TransportError> + Send + 'static,
    {
        let mut w = LogWriter::create(path, header, max_bytes, rules)?;
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let (tx, rx) = crossbeam::channel::bounded::<Record>(QUEUE);
        let (c1, c2) = (cpus.to_vec(), cpus.to_vec());
        let writer = std::thread::spawn(move || -> RecordOutcome {
            // Best effort: a refused pin leaves the thread where the scheduler puts it.
            let _ = rt::set_affinity(&c1);
            let mut out = RecordOutcome::default();
            loop {
                let r = match rx.recv_timeout(Duration::from_millis(10)) {
                    Ok(r) => Some(r),
                    Err(crossbeam::channel::RecvTimeoutError::Timeout) => None,
                    Err(crossbeam::channel::RecvTimeoutError::Disconnected) => break,
                };
                if out.stopped.is_some() {
                    if let Some(i) = r.as_ref().and_then(|r| slot_of(r.topic)) {
                        out.topic_dropped[i] += 1;
                    }
                    continue;
                }
                let res = match &r {
                    Some(r) => w.push(r),
                    None => Ok(()),
                }
                .and_then(|()| if rx.is_empty() { w.tick() } else { Ok(()) });
                if let Err(e) = res {
                    out.stopped = Some(e.to_string());
                }
            }
            if out.stopped.is_none()
                && let Err(e) = w.write_chunk()
            {
                out.stopped = Some(e.to_string());
            }
            out.records = w.records;
            out.topic_records = w.topic_records;
            out.bytes = w.bytes;
            out
        });
        let thread = std::thread::spawn(move || -> Result<RecordOutcome, LogError> {
            let _ = rt::set_affinity(&c2);
            let transport_err = |cause| LogError::Transport { cause };
            let t = open().map_err(transport_err)?;
            let mut subs = Subs::open(&t).map_err(transport_err)?;
            let q = Queue {
                tx,
                full: std::cell::Cell::new(PerTopic::default()),
                last_crc: std::cell::Cell::new(Default::default()),
                reopened: std::cell::Cell::new(Default::default()),
            };
            let _ = ready_tx.send(());
            let (mut failed, mut reopened) = (0, 0);
            loop {
                let last = s.load(Ordering::SeqCst);
                subs.drain_all(&q).map_err(transport_err)?;
                // A connection iceoryx2 could not make stays unmade, without an error, until a
                // port list changes: new subscribers are new ports, which every publisher
                // connects to again.
                let now_failed = t.failed_connections();
                if now_failed > failed && !last {
                    failed = now_failed;
                    drop(subs);
                    subs = Subs::open(&t).map_err(transport_err)?;
                    q.reopened.set([true; TopicId::RECORDED.len()]);
                    reopened += 1;
                }
                if last {
                    drop(q.tx);
                    let mut out = writer.join().map_err(|_| LogError::Panicked {
                        path: PathBuf::from("<recorder>"),
                        what: "the recorder's writer",
                    })?;
                    for (d, f) in out.topic_dropped.iter_mut().zip(q.full.get()) {
                        *d += f;
                    }
                    out.dropped = out.topic_dropped.iter().sum();
                    out.failed_connections = t.failed_connections();
                    out.reopened = reopened;
                    return Ok(out);
                }
                std::thread::sleep(POLL);
            }
        });
        // The subscribers must exist before the loop starts, or its first samples are missed.
        if let Err(e) = ready_rx.recv_timeout(Duration::from_secs(10)) {
            stop.store(true, Ordering::SeqCst);
            // The poller gave up (its transport would not open): its reason, not ours.
            let why = match e {
                std::sync::mpsc::RecvTimeoutError::Disconnected => match thread.join() {
                    Ok(Err(e)) => e.to_string(),
                    _ => "the recorder's poller stopped".to_string(),
                },
                std::sync::mpsc::RecvTimeoutError::Timeout => {
                    "the recorder did not start within 10 s".to_string()
                }
            };
            return Err(LogError::Start {
                path: path.to_path_buf(),
                why,
            });
        }
        Ok(Self {
            stop,
            thread,
            path: path.to_path_buf(),
        })
    }

    /// Stops after a last poll; what was recorded.
    pub fn stop(self) -> Result<RecordOutcome, LogError> {
        self.stop.store(true, Ordering::SeqCst);
        self.thread.join().map_err(|_| LogError::Panicked {
            path: self.path.clone(),
            what: "the recorder",
        })?
    }
}
