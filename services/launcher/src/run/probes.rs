//! The floor probes a `run --floor` starts beside the group, in the loop's own window: the
//! timer floor (one thread per CPU at the loop's period) and the wake-up floor (two processes
//! ping-ponging on the actuator's core at its scheduling).

use crate::bench::{floor, wake};
use anyhow::Result;
use minslip_rig::{Rig, Sched};
use minslip_transport::rt;

/// Both probes, running.
#[derive(Debug)]
pub struct Probes {
    timer: floor::Probe,
    wake: wake::WakeProbe,
}

impl Probes {
    /// Starts both for `duration_s`, the wake-up probe's first ping at `start_ns` (the loop's
    /// first tick) and then every period, half a period after the tick.
    pub fn start(rig: &Rig, duration_s: f64, start_ns: u64) -> Result<Self> {
        let a = rig.deploy.processes.actuator();
        let prio = (rig.deploy.processes.sched == Sched::Fifo).then_some(a.priority);
        let period = rig.deploy.control_loop.period_ns();
        let cpus: Vec<usize> = (0..rt::cpus_online()).collect();
        let timer = floor::start(duration_s, &cpus, prio, period, true)?;
        let wake = match wake::start(
            duration_s,
            a.cpus.first().copied(),
            prio,
            start_ns,
            period,
            period / 2,
        ) {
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
