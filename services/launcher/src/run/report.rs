//! The run report (`report.json`, `--json`): built from the services' typed statistics and
//! what the supervisor saw. Every key is documented in README.md and stable.

use crate::bench::floor::FloorReport;
use crate::group::SupervisionReport;
use crate::output::Percentiles;
use hdrhistogram::Histogram;
use minslip_messages::attitude_command::source;
use minslip_messages::status::Status;
use minslip_messages::{Hop, ServiceId};
use minslip_msza_solver::SolverCounters;
use minslip_node::ServiceStats;
use minslip_node::stats::{ActuatorStats, LoopCounters};
use minslip_rig::Rig;
use serde::Serialize;
use std::collections::BTreeMap;

/// One foot's leveling result.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FootReport {
    /// Leg index.
    pub index: usize,
    /// Leg name.
    pub name: String,
    /// Emulated net slip, m (null with hardware).
    pub slip_m: Option<f64>,
    /// Emulated slip along the path, m (null with hardware).
    pub slip_path_m: Option<f64>,
    /// Predicted slip summed over the plans, m.
    pub predicted_slip_m: Option<f64>,
}

/// Files the run wrote.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct Files {
    /// Report directory.
    pub dir: String,
    /// The JSON report.
    pub report_json: String,
    /// The SVG plot.
    pub plot_svg: String,
    /// The body's pitch and roll against time with the commands in force and the goal
    /// tolerance (drawn from the recording; null without one).
    pub attitude_svg: Option<String>,
    /// Each foot's net slip against time, the non-slipping foot marked (drawn from the
    /// recording's emulator truth; null without one, or from hardware).
    pub slip_svg: Option<String>,
    /// Percentile distributions.
    pub hgrm: Vec<String>,
    /// Service logs.
    pub logs: Vec<String>,
    /// The recorded log of every sample (`minslip replay`, `minslip log`).
    pub log: Option<String>,
    /// The loop's latency over time: one interval per status window, HdrHistogram's
    /// interval-log format (`latency.hlog`).
    pub hlog: Option<String>,
    /// The log as MCAP, for Foxglove (`--mcap`).
    pub mcap: Option<String>,
    /// iceoryx2's configuration for the run's group, where `iox2` finds it when started in
    /// the report directory (`config/iceoryx2.toml`).
    pub iceoryx2_config: Option<String>,
}

/// The loop's deadline accounting and end-to-end figures (flattened into the run and bench
/// reports: the keys are the documented JSON keys).
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Default)]
pub struct LoopFigures {
    /// Ticks of the run: every period after the loop's first tick, whether the loop ran it
    /// or not; `ticks = on_time + deadline_misses`.
    pub ticks: u64,
    /// Ticks whose setpoints arrived before the deadline.
    pub on_time: u64,
    /// Deadline, us.
    pub deadline_us: f64,
    /// Ticks whose setpoints missed the deadline (the outage's included).
    pub deadline_misses: u64,
    /// Ticks the actuators held (the outage's included).
    pub held_ticks: u64,
    /// Of the deadline misses, the periods the tick itself slept through (the emulator woke a
    /// period or more late, so no frame existed for the chain to answer): the platform's share.
    pub overrun_misses: u64,
    /// Of the deadline misses, ticks no actuator side ran: it was dead, hung or restarting.
    pub outage_misses: u64,
    /// Of the deadline misses, ticks that woke more than half the deadline late (the platform
    /// left the chain less than half its time). What is left, `deadline_misses -
    /// overrun_misses - outage_misses - late_wake_misses`, is the chain's own.
    pub late_wake_misses: u64,
    /// Wake-ups with at least one deadline miss: a stall of N periods counts once, as a floor
    /// probe's late wake-up does (compare with `floor.over_deadline_per_thread` in the bench).
    pub deadline_miss_events: u64,
    /// Samples lost in transport (sequence gaps not explained by injected drops or overruns).
    pub lost_samples: u64,
    /// End-to-end latency: tick due -> its setpoints at the emulator.
    pub e2e_us: Percentiles,
    /// The chain alone: raw frame published -> setpoints at the emulator (end to end without
    /// the tick's wake-up lateness).
    pub chain_us: Percentiles,
}

