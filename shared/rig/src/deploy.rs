//! The deployment of a rig: how the group runs, not what the walker is. The control loop's
//! rate, deadline and transport, the processes' placement and scheduling, their supervision,
//! and whether the actuator side is the emulator or the walker's controllers over UDP.

use crate::check::Ctx;
use crate::{RigError, raw};
use minslip_messages::ServiceId;

minslip_names::named! {
    /// Which transport carries the samples.
    pub enum TransportKind: "transport" {
        /// iceoryx2 shared memory (zero-copy) with minslip's own service type: a futex per
        /// listener, no allocation per sample (`minslip_transport::iox::LoopIpc`).
        Iceoryx2 = "iceoryx2",
        /// iceoryx2 shared memory with iceoryx2's default `ipc::Service` (a Unix datagram
        /// socket per listener): kept to measure against.
        Iceoryx2Socket = "iceoryx2-socket",
        /// Unix domain sockets, SOCK_SEQPACKET (the baseline).
        Uds = "uds",
    }
}

/// Control loop settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Loop {
    /// Tick rate, Hz.
    pub rate_hz: f64,
    /// Deadline for tick k's setpoints to reach the emulator, microseconds (default: one period).
    pub deadline_us: f64,
    /// The emulator's hybrid tick wait: it sleeps on the clock until this long before the tick
    /// is due, then spins the rest, so the tick is on time whatever the timer's wake-up
    /// lateness; only once the last tick's setpoints are in or overdue. Microseconds, 0: sleep
    /// all the way (at most half a period).
    pub tick_spin_us: f64,
    /// Transport.
    pub transport: TransportKind,
    /// Oldest sensor sample the solver acts on, microseconds.
    pub max_sample_age_us: f64,
    /// Cut-off of ingest's load-cell low-pass filter, Hz.
    pub force_filter_hz: f64,
}

impl Loop {
    /// Tick period, nanoseconds: the loop's one period, the one the tick timer runs at (every
    /// other figure of it derives from this).
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }

    /// Tick period, seconds ([`Loop::period_ns`]'s, for the integrators and filters).
    pub fn period_s(&self) -> f64 {
        self.period_ns() as f64 * 1e-9
    }

    /// Deadline, nanoseconds.
    pub fn deadline_ns(&self) -> u64 {
        (self.deadline_us * 1e3) as u64
    }

    /// The hybrid tick wait's spin, nanoseconds ([`Loop::tick_spin_us`]).
    pub fn tick_spin_ns(&self) -> u64 {
        (self.tick_spin_us * 1e3) as u64
    }
}

minslip_names::named! {
    /// Scheduling class of the services.
    pub enum Sched: "scheduling class" {
        /// SCHED_FIFO real-time.
        Fifo = "fifo",
        /// SCHED_OTHER (normal).
        Other = "other",
    }
}

minslip_names::named! {
    /// Which of a service's pages `lock_memory` locks.
    #[derive(Default)]
    pub enum LockPages: "page locking" {
        /// The pages it touches, as it touches them (`mlockall` with `MCL_ONFAULT`): what the
        /// loop uses stays resident once it has run; what it never touches (most of the
        /// binary, unused stack and shared-memory pages) is neither read in nor locked. About
        /// 36 MB for the default group where `all` takes 97 MB; a few pages the loop touches
        /// for the first time after its warm-up fault in (`page_faults_in_loop`).
        #[default]
        Touched = "touched",
        /// Every mapped page, at once (`mlockall` without `MCL_ONFAULT`): no page fault ever,
        /// every service's whole binary and every shared-memory segment resident.
        All = "all",
    }
}

minslip_names::named! {
    /// What stands at the actuator end of the loop.
    pub enum Backend: "backend" {
        /// The walker physics (`services/actuator-emulator`).
        Emulator = "emulator",
        /// The walker's controllers, over UDP (`services/hardware-bridge`).
        Hardware = "hardware",
    }
}

