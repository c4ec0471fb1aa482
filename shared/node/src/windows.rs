//! Probe-on and probe-off windows. A floor probe changes what it measures on a VM: while
//! it runs, the loop's vCPU never halts between ticks, so the loop looks faster than a plain
//! run's. A run with the probes (`minslip run --floor`, every bench configuration) therefore
//! alternates one-second windows of the loop's ticks (five in all in a run under five
//! seconds): the first is the warm-up, then the probes run in every odd window and are
//! stopped in every even one. The first tenth of every window is the switch (a probe starting
//! or stopping, a cyclictest process coming up or going away) and is counted in neither kind.
//!
//! The schedule is in ticks from the loop's tick 0, so the actuator side (which files every
//! tick's figures under its kind, [`WindowSplit`]) and the launcher's probes (which run in the
//! on windows, from the same tick 0 and period) agree on it without talking.

use crate::stats::{Hist, LoopCounters, LoopHistograms, new_histogram, new_histograms};
use hdrhistogram::{CreationError, Histogram};
use minslip_messages::status::COUNTER_SLOTS;
use serde::{Deserialize, Serialize};

/// What a tick of a windowed run is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum TickKind {
    /// The first window: start-up, the probes not running; reported in neither kind.
    Warmup,
    /// The start of a window, while the probes start or stop; reported in neither kind.
    Switch,
    /// The probes running.
    ProbesOn,
    /// The probes stopped.
    ProbesOff,
    /// After the run's length (the group stops a little after it): reported in neither kind.
    After,
}

impl TickKind {
    /// Every kind, in [`TickKind::name`]'s order.
    pub const ALL: [TickKind; 5] = [
        TickKind::Warmup,
        TickKind::Switch,
        TickKind::ProbesOn,
        TickKind::ProbesOff,
        TickKind::After,
    ];

    /// Its name: in the report's keys (`windows.probes_on`) and the interval log's tags.
    pub fn name(self) -> &'static str {
        match self {
            TickKind::Warmup => "warmup",
            TickKind::Switch => "switch",
            TickKind::ProbesOn => "probes_on",
            TickKind::ProbesOff => "probes_off",
            TickKind::After => "after",
        }
    }

    /// Its slot among the two measured kinds (None: neither).
    pub fn measured(self) -> Option<usize> {
        match self {
            TickKind::ProbesOn => Some(0),
            TickKind::ProbesOff => Some(1),
            TickKind::Warmup | TickKind::Switch | TickKind::After => None,
        }
    }
}

/// The alternation of a run's windows, in ticks from the loop's tick 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ProbeWindows {
    /// Ticks per window (one second's).
    pub window_ticks: u64,
    /// Ticks at the start of every window that belong to neither kind.
    pub switch_ticks: u64,
    /// The run's length in ticks: the probes' windows end there, and later ticks are
    /// [`TickKind::After`].
    pub run_ticks: u64,
}

impl ProbeWindows {
    /// A window's length, ns, in a run of [`ProbeWindows::FULL_FROM_S`] or more.
    pub const WINDOW_NS: u64 = 1_000_000_000;
    /// Runs at least this long (s) get one-second windows; a shorter one gets five windows
    /// in all (a warm-up and two of each kind).
    pub const FULL_FROM_S: f64 = 5.0;

    /// Windows of `window_ticks` (at least 10) in a run of `run_ticks`, the first tenth of
    /// each the switch: longer than cyclictest takes to start and to print its histograms
    /// and go (about 60 ms together here, against a one-second window's 100 ms).
    pub fn of_window(window_ticks: u64, run_ticks: u64) -> Self {
        let window_ticks = window_ticks.max(10);
        Self {
            window_ticks,
            switch_ticks: window_ticks / 10,
            run_ticks,
        }
    }

    /// The windows of a run of `duration_s` with tick period `period_ns`.
    pub fn for_run(period_ns: u64, duration_s: f64) -> Self {
        let p = period_ns.max(1) as f64;
        let window_ns = if duration_s >= Self::FULL_FROM_S {
            Self::WINDOW_NS as f64
        } else {
            duration_s.max(0.0) * 1e9 / 5.0
        };
        let run_ticks = (duration_s.max(0.0) * 1e9 / p) as u64;
        Self::of_window((window_ns / p).round() as u64, run_ticks)
    }

    /// The window tick `tick` is in.
    pub fn window_of(&self, tick: u64) -> u64 {
        tick / self.window_ticks.max(1)
    }

    /// Whether the probes run in window `j` (the odd ones; window 0 is the warm-up).
    pub fn probes_on_in(j: u64) -> bool {
        j % 2 == 1
    }

