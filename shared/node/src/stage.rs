//! The stage loop: the runtime of the four chain services. A stage's logic turns one input
//! into one output; the loop does everything else, the same way for every stage: it waits
//! for the input, reads it in place, writes the output's envelope (the input's tick and
//! stamps, this stage's receive and publish stamps: each written once, here), publishes it,
//! applies injected delays, measures the processing time and beats the heartbeat.

use crate::counters::{Counted, Counters};
use crate::ctx::ServiceCtx;
use crate::faults::Injector;
use crate::heartbeat::{Heartbeat, Progress};
use crate::stats::{Allocs, Detail, Hist, ServiceStats, new_histogram, new_histograms};
use hdrhistogram::Histogram;
use minslip_messages::fault::Fault;
use minslip_messages::status::state;
use minslip_messages::{Envelope, LoopSample};
use minslip_transport::{Clock, Publish, Subscribe, Transport, TransportError};
use std::time::Duration;

/// How long a stage blocks for its input before it looks at its stop flag, faults and
/// heartbeat (one futex wait with a timeout: a wake-up costs the same either way).
pub const WAIT: Duration = Duration::from_millis(5);

/// What a service's `run()` returns: its statistics, or why it stopped with an error.
pub type ServiceResult = Result<ServiceStats, ServiceError>;

/// Why a service stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// Transport failure.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// OS call failure.
    #[error("{what}: {cause}")]
    Os {
        /// What was attempted.
        what: &'static str,
        /// Cause.
        cause: std::io::Error,
    },
    /// A histogram could not be made.
    #[error("histogram: {0}")]
    Histogram(hdrhistogram::CreationError),
    /// A part of the service could not be set up from the rig (the emulator, the scanner).
    #[error("{what}: {cause}")]
    Setup {
        /// What was being set up.
        what: &'static str,
        /// The part's own error.
        cause: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The rig lacks what this service needs.
    #[error("{0}")]
    Config(&'static str),
}

// The message carries the cause (no `source()` chain, so `{:#}` does not say it twice).
impl From<hdrhistogram::CreationError> for ServiceError {
    fn from(e: hdrhistogram::CreationError) -> Self {
        Self::Histogram(e)
    }
}

/// What the stage loop counts for its logic: inputs handled, samples an injected fault delayed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StageCounts {
    /// Inputs handled (each published one output).
    pub processed: u64,
    /// Samples delayed by an injected fault.
    pub delayed: u64,
}

/// The logic of one stage of the chain: one input that wakes it, one output per input.
pub trait StageLogic<In, Out> {
    /// Its counters.
    type Counters: Counters;

    /// Its counters so far, with the loop's own `counts`: what its heartbeats carry and its
    /// statistics report.
    fn counters(&self, counts: &StageCounts) -> Self::Counters;

    /// Called before each input is read: poll side inputs here.
    fn before_input(&mut self) -> Result<(), TransportError> {
        Ok(())
    }

    /// Turns one input, received at `now_ns`, into the output (which starts as
    /// `Out::default()`; its envelope is the runtime's, not the logic's).
    fn on_input(&mut self, input: &In, now_ns: u64, out: &mut Out);
}

/// Where a chain stage's time per sample goes, in order along one sample's way through it.
/// The receive and publish stamps (the hops' ends) lie between the parts: `compute`, `loan`
/// and `write` are its `busy` (receive stamp to publish stamp); `wake_to_recv` ends the
/// incoming hop, `send_notify` starts the outgoing one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StagePart {
    /// From the wake-up (or the end of the previous sample in the same wake) to the receive
    /// stamp: the fault poll, the logic's `before_input`, taking the sample.
    WakeToRecv,
    /// The receive stamp to the output computed: the logic, and the input released.
    Compute,
    /// To the output's sample loaned (and zeroed): the fault hook, iceoryx2's loan.
    Loan,
    /// To the publish stamp: the output copied into the loaned sample.
    Write,
    /// The publish stamp to the send and the listeners' notification returned.
    SendNotify,
    /// To the end of the sample: the busy time and the counts recorded.
    Stats,
}

impl StagePart {
    /// How many.
    pub const COUNT: usize = 6;
    /// Every part, in order.
    pub const ALL: [StagePart; Self::COUNT] = [
        StagePart::WakeToRecv,
        StagePart::Compute,
        StagePart::Loan,
        StagePart::Write,
        StagePart::SendNotify,
        StagePart::Stats,
    ];

    /// Its name in the report (`stage_parts_us`).
    pub fn name(self) -> &'static str {
        match self {
            StagePart::WakeToRecv => "wake_to_recv",
            StagePart::Compute => "compute",
            StagePart::Loan => "loan",
            StagePart::Write => "write",
            StagePart::SendNotify => "send_notify",
            StagePart::Stats => "stats",
        }
    }
}

