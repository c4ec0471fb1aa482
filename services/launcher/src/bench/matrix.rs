//! The benchmark matrix: transport x placement x scheduling x load at 1 kHz, iceoryx2's
//! default service type beside minslip's own, plus 500 Hz, 2 kHz and 16 legs for the default
//! configuration; and the rig text of each configuration, made from the base rig's.

use anyhow::{Context, Result};
use minslip_messages::ServiceId;
use minslip_rig::Rig;
use serde::Serialize;

/// Process placements the matrix covers.
pub const PLACEMENTS: [&str; 3] = ["one-core", "emulator-own-core", "free"];

/// One configuration of the matrix.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Config {
    /// Unique name, e.g. `iceoryx2/one-core/fifo/idle/1000hz/8legs`.
    pub name: String,
    /// "iceoryx2", "iceoryx2-socket" or "uds".
    pub transport: &'static str,
    /// One of [`PLACEMENTS`].
    pub placement: &'static str,
    /// "fifo" or "other".
    pub sched: &'static str,
    /// "idle" or "hog".
    pub load: &'static str,
    /// Tick rate.
    pub rate_hz: f64,
    /// Legs of the walker.
    pub legs: usize,
}

/// The matrix, in run order.
pub fn matrix(base_legs: usize) -> Vec<Config> {
    let mut out = Vec::new();
    let mk = |transport, placement, sched, load, rate_hz: f64, legs: usize| Config {
        name: format!("{transport}/{placement}/{sched}/{load}/{rate_hz}hz/{legs}legs"),
        transport,
        placement,
        sched,
        load,
        rate_hz,
        legs,
    };
    for transport in ["iceoryx2", "uds"] {
        for placement in PLACEMENTS {
            for sched in ["fifo", "other"] {
                for load in ["idle", "hog"] {
                    out.push(mk(transport, placement, sched, load, 1000.0, base_legs));
                }
            }
        }
    }
    // iceoryx2 with its default service type (socket events), beside minslip's own.
    for load in ["idle", "hog"] {
        out.push(mk(
            "iceoryx2-socket",
            "one-core",
            "fifo",
            load,
            1000.0,
            base_legs,
        ));
    }
    out.push(mk("iceoryx2", "one-core", "fifo", "idle", 500.0, base_legs));
    out.push(mk(
        "iceoryx2", "one-core", "fifo", "idle", 2000.0, base_legs,
    ));
    out.push(mk("iceoryx2", "one-core", "fifo", "idle", 1000.0, 16));
    out
}

fn cpus_for(placement: &str, service: ServiceId) -> Vec<i64> {
    match placement {
        "one-core" => vec![1],
        "emulator-own-core" if service.is_actuator_side() => vec![0],
        "emulator-own-core" => vec![1],
        _ => vec![0, 1],
    }
}

/// The rig text of a configuration, from the base rig's text.
pub(crate) fn variant(base: &str, base_rig: &Rig, c: &Config) -> Result<String> {
    let mut t: toml::Table = base.parse().context("base rig is not a TOML table")?;
    let mut procs = toml::Table::new();
    procs.insert("sched".into(), c.sched.into());
    for s in base_rig.group() {
        let mut p = toml::Table::new();
        p.insert(
            "cpus".into(),
            toml::Value::Array(
                cpus_for(c.placement, s)
                    .into_iter()
                    .map(toml::Value::from)
                    .collect(),
            ),
        );
        procs.insert(s.name().into(), p.into());
    }
    t.insert("processes".into(), procs.into());
    let mut lp = table_of(&t, "loop");
    lp.insert("rate_hz".into(), c.rate_hz.into());
    lp.remove("deadline_us");
    lp.insert("transport".into(), c.transport.into());
    t.insert("loop".into(), lp.into());
    if c.legs != base_rig.legs() {
        // A longer frame walker: legs in two rows along x, on one sloped plane.
        let stroke = [
            base_rig.walker.geometry.legs()[0].l_min_m,
            base_rig.walker.geometry.legs()[0].l_max_m,
        ];
        let per_side = c.legs.div_ceil(2);
        let mut legs = Vec::new();
        for i in 0..c.legs {
            let (row, k) = (i / per_side, i % per_side);
            let x = -1.5 + 3.0 * k as f64 / (per_side.max(2) - 1) as f64;
            let y = if row == 0 { 1.0 } else { -1.0 };
            let mut l = toml::Table::new();
            l.insert("name".into(), format!("leg{i}").into());
            l.insert("hip_m".into(), toml::Value::Array(vec![x.into(), y.into()]));
            l.insert(
                "stroke_m".into(),
                toml::Value::Array(vec![stroke[0].into(), stroke[1].into()]),
            );
            legs.push(toml::Value::Table(l));
        }
        t.insert("legs".into(), toml::Value::Array(legs));
        let mut terrain = toml::Table::new();
        terrain.insert("kind".into(), "plane".into());
        terrain.insert("pitch_slope_deg".into(), 5.0.into());
        terrain.insert("roll_slope_deg".into(), (-3.0).into());
        t.insert("terrain".into(), terrain.into());
        let mut init = table_of(&t, "initial");
        init.insert(
            "body_height_m".into(),
            (0.5 * (stroke[0] + stroke[1])).into(),
        );
        t.insert("initial".into(), init.into());
    }
    Ok(toml::to_string(&t)?)
}

/// A copy of the rig's table `key` (empty when the rig has none).
fn table_of(t: &toml::Table, key: &str) -> toml::Table {
    t.get(key)
        .and_then(|v| v.as_table())
        .cloned()
        .unwrap_or_default()
}
