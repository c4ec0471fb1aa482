//! The benchmark matrix: transport x placement x scheduling x load at 1 kHz, iceoryx2's
//! default service type beside minslip's own, plus 500 Hz, 2 kHz and 16 legs for the default
//! configuration; and the rig of each configuration, made from the base rig's with the typed
//! rig builder.

use anyhow::Result;
use minslip_messages::ServiceId;
use minslip_names::Named;
use minslip_rig::Rig;
use minslip_rig::builder::{LegSpec, PlaneSpec, RigBuilder};
use minslip_rig::deploy::{Sched, TransportKind};
use serde::Serialize;

/// Process placements the matrix covers.
pub const PLACEMENTS: [&str; 3] = ["one-core", "emulator-own-core", "free"];

/// One configuration of the matrix.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Config {
    /// Unique name, e.g. `iceoryx2/one-core/fifo/idle/1000hz/8legs`.
    pub name: String,
    /// The loop's transport.
    pub transport: TransportKind,
    /// One of [`PLACEMENTS`].
    pub placement: &'static str,
    /// The services' scheduling class.
    pub sched: Sched,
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
    let mk =
        |transport: TransportKind, placement, sched: Sched, load, rate_hz: f64, legs: usize| {
            Config {
                name: format!(
                    "{}/{placement}/{}/{load}/{rate_hz}hz/{legs}legs",
                    transport.name(),
                    sched.name()
                ),
                transport,
                placement,
                sched,
                load,
                rate_hz,
                legs,
            }
        };
    for transport in [TransportKind::Iceoryx2, TransportKind::Uds] {
        for placement in PLACEMENTS {
            for sched in [Sched::Fifo, Sched::Other] {
                for load in ["idle", "hog"] {
                    out.push(mk(transport, placement, sched, load, 1000.0, base_legs));
                }
            }
        }
    }
    // iceoryx2 with its default service type (socket events), beside minslip's own.
    for load in ["idle", "hog"] {
        out.push(mk(
            TransportKind::Iceoryx2Socket,
            "one-core",
            Sched::Fifo,
            load,
            1000.0,
            base_legs,
        ));
    }
    let (iox, fifo) = (TransportKind::Iceoryx2, Sched::Fifo);
    out.push(mk(iox, "one-core", fifo, "idle", 500.0, base_legs));
    out.push(mk(iox, "one-core", fifo, "idle", 2000.0, base_legs));
    out.push(mk(iox, "one-core", fifo, "idle", 1000.0, 16));
    out
}

fn cpus_for(placement: &str, service: ServiceId) -> Vec<usize> {
    match placement {
        "one-core" => vec![1],
        "emulator-own-core" if service.is_actuator_side() => vec![0],
        "emulator-own-core" => vec![1],
        _ => vec![0, 1],
    }
}

/// The rig of a configuration: the base rig with its rate, transport, scheduling and
/// placement, and for another leg count a longer frame walker (legs in two rows along x, on
/// one sloped plane).
pub(crate) fn variant(base_rig: &Rig, c: &Config) -> Result<RigBuilder> {
    let mut b = RigBuilder::from_rig(base_rig)?
        .rate_hz(c.rate_hz)
        .transport(c.transport)
        .sched(c.sched);
    for s in base_rig.group() {
        b = b.cpus(s, cpus_for(c.placement, s));
    }
    if c.legs != base_rig.legs() {
        let stroke = [
            base_rig.walker.geometry.legs()[0].l_min_m,
            base_rig.walker.geometry.legs()[0].l_max_m,
        ];
        let per_side = c.legs.div_ceil(2);
        let legs: Vec<LegSpec> = (0..c.legs)
            .map(|i| {
                let (row, k) = (i / per_side, i % per_side);
                LegSpec {
                    name: format!("leg{i}"),
                    hip_m: [
                        -1.5 + 3.0 * k as f64 / (per_side.max(2) - 1) as f64,
                        if row == 0 { 1.0 } else { -1.0 },
                    ],
                    stroke_m: stroke,
                }
            })
            .collect();
        b = b
            .legs(&legs)
            .terrain_plane(PlaneSpec {
                pitch_slope_deg: 5.0,
                roll_slope_deg: -3.0,
                ..PlaneSpec::default()
            })
            .body_height_m(0.5 * (stroke[0] + stroke[1]));
    }
    Ok(b)
}