impl Backend {
    /// The service that stands there.
    pub fn service(self) -> ServiceId {
        match self {
            Backend::Emulator => ServiceId::ActuatorEmulator,
            Backend::Hardware => ServiceId::HardwareBridge,
        }
    }
}

/// The walker's controllers and the bridge's UDP link to them (rig table `[hardware]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Hardware {
    /// Emulator or hardware.
    pub backend: Backend,
    /// The controllers' UDP address (required for the hardware backend).
    pub controller: Option<std::net::SocketAddr>,
    /// The bridge's own UDP address.
    pub bind: std::net::SocketAddr,
    /// No sensor frame for this long: the link is down, ms.
    pub link_timeout_ms: f64,
    /// While the link is down the bridge says hello this often, ms.
    pub hello_interval_ms: f64,
}

/// Placement of one service.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Process {
    /// The service.
    pub service: ServiceId,
    /// CPUs it may run on (empty: any).
    pub cpus: Vec<usize>,
    /// SCHED_FIFO priority (1-99).
    pub priority: i32,
}

/// Placement and scheduling of the group's services.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Processes {
    /// Scheduling class.
    pub sched: Sched,
    /// One entry per member of the group, in data-flow order: the actuator side first
    /// (`actuator-emulator`, or `hardware-bridge` with the hardware backend), then the chain.
    pub list: Vec<Process>,
    /// Lock the services' memory (mlockall) so page faults never stall the loop.
    pub lock_memory: bool,
    /// Which pages `lock_memory` locks.
    pub lock_pages: LockPages,
}

impl Processes {
    /// The group's services, in order.
    pub fn members(&self) -> impl Iterator<Item = ServiceId> + '_ {
        self.list.iter().map(|p| p.service)
    }

    /// The scheduling class `s` runs with: the rig's `processes.sched` for the loop's
    /// services, always `other` for the terrain mapper ([`ServiceId::is_realtime`]), which must
    /// never preempt the loop.
    pub fn sched_of(&self, s: ServiceId) -> Sched {
        if s.is_realtime() {
            self.sched
        } else {
            Sched::Other
        }
    }

    /// The SCHED_FIFO priority `s` takes when its loop starts, if it runs SCHED_FIFO.
    pub fn fifo_priority(&self, s: ServiceId) -> Option<i32> {
        (self.sched_of(s) == Sched::Fifo)
            .then(|| self.get(s).map(|p| p.priority))
            .flatten()
    }

    /// The placement of `s`, if it is a member.
    pub fn get(&self, s: ServiceId) -> Option<&Process> {
        self.list.iter().find(|p| p.service == s)
    }

    /// The actuator side's placement (it owns the tick: the loop's priority).
    pub fn actuator(&self) -> &Process {
        &self.list[0]
    }

    /// The CPUs of a machine with `online` CPUs (and at least those the rig names) that no
    /// loop service is pinned to (empty when a service may run anywhere): where the
    /// launcher's own helpers (the recorder, the zenoh bridge) belong.
    pub fn spare_cpus(&self, online: usize) -> Vec<usize> {
        let rt = || self.list.iter().filter(|p| p.service.is_realtime());
        if rt().any(|p| p.cpus.is_empty()) {
            return Vec::new();
        }
        let named = rt()
            .flat_map(|p| p.cpus.iter().map(|c| c + 1))
            .max()
            .unwrap_or(0);
        (0..online.max(named))
            .filter(|c| !rt().any(|p| p.cpus.contains(c)))
            .collect()
    }
}

minslip_names::named! {
    /// What the launcher does when a service dies or hangs.
    pub enum Restart: "restart policy" {
        /// Stop the run.
        Never = "never",
        /// Restart the service (up to `max_restarts`, after `backoff_ms`).
        OnFailure = "on-failure",
    }
}

/// Supervision of the services by the launcher.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Supervision {
    /// Restart policy.
    pub restart: Restart,
    /// Restarts per service at most.
    pub max_restarts: u32,
    /// Wait before a restart, ms.
    pub backoff_ms: f64,
    /// A service whose heartbeat is older than this many ticks is hung.
    pub heartbeat_timeout_ticks: u32,
}

