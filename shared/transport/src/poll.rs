//! Waiting on descriptors: [`wait_readable`] (one descriptor, a nanosecond timeout) and a
//! minimal epoll over a fixed set of descriptors, allocation-free per wait.

use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};

/// Most descriptors one poller watches.
pub const MAX_FDS: usize = 8;

/// An epoll instance; each registered descriptor is reported by the token given.
#[derive(Debug)]
pub struct Poller {
    fd: OwnedFd,
    events: [libc::epoll_event; MAX_FDS],
}

impl Poller {
    /// A new, empty poller.
    pub fn new() -> io::Result<Self> {
        // SAFETY: plain syscall; the result is checked.
        let raw = unsafe { libc::epoll_create1(libc::EPOLL_CLOEXEC) };
        if raw < 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: fresh descriptor we own.
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        Ok(Self {
            fd,
            events: [libc::epoll_event { events: 0, u64: 0 }; MAX_FDS],
        })
    }

    /// Watches `fd` for readability, reported as `token`.
    pub fn add(&mut self, fd: RawFd, token: u64) -> io::Result<()> {
        let mut ev = libc::epoll_event {
            events: libc::EPOLLIN as u32,
            u64: token,
        };
        // SAFETY: valid epoll and target descriptors, valid event struct.
        let rc = unsafe { libc::epoll_ctl(self.fd.as_raw_fd(), libc::EPOLL_CTL_ADD, fd, &mut ev) };
        if rc < 0 {
            Err(io::Error::last_os_error())
        } else {
            Ok(())
        }
    }

    /// Waits up to `timeout_ms` (-1: forever); calls `ready` with each ready token.
    pub fn wait(&mut self, timeout_ms: i32, mut ready: impl FnMut(u64)) -> io::Result<usize> {
        // SAFETY: the events buffer holds MAX_FDS entries.
        let n = unsafe {
            libc::epoll_wait(
                self.fd.as_raw_fd(),
                self.events.as_mut_ptr(),
                MAX_FDS as i32,
                timeout_ms,
            )
        };
        if n < 0 {
            let e = io::Error::last_os_error();
            return if e.kind() == io::ErrorKind::Interrupted {
                Ok(0)
            } else {
                Err(e)
            };
        }
        for ev in &self.events[..n as usize] {
            ready(ev.u64);
        }
        Ok(n as usize)
    }
}

/// Waits until `fd` is readable or `timeout` passes; true when readable. `ppoll` takes a
/// timeout in nanoseconds: `epoll_wait` rounds 0.9 ms down to 0 (a SCHED_FIFO caller would
/// spin) and a socket's `SO_RCVTIMEO` rounds up to the next jiffy (up to a whole period at
/// 1 kHz). A signal is a wake-up (false), not a failure.
pub fn wait_readable(fd: RawFd, timeout: std::time::Duration) -> io::Result<bool> {
    let mut p = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask.
    let n = unsafe { libc::ppoll(&mut p, 1, &ts, std::ptr::null()) };
    if n < 0 {
        let e = io::Error::last_os_error();
        return if e.kind() == io::ErrorKind::Interrupted {
            Ok(false)
        } else {
            Err(e)
        };
    }
    Ok(n > 0)
}
