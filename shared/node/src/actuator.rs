//! The actuator side's runtime, beside the stage loop ([`crate::stage`]): what the emulator
//! and the hardware bridge share around their logic. It owns the raw frame's envelope (the
//! tick, its due or sampling time, this incarnation's restart flag and the publish stamp:
//! each written once, here), the heartbeat with the logic's counters, the status window
//! `minslip top` reads, the interval log and the allocation accounting. The logic owns the
//! physics or the wire, and its [`LoopAccounting`]; each side keeps its own wait (a tick
//! schedule, a UDP socket), which is the one thing they do not share.

use crate::accounting::LoopAccounting;
use crate::counters::Counters;
use crate::ctx::ServiceCtx;
use crate::heartbeat::Heartbeat;
use crate::stage::ServiceError;
use crate::stats::{Allocs, ServiceStats};
use crate::windows::WindowSplit;
use minslip_messages::loop_status::LoopStatus;
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::setpoints::Setpoints;
use minslip_messages::status::Status;
use minslip_messages::{Envelope, envelope_flags};
use minslip_transport::{Clock, Publish, Transport, TransportError};

/// The logic of an actuator side, as its runtime sees it.
pub trait ActuatorLogic {
    /// What its heartbeats and statistics count (the loop's counters, then its own).
    type Counters: Counters;

    /// Its loop accounting.
    fn accounting(&mut self) -> &mut LoopAccounting;

    /// Its counters so far.
    fn counters(&self) -> Self::Counters;

    /// Closes the status window at `now_ns` into `out`.
    fn loop_status(&mut self, now_ns: u64, out: &mut LoopStatus);

    /// Its statistics, with the loop thread's allocations.
    fn stats(&self, ctx: &ServiceCtx, allocs: Allocs) -> ServiceStats;
}

/// The envelopes of one incarnation's raw frames: tick `k`'s sequence number is `k`, its tick
/// stamp the time it was due (the emulator) or sampled (the bridge), and the first frame of
/// the incarnation carries [`envelope_flags::RESTARTED`] (the gap before it is an outage, not
/// a loss). The publish stamp is the runtime's, taken as the sample leaves.
#[derive(Debug, Clone, Copy, Default)]
pub struct FrameEnvelope {
    first: Option<u64>,
}

impl FrameEnvelope {
    /// The envelope of tick `k`, due (or sampled) at `tick_ns`.
    pub fn of_tick(&mut self, k: u64, tick_ns: u64) -> Envelope {
        let first = *self.first.get_or_insert(k);
        let mut env = Envelope {
            seq: k,
            flags: if first == k {
                envelope_flags::RESTARTED
            } else {
                0
            },
            ..Envelope::default()
        };
        env.stamps.tick_ns = tick_ns;
        env
    }
}

/// The actuator side's ports and everything it writes besides its logic's payload.
pub struct ActuatorSide<T: Transport> {
    frames: T::Publisher<RawFrame>,
    /// The setpoints, waited on by the side's own loop.
    pub setpoints: T::Subscriber<Setpoints>,
    status: T::Publisher<LoopStatus>,
    heartbeat: Heartbeat<T::Publisher<Status>>,
    envelope: FrameEnvelope,
}

impl<T: Transport> std::fmt::Debug for ActuatorSide<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ActuatorSide")
            .field("envelope", &self.envelope)
            .finish_non_exhaustive()
    }
}

impl<T: Transport> ActuatorSide<T> {
    /// Opens the side's ports on `t` for `ctx`'s service and gives `logic`'s accounting the
    /// service's interval log.
    pub fn open(
        t: &T,
        ctx: &ServiceCtx,
        logic: &mut impl ActuatorLogic,
    ) -> Result<Self, ServiceError> {
        let side = Self {
            frames: t.publisher::<RawFrame>()?,
            setpoints: t.subscriber::<Setpoints>()?,
            status: t.publisher::<LoopStatus>()?,
            heartbeat: Heartbeat::new(t, ctx.service)?,
            envelope: FrameEnvelope::default(),
        };
        logic.accounting().hlog = ctx.interval_log();
        if let Some(w) = ctx.probe_windows {
            logic.accounting().split = Some(WindowSplit::new(w).map_err(ServiceError::Histogram)?);
        }
        Ok(side)
    }

