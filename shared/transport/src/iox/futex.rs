//! An iceoryx2 event concept whose wake-up is a futex in the listener's shared memory: a
//! notification is one `FUTEX_WAKE` (none when no one sleeps), a wait one `FUTEX_WAIT`
//! (none when a notification is already pending), with a `CLOCK_MONOTONIC` timeout.
//!
//! iceoryx2 0.10's default event concept on Linux is a Unix datagram socket, whose
//! `Listener::timed_wait` costs about eight system calls per wake-up (`fcntl` twice,
//! `setsockopt`, `recvfrom` twice, the notifier's `sendto`, ...). Its semaphore concept
//! (`SemaphoreShmCountingBitSet`) wakes through a futex too, but with a monotonic clock its
//! `timed_wait` polls (`sched_yield`, then sleeps) instead of sleeping in the kernel, which
//! under SCHED_FIFO on one core starves the very process it waits for. This concept plugs into
//! iceoryx2-cal's generic [`EventImpl`] (the event-id bit set and the notification state are
//! iceoryx2's own); only the trigger (how a waiter sleeps and is woken) is ours.

use core::fmt::Debug;
use core::marker::PhantomData;
use core::mem::MaybeUninit;
use core::ptr::NonNull;
use core::sync::atomic::{AtomicU32, Ordering};
use core::time::Duration;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_bb_lock_free::mpmc::counting_bit_set::RelocatableCountingBitSet;
use iceoryx2_cal::dynamic_storage::{DynamicStorage, posix_shared_memory};
use iceoryx2_cal::event::common::EventImpl;
use iceoryx2_cal::event::event_state::EventState;
use iceoryx2_cal::event::trigger::{Configuration, HandlerInterface, State, WaiterInterface};
use iceoryx2_cal::event::{
    FileName, ListenerCreateError, ListenerWaitError, NotifierNotifyError, NotifierOpenError, Path,
};
use iceoryx2_cal::named_concept::{NamedConceptPathHintRemoveError, NamedConceptRemoveError};

/// The futex and its sleeper count, in the listener's shared memory.
#[derive(Debug)]
#[repr(C)]
pub struct FutexMgmt {
    /// Pending wake-ups (0: none); the futex word.
    word: AtomicU32,
    /// Waiters asleep (or about to sleep) on `word`: a notifier enters the kernel only when
    /// there is one.
    sleepers: AtomicU32,
}

// SAFETY: two atomics, no pointers: valid in any process that maps them; the layout is fixed
// by repr(C).
unsafe impl ZeroCopySend for FutexMgmt {}

fn futex(word: &AtomicU32, op: i32, val: u32, timeout: Option<&libc::timespec>) -> i64 {
    let ts = timeout.map_or(core::ptr::null(), |t| t as *const libc::timespec);
    // SAFETY: `word` is a valid, aligned u32 for the call's duration; the futex is shared
    // (no FUTEX_PRIVATE_FLAG) since the word lives in memory mapped by several processes.
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            op,
            val,
            ts,
            core::ptr::null::<u32>(),
            0u32,
        )
    }
}

impl FutexMgmt {
    fn wake(&self) {
        self.word.fetch_add(1, Ordering::SeqCst);
        if self.sleepers.load(Ordering::SeqCst) > 0 {
            futex(&self.word, libc::FUTEX_WAKE, u32::MAX, None);
        }
    }

    fn take(&self) -> bool {
        self.word.swap(0, Ordering::SeqCst) != 0
    }

    /// Sleeps until woken or `timeout` (None: forever); Ok(true) when woken.
    fn wait(&self, timeout: Option<Duration>) -> Result<bool, ListenerWaitError> {
        if self.take() {
            return Ok(true);
        }
        let deadline =
            timeout.map(|t| crate::clock::monotonic_ns().saturating_add(t.as_nanos() as u64));
        self.sleepers.fetch_add(1, Ordering::SeqCst);
        let result = loop {
            if self.word.load(Ordering::SeqCst) != 0 {
                break Ok(true);
            }
            let rel = match deadline {
                None => None,
                Some(d) => {
                    let now = crate::clock::monotonic_ns();
                    if now >= d {
                        break Ok(false);
                    }
                    let left = d - now;
                    Some(libc::timespec {
                        tv_sec: (left / 1_000_000_000) as libc::time_t,
                        tv_nsec: (left % 1_000_000_000) as libc::c_long,
                    })
                }
            };
            if futex(&self.word, libc::FUTEX_WAIT, 0, rel.as_ref()) < 0 {
                match std::io::Error::last_os_error().raw_os_error() {
                    // Woken or changed before we slept: look again.
                    Some(libc::EAGAIN) => {}
                    Some(libc::ETIMEDOUT) => {}
                    Some(libc::EINTR) => break Err(ListenerWaitError::InterruptSignal),
                    _ => break Err(ListenerWaitError::InternalFailure),
                }
            }
        };
        self.sleepers.fetch_sub(1, Ordering::SeqCst);
        if matches!(result, Ok(true)) {
            self.take();
        }
        result
    }
}