    /// What tick `tick` is.
    pub fn kind(&self, tick: u64) -> TickKind {
        let j = self.window_of(tick);
        if tick >= self.run_ticks {
            TickKind::After
        } else if j == 0 {
            TickKind::Warmup
        } else if tick % self.window_ticks.max(1) < self.switch_ticks {
            TickKind::Switch
        } else if Self::probes_on_in(j) {
            TickKind::ProbesOn
        } else {
            TickKind::ProbesOff
        }
    }

    /// The windows in which the probes run: each one's first tick and its length in ticks
    /// (the last one cut at the run's end).
    pub fn on_windows(&self) -> impl Iterator<Item = (u64, u64)> + '_ {
        let (w, ticks) = (self.window_ticks.max(1), self.run_ticks);
        (1..)
            .step_by(2)
            .map(move |j: u64| j * w)
            .take_while(move |first| *first < ticks)
            .map(move |first| (first, w.min(ticks - first)))
    }
}

/// One measured kind's figures: the loop's histograms and counters over its ticks.
#[derive(Debug)]
pub struct KindAcc {
    /// End to end.
    pub e2e: Histogram<u64>,
    /// The chain.
    pub chain: Histogram<u64>,
    /// Per chain hop.
    pub hops: [Histogram<u64>; 5],
    /// Per chain stage, receive to publish.
    pub recv_to_pub: [Histogram<u64>; 4],
    /// The tick's lateness.
    pub jitter: Histogram<u64>,
    /// The loop's counters over this kind's ticks, in [`LoopCounters::NAMES`] order.
    pub counters: [u64; COUNTER_SLOTS],
    /// Windows of this kind seen.
    pub windows: u64,
}

impl KindAcc {
    fn new() -> Result<Self, CreationError> {
        Ok(Self {
            e2e: new_histogram()?,
            chain: new_histogram()?,
            hops: new_histograms()?,
            recv_to_pub: new_histograms()?,
            jitter: new_histogram()?,
            counters: [0; COUNTER_SLOTS],
            windows: 0,
        })
    }
}

/// The actuator side's figures split by [`TickKind`]: histograms recorded into the kind of
/// the tick in progress, counters as the difference across each stretch of one kind (no
/// allocation after start-up).
#[derive(Debug)]
pub struct WindowSplit {
    /// The schedule.
    pub schedule: ProbeWindows,
    /// The two measured kinds, [`TickKind::measured`] order.
    pub kinds: [KindAcc; 2],
    current: Option<TickKind>,
    /// The counters when the current stretch began.
    from: [u64; COUNTER_SLOTS],
    changed: bool,
}

impl WindowSplit {
    /// An empty split on `schedule` (allocates its histograms: call before the loop).
    pub fn new(schedule: ProbeWindows) -> Result<Self, CreationError> {
        Ok(Self {
            schedule,
            kinds: [KindAcc::new()?, KindAcc::new()?],
            current: None,
            from: [0; COUNTER_SLOTS],
            changed: false,
        })
    }

    /// The kind of the tick in progress (None before the first).
    pub fn current(&self) -> Option<TickKind> {
        self.current
    }

    /// The measured kind's figures the tick in progress goes into.
    pub fn slot(&mut self) -> Option<&mut KindAcc> {
        let i = self.current?.measured()?;
        self.kinds.get_mut(i)
    }

    /// Tick `tick` begins, the loop's counters at `counters` before it: a new stretch when
    /// its kind differs from the last tick's (what the last stretch counted goes to its kind).
    pub fn begin_tick(&mut self, tick: u64, counters: &LoopCounters) {
        let kind = self.schedule.kind(tick);
        if self.current == Some(kind) {
            return;
        }
        self.close_stretch(counters);
        if let Some(i) = kind.measured() {
            self.kinds[i].windows += 1;
        }
        self.current = Some(kind);
        self.changed = true;
    }

    /// Ends the current stretch at `counters` (the end of the run, or a change of kind).
    pub fn close_stretch(&mut self, counters: &LoopCounters) {
        let mut now = [0u64; COUNTER_SLOTS];
        crate::counters::Counters::write_slots(counters, &mut now);
        if let Some(i) = self.current.and_then(TickKind::measured) {
            for ((acc, n), f) in self.kinds[i].counters.iter_mut().zip(now).zip(self.from) {
                *acc += n.saturating_sub(f);
            }
        }
        self.from = now;
    }

    /// Whether the kind changed since the last call (the status window then closes, so every
    /// interval of the log is of one kind).
    pub fn take_changed(&mut self) -> bool {
        std::mem::take(&mut self.changed)
    }

    /// The statistics of both kinds.
    pub fn stats(&self) -> WindowStats {
        let kind = |k: &KindAcc| KindStats {
            counters: LoopCounters::from_slots(&k.counters),
            windows: k.windows,
            histograms: LoopHistograms {
                e2e: Hist::from(&k.e2e),
                chain: Hist::from(&k.chain),
                hops: std::array::from_fn(|i| Hist::from(&k.hops[i])),
                recv_to_pub: std::array::from_fn(|i| Hist::from(&k.recv_to_pub[i])),
                jitter: Hist::from(&k.jitter),
                udp: None,
                physics: None,
            },
        };
        WindowStats {
            schedule: self.schedule,
            probes_on: kind(&self.kinds[0]),
            probes_off: kind(&self.kinds[1]),
        }
    }
}

