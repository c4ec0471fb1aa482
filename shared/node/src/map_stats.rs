//! The terrain map's figures in a service's statistics: the estimator's (the map hop, the
//! map's age, its counters ride in [`crate::stats::EstimatorCounters`]) and the mapper's.

use crate::stats::{EstimatorCounters, Hist};
use serde::{Deserialize, Serialize};

/// The foot estimator's figures: its counters and, with the terrain mapper, the map's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimatorStats {
    /// Counters.
    pub counters: EstimatorCounters,
    /// The `terrain_map` hop: the mapper's publish to the estimator's first read of the map, ns.
    pub map_hop: Option<Hist>,
    /// The age of the map at each estimate that used it (from the sample its pose came from),
    /// ns at the loop's rate.
    pub map_age: Option<Hist>,
}

crate::counters! {
    /// The terrain mapper's counters.
    pub struct MapperCounters {
        /// Maps published.
        maps,
        /// Rays cast.
        rays,
        /// Returns that fell in the grid.
        hits,
        /// Scans skipped: no sensor sample (no pose) yet, or no foot in contact.
        no_pose,
        /// Known cells of the last map.
        known_cells,
    }
    gauges: [known_cells]
}

/// The terrain mapper's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapperStats {
    /// Counters.
    pub counters: MapperCounters,
    /// Time per scan (cast, fuse, write the map in place, publish), ns.
    pub scan: Option<Hist>,
}

impl EstimatorCounters {
    /// The counter of map fall-back `code` (`foot_estimate::map_fallback`; `NONE`: the planes
    /// fitted, `map_slopes`).
    pub fn map_count_mut(&mut self, code: u8) -> &mut u64 {
        use minslip_messages::foot_estimate::map_fallback as f;
        match code {
            f::NONE => &mut self.map_slopes,
            f::NO_MAP => &mut self.map_fallback_no_map,
            f::STALE => &mut self.map_fallback_stale,
            f::OUTSIDE => &mut self.map_fallback_outside,
            _ => &mut self.map_fallback_too_few_cells,
        }
    }

    /// The count of map fall-back `code`, as [`EstimatorCounters::map_count_mut`].
    pub fn map_count(&self, code: u8) -> u64 {
        let mut c = *self;
        *c.map_count_mut(code)
    }
}
