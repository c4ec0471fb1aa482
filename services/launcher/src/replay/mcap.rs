//! A recorded log as MCAP for Foxglove (`minslip log LOG --mcap OUT`, and `minslip run --mcap`
//! after the run, from its log): the glue between the log, its rig and the exporter.

use anyhow::{Context, Result};
use minslip_foxglove_bridge::export::{Event, McapSummary, export};
use minslip_outfile::Rules;
use minslip_record::{Log, WallAnchor};
use std::io::Write;
use std::path::Path;

/// The log's wall-clock anchor; a log written without one is anchored at its file's last
/// change, taken as its last record's time.
fn anchor(log: &Log, path: &Path) -> WallAnchor {
    if let Some(a) = log.header.wall_anchor {
        return a;
    }
    let unix_ns = std::fs::metadata(path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos() as u64);
    WallAnchor {
        monotonic_ns: log.records.last().map_or(0, |r| r.recorded_ns),
        unix_ns,
    }
}

/// Writes `log` (read from `log_path`) to `out` as MCAP, with `events`, under `rules` (which
/// must hold the log as an input): complete or not at all, nothing removed on a failure.
pub fn write(
    log: &Log,
    log_path: &Path,
    out: &Path,
    events: &[Event],
    rules: &Rules,
) -> Result<McapSummary> {
    let (rig, _) = super::rig_of(&log.header, log_path)
        .with_context(|| format!("{}: the rig it recorded", log_path.display()))?;
    let file = rules.create(out)?;
    let (s, file) = export(
        log,
        minslip_foxglove_bridge::scene::Body::of(&rig),
        anchor(log, log_path),
        events,
        out,
        file,
    )
    .with_context(|| format!("writing {}", out.display()))?;
    file.commit()?;
    Ok(s)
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