impl LoopFigures {
    /// The misses the chain itself was late for: not overruns, not the outage, not a tick
    /// that woke over half the deadline late.
    pub fn chain_misses(&self) -> u64 {
        self.deadline_misses
            .saturating_sub(self.overrun_misses)
            .saturating_sub(self.outage_misses)
            .saturating_sub(self.late_wake_misses)
    }
}

/// Whether the command in force was reached.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct Goal {
    /// "reached", "not-reached" (its maneuver ended, or could not be planned, off by more than
    /// the tolerance), "in-progress" (the run ended while the walker was still moving),
    /// "no-link" (the actuator side never heard from the walker), "no-command".
    pub status: String,
    /// The tolerance, deg (twice the rig's `solver.replan_tolerance_deg`).
    pub tolerance_deg: f64,
}

/// The JSON report of a run (keys documented in README.md, stable).
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct RunReport {
    /// Rig name.
    pub rig: String,
    /// Scenario name.
    pub scenario: String,
    /// Requested run length, s.
    pub duration_s: f64,
    /// Tick rate, Hz.
    pub rate_hz: f64,
    /// Deadline accounting and end-to-end latency.
    #[serde(flatten)]
    pub figures: LoopFigures,
    /// Per-hop latency, by topic.
    pub hops: BTreeMap<String, Percentiles>,
    /// Tick wake-up lateness.
    pub jitter_us: Percentiles,
    /// Per-service processing time per sample.
    pub busy_us: BTreeMap<String, Percentiles>,
    /// Each chain stage's receive stamp to its publish stamp, read at the actuator side from
    /// the setpoints' stamps: the same samples as `chain_us` (a stage's own `busy_us` counts
    /// all it handled).
    pub recv_to_pub_us: BTreeMap<String, Percentiles>,
    /// The chain against its parts (the hops and `recv_to_pub_us`).
    pub chain_parts: Option<super::windows::ChainParts>,
    /// Where each chain stage's time per sample goes, by part (`wake_to_recv`, `compute`,
    /// `loan`, `write`, `send_notify`, `stats`: the stage loop's clock at each boundary).
    pub stage_parts_us: BTreeMap<String, BTreeMap<String, Percentiles>>,
    /// Heap allocations per loop iteration (tick, or sample) after start-up, per service.
    pub allocs_per_tick: BTreeMap<String, Option<f64>>,
    /// Page faults the loop thread took after its warm-up, per service (memory is locked as
    /// it is touched: these are pages the loop touched for the first time).
    pub page_faults_in_loop: BTreeMap<String, Option<u64>>,
    /// CPU time (user and system, every thread of the process) per tick period after the
    /// warm-up, per service, us: its share of one core times the period.
    pub cpu_per_tick_us: BTreeMap<String, Option<f64>>,
    /// The loop's services' CPU per tick summed, over the tick period: the share of one core
    /// the loop takes (the terrain mapper, off the loop, not counted).
    pub loop_cpu_share: Option<f64>,
    /// The share of one core the emulator's hybrid tick wait spent spinning
    /// (`loop.tick_spin_us`; its `tick_spin_ns` counter over the run's length), between 0 and
    /// 1; null without the emulator.
    pub tick_spin_cpu_share: Option<f64>,
    /// Final body pitch, deg.
    pub final_pitch_deg: f64,
    /// Final body roll, deg.
    pub final_roll_deg: f64,
    /// The body reference point's true world position at the end, m (null with hardware).
    pub final_body_position_m: Option<[f64; 3]>,
    /// The command in force at the end: pitch, deg.
    pub target_pitch_deg: f64,
    /// The command in force at the end: roll, deg.
    pub target_roll_deg: f64,
    /// Who issued it: "scenario", "ground", "foxglove", "replay", or "initial" (no command
    /// came).
    pub target_source: String,
    /// Its id (0: none).
    pub target_command_id: u64,
    /// Final attitude error against it, deg.
    pub final_attitude_error_deg: f64,
    /// Whether it was reached.
    pub goal: Goal,
    /// Per-foot slip.
    pub feet: Vec<FootReport>,
    /// Peak internal force, N (null with hardware).
    pub internal_force_n_max: Option<f64>,
    /// CPUs each service ran on.
    pub cpus: BTreeMap<String, Vec<usize>>,
    /// Scheduling policy each service ran with.
    pub sched: BTreeMap<String, String>,
    /// SCHED_FIFO priority each service ran with (0: not FIFO).
    pub priority: BTreeMap<String, i32>,
    /// Placement warnings and fall-backs.
    pub warnings: Vec<String>,
    /// Every service's counters.
    pub counters: BTreeMap<String, BTreeMap<String, u64>>,
    /// Notes from the services (planning errors, ...) and of the launcher.
    pub notes: Vec<String>,
    /// Whether the run was stopped early by Ctrl-C.
    pub interrupted: bool,
    /// Whether the loop started (its first tick was sent): a run refused or failed before
    /// that has no figures at all.
    pub started: bool,
    /// Why the run failed (null: it did not): a service gave up, statistics are missing, ...
    pub failure: Option<String>,
    /// Why `report.json` (or the report directory) could not be written, with the path and
    /// the OS error (null: it was written). Shown on stderr; the run then exits 1.
    pub report_error: Option<String>,
    /// The platform floor in the loop's window (with `--floor`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub floor: Option<FloorReport>,
    /// With `--floor`: each hop's p50 over the wake-up floor's p50 (`floor.hop_us`).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub hop_over_floor_p50: BTreeMap<String, f64>,
    /// With `--floor`: the chain's p50 over five wake-up floors plus the chain's computation
    /// (the four stages' `busy_us` p50s): how close the chain is to what it must cost.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub chain_over_floor_p50: Option<f64>,
    /// With `--floor`: the loop's figures in the probe-on and the probe-off windows (the
    /// top-level figures stay the whole run's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub windows: Option<super::windows::WindowsReport>,
    /// The floor's wake-up latencies, ns (written as `floor.hgrm`, not part of the JSON).
    #[serde(skip)]
    pub floor_histogram: Option<Histogram<u64>>,
    /// The run's iceoryx2 prefix (its `/dev/shm` files start with it; none remain after stop).
    pub prefix: String,
    /// Transport used.
    pub transport: String,
    /// Supervision: policy, restarts, events (deaths, hangs, restarts, injected faults).
    pub supervision: SupervisionReport,
    /// The terrain map's figures (with the terrain mapper or a live-map estimator).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub terrain_map: Option<super::terrain::MapReport>,
    /// Each service's memory while the loop ran (RSS, Pss and its parts, private, locked),
    /// sampled once 10 s in (half-way through a shorter run).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub memory: Option<super::memory::GroupMemory>,
    /// The tip-over that put the emulated walker in safe hold for the rest of the run, if one
    /// did (the centre of gravity left the support polygon), in words.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tip_over: Option<String>,
    /// A live traverse (a command with `steps`): its steps, planned and true.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub walk: Option<super::walk::WalkReport>,
    /// Records written to the log.
    pub records: u64,
    /// With `--foxglove`: what the live view served (its URL, most clients, messages per
    /// channel).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub foxglove: Option<crate::onboard::foxglove::ViewReport>,
    /// The recording's account: its file, size and rate, and per topic the samples
    /// published against those recorded (null with `--no-record`).
    pub recording: Option<super::recording::RecordingReport>,
    /// Files written.
    pub files: Files,
}