/// Declares a port's pointer to a [`FutexMgmt`] in the event service's shared memory.
macro_rules! mgmt_pointer {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Debug)]
        pub struct $name<E, S> {
            mgmt: *const FutexMgmt,
            _p: PhantomData<(E, S)>,
        }

        // SAFETY: the pointer is into shared memory that the port owning it keeps mapped;
        // the futex word and counters are atomics, safe to use from any thread.
        unsafe impl<E, S> Send for $name<E, S> {}
        // SAFETY: as above.
        unsafe impl<E, S> Sync for $name<E, S> {}

        impl<E, S> Abandonable for $name<E, S> {
            unsafe fn abandon_in_place(_this: NonNull<Self>) {}
        }
    };
}

mgmt_pointer!(
    /// The notifier side: a pointer to the listener's [`FutexMgmt`].
    FutexHandle
);

impl<E: EventState, S: DynamicStorage<State<E, FutexMgmt>>> HandlerInterface<E, FutexMgmt, S>
    for FutexHandle<E, S>
{
    fn open(
        _name: &FileName,
        _config: &Configuration,
        mgmt: &FutexMgmt,
    ) -> Result<Self, NotifierOpenError> {
        Ok(Self {
            mgmt,
            _p: PhantomData,
        })
    }

    fn notify(&self) -> Result<(), NotifierNotifyError> {
        // SAFETY: the handle lives inside the notifier, which keeps the storage mapped.
        unsafe { &*self.mgmt }.wake();
        Ok(())
    }
}

mgmt_pointer!(
    /// The listener side: a pointer to its own [`FutexMgmt`].
    FutexWaiter
);

impl<E, S> FutexWaiter<E, S> {
    fn m(&self) -> &FutexMgmt {
        // SAFETY: the waiter lives inside the listener, which owns and maps the storage.
        unsafe { &*self.mgmt }
    }
}

impl<E: EventState, S: DynamicStorage<State<E, FutexMgmt>>> WaiterInterface<E, FutexMgmt, S>
    for FutexWaiter<E, S>
{
    const IS_FILE_DESCRIPTOR_BASED: bool = false;

    unsafe fn remove(
        _name: &FileName,
        _config: &Configuration,
    ) -> Result<bool, NamedConceptRemoveError> {
        // Everything is in the dynamic storage, which iceoryx2 removes itself.
        Ok(true)
    }

    fn remove_path_hint(_value: &Path) -> Result<(), NamedConceptPathHintRemoveError> {
        Ok(())
    }

    fn create(
        _name: &FileName,
        _config: &Configuration,
        mgmt: &mut MaybeUninit<FutexMgmt>,
    ) -> Result<Self, ListenerCreateError> {
        mgmt.write(FutexMgmt {
            word: AtomicU32::new(0),
            sleepers: AtomicU32::new(0),
        });
        Ok(Self {
            mgmt: mgmt.as_ptr(),
            _p: PhantomData,
        })
    }

    fn try_wait(&self) -> Result<(), ListenerWaitError> {
        self.m().take();
        Ok(())
    }

    fn timed_wait(&self, timeout: Duration) -> Result<(), ListenerWaitError> {
        self.m().wait(Some(timeout)).map(|_| ())
    }

    fn blocking_wait(&self) -> Result<(), ListenerWaitError> {
        self.m().wait(None).map(|_| ())
    }

    fn empty_buffer(&self) -> Result<(), ListenerWaitError> {
        self.m().take();
        Ok(())
    }
}

type Storage = posix_shared_memory::Storage<State<RelocatableCountingBitSet, FutexMgmt>>;

/// The event concept: iceoryx2's counting bit set of event ids in POSIX shared memory, woken
/// through a futex.
pub type FutexShmCountingBitSet = EventImpl<
    RelocatableCountingBitSet,
    FutexMgmt,
    Storage,
    FutexHandle<RelocatableCountingBitSet, Storage>,
    FutexWaiter<RelocatableCountingBitSet, Storage>,
>;

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn a_wake_before_the_wait_is_not_lost_and_a_timeout_is_one() {
        let m = Arc::new(FutexMgmt {
            word: AtomicU32::new(0),
            sleepers: AtomicU32::new(0),
        });
        m.wake();
        assert_eq!(m.wait(Some(Duration::from_millis(1))), Ok(true));
        let t0 = std::time::Instant::now();
        assert_eq!(m.wait(Some(Duration::from_millis(20))), Ok(false));
        assert!(t0.elapsed() >= Duration::from_millis(20));
        let m2 = m.clone();
        let t = std::thread::spawn(move || m2.wait(Some(Duration::from_secs(10))));
        std::thread::sleep(Duration::from_millis(20));
        m.wake();
        assert_eq!(t.join().ok(), Some(Ok(true)));
        assert_eq!(m.sleepers.load(Ordering::SeqCst), 0);
    }
}
