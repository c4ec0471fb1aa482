//! The actuator side's accounting, one implementation for the emulator, the hardware bridge
//! and the emulated controllers: the loop's counters, its histograms (end to end, the chain,
//! every hop, the tick's jitter, the wire), the status window `minslip top` reads, and the
//! statistics the launcher reports.

use crate::heartbeat::Progress;
use crate::stats::{Hist, LoopCounters, LoopHistograms, new_histogram, new_histograms};
use crate::windows::{TickKind, WindowSplit};
use hdrhistogram::{CreationError, Histogram};
use minslip_messages::loop_status::{LoopStatus, Quantiles};
use minslip_messages::{Hop, MAX_LEGS, ServiceId, Stamps};

/// The loop's latency over the current window, for [`LoopStatus`] (histograms reset, not
/// reallocated, every window).
#[derive(Debug)]
pub struct LoopWindow {
    /// End to end.
    pub e2e: Histogram<u64>,
    /// Per hop, [`Hop::ALL`] order.
    pub hops: [Histogram<u64>; Hop::COUNT],
    /// The chain.
    pub chain: Histogram<u64>,
    /// The tick's lateness.
    pub jitter: Histogram<u64>,
    /// In a windowed run, the kind of every tick of the window (the window closes when the
    /// kind changes).
    pub kind: Option<TickKind>,
    start_ns: u64,
}

impl LoopWindow {
    /// An empty window starting at `now_ns`.
    pub fn new(now_ns: u64) -> Result<Self, CreationError> {
        Ok(Self {
            e2e: new_histogram()?,
            hops: new_histograms()?,
            chain: new_histogram()?,
            jitter: new_histogram()?,
            kind: None,
            start_ns: now_ns,
        })
    }

    /// Whether nothing was recorded in the window yet.
    pub fn is_empty(&self) -> bool {
        self.e2e.is_empty() && self.jitter.is_empty() && self.hops.iter().all(Histogram::is_empty)
    }

    /// When the window started.
    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// Whether the window is over at `now_ns`.
    pub fn due(&self, now_ns: u64) -> bool {
        now_ns >= self.start_ns.saturating_add(LoopStatus::PERIOD_NS)
    }

    /// Writes the window's percentiles into `out` and starts the next window.
    pub fn close(&mut self, now_ns: u64, out: &mut LoopStatus) {
        let q = |h: &Histogram<u64>| {
            if h.is_empty() {
                return Quantiles::default();
            }
            Quantiles {
                count: h.len(),
                p50_ns: h.value_at_quantile(0.5),
                p99_ns: h.value_at_quantile(0.99),
                p999_ns: h.value_at_quantile(0.999),
                max_ns: h.max(),
            }
        };
        out.now_ns = now_ns;
        out.window_ns = now_ns.saturating_sub(self.start_ns);
        out.e2e_ns = q(&self.e2e);
        for (o, h) in out.hop_ns.iter_mut().zip(&self.hops) {
            *o = q(h);
        }
        self.e2e.reset();
        for h in &mut self.hops {
            h.reset();
        }
        self.chain.reset();
        self.jitter.reset();
        self.start_ns = now_ns;
    }
}

/// The actuator side's counters, histograms and status window.
#[derive(Debug)]
pub struct LoopAccounting {
    /// Counters.
    pub counters: LoopCounters,
    /// End to end.
    pub e2e: Histogram<u64>,
    /// The chain.
    pub chain: Histogram<u64>,
    /// Per chain hop, [`Hop::CHAIN`] order.
    pub hops: [Histogram<u64>; 5],
    /// Per chain stage, its receive stamp to its publish stamp in the same samples as the
    /// chain ([`ServiceId::CHAIN`] order): with the hops, the chain's parts.
    pub recv_to_pub: [Histogram<u64>; 4],
    /// The tick's wake-up lateness (the bridge: frame arrival jitter).
    pub jitter: Histogram<u64>,
    /// The UDP round trip (hardware backend only).
    pub udp: Option<Histogram<u64>>,
    /// One physics tick (emulator only).
    pub physics: Option<Histogram<u64>>,
    /// The current status window.
    pub window: LoopWindow,
    /// The last tick index.
    pub last_tick: u64,
    /// The command in force at the solver, as the last setpoints' targets showed it.
    pub command_id: u64,
    /// Where the windows go as an interval log, if anywhere.
    pub hlog: Option<crate::hlog::IntervalLog>,
    /// In a run with probe windows, the figures split by the kind of tick.
    pub split: Option<WindowSplit>,
}

fn rec(h: &mut Histogram<u64>, ns: u64) {
    // Saturates at the histogram's top (10 s) rather than dropping a huge value.
    h.saturating_record(ns.max(1));
}

