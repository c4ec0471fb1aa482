//! The group supervisor: the one place a group of services is started, watched and stopped,
//! for `run` (and so `bench`) and `replay --live`.
//!
//! - [`spawn`]: how one service process is started;
//! - [`Member`]: one service's state (its process, last heartbeat, restarts, the last status
//!   of each incarnation that died);
//! - [`Supervisor`]: readiness, then one supervision turn every 2 ms: heartbeats in, deaths
//!   (`waitpid`) and hangs (no heartbeat for the timeout) out, the restart policy with its
//!   backoff and limit, and the launcher's own stalls taken out of every heartbeat's age.

pub mod decide;
pub mod spawn;

use anyhow::{Result, bail};
use minslip_messages::ServiceId;
use minslip_messages::status::{Status, state};
use minslip_rig::Supervision;
use minslip_transport::clock::monotonic_ns;
use minslip_transport::{Subscribe, cleanup};
use serde::Serialize;
use spawn::{Spawner, log_tail};
use std::process::Child;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How long the services get to become ready.
pub const READY_TIMEOUT: Duration = Duration::from_secs(20);

/// A gap in the launcher's own supervision loop (it sleeps 2 ms) longer than this is a stall
/// of the launcher, and on this kind of machine usually of everything: the services resume
/// from it together with the launcher and need a moment to beat again, so the gap is not
/// counted in any heartbeat's age. (Without this, a 600 ms stall of the whole group was seen
/// as all five services hung and killed them.)
pub const STALL_NS: u64 = 20_000_000;

minslip_names::named! {
    /// What the supervisor saw or did to a service.
    pub enum Seen: "supervision event" {
        /// Its process exited.
        Died = "died",
        /// Its heartbeat stopped: killed.
        Hung = "hung",
        /// Started again after the backoff.
        Restarted = "restarted",
        /// Out of restarts: the run ends, or goes on without a side service.
        GaveUp = "gave-up",
    }
}

/// What happened (JSON `event`: the supervisor's name, or `fault:<kind>` for a scenario's
/// fault as the scenario file names it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// The supervisor's.
    Seen(Seen),
    /// A scenario's fault, injected.
    Fault(&'static str),
}

impl EventKind {
    /// Whether it is an error (a viewer shows it as one).
    pub fn is_error(self) -> bool {
        matches!(
            self,
            EventKind::Seen(Seen::Died | Seen::Hung | Seen::GaveUp)
        )
    }
}

impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EventKind::Seen(s) => f.write_str(s.as_str()),
            EventKind::Fault(k) => write!(f, "fault:{k}"),
        }
    }
}

impl Serialize for EventKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// One supervision event (JSON `supervision.events[]`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Event {
    /// Seconds after the loop's start.
    pub at_s: f64,
    /// Service (or what a fault aimed at).
    pub service: String,
    /// What happened.
    pub event: EventKind,
    /// Details (exit status, heartbeat age, ...).
    pub detail: String,
}

/// Supervision summary (JSON `supervision`).
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct SupervisionReport {
    /// Restart policy.
    pub restart: String,
    /// Heartbeat timeout, ms.
    pub heartbeat_timeout_ms: f64,
    /// Restarts per service.
    pub restarts: std::collections::BTreeMap<String, u32>,
    /// Everything that happened, in order.
    pub events: Vec<Event>,
    /// Times the launcher itself did not run for more than [`STALL_NS`] (the machine stalled):
    /// heartbeat ages do not count such a gap against the services.
    pub stalls: u64,
    /// The longest such gap, ms.
    pub stall_max_ms: f64,
}

/// One service of the group.
#[derive(Debug)]
pub struct Member {
    /// Which.
    pub id: ServiceId,
    /// Its process (the latest incarnation).
    pub child: Child,
    /// Its latest heartbeat.
    pub status: Status,
    /// When the launcher last heard it, ns (stalls of the launcher taken out).
    pub last_beat_ns: u64,
    /// Restarts so far.
    pub restarts: u32,
    /// When a restart is due (after the backoff), ns.
    pub restart_at: Option<u64>,
    /// The last heartbeat of each incarnation that died or hung (what its counters said).
    pub dead: Vec<Status>,
    /// Given up on without ending the run: a side service (off the loop's path) past its
    /// restarts. Neither watched nor restarted any more.
    pub retired: bool,
    /// How long it may go without a heartbeat before it is hung, ns.
    pub timeout_ns: u64,
}

/// Why the group's run ends early.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    /// The service that failed.
    pub service: ServiceId,
    /// What happened, for the report and stderr.
    pub message: String,
}

/// The running group.
#[derive(Debug)]
pub struct Supervisor {
    spawner: Spawner,
    members: Vec<Member>,
    policy: Supervision,
    prev_ns: u64,
    /// What happened so far.
    pub report: SupervisionReport,
}

