//! Real-time placement of a process: CPU affinity, SCHED_FIFO priority, locked memory.
//! Each call reports failure instead of aborting, so a caller without the privilege can warn
//! and fall back.

use std::io;

/// Pins the calling process (all its threads created later) to `cpus`; empty means no change.
pub fn set_affinity(cpus: &[usize]) -> io::Result<()> {
    if cpus.is_empty() {
        return Ok(());
    }
    // SAFETY: cpu_set_t is plain data; CPU_SET bounds are checked below.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cpus {
            if c >= libc::CPU_SETSIZE as usize {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    format!("cpu {c} out of range"),
                ));
            }
            libc::CPU_SET(c, &mut set);
        }
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(io::Error::last_os_error());
        }
    }
    Ok(())
}

/// Switches the calling process to SCHED_FIFO at `priority` (1-99).
pub fn set_fifo(priority: i32) -> io::Result<()> {
    let p = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: valid sched_param.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

/// Locks current and future memory: with `all_pages`, every mapped page at once (no page
/// fault ever); otherwise as it is touched (`MCL_ONFAULT`): every page the process uses stays
/// resident, so once the loop has run its first ticks (the services' warm-up) it takes no page
/// faults but for pages it touches for the first time, and what it never touches (most of the
/// binary's text, the unused part of thread stacks and of shared-memory segments) is neither
/// read in nor locked.
pub fn lock_memory(all_pages: bool) -> io::Result<()> {
    let on_fault = if all_pages { 0 } else { libc::MCL_ONFAULT };
    // SAFETY: plain syscall.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE | on_fault) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

/// The scheduling policy in force ("fifo", "other", ...).
pub fn current_policy() -> &'static str {
    // SAFETY: plain syscall.
    match unsafe { libc::sched_getscheduler(0) } {
        libc::SCHED_FIFO => "fifo",
        libc::SCHED_RR => "rr",
        libc::SCHED_OTHER => "other",
        _ => "unknown",
    }
}

/// Number of CPUs online.
pub fn cpus_online() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Sets the calling thread's timer slack to 1 ns: its timed waits (futex timeouts, sleeps)
/// expire when asked, not up to 50 us later (the default slack of a normal thread).
pub fn no_timer_slack() -> io::Result<()> {
    // SAFETY: plain prctl on the calling thread.
    if unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}
