//! The log format against damage: round trips, torn ends, flipped bytes, unknown topics, old
//! logs, endless inputs, and arbitrary bytes.

use super::*;
use minslip_messages::TopicId;
use minslip_outfile::Rules;
use proptest::prelude::*;
use std::io::Write;

fn header() -> Header {
    Header {
        version: VERSION,
        minslip: "test".into(),
        rig: "dante".into(),
        rig_text: "name = \"dante\"".into(),
        scenario: "s".into(),
        transport: minslip_rig::TransportKind::Iceoryx2,
        prefix: "p_".into(),
        placement: vec![Placement {
            service: minslip_messages::ServiceId::Trajectory,
            cpus: vec![1],
            sched: minslip_rig::Sched::Fifo,
            priority: 74,
        }],
        rig_files: vec![("hm.csv".into(), "0, 1".into())],
        wall_anchor: Some(WallAnchor {
            monotonic_ns: 5,
            unix_ns: 1_700_000_000_000_000_000,
        }),
        rig_snapshot: Some(vec![1, 2, 3]),
    }
}

/// Record `i`: one of the first seven topics, with a payload of its sample's size.
fn rec(i: u64) -> Record {
    let topic = (i % 7) as u8;
    let len = TopicId::from_tag(topic).map_or(200, TopicId::size);
    Record {
        topic,
        recorded_ns: 1_000 + i,
        payload: (0..len).map(|b| (b as u64 * 31 + i) as u8).collect(),
    }
}

fn dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("minslip-record-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{e}"));
    d
}