/// What the group run left for the report besides the statistics files.
#[derive(Debug, Default)]
pub struct Outcome {
    /// The supervisor's account.
    pub supervision: SupervisionReport,
    /// The last heartbeat of each incarnation that died, by service (what it counted).
    pub dead: BTreeMap<ServiceId, Vec<Status>>,
    /// Side services given up on, the run going on without them (they leave no statistics).
    pub retired: Vec<ServiceId>,
    /// Why the run failed, if it did.
    pub failure: Option<String>,
    /// Ctrl-C.
    pub interrupted: bool,
    /// The loop's first tick (monotonic ns; 0: it never started): supervision events' `at_s`
    /// count from it.
    pub start_ns: u64,
    /// The live view's account (`--foxglove`), or why it has none.
    pub view: Option<Result<crate::onboard::foxglove::ViewReport, String>>,
    /// The services' memory, sampled while the loop ran.
    pub memory: Option<super::memory::GroupMemory>,
    /// Samples the launcher itself published on the recorded topics: attitude commands
    /// (the scenario's and their refreshes), faults.
    pub launcher_published: super::recording::LauncherPublished,
}

/// The statistics a run gathered, by service.
pub type Stats = BTreeMap<ServiceId, ServiceStats>;

fn hist(
    a: Option<&ActuatorStats>,
    f: impl Fn(&ActuatorStats) -> Option<&Histogram<u64>>,
) -> Percentiles {
    a.and_then(f).map(Percentiles::of).unwrap_or_default()
}

