//! Reading a log: streamed, bounded, damage counted and skipped.

use crate::{
    CHUNK_HEADER, CHUNK_MAGIC, DELTA, Damage, Header, LogError, MAGIC, MAGIC_V1, MAGIC_V2, Record,
    VERSION, from_bytes, limits, record_crc,
};
use minslip_messages::{Topic, TopicId};
use std::collections::VecDeque;
use std::io::{BufReader, ErrorKind, Read};
use std::path::{Path, PathBuf};

/// An empty list as bincode's standard configuration writes it: its length, 0, as one varint
/// byte.
pub(crate) const EMPTY_LIST: u8 = 0;

/// Most payload bytes [`read`] collects in memory (a longer log is streamed with
/// [`LogReader`]).
pub const MAX_COLLECT: u64 = 4 << 30;

/// A log being read, record by record.
#[derive(Debug)]
pub struct LogReader<R: Read> {
    r: R,
    path: PathBuf,
    offset: u64,
    version: u32,
    pending: VecDeque<Record>,
    done: bool,
    /// What was wrong, and where.
    pub damage: Vec<Damage>,
    /// Bytes after the last complete record (a chunk or record torn by a crash).
    pub torn_bytes: u64,
    /// Records of a topic this minslip does not know (kept, counted).
    pub unknown_topics: u64,
    /// Records written in an older layout of their sample, read as today's (`Topic::OLDER`:
    /// foot estimates from before they carried their slopes as (cos, sin), loop samples from
    /// before they carried the frame drive and the body's position): a replay of such a log
    /// is one of another version's.
    pub upgraded: u64,
    /// The last terrain map read, which the next may be stored as a change from ([`DELTA`]);
    /// forgotten at any damage.
    last_map: Option<Vec<u8>>,
}