impl LoopAccounting {
    /// Empty accounting; `udp` and `physics` say which optional histograms the side keeps.
    pub fn new(now_ns: u64, udp: bool, physics: bool) -> Result<Self, CreationError> {
        Ok(Self {
            counters: LoopCounters::default(),
            e2e: new_histogram()?,
            chain: new_histogram()?,
            hops: new_histograms()?,
            recv_to_pub: new_histograms()?,
            jitter: new_histogram()?,
            udp: if udp { Some(new_histogram()?) } else { None },
            physics: if physics {
                Some(new_histogram()?)
            } else {
                None
            },
            window: LoopWindow::new(now_ns)?,
            last_tick: 0,
            command_id: 0,
            hlog: None,
            split: None,
        })
    }

    /// Tick `tick` begins (before its counters move): in a windowed run, its kind.
    pub fn begin_tick(&mut self, tick: u64) {
        if let Some(s) = &mut self.split {
            s.begin_tick(tick, &self.counters);
        }
    }

    /// Whether the status window should close at `now_ns`: it is over, or (in a windowed run)
    /// the kind of tick changed and the window holds the last kind's figures.
    pub fn window_due(&mut self, now_ns: u64) -> bool {
        let changed = self.split.as_mut().is_some_and(WindowSplit::take_changed);
        // A window with nothing in it yet, or opened before the first tick, is of the new kind.
        if changed && (self.window.is_empty() || self.window.kind.is_none()) {
            self.window.kind = self.split.as_ref().and_then(WindowSplit::current);
            return self.window.due(now_ns);
        }
        changed || self.window.due(now_ns)
    }

    /// One end-to-end latency, into the run and the window.
    pub fn record_e2e(&mut self, ns: u64) {
        rec(&mut self.e2e, ns);
        rec(&mut self.window.e2e, ns);
        if let Some(k) = self.split.as_mut().and_then(WindowSplit::slot) {
            rec(&mut k.e2e, ns);
        }
    }

    /// The chain's latency.
    pub fn record_chain(&mut self, ns: u64) {
        rec(&mut self.chain, ns);
        rec(&mut self.window.chain, ns);
        if let Some(k) = self.split.as_mut().and_then(WindowSplit::slot) {
            rec(&mut k.chain, ns);
        }
    }

    /// One wake-up lateness.
    pub fn record_jitter(&mut self, ns: u64) {
        rec(&mut self.jitter, ns);
        rec(&mut self.window.jitter, ns);
        if let Some(k) = self.split.as_mut().and_then(WindowSplit::slot) {
            rec(&mut k.jitter, ns);
        }
    }

    /// One round trip on the wire.
    pub fn record_udp(&mut self, ns: u64) {
        if let Some(h) = &mut self.udp {
            rec(h, ns);
        }
        rec(&mut self.window.hops[Hop::Udp.index()], ns);
    }

    /// One physics tick.
    pub fn record_physics(&mut self, ns: u64) {
        if let Some(h) = &mut self.physics {
            rec(h, ns);
        }
    }

    /// The five hops of setpoints stamped `stamps`, received at `now_ns`, and the four
    /// stages' receive-to-publish times between them (missing or out-of-order stamps are
    /// skipped).
    pub fn record_hops(&mut self, stamps: &Stamps, now_ns: u64) {
        let mut slot = self.split.as_mut().and_then(WindowSplit::slot);
        for (i, v) in stamps.hops(now_ns).into_iter().enumerate() {
            if let Some(v) = v {
                rec(&mut self.hops[i], v);
                rec(&mut self.window.hops[i], v);
                if let Some(k) = slot.as_deref_mut() {
                    rec(&mut k.hops[i], v);
                }
            }
        }
        for (i, v) in stamps.stages().into_iter().enumerate() {
            if let Some(v) = v {
                rec(&mut self.recv_to_pub[i], v);
                if let Some(k) = slot.as_deref_mut() {
                    rec(&mut k.recv_to_pub[i], v);
                }
            }
        }
    }

    /// The interval log, with the window open at `now_ns` (the loop's last) handed to it.
    pub fn take_hlog(&mut self, now_ns: u64) -> Option<crate::hlog::IntervalLog> {
        let mut l = self.hlog.take()?;
        l.offer(&self.window, now_ns);
        Some(l)
    }

    /// The end of the run: the allocations counted over its ticks, and the interval log
    /// flushed to `now_ns` (finish it with [`crate::hlog::finish_into`] into the statistics'
    /// notes).
    pub fn end_of_run(
        &mut self,
        now_ns: u64,
    ) -> (crate::stats::Allocs, Option<crate::hlog::IntervalLog>) {
        if let Some(s) = &mut self.split {
            s.close_stretch(&self.counters);
        }
        (
            crate::stats::Allocs::now(self.counters.ticks),
            self.take_hlog(now_ns),
        )
    }