/// The deadline figures: the last actuator incarnation's, plus what the dead ones' last
/// heartbeats said, plus the ticks nobody ran.
fn figures(rig: &Rig, a: Option<&ActuatorStats>, c: LoopCounters, dead: &[Status]) -> LoopFigures {
    let (dead_on, dead_miss) = dead
        .iter()
        .fold((0, 0), |(o, m), s| (o + s.on_time, m + s.deadline_misses));
    let last = a
        .map_or(0, |a| a.last_tick)
        .max(dead.iter().map(|s| s.last_seq).max().unwrap_or(0));
    let on_time = c.on_time + dead_on;
    let counted = c.deadline_misses + dead_miss;
    let ticks = last.max(on_time + counted);
    let outage = ticks - on_time - counted;
    LoopFigures {
        ticks,
        on_time,
        deadline_us: rig.deploy.control_loop.deadline_us,
        deadline_misses: counted + outage,
        // Nothing moved the legs while no actuator side ran: those ticks were held too, and
        // an actuator side holds on every miss, so a dead incarnation's misses were holds.
        held_ticks: c.held_ticks + dead_miss + outage,
        overrun_misses: c.overruns,
        outage_misses: outage,
        late_wake_misses: c.late_wake_misses,
        deadline_miss_events: c.miss_events + u64::from(outage > 0),
        lost_samples: c.lost_samples,
        e2e_us: hist(a, |a| Some(&a.histograms.e2e.0)),
        chain_us: hist(a, |a| Some(&a.histograms.chain.0)),
    }
}

