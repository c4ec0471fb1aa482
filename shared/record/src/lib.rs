//! The run log: every sample of every recorded topic, with the time it was recorded.
//!
//! # Format, version 3
//!
//! Little-endian throughout. CRC-32 is IEEE (`crc32fast`).
//!
//! ```text
//! file   = magic header chunk*
//! magic  = "MSLOG\0\0" 0x03                                  8 bytes
//! header = len:u32 bincode(Header)[len] crc:u32              crc of the bincode bytes
//! chunk  = "MSCK" raw_len:u32 comp_len:u32 records:u32 comp_crc:u32 head_crc:u32 zstd[comp_len]
//!          head_crc covers the 20 bytes before it; comp_crc the compressed bytes
//! raw    = record*                                           the zstd frame's content
//! record = tag:u8 recorded_ns:u64 len:u32 payload[len] crc:u32   crc of tag..payload
//! ```
//!
//! A terrain map's payload is stored in byte planes ([`shuffle4`]); with its tag's [`DELTA`]
//! bit set, its bytes were first XOR-ed with the previous terrain map's of the log (same
//! length). From one scan to the next a cell's height moves in its low mantissa bits, so the
//! XOR's high planes are all but zero, which zstd all but removes (the maps were most of a
//! run's log). Every [`KEY_EVERY`]th map is stored whole, and a reader that
//! meets damage forgets the previous map, so what a damaged chunk takes with it is at most the
//! maps up to the next whole one, counted as damage. Version 2 logs (the same without
//! deltas) are still read.
//!
//! `Header` (bincode, standard config, serde): format version, minslip version, rig name and
//! its full TOML text, scenario, transport, prefix, placement. A record's `tag` is its
//! topic's `TopicId::tag`; its payload the `#[repr(C)]` message as it travelled (every
//! minslip message is plain data). The recorder writes a chunk (about 1 MiB of records, zstd
//! level 1) whenever it has caught up with the loop and 50 ms have passed, so a crash loses at
//! most the last 50 ms; the reader salvages the complete records of a torn last chunk.
//!
//! Version 1 logs (`MSLOG\0\0\x01`: `len:u32 bincode(Header)`, then `len:u32
//! bincode(Record)` records, no checksums, no compression) are still read.
//!
//! # Reading hostile files
//!
//! The magic is checked before anything else is read; every length is capped ([`limits`])
//! before a buffer of it is made; the file is streamed, never read whole. A chunk or record
//! whose checksum fails is skipped and counted with its offset ([`Damage`]) and reading goes
//! on at the next chunk; a record of a topic this minslip does not know is counted, not
//! dropped silently.

#![warn(missing_docs)]

mod read;
mod write;

pub use read::{Log, LogReader, read};
pub use write::{LogWriter, RecordOutcome, Recorder};

use minslip_messages::{ServiceId, Topic};
use minslip_rig::{Sched, TransportKind};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The magic of a version-3 log.
pub const MAGIC: [u8; 8] = *b"MSLOG\0\0\x03";

/// The magic of a version-2 log (no map deltas).
pub const MAGIC_V2: [u8; 8] = *b"MSLOG\0\0\x02";

/// A record tag's bit for a terrain map stored as a change from the previous one.
pub const DELTA: u8 = 0x80;

/// One terrain map in this many is stored whole (one a second at the mapper's 10 Hz).
pub const KEY_EVERY: u64 = 10;

/// Byte planes of 4-byte words: `out[p * n + i] = b[4 * i + p]` for the `n` whole words of
/// `b`, its tail bytes after them. A map's cells are `f32`s: their sign, exponent and high
/// mantissa bytes (what stays the same from scan to scan) come together, for zstd.
pub fn shuffle4(b: &[u8], out: &mut Vec<u8>) {
    let n = b.len() / 4;
    out.clear();
    out.resize(b.len(), 0);
    for p in 0..4 {
        for i in 0..n {
            out[p * n + i] = b[4 * i + p];
        }
    }
    out[4 * n..].copy_from_slice(&b[4 * n..]);
}

/// The inverse of [`shuffle4`].
pub fn unshuffle4(b: &[u8], out: &mut Vec<u8>) {
    let n = b.len() / 4;
    out.clear();
    out.resize(b.len(), 0);
    for p in 0..4 {
        for i in 0..n {
            out[4 * i + p] = b[p * n + i];
        }
    }
    out[4 * n..].copy_from_slice(&b[4 * n..]);
}

/// The magic of a version-1 log.
pub const MAGIC_V1: [u8; 8] = *b"MSLOG\0\0\x01";

/// The format version written.
pub const VERSION: u32 = 3;

/// The magic of a chunk.
pub const CHUNK_MAGIC: [u8; 4] = *b"MSCK";

/// Bytes of a chunk's header.
pub const CHUNK_HEADER: usize = 24;