impl Supervisor {
    /// Starts `services` under `policy`; a service is hung after `timeout_ns(service)`
    /// without a heartbeat (`Rig::heartbeat_timeout_ns_of`).
    pub fn start(
        spawner: Spawner,
        services: &[ServiceId],
        policy: Supervision,
        timeout_ns: impl Fn(ServiceId) -> u64,
    ) -> Result<Self> {
        let now = monotonic_ns();
        let mut members = Vec::with_capacity(services.len());
        for &id in services {
            members.push(Member {
                id,
                child: spawner.spawn(id)?,
                status: Status::default(),
                last_beat_ns: now,
                restarts: 0,
                restart_at: None,
                dead: Vec::new(),
                retired: false,
                timeout_ns: timeout_ns(id),
            });
        }
        // The loop's timeout: the shortest (a side service's may be longer).
        let loop_ns = members.iter().map(|m| m.timeout_ns).min().unwrap_or(0);
        Ok(Self {
            spawner,
            members,
            policy,
            prev_ns: now,
            report: SupervisionReport {
                restart: policy.restart.as_str().into(),
                heartbeat_timeout_ms: loop_ns as f64 / 1e6,
                ..SupervisionReport::default()
            },
        })
    }

    /// The members, in group order.
    pub fn members(&self) -> &[Member] {
        &self.members
    }

    /// The member `id`, if in the group.
    pub fn member(&self, id: ServiceId) -> Option<&Member> {
        self.members.iter().find(|m| m.id == id)
    }

    /// The log file of `id`.
    pub fn log(&self, id: ServiceId) -> std::path::PathBuf {
        self.spawner.log(id)
    }

    /// Waits until every member said READY; fails naming a member that exited first (with
    /// its log's tail), the ones not ready in time, or an interruption.
    pub fn wait_ready<S: Subscribe<Status>>(
        &mut self,
        status: &mut S,
        stop: &AtomicBool,
    ) -> Result<()> {
        let t0 = Instant::now();
        let mut ready = vec![false; self.members.len()];
        while !ready.iter().all(|r| *r) {
            for m in &mut self.members {
                if let Ok(Some(st)) = m.child.try_wait() {
                    bail!(
                        "service {} exited before it was ready ({st}): {}",
                        m.id,
                        log_tail(&self.spawner.log(m.id))
                    );
                }
            }
            if t0.elapsed() > READY_TIMEOUT {
                let missing: Vec<&str> = self
                    .members
                    .iter()
                    .zip(&ready)
                    .filter(|(_, r)| !**r)
                    .map(|(m, _)| m.id.name())
                    .collect();
                bail!(
                    "services not ready after {} s: {}",
                    READY_TIMEOUT.as_secs(),
                    missing.join(", ")
                );
            }
            if stop.load(Ordering::SeqCst) {
                bail!("interrupted while starting");
            }
            status.wait(Duration::from_millis(10))?;
            while let Some(s) = status.try_recv()? {
                if let Some(i) = self
                    .members
                    .iter()
                    .position(|m| Some(m.id) == s.service.id())
                {
                    self.members[i].status = s;
                    ready[i] = true;
                }
            }
        }
        let now = monotonic_ns();
        for m in &mut self.members {
            m.last_beat_ns = now;
        }
        self.prev_ns = now;
        Ok(())
    }

    /// Sends `sig` to `id`'s process.
    pub fn signal(&self, id: ServiceId, sig: i32) {
        if let Some(m) = self.member(id) {
            // SAFETY: sending a signal to our own child.
            unsafe { libc::kill(m.child.id() as libc::pid_t, sig) };
        }
    }

    /// One supervision turn at `now_ns` (`at_s` after the loop's start): takes in heartbeats,
    /// finds dead and hung members, applies the restart policy, restarts what is due.
    /// Returns the failure that ends the run, if any.
    pub fn turn<S: Subscribe<Status>>(
        &mut self,
        now_ns: u64,
        at_s: f64,
        status: &mut S,
    ) -> Result<Option<Failure>> {
        let stall = decide::stalled(self.prev_ns, now_ns, STALL_NS);
        self.prev_ns = now_ns;
        if let Some(gap) = stall {
            // Nobody could be seen beating while the launcher did not run.
            for m in &mut self.members {
                m.last_beat_ns = m.last_beat_ns.saturating_add(gap);
            }
            self.report.stalls += 1;
            self.report.stall_max_ms = self.report.stall_max_ms.max(gap as f64 / 1e6);
        }
        while let Some(s) = status.try_recv()? {
            if let Some(m) = self
                .members
                .iter_mut()
                .find(|m| Some(m.id) == s.service.id())
            {
                // A beat of the dead incarnation still in the queue is not a sign of life
                // of the next one (its pid differs).
                if m.restart_at.is_none() && s.pid == m.child.id() {
                    m.status = s;
                    m.last_beat_ns = now_ns;
                }
            }
        }
        for i in 0..self.members.len() {
            if let Some(f) = self.check(i, now_ns, at_s) {
                return Ok(Some(f));
            }
        }
        for i in 0..self.members.len() {
            if self.members[i].restart_at.is_some_and(|t| now_ns >= t) {
                self.restart(i, now_ns, at_s)?;
            }
        }
        Ok(None)
    }

