//! Clocks the service loops are generic over: CLOCK_MONOTONIC, or a manual clock for tests.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// A source of CLOCK_MONOTONIC-like nanoseconds.
pub trait Clock: Clone + Send + 'static {
    /// Now, ns.
    fn now_ns(&self) -> u64;
}

/// The real CLOCK_MONOTONIC.
#[derive(Debug, Clone, Copy, Default)]
pub struct Monotonic;

impl Clock for Monotonic {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }
}

/// CLOCK_MONOTONIC now, ns.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec to write into; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// A clock that only moves when told to (tests).
#[derive(Debug, Clone, Default)]
pub struct ManualClock(Arc<AtomicU64>);

impl ManualClock {
    /// A clock at `ns`.
    pub fn new(ns: u64) -> Self {
        Self(Arc::new(AtomicU64::new(ns)))
    }

    /// Sets the time.
    pub fn set(&self, ns: u64) {
        self.0.store(ns, Ordering::SeqCst);
    }

    /// Advances the time.
    pub fn advance(&self, ns: u64) {
        self.0.fetch_add(ns, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now_ns(&self) -> u64 {
        self.0.load(Ordering::SeqCst)
    }
}

/// The same instant on `CLOCK_MONOTONIC` and on the Unix clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct WallAnchor {
    /// Monotonic ns.
    pub monotonic_ns: u64,
    /// ns since the Unix epoch.
    pub unix_ns: u64,
}

impl WallAnchor {
    /// Now.
    pub fn now() -> Self {
        let monotonic_ns = monotonic_ns();
        let unix_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        Self {
            monotonic_ns,
            unix_ns,
        }
    }

    /// The Unix time of monotonic instant `mono_ns`.
    pub fn unix_of(&self, mono_ns: u64) -> u64 {
        if mono_ns >= self.monotonic_ns {
            self.unix_ns.saturating_add(mono_ns - self.monotonic_ns)
        } else {
            self.unix_ns.saturating_sub(self.monotonic_ns - mono_ns)
        }
    }
}
