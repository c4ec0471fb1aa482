//! A recorded log as MCAP for Foxglove (`minslip log LOG --mcap OUT`, and `minslip run --mcap`
//! after the run, from its log): the glue between the log, its rig and the exporter.

use anyhow::{Context, Result};
use minslip_foxglove_bridge::export::{Event, McapSummary, Source, export};
use minslip_outfile::Rules;
use minslip_record::{Damage, Header, LogError, LogReader, WallAnchor};
use std::io::Write;
use std::path::Path;

/// The log's wall-clock anchor; a log written without one is anchored at its file's last
/// change, taken as its last record's time (found by reading it through once).
fn anchor(header: &Header, path: &Path) -> Result<WallAnchor, LogError> {
    if let Some(a) = header.wall_anchor {
        return Ok(a);
    }
    let (_, mut log) = LogReader::open(path)?;
    let mut last = 0;
    while let Some(r) = log.next_record() {
        last = r.recorded_ns;
    }
    let unix_ns = std::fs::metadata(path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos() as u64);
    Ok(WallAnchor {
        monotonic_ns: last,
        unix_ns,
    })
}

/// Writes the log `log_path` to `out` as MCAP, with `events`, under `rules` (which must hold
/// the log as an input), streaming it: complete or not at all, nothing removed on a failure.
/// What the reader skipped comes back beside the summary, to be said.
pub fn write(
    log_path: &Path,
    out: &Path,
    events: &[Event],
    rules: &Rules,
) -> Result<(McapSummary, Vec<Damage>)> {
    let (header, mut log) = LogReader::open(log_path)?;
    let (rig, _) = super::rig_of(&header, log_path)
        .with_context(|| format!("{}: the rig it recorded", log_path.display()))?;
    let anchor = anchor(&header, log_path)?;
    let file = rules.create(out)?;
    let version = log.version();
    let src = Source {
        header: &header,
        version,
        records: std::iter::from_fn(|| log.next_record()),
    };
    let (s, file) = export(
        src,
        minslip_foxglove_bridge::scene::Body::of(&rig),
        anchor,
        events,
        out,
        file,
    )
    .with_context(|| format!("writing {}", out.display()))?;
    file.commit()?;
    Ok((s, log.damage))
}

/// The summary lines of an export.
pub fn summary(w: &mut impl Write, s: &McapSummary) -> std::io::Result<()> {
    writeln!(w, "mcap: {} (open it in Foxglove)", s.path.display())?;
    for (ch, n) in s.channels.iter().filter(|(_, n)| **n > 0) {
        writeln!(w, "  {ch:<28} {n:>8} messages")?;
    }
    if s.skipped > 0 {
        writeln!(w, "  {} records on no channel (unknown topics)", s.skipped)?;
    }
    Ok(())
}
