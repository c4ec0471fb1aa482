//! The terrain map in a run's figures: the `terrain_map` hop (the mapper's publish
//! to the estimator's first read of the map), the map's age when an estimate used it, the
//! mapper's time per scan, and where each foot's slope came from.

use crate::output::Percentiles;
use minslip_foot_estimator::EstimatorCounters;
use minslip_messages::ServiceId;
use minslip_messages::foot_estimate::map_fallback;
use minslip_messages::terrain_map::TerrainMap;
use minslip_node::ServiceStats;
use minslip_terrain_mapper::scan::MapperCounters;
use serde::Serialize;
use std::collections::BTreeMap;

/// The run report's `terrain_map`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MapReport {
    /// Bytes of one map sample (loaned and written in place).
    pub sample_bytes: usize,
    /// Maps the mapper published.
    pub maps_published: u64,
    /// Maps the estimator took (the newest when one came; older ones it never read).
    pub maps_received: u64,
    /// Publish -> the estimator's first read, us.
    pub hop_us: Percentiles,
    /// The map's age when an estimate used it (from the sample its pose came from), us.
    pub age_us: Percentiles,
    /// The mapper's time per scan (cast, fuse, write in place, publish), us.
    pub scan_us: Percentiles,
    /// Foot planes fitted from the map (the plan's slopes with `solver.slopes =
    /// "terrain-map"`, published beside them otherwise).
    pub map_slopes: u64,
    /// Feet the map gave no plane for, by reason (`no_map`, `stale`, `outside`,
    /// `too_few_cells`); with `terrain-map` they fell back to `foot-line`.
    pub fallbacks: BTreeMap<String, u64>,
    /// Known cells of the last map.
    pub known_cells: u64,
    /// Times the grid moved with the walker (by whole cells, keeping what it knew).
    pub scrolls: u64,
    /// Known cells those moves let go off the grid's trailing edge.
    pub cells_dropped: u64,
}

impl MapReport {
    /// From the mapper's and the estimator's statistics; `None` when neither mapped.
    pub fn of(stats: &BTreeMap<ServiceId, ServiceStats>) -> Option<Self> {
        let mapper = stats.get(&ServiceId::TerrainMapper).and_then(|s| {
            Some((
                s.mapper()?,
                s.counters.typed::<MapperCounters>().unwrap_or_default(),
            ))
        });
        let est = stats.get(&ServiceId::FootEstimator).and_then(|s| {
            let e = s.estimator().filter(|e| e.map_hop.is_some())?;
            Some((
                e,
                s.counters.typed::<EstimatorCounters>().unwrap_or_default(),
            ))
        });
        if mapper.is_none() && est.is_none() {
            return None;
        }
        let mut r = MapReport {
            sample_bytes: size_of::<TerrainMap>(),
            ..Default::default()
        };
        if let Some((m, mc)) = mapper {
            r.maps_published = mc.maps;
            r.known_cells = mc.known_cells;
            r.scrolls = mc.scrolls;
            r.cells_dropped = mc.cells_dropped;
            r.scan_us = m
                .scan
                .as_ref()
                .map(Percentiles::of_hist)
                .unwrap_or_default();
        }
        if let Some((e, c)) = est {
            r.maps_received = c.maps_received;
            r.map_slopes = c.map_slopes;
            r.hop_us = e
                .map_hop
                .as_ref()
                .map(Percentiles::of_hist)
                .unwrap_or_default();
            r.age_us = e
                .map_age
                .as_ref()
                .map(Percentiles::of_hist)
                .unwrap_or_default();
            for (code, name) in map_fallback::NAMES {
                if code == map_fallback::NONE {
                    continue;
                }
                r.fallbacks.insert(name.to_string(), c.map_count(code));
            }
        }
        Some(r)
    }

    /// The summary's lines.
    pub fn summary(&self, w: &mut impl std::io::Write) -> std::io::Result<()> {
        let fell: u64 = self.fallbacks.values().sum();
        writeln!(
            w,
            "terrain map: {} maps of {} KB published, {} read by the estimator; hop p50 {:.1} us p99 {:.1} us; age when used p50 {:.1} ms; scan p50 {:.1} ms",
            self.maps_published,
            self.sample_bytes / 1024,
            self.maps_received,
            self.hop_us.p50,
            self.hop_us.p99,
            self.age_us.p50 / 1e3,
            self.scan_us.p50 / 1e3,
        )?;
        if self.scrolls > 0 {
            writeln!(
                w,
                "  the grid moved with the walker {} times, letting {} known cells go",
                self.scrolls, self.cells_dropped
            )?;
        }
        let why: Vec<String> = self
            .fallbacks
            .iter()
            .filter(|(_, n)| **n > 0)
            .map(|(k, n)| format!("{k} {n}"))
            .collect();
        writeln!(
            w,
            "  foot planes fitted from the map {}, none for {}{} (those use foot-line under slopes = \"terrain-map\")",
            self.map_slopes,
            fell,
            if why.is_empty() {
                String::new()
            } else {
                format!(" ({})", why.join(", "))
            }
        )
    }
}