/// One measured kind in the statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KindStats {
    /// The loop's counters over its ticks.
    pub counters: LoopCounters,
    /// Windows of the kind.
    pub windows: u64,
    /// Its histograms (no wire, no physics).
    pub histograms: LoopHistograms,
}

/// The split in the actuator side's statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowStats {
    /// The schedule the run kept.
    pub schedule: ProbeWindows,
    /// The windows with the probes running.
    pub probes_on: KindStats,
    /// The windows with the probes stopped.
    pub probes_off: KindStats,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_alternate_after_the_warm_up_and_each_starts_with_its_switch() {
        let w = ProbeWindows::for_run(1_000_000, 60.0);
        assert_eq!((w.window_ticks, w.switch_ticks), (1000, 100));
        assert_eq!(w.kind(0), TickKind::Warmup);
        assert_eq!(w.kind(999), TickKind::Warmup);
        assert_eq!(w.kind(1000), TickKind::Switch);
        assert_eq!(w.kind(1099), TickKind::Switch);
        assert_eq!(w.kind(1100), TickKind::ProbesOn);
        assert_eq!(w.kind(1999), TickKind::ProbesOn);
        assert_eq!(w.kind(2000), TickKind::Switch);
        assert_eq!(w.kind(2100), TickKind::ProbesOff);
        assert_eq!(w.kind(3100), TickKind::ProbesOn);
        // 3.5 s: on windows 1 and 3, the last one cut at the run's end; the ticks after it
        // (the group stops a little late) in neither kind.
        let w = ProbeWindows::of_window(1000, 3500);
        let on: Vec<_> = w.on_windows().collect();
        assert_eq!(on, vec![(1000, 1000), (3000, 500)]);
        assert_eq!(w.kind(3499), TickKind::ProbesOn);
        assert_eq!(w.kind(3500), TickKind::After);
        // Every rate gets one-second windows.
        let w = ProbeWindows::for_run(100_000, 5.0);
        assert_eq!((w.window_ticks, w.switch_ticks), (10_000, 1000));
        let w = ProbeWindows::for_run(4_000_000, 20.0);
        assert_eq!((w.window_ticks, w.switch_ticks), (250, 25));
        // A one-second run: five windows of 0.2 s, two of each kind after the warm-up.
        let w = ProbeWindows::for_run(1_000_000, 1.0);
        assert_eq!(
            (w.window_ticks, w.switch_ticks, w.run_ticks),
            (200, 20, 1000)
        );
        assert_eq!(w.on_windows().count(), 2);
        assert_eq!(w.kind(999), TickKind::ProbesOff);
        assert_eq!(w.kind(1020), TickKind::After);
    }

    #[test]
    fn counters_go_to_the_kind_of_their_stretch_and_add_up() {
        let w = ProbeWindows {
            window_ticks: 10,
            switch_ticks: 2,
            run_ticks: 45,
        };
        let mut s = WindowSplit::new(w).unwrap_or_else(|e| panic!("{e}"));
        let mut c = LoopCounters::default();
        for tick in 0..45 {
            s.begin_tick(tick, &c);
            c.ticks += 1;
            // A miss on every fifth tick.
            if tick % 5 == 0 {
                c.deadline_misses += 1;
            } else {
                c.on_time += 1;
            }
            if let Some(k) = s.slot() {
                k.e2e.saturating_record(tick + 1);
            }
        }
        s.close_stretch(&c);
        let st = s.stats();
        // On: ticks 12-19 and 32-39; off: 22-29 and 42-44.
        assert_eq!(st.probes_on.counters.ticks, 16);
        assert_eq!(st.probes_off.counters.ticks, 11);
        assert_eq!(st.probes_on.windows, 2);
        assert_eq!(st.probes_off.windows, 2);
        // Ticks 15 and 35 missed in the on windows, 25 in the off ones.
        assert_eq!(st.probes_on.counters.deadline_misses, 2);
        assert_eq!(st.probes_off.counters.deadline_misses, 1);
        assert_eq!(st.probes_on.histograms.e2e.0.len(), 16);
        assert_eq!(st.probes_on.histograms.e2e.0.min(), 13);
        assert_eq!(st.probes_off.histograms.e2e.0.max(), 45);
        // The warm-up (10) and four switches (8) are the rest of the 45.
        let measured = st.probes_on.counters.ticks + st.probes_off.counters.ticks;
        assert_eq!(45 - measured, 10 + 4 * 2);
    }
}
