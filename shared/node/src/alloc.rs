//! Heap allocations of the loop thread, counted in the service processes themselves.
//!
//! [`CountingAlloc`] is the `minslip` binary's global allocator: it forwards to the system
//! allocator and, on a thread that called [`start_counting`] (every service loop does, in
//! `ServiceCtx::enter_loop`, and again from zero after [`WARMUP`] iterations), counts each
//! allocation. The service reports the count and its
//! loop iterations in its statistics, and the run report shows `allocs_per_tick`. Other
//! threads (start-up, the launcher, a signal handler's) are not counted: the invariant is
//! about the loop.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};

thread_local! {
    // (counting, allocations): const-initialized, no destructor, so touching it from the
    // allocator never allocates or recurses.
    static COUNT: Cell<(bool, u64)> = const { Cell::new((false, 0)) };
}

/// Set by the first allocation through [`CountingAlloc`]: whether counts mean anything.
static ACTIVE: AtomicBool = AtomicBool::new(false);

fn bump() {
    if !ACTIVE.load(Ordering::Relaxed) {
        ACTIVE.store(true, Ordering::Relaxed);
    }
    let _ = COUNT.try_with(|c| {
        let (on, n) = c.get();
        if on {
            c.set((on, n + 1));
        }
    });
}

/// The system allocator, counting the loop thread's allocations.
#[derive(Debug, Default, Clone, Copy)]
pub struct CountingAlloc;

// SAFETY: forwards every call to the system allocator unchanged; the counter is a
// thread-local cell that never allocates.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        bump();
        // SAFETY: the caller's contract, forwarded.
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        bump();
        // SAFETY: the caller's contract, forwarded.
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: the caller's contract, forwarded.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        bump();
        // SAFETY: the caller's contract, forwarded.
        unsafe { System.realloc(p, l, n) }
    }
}

/// Iterations a loop runs before its allocations count: the first loans fill the sample
/// pools, the first receives connect to their publishers.
pub const WARMUP: u64 = 100;

thread_local! {
    // This thread's page faults, and the process's CPU time (ns), when counting started.
    static FAULTS_AT_START: Cell<Option<u64>> = const { Cell::new(None) };
    static CPU_AT_START: Cell<Option<(u64, u64)>> = const { Cell::new(None) };
}

/// Clock `id` now, ns (`CLOCK_PROCESS_CPUTIME_ID`: the process's CPU time so far, user and
/// system, every thread; `CLOCK_MONOTONIC`: the time).
fn clock_ns(id: libc::clockid_t) -> Option<u64> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid timespec to fill.
    if unsafe { libc::clock_gettime(id, &mut ts) } != 0 {
        return None;
    }
    Some(ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64)
}

fn process_cpu_ns() -> Option<u64> {
    clock_ns(libc::CLOCK_PROCESS_CPUTIME_ID)
}

fn monotonic_ns() -> Option<u64> {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// The CPU time the process (every thread of it) used since [`start_counting`] was called on
/// this thread, and the time that passed meanwhile, ns: the service's steady-state cost,
/// start-up left out.
pub fn cpu_since_start_ns() -> Option<(u64, u64)> {
    let (cpu0, wall0) = CPU_AT_START.try_with(Cell::get).ok().flatten()?;
    Some((
        process_cpu_ns()?.saturating_sub(cpu0),
        monotonic_ns()?.saturating_sub(wall0),
    ))
}

/// This thread's page faults so far (minor and major, `RUSAGE_THREAD`).
fn thread_faults() -> Option<u64> {
    // SAFETY: getrusage fills the zeroed struct it is given.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: a valid rusage to fill, for the calling thread.
    if unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut ru) } != 0 {
        return None;
    }
    Some((ru.ru_minflt + ru.ru_majflt) as u64)
}

/// Starts counting this thread's allocations (from zero), and its page faults.
pub fn start_counting() {
    let _ = COUNT.try_with(|c| c.set((true, 0)));
    let _ = FAULTS_AT_START.try_with(|f| f.set(thread_faults()));
    let _ = CPU_AT_START.try_with(|c| c.set(process_cpu_ns().zip(monotonic_ns())));
}

/// Page faults (minor and major) this thread took since [`start_counting`]: with memory locked
/// as it is touched, what the loop touched for the first time after its warm-up.
pub fn faults_since_start() -> Option<u64> {
    let start = FAULTS_AT_START.try_with(Cell::get).ok().flatten()?;
    Some(thread_faults()?.saturating_sub(start))
}

/// Allocations on this thread since [`start_counting`]; `None` when nothing is counted (the
/// process does not use [`CountingAlloc`], or this thread never started counting).
pub fn counted() -> Option<u64> {
    let (on, n) = COUNT.try_with(|c| c.get()).unwrap_or((false, 0));
    (on && ACTIVE.load(Ordering::Relaxed)).then_some(n)
}

/// Whether this thread's allocations are being counted.
pub fn counting() -> bool {
    COUNT.try_with(|c| c.get().0).unwrap_or(false)
}
