//! The terrain map's figures in a service's statistics: the estimator's (the map hop, the
//! map's age) and the mapper's (the time per scan). Their counters are their services' own
//! types, carried as [`crate::counters::Counted`].

use crate::stats::Hist;
use serde::{Deserialize, Serialize};

/// The foot estimator's figures with the terrain mapper: the map's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimatorStats {
    /// The `terrain_map` hop: the mapper's publish to the estimator's first read of the map, ns.
    pub map_hop: Option<Hist>,
    /// The age of the map at each estimate that used it (from the sample its pose came from),
    /// ns at the loop's rate.
    pub map_age: Option<Hist>,
}

/// The terrain mapper's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapperStats {
    /// Time per scan (cast, fuse, write the map in place, publish), ns.
    pub scan: Option<Hist>,
}