/// What the stage loop measured.
#[derive(Debug)]
pub struct StageStats {
    /// Inputs handled (each published one output).
    pub processed: u64,
    /// Samples delayed by an injected fault.
    pub delayed: u64,
    /// Receive -> publish time per sample, ns (the publish stamp is taken before the
    /// notification, so a woken stage of higher priority never counts in it).
    pub busy: Histogram<u64>,
    /// Per sample, each [`StagePart`], ns.
    pub parts: [Histogram<u64>; StagePart::COUNT],
    /// The loop thread's allocations, taken when the loop ended.
    pub allocs: Allocs,
}

impl StageStats {
    /// What the loop counted.
    pub fn counts(&self) -> StageCounts {
        StageCounts {
            processed: self.processed,
            delayed: self.delayed,
        }
    }

    /// The service's statistics: these figures, the stage's `counters` and its own `detail`.
    pub fn into_stats(self, ctx: &ServiceCtx, counters: Counted, detail: Detail) -> ServiceStats {
        let mut st = ServiceStats::new(ctx, self.allocs, counters, detail);
        st.busy = Some(Hist(self.busy));
        st.parts = Some(self.parts.map(Hist));
        st
    }
}

/// The output of `logic` for `input` received at `now_ns`: what a live stage publishes (and a
/// replay recomputes), its envelope forwarded from the input.
pub fn stage_output<In: LoopSample, Out: LoopSample, L: StageLogic<In, Out>>(
    logic: &mut L,
    input: &In,
    now_ns: u64,
) -> Out {
    // Every output starts blank: what the logic does not write is zero, never a left-over of
    // the previous sample (replays must see the same bytes).
    let mut out = Out::default();
    logic.on_input(input, now_ns, &mut out);
    *out.env_mut() = Envelope::forwarded(input.env(), In::HOP, now_ns);
    out
}

/// Runs a stage until stopped. Allocation-free per sample.
pub fn run_stage<T, C, In, Out, L>(
    t: &T,
    clock: &C,
    ctx: &ServiceCtx,
    logic: &mut L,
) -> Result<StageStats, ServiceError>
where
    T: Transport,
    C: Clock,
    In: LoopSample,
    Out: LoopSample,
    L: StageLogic<In, Out>,
{
    let mut sub = t.subscriber::<In>()?;
    let mut publ = t.publisher::<Out>()?;
    let mut hb = Heartbeat::new(t, ctx.service)?;
    let mut faults = Injector::new(t.side_subscriber::<Fault>()?, ctx.service)?;
    let mut stats = StageStats {
        processed: 0,
        delayed: 0,
        busy: new_histogram()?,
        parts: new_histograms()?,
        allocs: Allocs::default(),
    };
    ctx.enter_loop();
    hb.ready(clock)?;
    let mut last_seq = 0;
    let mut first = minslip_messages::envelope_flags::RESTARTED;
    while !ctx.stopping() {
        sub.wait(WAIT)?;
        // Where each sample's time goes (`StagePart`): a clock read at every boundary.
        let mut woke = clock.now_ns();
        let _ = faults.poll()?;
        loop {
            logic.before_input()?;
            let Some(out) =
                sub.recv_with(|i| stage_output::<In, Out, L>(logic, i, clock.now_ns()))?
            else {
                break;
            };
            let computed = clock.now_ns();
            faults.before_publish();
            let recv = out.env().stamps.received(In::HOP);
            let (mut loaned, mut published) = (0, 0);
            publ.publish_with(|o| {
                loaned = clock.now_ns();
                *o = out;
                // This incarnation's first output: the gap before it is an outage.
                o.env_mut().flags |= first;
                published = clock.now_ns();
                if let Some(p) = o.env_mut().stamps.published_mut(Out::HOP) {
                    *p = published;
                }
            })?;
            let sent = clock.now_ns();
            stats
                .busy
                .saturating_record(published.saturating_sub(recv).max(1));
            first = 0;
            stats.processed += 1;
            Allocs::warm(stats.processed);
            last_seq = out.env().seq;
            let done = clock.now_ns();
            let bounds = [woke, recv, computed, loaned, published, sent, done];
            for (h, w) in stats.parts.iter_mut().zip(bounds.windows(2)) {
                h.saturating_record(w[1].saturating_sub(w[0]).max(1));
            }
            woke = done;
        }
        let counts = StageCounts {
            processed: stats.processed,
            delayed: faults.delayed,
        };
        hb.beat_if_due(
            clock,
            state::RUNNING,
            Progress {
                processed: stats.processed,
                last_seq,
                ..Progress::default()
            },
            |out| logic.counters(&counts).write_slots(out),
        )?;
    }
    stats.allocs = Allocs::now(stats.processed);
    stats.delayed = faults.delayed;
    Ok(stats)
}