    /// Says the service is ready.
    pub fn ready(&mut self, clock: &impl Clock) -> Result<(), TransportError> {
        self.heartbeat.ready(clock)
    }

    /// Publishes `frame`'s payload as tick `k`'s, due (or sampled) at `tick_ns`, with the
    /// envelope written here and the publish stamp taken as it leaves; counted in `logic`'s
    /// `frames`.
    pub fn publish(
        &mut self,
        clock: &impl Clock,
        k: u64,
        tick_ns: u64,
        frame: &RawFrame,
        logic: &mut impl ActuatorLogic,
    ) -> Result<(), TransportError> {
        let env = self.envelope.of_tick(k, tick_ns);
        self.frames.publish_with(|f| {
            *f = *frame;
            f.env = env;
            f.env.stamps.emulator_pub_ns = clock.now_ns();
        })?;
        logic.accounting().counters.frames += 1;
        Ok(())
    }

    /// What runs between ticks at `now_ns`: the heartbeat (its state `state`, the logic's
    /// counters and progress) when one is due, the status window when it is over, and the
    /// start of the allocation count once the loop is warm.
    pub fn housekeep(
        &mut self,
        clock: &impl Clock,
        now_ns: u64,
        state: u32,
        logic: &mut impl ActuatorLogic,
    ) -> Result<(), TransportError> {
        let progress = logic.accounting().progress();
        // The counters are gathered only when a beat is due (every 10 ms), not every wake-up.
        let logic_ref = &*logic;
        self.heartbeat.beat_if_due(clock, state, progress, |out| {
            logic_ref.counters().write_slots(out)
        })?;
        if logic.accounting().window_due(now_ns) {
            self.status.publish_with(|s| logic.loop_status(now_ns, s))?;
        }
        Allocs::warm(logic.accounting().counters.ticks);
        Ok(())
    }

    /// Ends the run at `now_ns`: the allocations counted, the interval log closed (its
    /// outcome a note), the logic's statistics.
    pub fn finish(
        self,
        now_ns: u64,
        ctx: &ServiceCtx,
        logic: &mut impl ActuatorLogic,
    ) -> ServiceStats {
        finish(now_ns, ctx, logic)
    }
}

/// Ends `logic`'s run at `now_ns` ([`ActuatorSide::finish`], and the emulated controllers',
/// which have no loop ports): the allocations counted, the interval log closed (its outcome a
/// note), the logic's statistics.
pub fn finish(now_ns: u64, ctx: &ServiceCtx, logic: &mut impl ActuatorLogic) -> ServiceStats {
    let (allocs, hlog) = logic.accounting().end_of_run(now_ns);
    let mut st = logic.stats(ctx, allocs);
    crate::hlog::finish_into(hlog, &mut st.notes);
    st
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_incarnations_first_frame_says_restarted_and_only_it() {
        let mut e = FrameEnvelope::default();
        let first = e.of_tick(41, 7_000);
        assert_eq!(
            (first.seq, first.flags, first.stamps.tick_ns),
            (41, envelope_flags::RESTARTED, 7_000)
        );
        let next = e.of_tick(42, 8_000);
        assert_eq!((next.seq, next.flags, next.stamps.tick_ns), (42, 0, 8_000));
        // Nothing else of the envelope is the side's to write before it leaves.
        assert_eq!(next.stamps.emulator_pub_ns, 0);
        // A new incarnation starts over.
        let mut again = FrameEnvelope::default();
        assert_eq!(again.of_tick(90, 1).flags, envelope_flags::RESTARTED);
    }
}
