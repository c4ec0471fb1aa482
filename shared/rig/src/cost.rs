//! Settings checked by what they cost, not only by range: a rig whose mapper casts more rays
//! per scan than it has time for, or whose map fit reads more cells per tick than the
//! estimator's share of the period, is refused at load with the figure, before a run finds it
//! out (a mapper killed for a scan that outlasts its heartbeat, an estimator late on every
//! tick).
//!
//! The costs are upper bounds of what was measured, with room for a slower machine:
//! [`RAY_NS`] per ray cast and fused (0.33 us measured: the default 280 x 280 rays in 26 ms,
//! AMD EPYC, 2 vCPUs), [`GENERATED_RAY_NS`] on a generated terrain (2.1 us measured: the same
//! rays on the default rough ground in 166 ms, each ray marching the analytic field),
//! [`CELL_NS`] per cell a plane fit reads (3.2 ns measured: eight feet over a whole 256 x 256
//! map in 1.7 ms).

use crate::RigError;
use crate::check::Ctx;
use crate::deploy::Deployment;
use crate::mapper::Mapper;

/// What one ray of a scan costs at most, ns (cast on the terrain, fused into the grid).
pub const RAY_NS: f64 = 1000.0;

/// The same on a generated terrain (its rays march an analytic field).
pub const GENERATED_RAY_NS: f64 = 5000.0;

/// What one cell of a foot's plane fit costs at most, ns.
pub const CELL_NS: f64 = 10.0;

/// The share of the loop's period the estimator's map fits may take, over every foot.
pub const FIT_SHARE: f64 = 0.25;

/// Checks the mapper of `m` (when it runs) against the time it has: a scan within the
/// mapper's period (it beats between scans, and its heartbeat timeout is at least two periods:
/// `Rig::heartbeat_timeout_ns_of`), the fits of every foot of `legs` within [`FIT_SHARE`] of
/// the loop's period.
pub(crate) fn check(
    c: &Ctx<'_>,
    m: &Mapper,
    terrain: &minslip_math::Terrain,
    d: &Deployment,
    legs: usize,
) -> Result<(), RigError> {
    if !m.enabled {
        return Ok(());
    }
    let ray_ns = match terrain {
        minslip_math::Terrain::Generated(_) => GENERATED_RAY_NS,
        _ => RAY_NS,
    };
    let budget_ms = m.period_ns() as f64 / 1e6;
    let rays = m.rays_per_scan();
    let scan_ms = rays as f64 * ray_ns / 1e6;
    if scan_ms > budget_ms {
        let most = (budget_ms * 1e6 / ray_ns) as usize;
        let side = (most as f64).sqrt().floor().max(2.0);
        let finest = m.fov_rad.to_degrees() / (side - 1.0);
        return Err(c.err(
            "mapper.resolution_deg",
            m.resolution_rad.to_degrees(),
            format!(
                "casts {rays} rays a scan ({} a side over mapper.fov_deg {:.1}), about {scan_ms:.0} ms at {ray_ns:.0} ns a ray{}, over the {budget_ms:.0} ms a scan may take (the mapper's period, mapper.rate_hz {}): at most {most} rays, a resolution of at least {finest:.2} deg",
                m.rays_per_side(),
                m.fov_rad.to_degrees(),
                if ray_ns == GENERATED_RAY_NS {
                    " on a generated terrain"
                } else {
                    ""
                },
                m.rate_hz
            ),
        ));
    }
    let cells = m.cells_per_fit();
    let fit_us = (cells * legs) as f64 * CELL_NS / 1e3;
    let loop_us = d.control_loop.period_ns() as f64 / 1e3;
    let allowed_us = FIT_SHARE * loop_us;
    if fit_us > allowed_us {
        let most = (allowed_us * 1e3 / (CELL_NS * legs as f64)) as usize;
        let radius = m.cell_m * (most as f64 / std::f64::consts::PI).sqrt();
        return Err(c.err(
            "mapper.fit_radius_m",
            m.fit_radius_m,
            format!(
                "fits {cells} cells around each of {legs} feet every tick, about {fit_us:.0} us at {CELL_NS:.0} ns a cell, over the {allowed_us:.0} us ({:.0} % of the loop's {loop_us:.0} us period) the estimator may spend on it: at most {most} cells a foot, a radius of at most {radius:.3} m at mapper.cell_m {}",
                FIT_SHARE * 100.0,
                m.cell_m
            ),
        ));
    }
    Ok(())
}
