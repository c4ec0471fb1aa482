//! `minslip log LOG`: a recorded log's summary (topics, ticks, gaps, what the reader
//! skipped), or one topic as CSV ([`csv`]).

use crate::cli::LogArgs;
use anyhow::{Result, bail};
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::leg_targets::LegTargets;
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::sensor_sample::SensorSample;
use minslip_messages::setpoints::Setpoints;
use minslip_messages::terrain_map;
use minslip_messages::{LoopSample, TopicId};
use minslip_outfile::Rules;
use minslip_record::{Log, read};
use serde::Serialize;
use std::io::Write;

pub use super::csv::csv;

/// Per-topic counts of a log.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TopicSummary {
    /// Topic.
    pub topic: &'static str,
    /// Samples.
    pub samples: u64,
    /// Lowest and highest tick (loop topics).
    pub seq_range: Option<(u64, u64)>,
    /// Ticks missing between them.
    pub gaps: u64,
}

fn seqs<T: LoopSample>(log: &Log) -> Vec<u64> {
    let mut v: Vec<u64> = log.samples::<T>().iter().map(|x| x.env().seq).collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// The ticks of the first and last map's poses.
fn map_ticks(log: &Log) -> Option<(u64, u64)> {
    let tag = TopicId::TerrainMap.tag();
    // The tick is the map's first field: read it, not the whole 0.5 MB.
    let seq = |r: &minslip_record::Record| terrain_map::ids_of(&r.payload).map(|(s, _)| s);
    let mut it = log
        .records
        .iter()
        .filter(|r| r.topic == tag)
        .filter_map(seq);
    let first = it.next()?;
    Some((first, it.next_back().unwrap_or(first)))
}

/// Summary of a log.
pub fn summary(log: &Log) -> Vec<TopicSummary> {
    TopicId::RECORDED
        .iter()
        .map(|&id| {
            let s = match id {
                TopicId::RawFrame => seqs::<RawFrame>(log),
                TopicId::SensorSample => seqs::<SensorSample>(log),
                TopicId::FootEstimate => seqs::<FootEstimate>(log),
                TopicId::LegTargets => seqs::<LegTargets>(log),
                TopicId::Setpoints => seqs::<Setpoints>(log),
                _ => Vec::new(),
            };
            let range = s.first().zip(s.last()).map(|(a, b)| (*a, *b));
            let gaps = range.map_or(0, |(a, b)| (b - a + 1).saturating_sub(s.len() as u64));
            // A map per scan, named by the tick of its pose: its ticks have no gaps to count.
            let range = match id {
                TopicId::TerrainMap => map_ticks(log),
                _ => range,
            };
            TopicSummary {
                topic: id.name(),
                samples: log.records.iter().filter(|r| r.topic == id.tag()).count() as u64,
                seq_range: range,
                gaps,
            }
        })
        .collect()
}

/// `minslip log`.
pub fn main(a: &LogArgs) -> Result<u8> {
    let log = read(&a.log)?;
    let rules = Rules::force(a.force).input(&a.log);
    for out in [&a.mcap, &a.csv].into_iter().flatten() {
        rules.check(out)?;
    }
    if a.mcap.is_some() || a.csv.is_some() {
        // What the export leaves out, as the summary would say it.
        let mut err = std::io::stderr().lock();
        for d in &log.damage {
            writeln!(err, "minslip log: {}: {}", a.log.display(), damage_line(d))?;
        }
    }
    if let Some(out) = &a.mcap {
        let s = super::mcap::write(&log, &a.log, out, &[], &rules)?;
        if out.as_os_str() != minslip_outfile::STDOUT {
            super::mcap::summary(&mut std::io::stdout().lock(), &s)?;
        }
        return Ok(0);
    }
    if let Some(topic) = &a.topic {
        match &a.csv {
            Some(p) => {
                let mut f = rules.create(p)?;
                csv(&log, topic, &mut f)?;
                f.commit()?;
            }
            None => csv(&log, topic, &mut std::io::stdout().lock())?,
        }
        return Ok(0);
    } else if a.csv.is_some() {
        bail!("--csv needs --topic: which topic to export");
    }
    let mut out = std::io::stdout().lock();
    let h = &log.header;
    writeln!(
        out,
        "{}: minslip log v{} (minslip {}), rig {}, scenario {}, transport {}",
        a.log.display(),
        log.version,
        h.minslip,
        h.rig,
        h.scenario,
        h.transport
    )?;
    for p in &h.placement {
        writeln!(
            out,
            "  {:<18} cpus {:?} {} {}",
            p.service.name(),
            p.cpus,
            p.sched,
            p.priority
        )?;
    }
    writeln!(
        out,
        "{} records{}",
        log.records.len(),
        if log.torn_bytes > 0 {
            format!(", {} bytes of a torn last record ignored", log.torn_bytes)
        } else {
            String::new()
        }
    )?;
    for s in summary(&log) {
        let range = s
            .seq_range
            .map_or_else(|| "-".to_string(), |(a, b)| format!("ticks {a}..{b}"));
        writeln!(
            out,
            "  {:<17} {:>8} samples  {range}  gaps {}",
            s.topic, s.samples, s.gaps
        )?;
    }
    if log.unknown_topics > 0 {
        writeln!(
            out,
            "  {} records of topics this minslip does not know",
            log.unknown_topics
        )?;
    }
    for d in &log.damage {
        writeln!(out, "  {}", damage_line(d))?;
    }
    Ok(0)
}

/// One damaged part of a log, as `log`, its exports and `replay` say it.
pub fn damage_line(d: &minslip_record::Damage) -> String {
    format!(
        "skipped at byte {}: {}{}",
        d.offset,
        d.what,
        d.records_lost
            .map_or_else(String::new, |n| format!(" ({n} records lost)"))
    )
}
