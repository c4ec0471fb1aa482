//! `minslip service NAME`: one process of the group. Loads the rig, applies its placement
//! (affinity, SCHED_FIFO, mlockall; warnings and fall-back when not permitted), opens the
//! iceoryx2 node under the run's prefix, runs the service until SIGTERM/SIGINT and writes its
//! statistics into the run directory.

use crate::cli::ServiceArgs;
use anyhow::{Context, Result, bail};
use iceoryx2::prelude::ipc;
use minslip_rig::{Rig, Sched, Transport as TransportKind};
use minslip_transport::iox::Iox;
use minslip_transport::service::{
    ServiceCtx, ServiceError, ServiceStats, apply_placement, stop_flag,
};
use minslip_transport::uds::Uds;
use minslip_transport::{Clock, Monotonic, Transport};
use std::io::Write;
use std::sync::{Arc, Mutex};

/// Test hook: a service whose name this variable holds fails at start.
pub const FAIL_START_ENV: &str = "MINSLIP_FAIL_START";

/// Index of a service by name in `rig`'s group.
pub fn index(rig: &Rig, name: &str) -> Option<usize> {
    rig.service_names().iter().position(|s| *s == name)
}

/// Runs service `name` on transport `t` (any transport, any clock): the common entry point
/// for processes and in-process tests.
pub fn run_service<T: Transport, C: Clock>(
    name: &str,
    t: &T,
    clock: &C,
    rig: &Rig,
    ctx: &ServiceCtx,
) -> Result<ServiceStats, ServiceError> {
    match name {
        "actuator-emulator" => minslip_actuator_emulator::run(t, clock, rig, ctx),
        minslip_rig::HARDWARE_BRIDGE => minslip_hardware_bridge::run(t, clock, rig, ctx),
        "sensor-ingest" => minslip_sensor_ingest::run(t, clock, rig, ctx),
        "foot-estimator" => minslip_foot_estimator::run(t, clock, rig, ctx),
        "msza-solver" => minslip_msza_solver::run(t, clock, rig, ctx),
        "trajectory" => minslip_trajectory::run(t, clock, rig, ctx),
        other => Err(ServiceError::Setup(format!("no service named '{other}'"))),
    }
}

/// `minslip service`.
pub fn main(a: &ServiceArgs) -> Result<u8> {
    if std::env::var(FAIL_START_ENV).is_ok_and(|v| v == a.name) {
        bail!(
            "service {}: start failure injected by {FAIL_START_ENV}",
            a.name
        );
    }
    let rig = Rig::load(&a.rig)?;
    let Some(i) = index(&rig, &a.name) else {
        bail!(
            "no service named '{}' in rig {} (its backend is {}; expected one of {})",
            a.name,
            rig.name,
            rig.hardware.backend.as_str(),
            rig.service_names().join(", ")
        );
    };
    let stop = stop_flag();
    let p = &rig.processes.list[i];
    // CPUs and locked memory now; SCHED_FIFO only when the loop starts (`enter_loop`).
    let placement = apply_placement(&p.cpus, None, rig.processes.lock_memory);
    {
        let mut err = std::io::stderr().lock();
        for w in &placement.warnings {
            writeln!(err, "minslip service {}: warning: {w}", a.name)?;
        }
    }
    let transport = match &a.transport {
        Some(t) => TransportKind::parse(t)
            .with_context(|| format!("--transport '{t}': expected iceoryx2 or uds"))?,
        None => rig.control_loop.transport,
    };
    let ctx = ServiceCtx {
        index: i as u32,
        stop,
        report_dir: a.report_dir.clone(),
        placement: Arc::new(Mutex::new(placement)),
        fifo_priority: (rig.processes.sched == Sched::Fifo).then_some(p.priority),
        autostart: a.autostart,
    };
    let stats = match transport {
        TransportKind::Iceoryx2 => {
            // Onboard (no launcher), a unit restarted by systemd after a SIGKILL cleans up what
            // the dead process left. Under a launcher only the launcher cleans, before it
            // restarts a service: a second clean-up racing the others' opens interrupts them.
            if a.autostart {
                let _ = minslip_transport::cleanup::remove_dead_nodes(&a.prefix);
            }
            let t = Iox::<ipc::Service>::new(&format!("minslip-{}", a.name), &a.prefix)
                .with_context(|| format!("service {}", a.name))?;
            run_service(&a.name, &t, &Monotonic, &rig, &ctx)
        }
        TransportKind::Uds => {
            let t = Uds::new(&Uds::root_for(&a.prefix))
                .with_context(|| format!("service {}", a.name))?;
            run_service(&a.name, &t, &Monotonic, &rig, &ctx)
        }
    }
    .with_context(|| format!("service {}", a.name))?;
    stats
        .write(&a.report_dir)
        .with_context(|| format!("service {}: writing statistics", a.name))?;
    Ok(0)
}