impl Deployment {
    /// How long a service may go without a heartbeat before it is hung, ns: the rig's ticks
    /// at the loop's period, and never under 30 ms (a heartbeat comes every 10 ms).
    pub fn heartbeat_timeout_ns(&self) -> u64 {
        (u64::from(self.supervision.heartbeat_timeout_ticks) * self.control_loop.period_ns())
            .max(30_000_000)
    }
}

/// How the group runs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Deployment {
    /// Control loop.
    pub control_loop: Loop,
    /// Process placement.
    pub processes: Processes,
    /// Supervision.
    pub supervision: Supervision,
    /// Emulator or hardware, and the link to the controllers.
    pub hardware: Hardware,
}

/// The default SCHED_FIFO priority of `s`: the actuator side, which owns the tick and takes
/// the setpoints, highest; the chain rising along the data flow, so each woken stage runs at
/// once instead of queueing behind its publisher's remaining work (ARCHITECTURE.md).
pub fn default_priority(s: ServiceId) -> i32 {
    match s {
        ServiceId::ActuatorEmulator | ServiceId::HardwareBridge => 80,
        ServiceId::SensorIngest => 71,
        ServiceId::FootEstimator => 72,
        ServiceId::MszaSolver => 73,
        ServiceId::Trajectory => 74,
        // Never used: the mapper runs at the default policy (`ServiceId::is_realtime`).
        ServiceId::TerrainMapper => 1,
    }
}

pub(crate) fn deployment(
    c: &Ctx<'_>,
    r: &raw::RawRig,
    mapper: bool,
) -> Result<Deployment, RigError> {
    let hardware = hardware(c, &r.hardware)?;
    Ok(Deployment {
        control_loop: control_loop(c, &r.control_loop)?,
        processes: processes(c, &r.processes, hardware.backend, mapper)?,
        supervision: supervision(c, &r.supervision)?,
        hardware,
    })
}

fn control_loop(c: &Ctx<'_>, lp: &raw::RawLoop) -> Result<Loop, RigError> {
    let rate_hz = c.positive("loop.rate_hz", lp.rate_hz)?;
    if !(10.0..=20_000.0).contains(&rate_hz) {
        return Err(c.err("loop.rate_hz", rate_hz, "must be between 10 and 20000 Hz"));
    }
    let deadline_us = match lp.deadline_us {
        Some(d) => c.within("loop.deadline_us", d, 1.0, 1e6)?,
        None => 1e6 / rate_hz,
    };
    let transport = lp.transport;
    let tick_spin_us = c.within("loop.tick_spin_us", lp.tick_spin_us, 0.0, 0.5e6 / rate_hz)?;
    Ok(Loop {
        rate_hz,
        deadline_us,
        tick_spin_us,
        transport,
        max_sample_age_us: c.within("loop.max_sample_age_us", lp.max_sample_age_us, 1.0, 1e7)?,
        force_filter_hz: c.positive("loop.force_filter_hz", lp.force_filter_hz)?,
    })
}

fn hardware(c: &Ctx<'_>, h: &raw::RawHardware) -> Result<Hardware, RigError> {
    let addr = |key: &str, v: &str| {
        v.parse::<std::net::SocketAddr>().map_err(|_| {
            c.err(
                key,
                format!("\"{v}\""),
                "expected an IP address and port, e.g. \"192.168.1.20:47100\"",
            )
        })
    };
    let backend = h.backend;
    let controller = match &h.controller {
        Some(v) => Some(addr("hardware.controller", v)?),
        None if backend == Backend::Hardware => {
            return Err(c.err(
                "hardware.controller",
                "(missing)",
                "the hardware backend needs the controllers' UDP address",
            ));
        }
        None => None,
    };
    Ok(Hardware {
        backend,
        controller,
        bind: addr("hardware.bind", &h.bind)?,
        link_timeout_ms: c.within("hardware.link_timeout_ms", h.link_timeout_ms, 1.0, 60_000.0)?,
        hello_interval_ms: c.within(
            "hardware.hello_interval_ms",
            h.hello_interval_ms,
            1.0,
            60_000.0,
        )?,
    })
}