/// Caps on every length read from a file.
pub mod limits {
    /// Largest header, bytes (the rig text is at most 1 MiB).
    pub const HEADER: usize = 16 << 20;
    /// Largest chunk, compressed or not, bytes.
    pub const CHUNK: usize = 64 << 20;
    /// Largest payload of one record, bytes.
    pub const RECORD: usize = 16 << 20;
}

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
    pub transport: TransportKind,
    /// iceoryx2 prefix of the run.
    pub prefix: String,
    /// Where each service ran.
    pub placement: Vec<Placement>,
    /// The files the rig names (a height map's CSV): (name, text), so the log alone rebuilds
    /// the rig.
    pub rig_files: Vec<(String, String)>,
    /// One instant on both clocks, so the records' monotonic stamps map to dates (MCAP
    /// export). Encoded after the header's other fields in the same checksummed block, so a
    /// log written without it still reads (`None`).
    #[serde(skip)]
    pub wall_anchor: Option<WallAnchor>,
    /// The checked rig the run ran (`minslip_rig::snapshot`: its edits included), encoded
    /// after the wall anchor (which it needs) in the same block: a log without it still reads
    /// (`None`), and replays then rebuild the rig from `rig_text`.
    #[serde(skip)]
    pub rig_snapshot: Option<Vec<u8>>,
}

pub use minslip_transport::clock::WallAnchor;

/// Where one service ran. Its names are encoded as the strings they are everywhere
/// (`minslip_names`), the layout of the `(service, cpus, sched, priority)` tuples of logs
/// written before: those read as these.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// The service.
    pub service: ServiceId,
    /// Its CPUs (empty: any).
    pub cpus: Vec<usize>,
    /// Its scheduling class.
    pub sched: Sched,
    /// Its SCHED_FIFO priority.
    pub priority: i32,
}

/// One recorded sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// The topic's tag (`TopicId::tag`).
    pub topic: u8,
    /// When the recorder read it, CLOCK_MONOTONIC ns.
    pub recorded_ns: u64,
    /// The sample's bytes.
    pub payload: Vec<u8>,
}

/// Something wrong found while reading, and where.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Damage {
    /// Byte offset in the file.
    pub offset: u64,
    /// What was wrong.
    pub what: String,
    /// Records lost to it, when known.
    pub records_lost: Option<u64>,
}

/// Why a log could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// File IO.
    #[error("{path}: {cause}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        cause: std::io::Error,
    },
    /// The log file could not be created (it exists, is not a regular file, ...).
    #[error(transparent)]
    Create(#[from] minslip_outfile::OutFileError),
    /// Not a minslip log, or one this minslip cannot read (what the file holds is wrong).
    #[error("{path}: {reason}")]
    Format {
        /// File.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// More samples than a reader loads whole.
    #[error(
        "{path}: more than {max_gib} GiB of samples: too large to load whole (export topics with `minslip log --topic`, which streams)"
    )]
    TooLarge {
        /// File.
        path: PathBuf,
        /// The limit, GiB.
        max_gib: u64,
    },
    /// The header could not be encoded.
    #[error("{path}: cannot encode the header: {cause}")]
    Encode {
        /// File.
        path: PathBuf,
        /// The encoder's error.
        cause: bincode::error::EncodeError,
    },
    /// A header the writer refuses (an extension without the one it needs).
    #[error("{path}: {problem}")]
    Header {
        /// File.
        path: PathBuf,
        /// What is wrong with it.
        problem: &'static str,
    },
    /// The log reached its size limit (`--record-max-mb`): recording stops, the log stays.
    #[error("{path}: the log reached its size limit ({max_mb} MB): recording stopped")]
    SizeLimit {
        /// File.
        path: PathBuf,
        /// The limit, MB.
        max_mb: u64,
    },
    /// The file system has less room than is kept for the run's statistics and report:
    /// recording stops, the log stays.
    #[error(
        "{path}: its file system has {} KB free, under the {} MB kept for the run's statistics and report",
        free_bytes / 1024,
        minslip_outfile::RESERVE_BYTES >> 20
    )]
    NoRoom {
        /// File.
        path: PathBuf,
        /// Free bytes left.
        free_bytes: u64,
    },
    /// The recorder could not open its subscriptions.
    #[error("recorder: {cause}")]
    Transport {
        /// The transport's error.
        #[source]
        cause: minslip_transport::TransportError,
    },
    /// The recorder did not start.
    #[error("{path}: recording could not start: {why}")]
    Start {
        /// File.
        path: PathBuf,
        /// Why (the poller's own error, or the time it was given).
        why: String,
    },
    /// A recorder thread panicked.
    #[error("{path}: {what} panicked")]
    Panicked {
        /// File.
        path: PathBuf,
        /// Which thread.
        what: &'static str,
    },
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
    // floats and arrays of them: the messages crate's wire rules); read_unaligned copes with
    // the buffer's alignment.
    Some(unsafe { std::ptr::read_unaligned(b.as_ptr().cast::<T>()) })
}

/// [`from_bytes`] straight onto the heap: for a sample too large to pass through the stack
/// (a 0.5 MB terrain map).
pub fn from_bytes_boxed<T: Topic>(b: &[u8]) -> Option<Box<T>> {
    if b.len() != std::mem::size_of::<T>() {
        return None;
    }
    let mut boxed = Box::<T>::new_uninit();
    // SAFETY: as in `from_bytes`; the bytes are copied into the allocation, which they fill
    // (the length matches), so it holds a valid T when `assume_init` is called.
    unsafe {
        std::ptr::copy_nonoverlapping(b.as_ptr(), boxed.as_mut_ptr().cast::<u8>(), b.len());
        Some(boxed.assume_init())
    }
}

/// The CRC of one record's fields, as written after it.
pub(crate) fn record_crc(topic: u8, recorded_ns: u64, payload: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(&[topic]);
    h.update(&recorded_ns.to_le_bytes());
    h.update(&(payload.len() as u32).to_le_bytes());
    h.update(payload);
    h.finalize()
}

#[cfg(test)]
mod tests;