/// Reads into `buf` until full or the end; returns the bytes read.
fn fill(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

impl LogReader<BufReader<std::fs::File>> {
    /// Opens `path`; checks its magic and reads its header.
    pub fn open(path: &Path) -> Result<(Header, Self), LogError> {
        let io = |cause| LogError::Io {
            path: path.to_path_buf(),
            cause,
        };
        use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
        let kind = std::fs::metadata(path).map_err(io)?.file_type();
        if kind.is_dir() {
            return Err(LogError::Format {
                path: path.to_path_buf(),
                reason: "is a directory, not a minslip log".into(),
            });
        }
        // A FIFO is read as a stream; opened without blocking, so one nobody writes to is an
        // empty input, not a hang.
        let mut o = std::fs::OpenOptions::new();
        o.read(true);
        if kind.is_fifo() {
            o.custom_flags(libc::O_NONBLOCK);
        }
        let f = o.open(path).map_err(io)?;
        if kind.is_fifo() {
            use std::os::fd::AsRawFd;
            // SAFETY: fcntl on a descriptor we own; back to blocking reads.
            unsafe { libc::fcntl(f.as_raw_fd(), libc::F_SETFL, 0) };
        }
        Self::from_reader(BufReader::with_capacity(1 << 20, f), path)
    }
}

impl<R: Read> LogReader<R> {
    /// Reads the magic and the header from `r` (`path` names it in errors).
    pub fn from_reader(mut r: R, path: &Path) -> Result<(Header, Self), LogError> {
        let bad = |reason: String| LogError::Format {
            path: path.to_path_buf(),
            reason,
        };
        let io = |cause| LogError::Io {
            path: path.to_path_buf(),
            cause,
        };
        let mut magic = [0u8; 8];
        let n = fill(&mut r, &mut magic).map_err(io)?;
        let version = match magic {
            m if n == 8 && m == MAGIC => 3,
            m if n == 8 && m == MAGIC_V2 => 2,
            m if n == 8 && m == MAGIC_V1 => 1,
            m if n == 8 && m[..7] == MAGIC[..7] => {
                return Err(bad(format!(
                    "log format version {} (this minslip reads 1 to {VERSION})",
                    m[7]
                )));
            }
            _ if n == 0 => return Err(bad("empty, not a minslip log".into())),
            _ if n < 8 => return Err(bad(format!("{n} bytes, not a minslip log"))),
            _ => return Err(bad("not a minslip log (bad magic)".into())),
        };
        let mut len = [0u8; 4];
        if fill(&mut r, &mut len).map_err(io)? < 4 {
            return Err(bad("truncated header".into()));
        }
        let len = u32::from_le_bytes(len) as usize;
        if len > limits::HEADER {
            return Err(bad(format!(
                "header of {len} bytes (at most {} allowed)",
                limits::HEADER
            )));
        }
        let mut hb = vec![0u8; len];
        if fill(&mut r, &mut hb).map_err(io)? < len {
            return Err(bad("truncated header".into()));
        }
        let mut offset = 12 + len as u64;
        if version >= 2 {
            let mut crc = [0u8; 4];
            if fill(&mut r, &mut crc).map_err(io)? < 4 {
                return Err(bad("truncated header".into()));
            }
            if u32::from_le_bytes(crc) != crc32fast::hash(&hb) {
                return Err(bad("header checksum mismatch".into()));
            }
            offset += 4;
        }
        if version == 1 {
            // A version-1 header is a version-2 one without its last field, the rig files:
            // it reads as one with that list empty.
            hb.push(EMPTY_LIST);
        }
        let header: Header = {
            bincode::serde::decode_from_slice::<Header, _>(&hb, bincode::config::standard()).map(
                |(mut h, used)| {
                    // The extensions after the fields, when the writer put them.
                    let cfg = bincode::config::standard();
                    if let Ok((a, n)) =
                        bincode::serde::decode_from_slice::<crate::WallAnchor, _>(&hb[used..], cfg)
                    {
                        h.wall_anchor = Some(a);
                        h.rig_snapshot =
                            bincode::serde::decode_from_slice::<Vec<u8>, _>(&hb[used + n..], cfg)
                                .ok()
                                .map(|(s, _)| s);
                    }
                    h
                },
            )
        }
        .map_err(|e| bad(format!("bad header: {e}")))?;
        if header.version != version {
            return Err(bad(format!(
                "header says format version {}, magic says {version}",
                header.version
            )));
        }
        Ok((
            header,
            Self {
                r,
                path: path.to_path_buf(),
                offset,
                version,
                pending: VecDeque::new(),
                done: false,
                damage: Vec::new(),
                torn_bytes: 0,
                unknown_topics: 0,
                upgraded: 0,
                last_map: None,
            },
        ))
    }

    /// The format version of the file.
    pub fn version(&self) -> u32 {
        self.version
    }

    fn damaged(&mut self, offset: u64, what: impl Into<String>, lost: Option<u64>) {
        // What was lost may hold the map the next one is a change from.
        self.last_map = None;
        self.noted(offset, what, lost);
    }

    /// Damage in records read whole (a wrong size): nothing between them was lost.
    fn noted(&mut self, offset: u64, what: impl Into<String>, lost: Option<u64>) {
        self.damage.push(Damage {
            offset,
            what: what.into(),
            records_lost: lost,
        });
    }

    /// Queues record `r` (read at byte `at`), unless it is a known topic's of the wrong size:
    /// that one is damage (one entry per topic, at the first such record, counting them all),
    /// so every reader of the log (its summary, CSV, MCAP, replay) leaves out the same
    /// records and says so.
    fn take(&mut self, at: u64, mut r: Record) {
        let map = TopicId::TerrainMap.tag();
        if self.version >= 3 && r.topic & !DELTA == map {
            let mut plain = Vec::new();
            crate::unshuffle4(&r.payload, &mut plain);
            r.payload = plain;
        }
        if self.version >= 3 && r.topic == map | DELTA {
            match self
                .last_map
                .as_ref()
                .filter(|m| m.len() == r.payload.len())
            {
                Some(last) => {
                    for (b, l) in r.payload.iter_mut().zip(last) {
                        *b ^= l;
                    }
                    r.topic = map;
                }
                None => {
                    let head = "terrain maps stored as changes from one that was lost";
                    match self.damage.iter_mut().find(|d| d.what.starts_with(head)) {
                        Some(d) => d.records_lost = Some(d.records_lost.unwrap_or(0) + 1),
                        None => self.damage.push(Damage {
                            offset: at,
                            what: format!("{head} (up to the next whole map), from here on"),
                            records_lost: Some(1),
                        }),
                    }
                    return;
                }
            }
        }
        if r.topic == map {
            let last = self.last_map.get_or_insert_with(Vec::new);
            last.clear();
            last.extend_from_slice(&r.payload);
        }
        let Some(t) = TopicId::from_tag(r.topic).filter(|t| r.payload.len() != t.size()) else {
            self.pending.push_back(r);
            return;
        };
        if let Some(b) = t.upgrade(&r.payload) {
            r.payload = b;
            self.upgraded += 1;
            self.pending.push_back(r);
            return;
        }
        let head = format!("{} records of the wrong size", t.name());
        if let Some(d) = self.damage.iter_mut().find(|d| d.what.starts_with(&head)) {
            d.records_lost = Some(d.records_lost.unwrap_or(0) + 1);
            return;
        }
        let what = format!(
            "{head} (a {} sample is {} bytes; the first was {}), from here on",
            t.name(),
            t.size(),
            r.payload.len()
        );
        self.noted(at, what, Some(1));
    }

    /// The next record; `None` at the end (see [`LogReader::damage`] and
    /// [`LogReader::torn_bytes`] for what was skipped).
    pub fn next_record(&mut self) -> Option<Record> {
        while self.pending.is_empty() && !self.done {
            match self.version {
                1 => self.next_v1(),
                _ => self.next_chunk(),
            }
        }
        let r = self.pending.pop_front()?;
        if TopicId::from_tag(r.topic).is_none() {
            self.unknown_topics += 1;
        }
        Some(r)
    }

    fn io_failed(&mut self, e: std::io::Error) {
        let at = self.offset;
        self.damaged(
            at,
            format!("read error: {e} ({})", self.path.display()),
            None,
        );
        self.done = true;
    }

    fn next_v1(&mut self) {
        let at = self.offset;
        let mut len = [0u8; 4];
        match fill(&mut self.r, &mut len) {
            Ok(0) => {
                self.done = true;
                return;
            }
            Ok(4) => {}
            Ok(n) => {
                self.torn_bytes += n as u64;
                self.done = true;
                return;
            }
            Err(e) => return self.io_failed(e),
        }
        let len = u32::from_le_bytes(len) as usize;
        if len > limits::RECORD + 64 {
            // No checksums in version 1: nothing to resynchronize on.
            self.damaged(
                at,
                format!(
                    "record length {len} out of range; the rest of this version-1 log is unreadable"
                ),
                None,
            );
            self.done = true;
            return;
        }
        let mut b = vec![0u8; len];
        match fill(&mut self.r, &mut b) {
            Ok(n) if n == len => {}
            Ok(n) => {
                self.torn_bytes += 4 + n as u64;
                self.done = true;
                return;
            }
            Err(e) => return self.io_failed(e),
        }
        self.offset += 4 + len as u64;
        match bincode::serde::decode_from_slice::<Record, _>(&b, bincode::config::standard()) {
            Ok((r, _)) => self.take(at, r),
            Err(e) => self.damaged(at, format!("undecodable record: {e}"), Some(1)),
        }
    }

    fn next_chunk(&mut self) {
        let at = self.offset;
        let mut h = [0u8; CHUNK_HEADER];
        let n = match fill(&mut self.r, &mut h) {
            Ok(n) => n,
            Err(e) => return self.io_failed(e),
        };
        if n == 0 {
            self.done = true;
            return;
        }
        if n < CHUNK_HEADER {
            self.torn_bytes += n as u64;
            self.done = true;
            return;
        }
        self.offset += CHUNK_HEADER as u64;
        if valid_header(&h) {
            self.chunk_body(at, &h);
        } else {
            self.resync(at, h);
        }
    }

    /// The chunk whose (valid) header `h` starts at `at`.
    fn chunk_body(&mut self, at: u64, h: &[u8; CHUNK_HEADER]) {
        let (raw_len, comp_len, records, comp_crc) = (
            u32_at(h, 4) as usize,
            u32_at(h, 8) as usize,
            u64::from(u32_at(h, 12)),
            u32_at(h, 16),
        );
        if raw_len > limits::CHUNK || comp_len > limits::CHUNK {
            // The header's checksum holds, so a writer wrote this: nothing here to trust.
            self.damaged(
                at,
                format!("chunk of {comp_len}/{raw_len} bytes out of range; the rest is unreadable"),
                Some(records),
            );
            self.done = true;
            return;
        }
        let mut comp = vec![0u8; comp_len];
        let got = match fill(&mut self.r, &mut comp) {
            Ok(g) => g,
            Err(e) => return self.io_failed(e),
        };
        self.offset += got as u64;
        if got < comp_len {
            // Torn by a crash: salvage the complete records of what was written.
            self.salvage(&comp[..got], raw_len, at);
            self.torn_bytes += (CHUNK_HEADER + got) as u64;
            self.done = true;
            return;
        }
        if crc32fast::hash(&comp) != comp_crc {
            let before = self.pending.len();
            self.salvage(&comp, raw_len, at);
            let salvaged = (self.pending.len() - before) as u64;
            self.damaged(
                at,
                format!("chunk checksum mismatch ({salvaged} of {records} records salvaged)"),
                Some(records.saturating_sub(salvaged)),
            );
            return;
        }
        match zstd::bulk::decompress(&comp, raw_len) {
            Ok(raw) => {
                let n = self.parse(&raw, at);
                if n < records {
                    self.damaged(
                        at,
                        format!("chunk holds {n} of its {records} records"),
                        Some(records - n),
                    );
                }
            }
            Err(e) => self.damaged(at, format!("chunk does not decompress: {e}"), Some(records)),
        }
    }

    /// Decodes what it can of damaged or torn compressed bytes; keeps the records whose
    /// checksums hold.
    fn salvage(&mut self, comp: &[u8], raw_len: usize, at: u64) {
        let mut raw = Vec::new();
        if let Ok(d) = zstd::stream::read::Decoder::new(comp) {
            let _ = d.take(raw_len as u64).read_to_end(&mut raw);
        }
        self.parse(&raw, at);
    }

    /// The records of a chunk's content; stops at the first that does not hold together.
    fn parse(&mut self, raw: &[u8], at: u64) -> u64 {
        let mut i = 0;
        let mut n = 0;
        while raw.len() - i >= 13 {
            let topic = raw[i];
            let mut ns = [0u8; 8];
            ns.copy_from_slice(&raw[i + 1..i + 9]);
            let recorded_ns = u64::from_le_bytes(ns);
            let len = u32_at(raw, i + 9) as usize;
            let end = i + 13 + len;
            if len > limits::RECORD || end + 4 > raw.len() {
                break;
            }
            let payload = &raw[i + 13..end];
            if u32_at(raw, end) != record_crc(topic, recorded_ns, payload) {
                self.damaged(
                    at,
                    format!("record {n} of the chunk: checksum mismatch"),
                    None,
                );
                break;
            }
            self.take(
                at,
                Record {
                    topic,
                    recorded_ns,
                    payload: payload.to_vec(),
                },
            );
            n += 1;
            i = end + 4;
        }
        n
    }

    /// After a bad chunk header at `at`: finds the next chunk header whose checksum holds,
    /// and reads on from it.
    fn resync(&mut self, at: u64, mut h: [u8; CHUNK_HEADER]) {
        let mut skipped = 0u64;
        loop {
            h.copy_within(1.., 0);
            let mut b = [0u8; 1];
            match fill(&mut self.r, &mut b) {
                Ok(1) => {}
                Ok(_) => {
                    let lost = skipped + CHUNK_HEADER as u64;
                    self.damaged(
                        at,
                        format!("bad chunk header; {lost} bytes to the end skipped"),
                        None,
                    );
                    self.done = true;
                    return;
                }
                Err(e) => return self.io_failed(e),
            }
            h[CHUNK_HEADER - 1] = b[0];
            skipped += 1;
            self.offset += 1;
            if valid_header(&h) {
                self.damaged(
                    at,
                    format!("bad chunk header; {skipped} bytes skipped to the next chunk"),
                    None,
                );
                let start = self.offset - CHUNK_HEADER as u64;
                return self.chunk_body(start, &h);
            }
        }
    }
}

fn valid_header(h: &[u8; CHUNK_HEADER]) -> bool {
    h[..4] == CHUNK_MAGIC && u32_at(h, 20) == crc32fast::hash(&h[..20])
}

/// A log read whole.
#[derive(Debug, Clone)]
pub struct Log {
    /// Header.
    pub header: Header,
    /// The file's format version.
    pub version: u32,
    /// Records, in file order (those of unknown topics included).
    pub records: Vec<Record>,
    /// Bytes of a record or chunk torn by a crash, after the last complete one.
    pub torn_bytes: u64,
    /// What was skipped, and where.
    pub damage: Vec<Damage>,
    /// Records of topics this minslip does not know.
    pub unknown_topics: u64,
    /// Records read from an older layout of their sample ([`LogReader::upgraded`]).
    pub upgraded: u64,
}

/// Reads a log whole (up to [`MAX_COLLECT`] bytes of payload).
pub fn read(path: &Path) -> Result<Log, LogError> {
    let (header, mut r) = LogReader::open(path)?;
    let mut records = Vec::new();
    let mut bytes = 0u64;
    while let Some(rec) = r.next_record() {
        bytes += rec.payload.len() as u64;
        if bytes > MAX_COLLECT {
            return Err(LogError::TooLarge {
                path: path.to_path_buf(),
                max_gib: MAX_COLLECT >> 30,
            });
        }
        records.push(rec);
    }
    Ok(Log {
        header,
        version: r.version,
        records,
        torn_bytes: r.torn_bytes,
        damage: r.damage,
        unknown_topics: r.unknown_topics,
        upgraded: r.upgraded,
    })
}

impl Log {
    /// The samples of topic `T`, in file order (records of the wrong size never get here: the
    /// reader counts them as damage).
    pub fn samples<T: Topic>(&self) -> Vec<T> {
        let tag = T::ID.tag();
        self.records
            .iter()
            .filter(|r| r.topic == tag)
            .filter_map(|r| from_bytes::<T>(&r.payload))
            .collect()
    }

    /// [`Log::samples`] on the heap, one box a sample: for a topic too large for the stack.
    pub fn boxed_samples<T: Topic>(&self) -> Vec<Box<T>> {
        let tag = T::ID.tag();
        self.records
            .iter()
            .filter(|r| r.topic == tag)
            .filter_map(|r| crate::from_bytes_boxed::<T>(&r.payload))
            .collect()
    }
}
