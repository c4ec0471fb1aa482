//! Faults the launcher injects (scenario `[[faults]]`) as they reach a service: a delay aimed
//! at it is applied here (the service sleeps before publishing); the others are handed to the
//! service.

use minslip_messages::ServiceId;
use minslip_messages::fault::{Fault, kind};
use minslip_transport::{Subscribe, TransportError};
use std::time::Duration;

/// Applies the delay fault and hands on the others.
#[derive(Debug)]
pub struct Injector<S> {
    sub: S,
    service: ServiceId,
    seen: u64,
    delay_left: u32,
    delay: Duration,
    /// Samples delayed so far.
    pub delayed: u64,
}

impl<S: Subscribe<Fault>> Injector<S> {
    /// An injector for `service`; faults already published before it started (the topic
    /// keeps the last one for late joiners) are ignored, so a restarted service does not
    /// re-apply them.
    pub fn new(mut sub: S, service: ServiceId) -> Result<Self, TransportError> {
        let mut seen = 0;
        while let Some(f) = sub.try_recv()? {
            seen = seen.max(f.fault_id);
        }
        Ok(Self {
            sub,
            service,
            seen,
            delay_left: 0,
            delay: Duration::ZERO,
            delayed: 0,
        })
    }

    /// Takes new faults: applies a delay aimed at this service, returns the others.
    pub fn poll(&mut self) -> Result<Option<Fault>, TransportError> {
        while let Some(f) = self.sub.try_recv()? {
            if f.fault_id <= self.seen {
                continue;
            }
            self.seen = f.fault_id;
            if f.kind == kind::DELAY {
                if f.target == self.service.code().0 {
                    self.delay_left = f.count;
                    self.delay = Duration::from_secs_f64(f.value.clamp(0.0, 1e6) / 1e6);
                }
                continue;
            }
            return Ok(Some(f));
        }
        Ok(None)
    }

    /// Call before publishing a sample: sleeps while a delay fault is in force.
    pub fn before_publish(&mut self) {
        if self.delay_left > 0 {
            self.delay_left -= 1;
            self.delayed += 1;
            std::thread::sleep(self.delay);
        }
    }
}