impl RunReport {
    /// The report of a run of `rig` from its services' statistics.
    pub fn build(rig: &Rig, scenario: &str, duration_s: f64, stats: &Stats, o: &Outcome) -> Self {
        let actuator = stats.get(&rig.actuator());
        let a = actuator.and_then(ServiceStats::actuator);
        let mut r = RunReport {
            rig: rig.name.clone(),
            scenario: scenario.to_string(),
            duration_s,
            rate_hz: rig.deploy.control_loop.rate_hz,
            figures: figures(
                rig,
                a,
                actuator
                    .and_then(ServiceStats::loop_counters)
                    .unwrap_or_default(),
                o.dead.get(&rig.actuator()).map_or(&[][..], Vec::as_slice),
            ),
            jitter_us: hist(a, |a| Some(&a.histograms.jitter.0)),
            interrupted: o.interrupted,
            started: o.start_ns != 0,
            failure: o.failure.clone(),
            supervision: o.supervision.clone(),
            internal_force_n_max: a.and_then(|a| a.internal_force_n_max),
            memory: o.memory.clone(),
            ..Default::default()
        };
        if let Some(a) = a {
            for (h, v) in Hop::CHAIN.iter().zip(&a.histograms.hops) {
                r.hops.insert(h.name().into(), Percentiles::of(&v.0));
            }
            r.recv_to_pub_us = super::windows::recv_to_pub(&a.histograms);
            r.chain_parts = super::windows::ChainParts::of(&a.histograms);
            if let Some(u) = &a.histograms.udp {
                r.hops.insert(Hop::Udp.name().into(), Percentiles::of(&u.0));
            }
        }
        let period_us = rig.deploy.control_loop.period_s() * 1e6;
        for (id, s) in stats {
            let name = id.name().to_string();
            let busy = match s.actuator().and_then(|a| a.histograms.physics.as_ref()) {
                Some(p) => Some(p),
                None => s.busy.as_ref(),
            };
            if let Some(b) = busy {
                r.busy_us.insert(name.clone(), Percentiles::of(&b.0));
            }
            if let Some(parts) = &s.parts {
                let by_part = minslip_node::stage::StagePart::ALL
                    .iter()
                    .zip(parts)
                    .map(|(p, h)| (p.name().to_string(), Percentiles::of(&h.0)))
                    .collect();
                r.stage_parts_us.insert(name.clone(), by_part);
            }
            r.allocs_per_tick
                .insert(name.clone(), s.allocs.per_iteration());
            r.page_faults_in_loop
                .insert(name.clone(), s.allocs.page_faults);
            r.cpu_per_tick_us
                .insert(name.clone(), s.allocs.cpu_share().map(|c| c * period_us));
            r.cpus.insert(name.clone(), s.placement.cpus.clone());
            r.sched.insert(name.clone(), s.placement.sched.clone());
            r.priority.insert(name.clone(), s.placement.priority);
            r.warnings
                .extend(s.placement.warnings.iter().map(|w| format!("{name}: {w}")));

            r.notes
                .extend(s.notes.iter().map(|n| format!("{name}: {n}")));
        }
        r.loop_cpu_share = stats
            .iter()
            .filter(|(id, _)| id.is_realtime())
            .map(|(_, s)| s.allocs.cpu_share())
            .sum();
        // Every service's counters over its incarnations: what the dead ones' last heartbeats
        // carried, with what the last one wrote.
        for id in rig.group() {
            let last = stats.get(&id).map(ServiceStats::counters);
            let dead: Vec<&[u64]> = o
                .dead
                .get(&id)
                .into_iter()
                .flatten()
                .map(|s| &s.counters[..(s.n_counters as usize).min(s.counters.len())])
                .collect();
            if last.is_none() && dead.is_empty() {
                continue;
            }
            let (names, gauges) = crate::host::counter_names(id);
            r.counters.insert(
                id.name().to_string(),
                minslip_node::counters::merge(last.as_ref(), &dead, &names, &gauges),
            );
        }
        r.tick_spin_cpu_share = r
            .counters
            .get(ServiceId::ActuatorEmulator.name())
            .and_then(|c| c.get("tick_spin_ns"))
            .filter(|_| r.duration_s > 0.0)
            .map(|&ns| ns as f64 / (r.duration_s * 1e9));
        r.windows = a.and_then(|a| a.windows.as_ref()).map(|w| {
            let c = &rig.deploy.control_loop;
            super::windows::WindowsReport::of(w, c.period_ns(), c.deadline_us, r.figures.ticks)
        });
        r.leveling(rig, stats, a);
        r.tip_over = a.and_then(|a| a.tip_over.clone());
        r.walk = super::walk::WalkReport::of(
            rig,
            stats
                .get(&ServiceId::MszaSolver)
                .and_then(ServiceStats::solver)
                .and_then(|s| s.walk.as_ref()),
            a.map_or(&[][..], |a| a.walk.as_slice()),
            a.and_then(|a| a.tip_over.as_deref()),
        );
        r.terrain_map = super::terrain::MapReport::of(stats);
        r
    }

