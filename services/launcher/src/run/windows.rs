//! The loop's figures in probe-on and probe-off windows (`windows` of a run with `--floor`
//! and of every bench configuration): what the actuator side filed under each kind of tick
//! ([`minslip_node::windows`]), as the report gives it, beside the whole run's top-level keys.

use super::report::LoopFigures;
use crate::output::Percentiles;
use minslip_messages::{Hop, ServiceId};
use minslip_node::stats::{Hist, LoopHistograms};
use minslip_node::windows::{KindStats, ProbeWindows, WindowStats};
use serde::Serialize;
use std::collections::BTreeMap;

/// One kind of window's loop figures.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct WindowFigures {
    /// Windows of this kind.
    pub windows: u64,
    /// Deadline accounting and end-to-end latency over the kind's ticks (`ticks = on_time +
    /// deadline_misses`; no outage: a window's ticks are those an actuator side ran).
    #[serde(flatten)]
    pub figures: LoopFigures,
    /// Per-hop latency, by topic.
    pub hops: BTreeMap<String, Percentiles>,
    /// Tick wake-up lateness.
    pub jitter_us: Percentiles,
    /// Each chain stage's receive stamp to its publish stamp, in the chain's samples.
    pub recv_to_pub_us: BTreeMap<String, Percentiles>,
    /// The chain against its parts.
    pub chain_parts: Option<ChainParts>,
    /// Probe-on windows: each hop's p50 over the wake-up floor's p50, both measured in them.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub hop_over_floor_p50: BTreeMap<String, f64>,
    /// Probe-on windows: the chain's p50 over five wake-up floors plus the stages' busy p50s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub chain_over_floor_p50: Option<f64>,
}

impl WindowFigures {
    fn of(k: &KindStats, deadline_us: f64) -> Self {
        let c = &k.counters;
        let h = &k.histograms;
        Self {
            windows: k.windows,
            figures: LoopFigures {
                ticks: c.on_time + c.deadline_misses,
                on_time: c.on_time,
                deadline_us,
                deadline_misses: c.deadline_misses,
                held_ticks: c.held_ticks,
                overrun_misses: c.overruns,
                outage_misses: 0,
                late_wake_misses: c.late_wake_misses,
                deadline_miss_events: c.miss_events,
                lost_samples: c.lost_samples,
                e2e_us: Percentiles::of(&h.e2e.0),
                chain_us: Percentiles::of(&h.chain.0),
            },
            hops: Hop::CHAIN
                .iter()
                .zip(&h.hops)
                .map(|(hop, v)| (hop.name().to_string(), Percentiles::of(&v.0)))
                .collect(),
            jitter_us: Percentiles::of(&h.jitter.0),
            recv_to_pub_us: recv_to_pub(h),
            chain_parts: ChainParts::of(h),
            ..Self::default()
        }
    }
}

/// The run's windows.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct WindowsReport {
    /// One window's length, s.
    pub window_s: f64,
    /// The switch at the start of every window, counted in neither kind, s.
    pub switch_s: f64,
    /// Ticks in neither kind: the first window (the warm-up), every window's switch and the
    /// ticks after the run's length.
    /// `probes_on.ticks + probes_off.ticks + unmeasured_ticks` is the run's `ticks`.
    pub unmeasured_ticks: u64,
    /// The windows with the floor probes running (the floor is measured in these alone).
    pub probes_on: WindowFigures,
    /// The windows with the probes stopped: what a plain `minslip run` gets.
    pub probes_off: WindowFigures,
}

impl WindowsReport {
    /// The report of `w` for a loop of period `period_ns`, deadline `deadline_us`, whose whole
    /// run had `ticks` ticks.
    pub fn of(w: &WindowStats, period_ns: u64, deadline_us: f64, ticks: u64) -> Self {
        let s: ProbeWindows = w.schedule;
        let (on, off) = (
            WindowFigures::of(&w.probes_on, deadline_us),
            WindowFigures::of(&w.probes_off, deadline_us),
        );
        Self {
            window_s: (s.window_ticks * period_ns) as f64 / 1e9,
            switch_s: (s.switch_ticks * period_ns) as f64 / 1e9,
            unmeasured_ticks: ticks.saturating_sub(on.figures.ticks + off.figures.ticks),
            probes_on: on,
            probes_off: off,
        }
    }
}

/// The chain against its parts (`chain_parts` of the report and of each kind of window):
/// sample by sample the five hops and the four stages' receive-to-publish times tile the
/// chain, so the means add up exactly; the p50s add up only as far as the parts' tails are
/// rare (a median of sums is not the sum of the medians).
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Default)]
pub struct ChainParts {
    /// The chain's p50, us.
    pub chain_p50_us: f64,
    /// The hops' p50s and the stages' `recv_to_pub_us` p50s summed, us.
    pub parts_p50_sum_us: f64,
    /// `chain_p50_us / parts_p50_sum_us`.
    pub chain_over_parts_p50: f64,
    /// The chain's mean, us.
    pub chain_mean_us: f64,
    /// The hops' means, summed, us.
    pub hops_mean_sum_us: f64,
    /// The stages' receive-to-publish means, summed, us.
    pub stages_mean_sum_us: f64,
}

impl ChainParts {
    /// From the actuator side's histograms (None without a chain measured).
    pub fn of(h: &LoopHistograms) -> Option<Self> {
        if h.chain.0.is_empty() {
            return None;
        }
        let us = |ns: f64| ns / 1e3;
        let p50 = |x: &Hist| us(x.0.value_at_quantile(0.5) as f64);
        let parts_p50: f64 = h.hops.iter().chain(&h.recv_to_pub).map(p50).sum();
        Some(Self {
            chain_p50_us: p50(&h.chain),
            parts_p50_sum_us: parts_p50,
            chain_over_parts_p50: p50(&h.chain) / parts_p50,
            chain_mean_us: us(h.chain.0.mean()),
            hops_mean_sum_us: h.hops.iter().map(|x| us(x.0.mean())).sum(),
            stages_mean_sum_us: h.recv_to_pub.iter().map(|x| us(x.0.mean())).sum(),
        })
    }
}

/// Each chain stage's receive-to-publish percentiles by name.
pub fn recv_to_pub(h: &LoopHistograms) -> BTreeMap<String, Percentiles> {
    ServiceId::CHAIN
        .iter()
        .zip(&h.recv_to_pub)
        .filter(|(_, x)| !x.0.is_empty())
        .map(|(s, x)| (s.name().to_string(), Percentiles::of(&x.0)))
        .collect()
}

/// Each hop's p50 over the wake-up floor's `hop_floor_p50`, and the chain's p50 over five
/// floors plus the chain stages' busy p50s (`busy_us`).
pub fn floor_ratios(
    hops: &BTreeMap<String, Percentiles>,
    chain: &Percentiles,
    busy_us: &BTreeMap<String, Percentiles>,
    hop_floor_p50: f64,
) -> (BTreeMap<String, f64>, Option<f64>) {
    let per_hop = Hop::CHAIN
        .iter()
        .filter_map(|h| {
            Some((
                h.name().to_string(),
                hops.get(h.name())?.p50 / hop_floor_p50,
            ))
        })
        .collect();
    let busy: f64 = ServiceId::CHAIN
        .iter()
        .filter_map(|s| busy_us.get(s.name()))
        .map(|b| b.p50)
        .sum();
    let floor = 5.0 * hop_floor_p50 + busy;
    (per_hop, (chain.count > 0).then(|| chain.p50 / floor))
}