/// A log of `n` records in chunks of `per_chunk`.
fn write_log(path: &std::path::Path, n: u64, per_chunk: u64) {
    let mut w = LogWriter::create(path, &header(), u64::MAX, &Rules::force(true))
        .unwrap_or_else(|e| panic!("{e}"));
    for i in 0..n {
        w.push(&rec(i)).unwrap_or_else(|e| panic!("{e}"));
        if (i + 1) % per_chunk == 0 {
            w.write_chunk().unwrap_or_else(|e| panic!("{e}"));
        }
    }
    w.write_chunk().unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn records_round_trip_compressed() {
    let d = dir("rt");
    let p = d.join("a.mslog");
    write_log(&p, 1000, 300);
    let l = read(&p).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(l.header, header());
    assert_eq!(l.records.len(), 1000);
    assert_eq!(l.records[999], rec(999));
    assert!(l.damage.is_empty() && l.torn_bytes == 0 && l.unknown_topics == 0);
    // The repetitive payloads compress.
    let size = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
    let raw: usize = l.records.iter().map(|r| r.payload.len()).sum();
    assert!(size < raw as u64 / 2, "{size} bytes of {raw}");
}

#[test]
fn a_torn_end_keeps_every_complete_record() {
    let d = dir("torn");
    let p = d.join("a.mslog");
    write_log(&p, 1000, 100);
    let bytes = std::fs::read(&p).unwrap_or_default();
    let cut = d.join("cut.mslog");
    std::fs::write(&cut, &bytes[..bytes.len() - 7]).unwrap_or_else(|e| panic!("{e}"));
    let l = read(&cut).unwrap_or_else(|e| panic!("{e}"));
    // Nine whole chunks; of the torn tenth, what zstd can still decode.
    assert!(
        l.records.len() >= 900 && l.records.len() < 1000,
        "{}",
        l.records.len()
    );
    assert!(l.torn_bytes > 0);
    assert_eq!(l.records[..900], (0..900).map(rec).collect::<Vec<_>>()[..]);
}

#[test]
fn flipped_bytes_cost_one_chunk_counted_with_its_offset() {
    let d = dir("flip");
    let p = d.join("a.mslog");
    write_log(&p, 1000, 100);
    let mut bytes = std::fs::read(&p).unwrap_or_default();
    // Four 0xFF bytes in the middle of the file.
    let mid = bytes.len() / 2;
    bytes[mid..mid + 4].fill(0xFF);
    let bad = d.join("bad.mslog");
    std::fs::write(&bad, &bytes).unwrap_or_else(|e| panic!("{e}"));
    let l = read(&bad).unwrap_or_else(|e| panic!("{e}"));
    assert!(!l.damage.is_empty(), "undetected");
    let lost: u64 = l.damage.iter().filter_map(|d| d.records_lost).sum();
    assert!(
        l.records.len() as u64 + lost >= 1000 - 100,
        "{} read, {lost} lost",
        l.records.len()
    );
    assert!(l.records.len() >= 800, "{} records", l.records.len());
    // The damage is located: its offset is within the chunk that holds `mid`.
    assert!(
        l.damage
            .iter()
            .any(|d| d.offset <= mid as u64 && mid as u64 - d.offset < 64 << 10)
    );
    // A corrupted chunk header is skipped to the next chunk.
    let mut b2 = std::fs::read(&p).unwrap_or_default();
    let first_chunk = b2
        .windows(4)
        .position(|w| w == CHUNK_MAGIC)
        .unwrap_or_else(|| panic!("no chunk"));
    b2[first_chunk + 5] ^= 0x55;
    std::fs::write(&bad, &b2).unwrap_or_else(|e| panic!("{e}"));
    let l = read(&bad).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(l.records.len(), 900);
    assert!(
        l.damage[0].what.contains("bad chunk header"),
        "{:?}",
        l.damage
    );
}

#[test]
fn unknown_topics_are_kept_and_counted() {
    let d = dir("unknown");
    let p = d.join("a.mslog");
    let mut w = LogWriter::create(&p, &header(), u64::MAX, &Rules::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let mut r = rec(1);
    r.topic = 200;
    w.push(&r).unwrap_or_else(|e| panic!("{e}"));
    w.push(&rec(2)).unwrap_or_else(|e| panic!("{e}"));
    w.write_chunk().unwrap_or_else(|e| panic!("{e}"));
    let l = read(&p).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((l.records.len(), l.unknown_topics), (2, 1));
}

#[test]
fn records_of_the_wrong_size_are_damage_every_reader_sees() {
    let d = dir("size");
    let p = d.join("a.mslog");
    let mut w = LogWriter::create(&p, &header(), u64::MAX, &Rules::default())
        .unwrap_or_else(|e| panic!("{e}"));
    for i in 0..70 {
        let mut r = rec(i);
        // Every setpoints record (tag 4) from the fifth on cut short, in two chunks.
        if r.topic == 4 && i >= 35 {
            r.payload.truncate(10);
        }
        w.push(&r).unwrap_or_else(|e| panic!("{e}"));
        if i == 50 {
            w.write_chunk().unwrap_or_else(|e| panic!("{e}"));
        }
    }
    w.write_chunk().unwrap_or_else(|e| panic!("{e}"));
    let l = read(&p).unwrap_or_else(|e| panic!("{e}"));
    // Setpoints at i = 4, 11, ..., 67: five whole, five cut; the cut ones are one damage
    // entry that counts them, and no reader is handed them.
    assert_eq!(l.records.len(), 65);
    assert_eq!(l.damage.len(), 1, "{:?}", l.damage);
    assert_eq!(l.damage[0].records_lost, Some(5));
    assert!(
        l.damage[0]
            .what
            .contains("setpoints records of the wrong size")
            && l.damage[0].what.contains("the first was 10"),
        "{}",
        l.damage[0].what
    );
    assert_eq!(
        l.samples::<minslip_messages::setpoints::Setpoints>().len(),
        5
    );
}

#[test]
fn version_1_logs_are_still_read() {
    let d = dir("v1");
    let p = d.join("old.mslog");
    let mut f = std::fs::File::create(&p).unwrap_or_else(|e| panic!("{e}"));
    let enc = |v: &dyn erased::Enc| v.bytes();
    // A version-1 header: the fields a version-2 one starts with, in order, no rig files.
    let h = header();
    let v1 = (
        1u32,
        &h.minslip,
        &h.rig,
        &h.rig_text,
        &h.scenario,
        &h.transport,
        &h.prefix,
        &h.placement,
    );
    let hb = enc(&v1);
    f.write_all(&MAGIC_V1).unwrap_or_default();
    f.write_all(&(hb.len() as u32).to_le_bytes())
        .unwrap_or_default();
    f.write_all(&hb).unwrap_or_default();
    for i in 0..10 {
        let rb = enc(&rec(i));
        f.write_all(&(rb.len() as u32).to_le_bytes())
            .unwrap_or_default();
        f.write_all(&rb).unwrap_or_default();
    }
    drop(f);
    let l = read(&p).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((l.version, l.records.len()), (1, 10));
    let want = Header {
        version: 1,
        rig_files: Vec::new(),
        wall_anchor: None,
        rig_snapshot: None,
        ..header()
    };
    assert_eq!(l.header, want);
    assert_eq!(l.records[3], rec(3));
}

#[test]
fn an_empty_list_is_one_byte() {
    let empty: Vec<(String, String)> = Vec::new();
    assert_eq!(erased::Enc::bytes(&empty), [read::EMPTY_LIST]);
}

mod erased {
    pub trait Enc {
        fn bytes(&self) -> Vec<u8>;
    }
    impl<T: serde::Serialize> Enc for T {
        fn bytes(&self) -> Vec<u8> {
            bincode::serde::encode_to_vec(self, bincode::config::standard()).unwrap_or_default()
        }
    }
}

/// The error reading `p` gives (a test failure if it reads).
fn refusal(p: impl AsRef<std::path::Path>) -> String {
    match read(p.as_ref()) {
        Ok(_) => panic!("{} was read", p.as_ref().display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn endless_and_foreign_inputs_are_refused_by_their_first_bytes() {
    // /dev/zero never ends: the magic is wrong, nothing more is read.
    let e = refusal(std::path::Path::new("/dev/zero"));
    assert!(e.to_string().contains("not a minslip log"), "{e}");
    let d = dir("foreign");
    let e = refusal(&d);
    assert!(e.to_string().contains("is a directory"), "{e}");
    // A header length of 4 GiB is refused before a buffer of it is made.
    let p = d.join("big.mslog");
    let mut b = MAGIC.to_vec();
    b.extend_from_slice(&u32::MAX.to_le_bytes());
    std::fs::write(&p, &b).unwrap_or_default();
    let e = refusal(&p);
    assert!(e.to_string().contains("header of 4294967295 bytes"), "{e}");
    // A later version is named.
    let mut b = MAGIC.to_vec();
    b[7] = 9;
    std::fs::write(&p, &b).unwrap_or_default();
    let e = refusal(&p);
    assert!(e.to_string().contains("version 9"), "{e}");
}

#[test]
fn the_size_limit_stops_writing_with_a_reason() {
    let d = dir("limit");
    let p = d.join("a.mslog");
    let mut w = LogWriter::create(&p, &header(), 4_000, &Rules::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let mut err = None;
    for i in 0..10_000 {
        if let Err(e) = w.push(&rec(i)).and_then(|()| w.write_chunk()) {
            err = Some(e.to_string());
            break;
        }
    }
    let e = err.unwrap_or_default();
    assert!(e.contains("size limit"), "{e}");
    assert!(std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0) <= 4_000);
    // What was written is a valid log.
    let l = read(&p).unwrap_or_else(|e| panic!("{e}"));
    assert!(!l.records.is_empty() && l.damage.is_empty());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Arbitrary bytes after a valid header, or a valid log with arbitrary bytes changed:
    /// the reader never panics, and reports what it skipped.
    #[test]
    fn the_reader_never_panics(
        tail in proptest::collection::vec(any::<u8>(), 0..3000),
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..20),
        cut in any::<usize>(),
    ) {
        let d = std::env::temp_dir().join(format!("minslip-record-fuzz-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&d);
        let p = d.join("f.mslog");
        write_log(&p, 50, 10);
        let mut bytes = std::fs::read(&p).unwrap_or_default();
        for (at, v) in flips {
            let i = at % bytes.len();
            bytes[i] ^= v;
        }
        bytes.truncate(cut % (bytes.len() + 1));
        bytes.extend_from_slice(&tail);
        std::fs::write(&p, &bytes).unwrap_or_default();
        if let Ok(l) = read(&p) {
            prop_assert!(l.records.len() <= 50 + tail.len() / 17);
        }
    }
}

#[test]
fn a_sample_read_onto_the_heap_is_the_sample_read_onto_the_stack() {
    use minslip_messages::leg_targets::LegTargets;
    let mut t = LegTargets {
        plan_id: 7,
        ..LegTargets::default()
    };
    t.target_m[3] = 0.25;
    let bytes = bytes_of(&t).to_vec();
    assert_eq!(from_bytes_boxed::<LegTargets>(&bytes).map(|b| *b), Some(t));
    assert_eq!(from_bytes::<LegTargets>(&bytes), Some(t));
    assert!(from_bytes_boxed::<LegTargets>(&bytes[1..]).is_none());
}

/// Map `k` of a series as a mapper makes them: cell heights that move in their low bits from
/// scan to scan (noise), some unknown (NaN) cells.
fn map_rec(k: u64) -> Record {
    let len = TopicId::TerrainMap.size();
    let mut payload = vec![0u8; len];
    for (i, c) in payload.chunks_exact_mut(4).enumerate() {
        let v = if i % 17 == 0 {
            f32::NAN
        } else {
            let noise = ((i as u64 * 2_654_435_761 + k * 40_503) % 1_000) as f32;
            1.0 + (i % 97) as f32 * 0.01 + noise * 1e-7
        };
        c.copy_from_slice(&v.to_le_bytes());
    }
    Record {
        topic: TopicId::TerrainMap.tag(),
        recorded_ns: 10_000 + k,
        payload,
    }
}

/// Terrain maps are stored as their changes from the previous one (a whole one every
/// KEY_EVERY) in byte planes, and read back byte for byte, smaller than stored whole.
#[test]
fn maps_stored_as_changes_read_back_whole() {
    let d = dir("delta");
    let p = d.join("a.mslog");
    let mut w = LogWriter::create(&p, &header(), u64::MAX, &Rules::force(true))
        .unwrap_or_else(|e| panic!("{e}"));
    for k in 0..25 {
        w.push(&map_rec(k)).unwrap_or_else(|e| panic!("{e}"));
        w.push(&rec(k)).unwrap_or_else(|e| panic!("{e}"));
    }
    w.write_chunk().unwrap_or_else(|e| panic!("{e}"));
    drop(w);
    let l = read(&p).unwrap_or_else(|e| panic!("{e}"));
    assert!(l.damage.is_empty(), "{:?}", l.damage);
    let maps: Vec<&Record> = l
        .records
        .iter()
        .filter(|r| r.topic == TopicId::TerrainMap.tag())
        .collect();
    assert_eq!(maps.len(), 25);
    for (k, m) in maps.iter().enumerate() {
        assert!(**m == map_rec(k as u64), "map {k} differs");
    }
    // The bytes as stored: 22 of the 25 maps are changes, each mostly zero.
    let raw = std::fs::read(&p).unwrap_or_default();
    let mut deltas = 0;
    let mut at = raw
        .windows(4)
        .position(|w| w == CHUNK_MAGIC)
        .unwrap_or(raw.len());
    while at + CHUNK_HEADER <= raw.len() {
        let u = |o: usize| {
            u32::from_le_bytes([
                raw[at + o],
                raw[at + o + 1],
                raw[at + o + 2],
                raw[at + o + 3],
            ]) as usize
        };
        let (raw_len, comp_len) = (u(4), u(8));
        let body = &raw[at + CHUNK_HEADER..at + CHUNK_HEADER + comp_len];
        let content = zstd::bulk::decompress(body, raw_len).unwrap_or_default();
        // Walk the records: tag, time, length, payload, crc.
        let mut i = 0;
        while i + 13 <= content.len() {
            let len = u32::from_le_bytes([
                content[i + 9],
                content[i + 10],
                content[i + 11],
                content[i + 12],
            ]) as usize;
            deltas += usize::from(content[i] == TopicId::TerrainMap.tag() | DELTA);
            i += 13 + len + 4;
        }
        at += CHUNK_HEADER + comp_len;
    }
    assert!(deltas >= 22, "{deltas} delta tags");
    let whole = {
        let mut v = Vec::new();
        for k in 0..25 {
            v.extend_from_slice(&map_rec(k).payload);
        }
        zstd::bulk::compress(&v, crate::write::LEVEL).map_or(0, |c| c.len())
    };
    let stored = std::fs::metadata(&p).map_or(0, |m| m.len()) as usize;
    assert!(
        stored < whole * 3 / 4,
        "stored as changes: {stored} bytes, whole maps {whole}"
    );
}

/// A damaged chunk takes the maps stored as changes from what it held with it, up to the next
/// whole map: counted as damage, never a wrong map.
#[test]
fn a_lost_map_costs_the_changes_from_it_and_no_more() {
    let d = dir("delta-dmg");
    let p = d.join("a.mslog");
    let mut w = LogWriter::create(&p, &header(), u64::MAX, &Rules::force(true))
        .unwrap_or_else(|e| panic!("{e}"));
    // One map per chunk.
    for k in 0..25 {
        w.push(&map_rec(k)).unwrap_or_else(|e| panic!("{e}"));
        w.write_chunk().unwrap_or_else(|e| panic!("{e}"));
    }
    drop(w);
    let mut bytes = std::fs::read(&p).unwrap_or_default();
    let starts: Vec<usize> = bytes
        .windows(4)
        .enumerate()
        .filter(|(_, w)| *w == CHUNK_MAGIC)
        .map(|(i, _)| i)
        .collect();
    // Break the fourth chunk's compressed bytes (map 3, a change from map 2).
    let at = starts[3] + CHUNK_HEADER + 8;
    bytes[at] ^= 0xFF;
    std::fs::write(&p, &bytes).unwrap_or_else(|e| panic!("{e}"));
    let l = read(&p).unwrap_or_else(|e| panic!("{e}"));
    let got: Vec<u64> = l.records.iter().map(|r| r.recorded_ns - 10_000).collect();
    // Maps 4..9 were changes from map 3: lost with it; 10 is whole again.
    let want: Vec<u64> = (0..3).chain(10..25).collect();
    assert_eq!(got, want);
    for r in &l.records {
        assert!(*r == map_rec(r.recorded_ns - 10_000));
    }
    let lost: u64 = l.damage.iter().filter_map(|d| d.records_lost).sum();
    assert_eq!(lost, 7, "{:?}", l.damage);
    assert!(
        l.damage.iter().any(|d| d
            .what
            .starts_with("terrain maps stored as changes from one that was lost")),
        "{:?}",
        l.damage
    );
}

proptest! {
    /// Byte planes are undone exactly, whatever the length.
    #[test]
    fn byte_planes_round_trip(b in proptest::collection::vec(any::<u8>(), 0..200)) {
        let (mut s, mut u) = (Vec::new(), Vec::new());
        shuffle4(&b, &mut s);
        unshuffle4(&s, &mut u);
        prop_assert_eq!(u, b);
    }
}
