//! `minslip service NAME`: one process of the group. Loads the checked rig (the launcher's
//! snapshot, or a rig file by hand), applies its placement
//! (affinity, mlockall; SCHED_FIFO when the loop starts; warnings and fall-back when not
//! permitted), joins the run's group on its transport, runs the service until SIGTERM/SIGINT
//! and writes its statistics into the run directory.

use crate::cli::ServiceArgs;
use crate::on_transport;
use anyhow::{Context, Result, bail};
use minslip_messages::ServiceId;
use minslip_node::Counters;
use minslip_node::{ServiceCtx, ServiceError, ServiceStats, apply_placement, stop_flag};
use minslip_rig::Rig;
use minslip_transport::{Clock, Connect, Monotonic, Transport};
use std::io::Write;
use std::sync::{Arc, Mutex};

/// Test hook: a service whose name this variable holds fails at start.
pub const FAIL_START_ENV: &str = "MINSLIP_FAIL_START";

/// Runs service `id` on transport `t` (any transport, any clock): the common entry point
/// for processes and in-process tests.
pub fn run_service<T: Transport, C: Clock>(
    t: &T,
    clock: &C,
    rig: &Rig,
    ctx: &ServiceCtx,
) -> Result<ServiceStats, ServiceError> {
    match ctx.service {
        ServiceId::ActuatorEmulator => minslip_actuator_emulator::run(t, clock, rig, ctx),
        ServiceId::HardwareBridge => minslip_hardware_bridge::run(t, clock, rig, ctx),
        ServiceId::SensorIngest => minslip_sensor_ingest::run(t, clock, rig, ctx),
        ServiceId::FootEstimator => minslip_foot_estimator::run(t, clock, rig, ctx),
        ServiceId::MszaSolver => minslip_msza_solver::run(t, clock, rig, ctx),
        ServiceId::Trajectory => minslip_trajectory::run(t, clock, rig, ctx),
        ServiceId::TerrainMapper => minslip_terrain_mapper::run(t, clock, rig, ctx),
    }
}

/// The names and the gauges of the counters service `id`'s heartbeats carry, in slot order:
/// its logic's own counters type (the actuator side's: the loop's, then its backend's). The
/// one table of them, beside the one of what each service runs.
pub fn counter_names(id: ServiceId) -> (Vec<&'static str>, Vec<&'static str>) {
    fn of<C: Counters>() -> (Vec<&'static str>, Vec<&'static str>) {
        (C::names(), C::gauges())
    }
    match id {
        ServiceId::ActuatorEmulator => of::<minslip_actuator_emulator::EmulatorBeat>(),
        ServiceId::HardwareBridge => of::<minslip_hardware_bridge::BridgeBeat>(),
        ServiceId::SensorIngest => of::<minslip_sensor_ingest::IngestCounters>(),
        ServiceId::FootEstimator => of::<minslip_foot_estimator::EstimatorCounters>(),
        ServiceId::MszaSolver => of::<minslip_msza_solver::SolverCounters>(),
        ServiceId::Trajectory => of::<minslip_trajectory::TrajectoryCounters>(),
        ServiceId::TerrainMapper => of::<minslip_terrain_mapper::scan::MapperCounters>(),
    }
}

fn join_and_run<T: Connect>(a: &ServiceArgs, rig: &Rig, ctx: &ServiceCtx) -> Result<ServiceStats> {
    let t = T::connect(&format!("minslip-{}", a.name), &a.prefix)
        .with_context(|| format!("service {}: joining group {}", a.name, a.prefix))?;
    let mut stats =
        run_service(&t, &Monotonic, rig, ctx).with_context(|| format!("service {}", a.name))?;
    // A connection iceoryx2 could not make loses every sample between the two ports, with no
    // error on either side: said in the report, with the recorder's account beside it.
    let failed = t.failed_connections();
    if failed > 0 {
        stats.notes.push(format!(
            "{}: {failed} connection(s) between its ports and a peer's could not be made (the samples between them were lost)",
            a.name
        ));
    }
    Ok(stats)
}

/// `minslip service`.
pub fn main(a: &ServiceArgs) -> Result<u8> {
    if std::env::var(FAIL_START_ENV).is_ok_and(|v| v == a.name.name()) {
        bail!(
            "service {}: start failure injected by {FAIL_START_ENV}",
            a.name
        );
    }
    // A launcher's child runs the checked rig it was given; by hand, a rig file is parsed.
    let rig = match (&a.snapshot, &a.rig) {
        (Some(s), _) => Rig::load_snapshot(s)?,
        (None, Some(r)) => Rig::load(r)?,
        (None, None) => bail!("service {}: give --snapshot or --rig", a.name),
    };
    let id = a.name;
    if !rig.group().contains(&id) {
        bail!(
            "service {} is not of rig {}'s group (its backend is {}; the group is {})",
            a.name,
            rig.name,
            rig.deploy.hardware.backend.as_str(),
            crate::run::names(&rig.group())
        );
    };
    let stop = stop_flag();
    let Some(p) = rig.deploy.processes.get(id) else {
        bail!("rig {} places no service {id}", rig.name);
    };
    // CPUs and locked memory now; SCHED_FIFO only when the loop starts (`enter_loop`).
    let procs = &rig.deploy.processes;
    let lock = procs
        .lock_memory
        .then_some(procs.lock_pages == minslip_rig::deploy::LockPages::All);
    let placement = apply_placement(&p.cpus, None, lock);
    {
        let mut err = std::io::stderr().lock();
        for w in &placement.warnings {
            writeln!(err, "minslip service {}: warning: {w}", a.name)?;
        }
    }
    let transport = crate::run::options::transport_flag(a.transport, &rig);
    let ctx = ServiceCtx {
        service: id,
        stop,
        report_dir: a.report_dir.clone(),
        placement: Arc::new(Mutex::new(placement)),
        fifo_priority: rig.deploy.processes.fifo_priority(id),
        autostart: a.autostart,
        interval_log: true,
        group: a.prefix.clone(),
        probe_windows: a.probe_window_ticks.map(|w| {
            let run = a.probe_run_ticks.unwrap_or(u64::MAX);
            minslip_node::windows::ProbeWindows::of_window(w, run)
        }),
    };
    // Onboard (no launcher), a unit restarted by systemd after a SIGKILL cleans up what the
    // dead process left. Under a launcher only the launcher cleans, before it restarts a
    // service: a second clean-up racing the others' opens interrupts them.
    if a.autostart && transport != minslip_rig::TransportKind::Uds {
        let _ = minslip_transport::cleanup::remove_dead_nodes(&a.prefix);
    }
    let stats = on_transport!(transport, join_and_run(a, &rig, &ctx))?;
    stats
        .write(&a.report_dir)
        .with_context(|| format!("service {}: writing statistics", a.name))?;
    Ok(0)
}
