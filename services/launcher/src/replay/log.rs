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
use minslip_record::LogReader;
use serde::Serialize;
use std::collections::BTreeMap;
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

/// The ticks seen of one topic, as disjoint runs `start -> end` (inclusive): as many entries
/// as the log has gaps, whatever its length.
#[derive(Debug, Default)]
struct Ticks(BTreeMap<u64, u64>);

impl Ticks {
    fn insert(&mut self, seq: u64) {
        let prev = self.0.range(..=seq).next_back().map(|(&s, &e)| (s, e));
        if prev.is_some_and(|(_, e)| seq <= e) {
            return;
        }
        // A run that starts right after it joins it.
        let end = seq
            .checked_add(1)
            .and_then(|n| self.0.remove(&n))
            .unwrap_or(seq);
        match prev {
            Some((s, e)) if e.checked_add(1) == Some(seq) => self.0.insert(s, end),
            _ => self.0.insert(seq, end),
        };
    }

    /// Lowest and highest tick, and the ticks missing between them.
    fn range_and_gaps(&self) -> (Option<(u64, u64)>, u64) {
        let (Some((&lo, _)), Some((_, &hi))) = (self.0.first_key_value(), self.0.last_key_value())
        else {
            return (None, 0);
        };
        // In u128: a hostile log's ticks may span all of u64.
        let have: u128 = self.0.iter().map(|(s, e)| u128::from(e - s) + 1).sum();
        let span = u128::from(hi - lo) + 1;
        let gaps = u64::try_from(span.saturating_sub(have)).unwrap_or(u64::MAX);
        (Some((lo, hi)), gaps)
    }
}

/// What one pass over a log counts per topic.
#[derive(Debug, Default)]
pub struct Tally {
    samples: [u64; TopicId::RECORDED.len()],
    ticks: [Ticks; TopicId::RECORDED.len()],
    /// The first and last map's pose ticks.
    maps: Option<(u64, u64)>,
    /// Records read.
    pub records: u64,
}

impl Tally {
    /// Counts one record.
    pub fn offer(&mut self, r: &minslip_record::Record) {
        self.records += 1;
        let Some(i) = TopicId::RECORDED.iter().position(|t| t.tag() == r.topic) else {
            return;
        };
        self.samples[i] += 1;
        let seq = match TopicId::RECORDED[i] {
            TopicId::RawFrame => seq_of::<RawFrame>(r),
            TopicId::SensorSample => seq_of::<SensorSample>(r),
            TopicId::FootEstimate => seq_of::<FootEstimate>(r),
            TopicId::LegTargets => seq_of::<LegTargets>(r),
            TopicId::Setpoints => seq_of::<Setpoints>(r),
            TopicId::TerrainMap => {
                // The tick is the map's first field: read it, not the whole 0.5 MB.
                if let Some((s, _)) = terrain_map::ids_of(&r.payload) {
                    self.maps = Some(self.maps.map_or((s, s), |(a, _)| (a, s)));
                }
                None
            }
            _ => None,
        };
        if let Some(s) = seq {
            self.ticks[i].insert(s);
        }
    }

    /// The summary of what was counted.
    pub fn summary(&self) -> Vec<TopicSummary> {
        TopicId::RECORDED
            .iter()
            .enumerate()
            .map(|(i, &id)| {
                let (range, gaps) = self.ticks[i].range_and_gaps();
                // A map per scan, named by the tick of its pose: its ticks have no gaps to count.
                let range = match id {
                    TopicId::TerrainMap => self.maps,
                    _ => range,
                };
                TopicSummary {
                    topic: id.name(),
                    samples: self.samples[i],
                    seq_range: range,
                    gaps,
                }
            })
            .collect()
    }
}

fn seq_of<T: LoopSample>(r: &minslip_record::Record) -> Option<u64> {
    minslip_record::from_bytes::<T>(&r.payload).map(|x| x.env().seq)
}

/// `minslip log`.
pub fn main(a: &LogArgs) -> Result<u8> {
    let (header, mut log) = LogReader::open(&a.log)?;
    let rules = Rules::force(a.force).input(&a.log);
    for out in [&a.mcap, &a.csv].into_iter().flatten() {
        rules.check(out)?;
    }
    if a.csv.is_some() && a.topic.is_none() {
        bail!("--csv needs --topic: which topic to export");
    }
    // What an export left out, as the summary would say it.
    let say_damage = |damage: &[minslip_record::Damage]| -> std::io::Result<()> {
        let mut err = std::io::stderr().lock();
        for d in damage {
            writeln!(err, "minslip log: {}: {}", a.log.display(), damage_line(d))?;
        }
        Ok(())
    };
    if let Some(out) = &a.mcap {
        let (s, damage) = super::mcap::write(&a.log, out, &[], &rules)?;
        say_damage(&damage)?;
        if out.as_os_str() != minslip_outfile::STDOUT {
            super::mcap::summary(&mut std::io::stdout().lock(), &s)?;
        }
        return Ok(0);
    }
    if let Some(topic) = &a.topic {
        let damage = match &a.csv {
            Some(p) => {
                let mut f = rules.create(p)?;
                let d = csv(&a.log, &header, topic, &mut f)?;
                f.commit()?;
                d
            }
            None => csv(&a.log, &header, topic, &mut std::io::stdout().lock())?,
        };
        say_damage(&damage)?;
        return Ok(0);
    }
    let mut tally = Tally::default();
    while let Some(r) = log.next_record() {
        tally.offer(&r);
    }
    let mut out = std::io::stdout().lock();
    let h = &header;
    writeln!(
        out,
        "{}: minslip log v{} (minslip {}), rig {}, scenario {}, transport {}",
        a.log.display(),
        log.version(),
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
        tally.records,
        if log.torn_bytes > 0 {
            format!(", {} bytes of a torn last record ignored", log.torn_bytes)
        } else {
            String::new()
        }
    )?;
    for s in tally.summary() {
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

#[cfg(test)]
mod tests {
    use super::Ticks;

    /// Ticks in any order, repeated or not, make runs; the gaps are the ticks between the
    /// lowest and the highest that are in none.
    #[test]
    fn ticks_count_their_gaps_in_runs() {
        let mut t = Ticks::default();
        for s in [5, 3, 4, 4, 10, 8, 9, 20, 2, u64::MAX] {
            t.insert(s);
        }
        let runs: Vec<(u64, u64)> = t.0.iter().map(|(a, b)| (*a, *b)).collect();
        assert_eq!(runs, vec![(2, 5), (8, 10), (20, 20), (u64::MAX, u64::MAX)]);
        let (range, gaps) = t.range_and_gaps();
        assert_eq!(range, Some((2, u64::MAX)));
        assert_eq!(gaps, u64::MAX - 2 + 1 - 9);
        let mut t = Ticks::default();
        t.insert(0);
        t.insert(u64::MAX);
        assert_eq!(t.range_and_gaps(), (Some((0, u64::MAX)), u64::MAX - 1));
        let mut t = Ticks::default();
        for s in (0..1000).rev() {
            t.insert(s);
        }
        assert_eq!(t.0.len(), 1);
        assert_eq!(t.range_and_gaps(), (Some((0, 999)), 0));
    }
}