fn placement(
    c: &Ctx<'_>,
    service: ServiceId,
    g: Option<&raw::RawProcess>,
) -> Result<Process, RigError> {
    let mut p = Process {
        service,
        // The loop on CPU 1; the mapper beside the launcher's helpers, off the loop's core.
        cpus: vec![if service.is_realtime() { 1 } else { 0 }],
        priority: default_priority(service),
    };
    let Some(g) = g else { return Ok(p) };
    let key = |k: &str| format!("processes.{}.{k}", service.name());
    if let Some(cpus) = &g.cpus {
        if cpus.is_empty() {
            return Err(c.err(
                key("cpus"),
                "[]",
                "names no CPU; list every CPU to let the service run on any",
            ));
        }
        if let Some(cpu) = cpus.iter().find(|c| **c >= 1024) {
            return Err(c.err(
                key("cpus"),
                format!("{cpus:?}"),
                format!("CPU numbers must be below 1024 (got {cpu})"),
            ));
        }
        p.cpus = cpus.clone();
    }
    if let Some(prio) = g.priority {
        if !(1..=99).contains(&prio) {
            return Err(c.err(key("priority"), prio, "SCHED_FIFO priority must be 1 to 99"));
        }
        p.priority = prio;
    }
    Ok(p)
}

fn processes(
    c: &Ctx<'_>,
    p: &raw::RawProcesses,
    backend: Backend,
    mapper: bool,
) -> Result<Processes, RigError> {
    let sched = p.sched.unwrap_or(Sched::Fifo);
    let mut tables = std::collections::BTreeMap::new();
    for (name, v) in &p.services {
        let Some(s) = ServiceId::parse(name) else {
            return Err(c.err(
                format!("processes.{name}"),
                "(table)",
                format!(
                    "unknown key: expected sched, lock_memory, lock_pages or a service ({})",
                    ServiceId::names()
                ),
            ));
        };
        let t: raw::RawProcess = v.clone().try_into().map_err(|e: toml::de::Error| {
            c.err(
                format!("processes.{name}"),
                v.to_string().trim(),
                e.to_string().trim().replace('\n', " | "),
            )
        })?;
        tables.insert(s, t);
    }
    if !mapper && tables.contains_key(&ServiceId::TerrainMapper) {
        return Err(c.err(
            "processes.terrain-mapper",
            "(table)",
            "places a service the rig does not run: set mapper.enabled = true",
        ));
    }
    let members = std::iter::once(backend.service())
        .chain(ServiceId::CHAIN)
        .chain(mapper.then_some(ServiceId::TerrainMapper));
    let list = members
        .map(|s| placement(c, s, tables.get(&s)))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Processes {
        sched,
        list,
        lock_memory: p.lock_memory.unwrap_or(true),
        lock_pages: p.lock_pages.unwrap_or_default(),
    })
}

fn supervision(c: &Ctx<'_>, sv: &raw::RawSupervision) -> Result<Supervision, RigError> {
    let restart = sv.restart;
    if sv.heartbeat_timeout_ticks < 20 {
        return Err(c.err(
            "supervision.heartbeat_timeout_ticks",
            sv.heartbeat_timeout_ticks,
            "must be at least 20 (heartbeats come every 10 ms)",
        ));
    }
    if sv.max_restarts > 1000 {
        return Err(c.err(
            "supervision.max_restarts",
            sv.max_restarts,
            "must be at most 1000",
        ));
    }
    Ok(Supervision {
        restart,
        max_restarts: sv.max_restarts,
        backoff_ms: c.within(
            "supervision.backoff_ms",
            c.non_negative("supervision.backoff_ms", sv.backoff_ms)?,
            0.0,
            600_000.0,
        )?,
        heartbeat_timeout_ticks: sv.heartbeat_timeout_ticks,
    })
}