    /// What the heartbeat says.
    pub fn progress(&self) -> Progress {
        Progress {
            processed: self.counters.ticks,
            last_seq: self.last_tick,
            on_time: self.counters.on_time,
            deadline_misses: self.counters.deadline_misses,
        }
    }

    /// Closes the status window at `now_ns` into `out`, with the side's attitude and legs.
    pub fn loop_status(
        &mut self,
        now_ns: u64,
        service: ServiceId,
        attitude_rad: (f64, f64),
        lengths_m: &[f64],
        out: &mut LoopStatus,
    ) {
        if let Some(l) = &mut self.hlog {
            l.offer(&self.window, now_ns);
        }
        self.window.close(now_ns, out);
        self.window.kind = self.split.as_ref().and_then(WindowSplit::current);
        let c = &self.counters;
        let n = lengths_m.len().min(MAX_LEGS);
        out.service = service.code();
        out.n_legs = n as u32;
        out.ticks = c.ticks;
        out.on_time = c.on_time;
        out.deadline_misses = c.deadline_misses;
        out.held_ticks = c.held_ticks;
        out.lost_samples = c.lost_samples;
        (out.pitch_rad, out.roll_rad) = attitude_rad;
        out.length_m[..n].copy_from_slice(&lengths_m[..n]);
        out.command_id = self.command_id;
    }

    /// The split by kind of window, for the statistics (a run with probe windows).
    pub fn windows(&self) -> Option<crate::windows::WindowStats> {
        self.split.as_ref().map(WindowSplit::stats)
    }

    /// The histograms, for the statistics.
    pub fn histograms(&self) -> LoopHistograms {
        LoopHistograms {
            e2e: Hist::from(&self.e2e),
            chain: Hist::from(&self.chain),
            hops: std::array::from_fn(|i| Hist::from(&self.hops[i])),
            recv_to_pub: std::array::from_fn(|i| Hist::from(&self.recv_to_pub[i])),
            jitter: Hist::from(&self.jitter),
            udp: self.udp.as_ref().map(Hist::from),
            physics: self.physics.as_ref().map(Hist::from),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hops_go_into_the_run_and_the_window_and_missing_stamps_are_skipped() {
        let mut a = LoopAccounting::new(0, true, false).unwrap_or_else(|e| panic!("{e}"));
        let stamps = Stamps {
            tick_ns: 1_000,
            emulator_pub_ns: 2_000,
            ingest_recv_ns: 9_000,
            ingest_pub_ns: 10_000,
            // The estimator's receive stamp is missing: hop 1 is not recorded.
            estimator_recv_ns: 0,
            estimator_pub_ns: 20_000,
            solver_recv_ns: 26_000,
            solver_pub_ns: 30_000,
            trajectory_recv_ns: 34_000,
            trajectory_pub_ns: 40_000,
        };
        a.record_hops(&stamps, 45_000);
        let counts: Vec<u64> = a.hops.iter().map(|h| h.len()).collect();
        assert_eq!(counts, [1, 0, 1, 1, 1]);
        // The stages between the hops: ingest 9 -> 10 us, the estimator's receive missing,
        // the solver 26 -> 30, the trajectory 34 -> 40.
        let stages: Vec<u64> = a.recv_to_pub.iter().map(|h| h.max()).collect();
        assert!(a.recv_to_pub[0].equivalent(stages[0], 1_000));
        assert!(a.recv_to_pub[1].is_empty());
        assert!(a.recv_to_pub[2].equivalent(stages[2], 4_000));
        assert!(a.recv_to_pub[3].equivalent(stages[3], 6_000));
        let window: Vec<u64> = a.window.hops[..5].iter().map(|h| h.len()).collect();
        assert_eq!(window, counts);
        assert!(a.hops[0].equivalent(a.hops[0].max(), 7_000));
        assert!(a.hops[4].equivalent(a.hops[4].max(), 5_000));
        // The wire's slot is not a loop hop; it fills from its own records.
        assert!(a.window.hops[Hop::Udp.index()].is_empty());
        a.record_udp(80_000);
        a.record_e2e(u64::MAX);
        let mut out = LoopStatus::default();
        a.loop_status(
            600_000_000,
            ServiceId::HardwareBridge,
            (0.1, 0.2),
            &[0.5; 3],
            &mut out,
        );
        assert_eq!(out.hop_ns[Hop::Udp.index()].count, 1);
        assert_eq!((out.e2e_ns.count, out.n_legs), (1, 3));
        assert_eq!(out.service.id(), Some(ServiceId::HardwareBridge));
        // The window starts again.
        assert!(a.window.e2e.is_empty());
    }
}
