//! The wake-up floor: what one hop's wake-up costs on this machine, measured beside the loop.
//!
//! Two processes on the loop's core at the tick's scheduling ping-pong through a pair of
//! eventfds (the kernel's cheapest wake-up between two processes: one `write`, one blocking
//! `read`): the launcher's probe thread writes a ping once per period (half a period out of
//! phase with the loop's ticks, so it falls between the chain's runs), carrying the
//! CLOCK_MONOTONIC time it was sent as the eventfd's value; the child (`minslip
//! wake-probe`), asleep since the last period like a stage of the loop, wakes and answers
//! with `now - that`: one process's write to the other's return from `read` after a
//! period's sleep, one wake-up, as a hop's (the direction back, to a thread that ran a
//! microsecond earlier, is warmer and would flatter the floor: it is not the one measured).
//! The hops of the loop are set beside this figure (`floor.hop_us`, `hop_over_floor_p50`).

use super::floor::Schedule;
use crate::child::ChildArgs;
use crate::cli::WakeProbeArgs;
use anyhow::{Context, Result, bail};
use hdrhistogram::Histogram;
use minslip_node::new_histogram;
use minslip_transport::clock::monotonic_ns;
use minslip_transport::poll::wait_readable;
use minslip_transport::rt;
use minslip_transport::timer::TickTimer;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::process::{Child, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// The value that tells the child to stop (a ping's value is a time, never 1).
const STOP: u64 = 1;

fn eventfd() -> Result<OwnedFd> {
    // SAFETY: plain syscall; the result is checked. Not CLOEXEC: the child inherits it.
    let fd = unsafe { libc::eventfd(0, 0) };
    if fd < 0 {
        return Err(std::io::Error::last_os_error()).context("eventfd");
    }
    // SAFETY: a fresh descriptor we own.
    Ok(unsafe { OwnedFd::from_raw_fd(fd) })
}

fn put(fd: RawFd, v: u64) -> std::io::Result<()> {
    // SAFETY: writing 8 bytes from a u64 to an eventfd.
    let n = unsafe { libc::write(fd, (&v as *const u64).cast(), 8) };
    if n == 8 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

fn take(fd: RawFd) -> std::io::Result<u64> {
    let mut v = 0u64;
    loop {
        // SAFETY: reading 8 bytes into a u64 from an eventfd.
        let n = unsafe { libc::read(fd, (&mut v as *mut u64).cast(), 8) };
        if n == 8 {
            return Ok(v);
        }
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::Interrupted {
            return Err(e);
        }
    }
}

/// A running wake-up probe.
#[derive(Debug)]
pub struct WakeProbe {
    child: Child,
    thread: JoinHandle<Result<Histogram<u64>>>,
    stop: Arc<AtomicBool>,
}

/// Starts the probe on `cpu`, one ping per period in each window of `schedule` (asleep
/// between them), both processes at SCHED_FIFO `priority` (None: SCHED_OTHER).
pub fn start(schedule: &Schedule, cpu: Option<usize>, priority: Option<i32>) -> Result<WakeProbe> {
    let (ping, pong) = (eventfd()?, eventfd()?);
    let exe = std::env::current_exe().context("locating the minslip executable")?;
    let mut cmd = WakeProbeArgs {
        ping_fd: ping.as_raw_fd(),
        pong_fd: pong.as_raw_fd(),
        cpu,
        priority,
    }
    .command(&exe);
    cmd.stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let child = cmd.spawn().context("starting the wake-up probe")?;
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let (windows, period_ns) = (schedule.windows.clone(), schedule.period_ns.max(1));
    let thread = std::thread::spawn(move || -> Result<Histogram<u64>> {
        if let Some(c) = cpu {
            let _ = rt::set_affinity(&[c]);
        }
        if let Some(p) = priority {
            let _ = rt::set_fifo(p);
        }
        let _ = rt::no_timer_slack();
        let mut h = new_histogram()?;
        let mut answers = 0u64;
        for (first_ns, periods) in windows {
            let t = TickTimer::new(first_ns.max(monotonic_ns() + period_ns), period_ns)?;
            let mut k = 0u64;
            while !s.load(Ordering::Relaxed) && k < periods {
                k += t.wait()?;
                put(ping.as_raw_fd(), monotonic_ns().max(2))?;
                // A child that died must not hang the run: give up after 100 ms, or, for
                // the first ping, after the 5 s a child may take to start on a loaded
                // machine (the ping waits in the eventfd meanwhile; that first one-way time
                // is start-up, not a wake-up, and is not recorded). Each window's first ping
                // finds the child asleep since the last window, not since the last period:
                // not recorded either.
                let limit = Duration::from_millis(if answers == 0 { 5_000 } else { 100 });
                let answered = wait_readable(pong.as_raw_fd(), limit)
                    .context("waiting for the wake-up probe's answer")?;
                if !answered {
                    bail!("the wake-up probe's child did not answer");
                }
                let one_way = take(pong.as_raw_fd())?.saturating_sub(1);
                if answers > 0 && k > 1 {
                    h.saturating_record(one_way.max(1));
                }
                answers += 1;
            }
        }
        let _ = put(ping.as_raw_fd(), STOP);
        Ok(h)
    });
    Ok(WakeProbe {
        child,
        thread,
        stop,
    })
}

impl WakeProbe {
    /// Waits for the window's end; the one-way wake-up latencies, ns.
    pub fn finish(mut self) -> Result<Histogram<u64>> {
        let h = self
            .thread
            .join()
            .map_err(|_| anyhow::anyhow!("the wake-up probe thread panicked"))?;
        let _ = self.child.kill();
        let _ = self.child.wait();
        h
    }

    /// Stops early.
    pub fn abort(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = self.thread.join();
    }
}

/// `minslip wake-probe` (internal): the probe's child. Answers every ping with the ping's
/// one-way latency (+ 1: an eventfd cannot carry 0), until told to stop.
pub fn child_main(a: &crate::cli::WakeProbeArgs) -> Result<u8> {
    if let Some(c) = a.cpu {
        let _ = rt::set_affinity(&[c]);
    }
    if let Some(p) = a.priority {
        let _ = rt::set_fifo(p);
    }
    let _ = rt::no_timer_slack();
    loop {
        let sent = take(a.ping_fd)?;
        let now = monotonic_ns();
        if sent == STOP {
            return Ok(0);
        }
        put(a.pong_fd, now.saturating_sub(sent) + 1)?;
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn ping_pong_through_eventfds_in_one_process() {
        // The mechanism without the child process: a thread stands in for it.
        let (a, b) = (
            super::eventfd().unwrap_or_else(|e| panic!("{e:#}")),
            super::eventfd().unwrap_or_else(|e| panic!("{e:#}")),
        );
        let (ra, rb) = (
            std::os::fd::AsRawFd::as_raw_fd(&a),
            std::os::fd::AsRawFd::as_raw_fd(&b),
        );
        let t = std::thread::spawn(move || {
            loop {
                let sent = super::take(ra).unwrap_or(super::STOP);
                if sent == super::STOP {
                    break;
                }
                let now = minslip_transport::clock::monotonic_ns();
                let _ = super::put(rb, now.saturating_sub(sent) + 1);
            }
        });
        for _ in 0..100 {
            let t0 = minslip_transport::clock::monotonic_ns();
            super::put(ra, t0).unwrap_or_else(|e| panic!("{e}"));
            let one_way = super::take(rb).unwrap_or_else(|e| panic!("{e}")) - 1;
            // The answer is the ping's latency: at most the whole round trip.
            assert!(one_way <= minslip_transport::clock::monotonic_ns() - t0);
        }
        super::put(ra, super::STOP).unwrap_or_else(|e| panic!("{e}"));
        assert!(t.join().is_ok());
    }
}