    fn event(&mut self, at_s: f64, service: ServiceId, event: Seen, detail: String) {
        self.report.events.push(Event {
            at_s,
            service: service.name().into(),
            event: EventKind::Seen(event),
            detail,
        });
    }

    /// Whether member `i` died or hung; schedules its restart or says the run failed.
    fn check(&mut self, i: usize, now_ns: u64, at_s: f64) -> Option<Failure> {
        let m = &mut self.members[i];
        let timeout = m.timeout_ns;
        if m.restart_at.is_some() || m.retired {
            return None;
        }
        let late = decide::late(now_ns, m.last_beat_ns, timeout);
        let (event, detail) = match (m.child.try_wait(), late) {
            (Ok(Some(st)), _) => (Seen::Died, st.to_string()),
            (_, Some(age)) => {
                let _ = m.child.kill();
                let _ = m.child.wait();
                (
                    Seen::Hung,
                    format!(
                        "no heartbeat for {age:.0} ms (timeout {:.0} ms); killed",
                        timeout as f64 / 1e6
                    ),
                )
            }
            _ => return None,
        };
        let id = m.id;
        m.dead.push(m.status);
        m.status = Status::default();
        let restarts = m.restarts;
        self.event(at_s, id, event, detail.clone());
        let why = match decide::after_failure(&self.policy, id, restarts, now_ns) {
            decide::After::Restart { at_ns } => {
                self.members[i].restart_at = Some(at_ns);
                return None;
            }
            decide::After::Retire { why } => {
                // Off the loop's path: the loop goes on without it (the estimator's map goes
                // stale and it falls back to foot-line), and the run is not lost for it.
                self.members[i].retired = true;
                self.event(
                    at_s,
                    id,
                    Seen::GaveUp,
                    format!("{why}; the run goes on without it"),
                );
                return None;
            }
            decide::After::Fail { why } => why,
        };
        self.event(at_s, id, Seen::GaveUp, why.clone());
        Some(Failure {
            service: id,
            message: format!(
                "service {id} {event} during the run ({detail}); {why}; its log: {}",
                log_tail(&self.spawner.log(id))
            ),
        })
    }

    fn restart(&mut self, i: usize, now_ns: u64, at_s: f64) -> Result<()> {
        // What the dead process left (iceoryx2 detects it by its file locks).
        let cleaned = cleanup::remove_dead_nodes(&self.spawner.prefix).unwrap_or(0);
        let child = self.spawner.spawn(self.members[i].id)?;
        let p = self.policy;
        let m = &mut self.members[i];
        m.child = child;
        m.restart_at = None;
        m.restarts += 1;
        // The newcomer gets the start-up allowance before heartbeats count.
        m.last_beat_ns = now_ns + READY_TIMEOUT.as_nanos() as u64 / 4;
        let (id, n) = (m.id, m.restarts);
        self.event(
            at_s,
            id,
            Seen::Restarted,
            format!(
                "restart {n} of {}, {cleaned} dead node(s) cleaned",
                p.max_restarts
            ),
        );
        Ok(())
    }

    /// Whether every member is running (its last beat says so), those given up on aside.
    pub fn all_running(&self) -> bool {
        self.members
            .iter()
            .filter(|m| !m.retired)
            .all(|m| m.restart_at.is_none() && m.status.state == state::RUNNING)
    }

    /// The members given up on without ending the run.
    pub fn retired(&self) -> Vec<ServiceId> {
        self.members
            .iter()
            .filter(|m| m.retired)
            .map(|m| m.id)
            .collect()
    }

    /// Stops the actuator side first (no new ticks), lets the chain drain, then the rest;
    /// waits up to 5 s, then kills what is left.
    pub fn stop(&mut self) {
        let term = |m: &Member| {
            // SAFETY: sending a signal to our own child.
            unsafe { libc::kill(m.child.id() as libc::pid_t, libc::SIGTERM) };
        };
        for m in self.members.iter().filter(|m| m.id.is_actuator_side()) {
            term(m);
        }
        std::thread::sleep(Duration::from_millis(30));
        for m in self.members.iter().filter(|m| !m.id.is_actuator_side()) {
            term(m);
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        for m in &mut self.members {
            loop {
                if matches!(m.child.try_wait(), Ok(Some(_))) {
                    break;
                }
                if Instant::now() > deadline {
                    let _ = m.child.kill();
                    let _ = m.child.wait();
                    break;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        for m in &self.members {
            self.report.restarts.insert(m.id.name().into(), m.restarts);
        }
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        for m in &mut self.members {
            if matches!(m.child.try_wait(), Ok(None)) {
                let _ = m.child.kill();
                let _ = m.child.wait();
            }
        }
    }
}