    /// Final attitude, the command in force and the goal; the feet.
    fn leveling(&mut self, rig: &Rig, stats: &Stats, a: Option<&ActuatorStats>) {
        let solver_stats = stats.get(&ServiceId::MszaSolver);
        let solver = solver_stats.and_then(ServiceStats::solver);
        let infeasible = solver_stats
            .and_then(|s| s.counters.typed::<SolverCounters>())
            .is_some_and(|c| c.infeasible > 0);
        let ticks = stats
            .get(&rig.actuator())
            .and_then(ServiceStats::loop_counters)
            .map_or(0, |c| c.ticks);
        let (fp, fr) = a.map_or((f64::NAN, f64::NAN), |a| {
            (a.final_pitch_rad, a.final_roll_rad)
        });
        let init = rig.walker.initial.attitude;
        let cmd = solver.map(|s| s.command).filter(|c| c.command_id != 0);
        let (tp, tr) = cmd.map_or((init.pitch_rad, init.roll_rad), |c| {
            (c.pitch_rad, c.roll_rad)
        });
        self.final_pitch_deg = fp.to_degrees();
        self.final_roll_deg = fr.to_degrees();
        self.final_body_position_m = a.and_then(|a| a.final_body_position_m);
        self.target_pitch_deg = tp.to_degrees();
        self.target_roll_deg = tr.to_degrees();
        self.target_source = cmd.map_or("initial", |c| source::name(c.source)).into();
        self.target_command_id = cmd.map_or(0, |c| c.command_id);
        self.final_attitude_error_deg = (fp - tp).hypot(fr - tr).to_degrees();
        let tolerance_deg = 2.0 * rig.walker.solver.replan_tolerance_rad.to_degrees();
        let status = if a.is_none() || (ticks == 0 && !fp.is_finite()) {
            "no-link"
        } else if cmd.is_none() {
            "no-command"
        } else if self.final_attitude_error_deg <= tolerance_deg {
            "reached"
        } else if solver.is_some_and(|s| s.settled) || infeasible {
            "not-reached"
        } else {
            "in-progress"
        };
        self.goal = Goal {
            status: status.into(),
            tolerance_deg,
        };
        let pred = solver.map(|s| s.predicted_slip_m.as_slice()).unwrap_or(&[]);
        self.feet = (0..rig.legs())
            .map(|i| {
                let f = a.and_then(|a| a.feet.get(i));
                FootReport {
                    index: i,
                    name: rig.walker.geometry.name(i).to_string(),
                    slip_m: f.and_then(|f| f.slip_m),
                    slip_path_m: f.and_then(|f| f.slip_path_m),
                    predicted_slip_m: pred.get(i).copied(),
                }
            })
            .collect();
    }

    /// The ratios to the wake-up floor (after `floor` is set): with probe windows, of the
    /// probe-on windows (the floor is measured in them alone), at the top level too.
    pub fn floor_ratios(&mut self) {
        let Some(hop) = self
            .floor
            .as_ref()
            .and_then(|f| f.hop_us)
            .filter(|h| h.p50 > 0.0)
        else {
            return;
        };
        let (per_hop, chain) = match &mut self.windows {
            Some(w) => {
                let on = &mut w.probes_on;
                (on.hop_over_floor_p50, on.chain_over_floor_p50) = super::windows::floor_ratios(
                    &on.hops,
                    &on.figures.chain_us,
                    &self.busy_us,
                    hop.p50,
                );
                (on.hop_over_floor_p50.clone(), on.chain_over_floor_p50)
            }
            None => super::windows::floor_ratios(
                &self.hops,
                &self.figures.chain_us,
                &self.busy_us,
                hop.p50,
            ),
        };
        self.hop_over_floor_p50 = per_hop;
        self.chain_over_floor_p50 = chain;
    }

    /// Whether the run did what was asked: no failure, and the command in force reached (or
    /// still being reached when the run's time was up).
    pub fn goal_met(&self) -> bool {
        self.failure.is_none()
            && matches!(
                self.goal.status.as_str(),
                "reached" | "in-progress" | "no-command"
            )
    }
}
