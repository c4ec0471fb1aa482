//! The heartbeat every service publishes on `status`, and what it carries: its state, its
//! progress and its counters so far.

use minslip_messages::ServiceId;
use minslip_messages::status::{self, Status};
use minslip_transport::{Clock, Publish, Transport, TransportError};

/// Heartbeat period, ns.
pub const HEARTBEAT_NS: u64 = 10_000_000;

/// What a beat says of the service's progress.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Progress {
    /// Samples processed (the actuator side: ticks checked).
    pub processed: u64,
    /// Last tick seen.
    pub last_seq: u64,
    /// The actuator side: ticks on time so far.
    pub on_time: u64,
    /// The actuator side: deadline misses so far.
    pub deadline_misses: u64,
}

/// Publishes the service's heartbeat.
#[derive(Debug)]
pub struct Heartbeat<P> {
    publisher: P,
    service: ServiceId,
    pid: u32,
    beats: u64,
    next_ns: u64,
}

impl<P: Publish<Status>> Heartbeat<P> {
    /// A heartbeat for `service`.
    pub fn new<T: Transport<Publisher<Status> = P>>(
        t: &T,
        service: ServiceId,
    ) -> Result<Self, TransportError> {
        Ok(Self {
            publisher: t.publisher::<Status>()?,
            service,
            // Once: `process::id()` is a system call each time.
            pid: std::process::id(),
            beats: 0,
            next_ns: 0,
        })
    }

    /// Sends one beat; `counters` writes the service's counters into the beat's slots (in
    /// their names' order, [`crate::counters`]) and says how many.
    pub fn beat(
        &mut self,
        clock: &impl Clock,
        state: u32,
        p: Progress,
        counters: impl FnOnce(&mut [u64]) -> usize,
    ) -> Result<(), TransportError> {
        self.beats += 1;
        let (service, beats, pid) = (self.service.code(), self.beats, self.pid);
        let now = clock.now_ns();
        self.next_ns = now + HEARTBEAT_NS;
        self.publisher.publish_with(|s| {
            *s = Status {
                service,
                state,
                pid,
                n_counters: 0,
                heartbeat: beats,
                now_ns: now,
                processed: p.processed,
                last_seq: p.last_seq,
                on_time: p.on_time,
                deadline_misses: p.deadline_misses,
                counters: [0; minslip_messages::status::COUNTER_SLOTS],
            };
            s.n_counters = counters(&mut s.counters) as u32;
        })
    }

    /// Beats if a period has passed since the last beat (`counters` is called only then).
    pub fn beat_if_due(
        &mut self,
        clock: &impl Clock,
        state: u32,
        p: Progress,
        counters: impl FnOnce(&mut [u64]) -> usize,
    ) -> Result<(), TransportError> {
        if clock.now_ns() >= self.next_ns {
            self.beat(clock, state, p, counters)?;
        }
        Ok(())
    }

    /// Sends the READY beat (nothing counted yet).
    pub fn ready(&mut self, clock: &impl Clock) -> Result<(), TransportError> {
        self.beat(clock, status::state::READY, Progress::default(), |_| 0)
    }
}
