//! The floor probes a `run --floor` starts beside the group, in the loop's own probe-on
//! windows ([`minslip_node::windows`]: every odd second after the first): the timer floor
//! (one thread per CPU at the loop's period) and the wake-up floor (two processes
//! ping-ponging on the actuator's core at its scheduling). Between those windows both sleep,
//! so the probe-off windows show what a plain run gets.

use crate::bench::floor::{self, Schedule};
use crate::bench::wake;
use anyhow::Result;
use minslip_node::windows::ProbeWindows;
use minslip_rig::{Rig, Sched};
use minslip_transport::rt;

/// Both probes, running.
#[derive(Debug)]
pub struct Probes {
    timer: floor::Probe,
    wake: wake::WakeProbe,
}

impl Probes {
    /// Starts both for a loop whose tick 0 is due at `start_ns`, in the probe-on windows of
    /// `windows`; the wake-up probe pings every period, half a period after the tick.
    pub fn start(rig: &Rig, windows: &ProbeWindows, start_ns: u64) -> Result<Self> {
        let a = rig.deploy.processes.actuator();
        let prio = (rig.deploy.processes.sched == Sched::Fifo).then_some(a.priority);
        let period = rig.deploy.control_loop.period_ns();
        let schedule = Schedule::windowed(windows, start_ns, period);
        let cpus: Vec<usize> = (0..rt::cpus_online()).collect();
        let timer = floor::start(&schedule, &cpus, prio, true)?;
        let pings = schedule.shifted(period / 2);
        let wake = match wake::start(&pings, a.cpus.first().copied(), prio) {
            Ok(w) => w,
            Err(e) => {
                timer.abort();
                return Err(e);
            }
        };
        Ok(Self { timer, wake })
    }

    /// The floor when the run went to its end (`ok`); otherwise both are stopped and nothing
    /// is reported (a cut run's floor would not be the loop's window).
    pub fn finish(self, ok: bool) -> Result<Option<floor::Floor>> {
        if !ok {
            self.timer.abort();
            self.wake.abort();
            return Ok(None);
        }
        let mut f = floor::finish(self.timer)?;
        f.hop = Some(self.wake.finish()?);
        Ok(Some(f))
    }
}
