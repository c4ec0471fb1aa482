//! Terrain mapper: an emulated scanning range sensor on the body, casting rays on the rig's
//! terrain at `mapper.rate_hz` (default 10 Hz), its returns fused into a body-centred 2.5-D
//! elevation grid ([`scan`]) and published on `terrain_map`: about 0.5 MB a map, loaned and
//! written in place, never copied on the way. The estimator takes each foot's slope from it
//! (`solver.slopes = "terrain-map"`; report section 4.1.1's "terrain maps").
//!
//! Off the loop's path: the mapper reads the newest sensor sample without a listener (no one
//! wakes it), runs at the default scheduling policy on the CPUs the loop does not use, and
//! the estimator reads its newest map without waiting for it; a stalled or dead mapper only
//! makes the map old, and the estimator falls back to `foot-line` when it is.

pub mod scan;

use minslip_messages::sensor_sample::SensorSample;
use minslip_messages::status::state;
use minslip_messages::terrain_map::TerrainMap;
use minslip_node::Counters;
use minslip_node::counters::Counted;
use minslip_node::heartbeat::{Heartbeat, Progress};
use minslip_node::stats::{Allocs, Hist, MapperStats, new_histogram};
use minslip_node::{Detail, ServiceCtx, ServiceError, ServiceResult, ServiceStats};
use minslip_rig::Rig;
use minslip_transport::{Clock, Publish, Subscribe, Transport};
use scan::Scanner;
use std::time::Duration;

/// Longest sleep between looks at the stop flag and the heartbeat.
const NAP: Duration = Duration::from_millis(5);

/// Runs the mapper service until stopped.
pub fn run<T: Transport, C: Clock>(t: &T, clock: &C, rig: &Rig, ctx: &ServiceCtx) -> ServiceResult {
    let mut scanner = Scanner::new(rig).map_err(|e| ServiceError::Setup {
        what: "scanner",
        cause: Box::new(e),
    })?;
    let mut samples = t.side_subscriber::<SensorSample>()?;
    let mut maps = t.publisher::<TerrainMap>()?;
    let mut hb = Heartbeat::new(t, ctx.service)?;
    let mut scan_ns = new_histogram()?;
    let period_ns = rig.walker.mapper.period_ns();
    ctx.enter_loop();
    hb.ready(clock)?;
    let mut latest: Option<SensorSample> = None;
    let (mut next, mut iterations, mut last_seq) = (clock.now_ns(), 0u64, 0u64);
    while !ctx.stopping() {
        // The newest sample (the older pending ones are released unread): one copy of 0.5 KB
        // per look, not one per pending sample.
        if let Some(s) = samples.take_latest()? {
            latest = Some(*s);
        }
        let now = clock.now_ns();
        if now >= next {
            // A scan that overran (or a stall) does not queue up scans to catch up.
            next = (next + period_ns).max(now + period_ns / 2);
            match latest.as_ref().and_then(|s| scanner.pose(s)) {
                Some(pose) => {
                    let cast = scanner.scan(&pose);
                    maps.publish_in_place(|m| {
                        scanner.write(&pose, cast, m);
                        m.published_ns = clock.now_ns();
                    })?;
                    scan_ns.saturating_record(clock.now_ns().saturating_sub(now).max(1));
                    last_seq = pose.seq;
                }
                None => scanner.counters.no_pose += 1,
            }
        }
        iterations += 1;
        Allocs::warm(iterations);
        hb.beat_if_due(
            clock,
            state::RUNNING,
            Progress {
                processed: scanner.counters.maps,
                last_seq,
                ..Progress::default()
            },
            |out| scanner.counters.write_slots(out),
        )?;
        let wait = next.saturating_sub(clock.now_ns());
        std::thread::sleep(Duration::from_nanos(wait).min(NAP));
    }
    let m = MapperStats {
        scan: Some(Hist(scan_ns)),
    };
    Ok(ServiceStats::new(
        ctx,
        Allocs::now(iterations),
        Counted::of(&scanner.counters),
        Detail::Mapper(Box::new(m)),
    ))
}
