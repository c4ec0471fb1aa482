//! The loop's tick: an absolute periodic `timerfd` (`TFD_TIMER_ABSTIME` on CLOCK_MONOTONIC),
//! whose expiration count reveals overruns. Not sleep-from-now, not WaitSet intervals (those
//! are rounded to milliseconds by epoll).

use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};

/// A periodic absolute timer.
#[derive(Debug)]
pub struct TickTimer {
    fd: OwnedFd,
    first_ns: u64,
    period_ns: u64,
}

fn ts(ns: u64) -> libc::timespec {
    libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    }
}

impl TickTimer {
    /// Arms a timer expiring first at CLOCK_MONOTONIC `first_ns`, then every `period_ns`.
    pub fn new(first_ns: u64, period_ns: u64) -> io::Result<Self> {
        Self::from_index(first_ns, period_ns, 0)
    }

    /// A timer whose tick `k` is due at `origin_ns + k * period_ns`, armed to expire first at
    /// tick `first` (a restarted loop keeps its tick numbering).
    pub fn from_index(origin_ns: u64, period_ns: u64, first: u64) -> io::Result<Self> {
        let first_ns = origin_ns;
        let start_ns = origin_ns + first * period_ns;
        // SAFETY: plain syscall; the result is checked.
        let raw = unsafe { libc::timerfd_create(libc::CLOCK_MONOTONIC, libc::TFD_CLOEXEC) };
        if raw < 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: `raw` is a fresh descriptor we own.
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        let spec = libc::itimerspec {
            it_interval: ts(period_ns),
            it_value: ts(start_ns),
        };
        // SAFETY: valid descriptor and itimerspec.
        let rc = unsafe {
            libc::timerfd_settime(
                fd.as_raw_fd(),
                libc::TFD_TIMER_ABSTIME,
                &spec,
                std::ptr::null_mut(),
            )
        };
        if rc < 0 {
            return Err(io::Error::last_os_error());
        }
        Ok(Self {
            fd,
            first_ns,
            period_ns,
        })
    }

    /// Blocks until the next expiry; returns how many periods expired since the last read
    /// (more than 1 means ticks were overrun).
    pub fn wait(&self) -> io::Result<u64> {
        let mut n: u64 = 0;
        loop {
            // SAFETY: reading 8 bytes into a u64 from a timerfd.
            let r = unsafe { libc::read(self.fd.as_raw_fd(), (&mut n as *mut u64).cast(), 8) };
            if r == 8 {
                return Ok(n);
            }
            let e = io::Error::last_os_error();
            if e.kind() != io::ErrorKind::Interrupted {
                return Err(e);
            }
        }
    }

    /// When tick `k` (0-based) is due, ns.
    pub fn due_ns(&self, k: u64) -> u64 {
        self.first_ns
            .saturating_add(k.saturating_mul(self.period_ns))
    }

    /// Period, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The descriptor (readable at expiry), for an own epoll.
    pub fn raw_fd(&self) -> RawFd {
        self.fd.as_raw_fd()
    }
}
