//! What `minslip traverse` reports: the rows of `traverse.json` (per traverse and per step),
//! the campaign that identifies its shards, the ratios of the methods' slips, and
//! `timing.json`; and how a walk's outcome becomes its row.

use minslip_emulator::traverse::{Outcome, StepRecord};
use minslip_math::Method;
use minslip_math::generate::GeneratorKind;
use minslip_names::Named;
use minslip_rig::Rig;
use serde::{Deserialize, Serialize};

/// One terrain walked: a generator with its parameters and a seed.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TerrainCase {
    /// The generator.
    pub generator: GeneratorKind,
    /// Its seed.
    pub seed: u64,
    /// Its parameters by key.
    pub params: Vec<(String, f64)>,
}

/// Where and why a walk stopped.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StopRow {
    /// The step it could not do (0-based).
    pub step: u32,
    /// The phase: `plan` (the checks before the step), `start` (the walker could not stand
    /// on the terrain), or the step's phase.
    pub phase: String,
    /// Why.
    pub reason: String,
}

/// One foothold.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Foothold {
    /// Leg name.
    pub leg: String,
    /// World position, m.
    pub at_m: [f64; 3],
}

/// One step of one traverse.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StepRow {
    /// Step number, from 0.
    pub step: u32,
    /// The frame that stepped.
    pub frame: minslip_rig::FrameName,
    /// Stride taken, m.
    pub stride_m: f64,
    /// Whether the planner shortened it.
    pub shortened: bool,
    /// The body raise (common leg change, m) the step started with to make room for it.
    pub raise_m: f64,
    /// Body advance from the start, m.
    pub distance_m: f64,
    /// The attitude leveled to (pitch, roll), deg.
    pub target_deg: [f64; 2],
    /// Attitude error after the step's last leveling, deg.
    pub attitude_error_deg: f64,
    /// Levelings run (first plan and re-plans).
    pub levelings: u32,
    /// Whether it reached the goal tolerance.
    pub within_goal: bool,
    /// Each foot's slip over the step (along its path), m.
    pub slip_m: Vec<f64>,
    /// The step's slip, all feet, m.
    pub slip_step_m: f64,
    /// Slip since the start, all feet, m.
    pub slip_cumulative_m: f64,
    /// Peak internal force, N.
    pub internal_force_n_max: f64,
    /// Smallest stability margin over the step, m.
    pub margin_min_m: f64,
    /// Ticks the step took.
    pub ticks: u64,
    /// Where the stepping frame's feet came down.
    pub footholds: Vec<Foothold>,
    /// The leg odometry's distance from the true body position at the end of the step, m.
    pub odometry_error_m: f64,
    /// The same in the ground plane, m.
    pub odometry_error_xy_m: f64,
}

/// One method over one terrain.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TraverseRow {
    /// The method.
    pub method: Method,
    /// The generator.
    pub generator: GeneratorKind,
    /// The seed.
    pub seed: u64,
    /// Steps done.
    pub steps_done: u32,
    /// Body advance, m.
    pub distance_m: f64,
    /// Slip of all feet over the whole walk, m.
    pub slip_total_m: f64,
    /// The largest one step slipped, m.
    pub slip_step_max_m: f64,
    /// Peak internal force, N.
    pub internal_force_n_max: f64,
    /// Attitude error after the levelings: mean and largest, deg.
    pub attitude_error_deg_mean: f64,
    /// Largest, deg.
    pub attitude_error_deg_max: f64,
    /// Steps whose leveling did not reach the goal tolerance.
    pub steps_outside_goal: Vec<u32>,
    /// Steps the planner shortened.
    pub steps_shortened: u32,
    /// Smallest stability margin, m.
    pub margin_min_m: f64,
    /// The leg odometry's largest distance from the true body position after a step, m.
    pub odometry_error_m_max: f64,
    /// The same in the ground plane, m.
    pub odometry_error_xy_m_max: f64,
    /// Emulated time, s.
    pub emulated_s: f64,
    /// Where it stopped early, if it did.
    pub stopped: Option<StopRow>,
    /// Every step.
    pub steps: Vec<StepRow>,
}

/// MSZA's cumulative slip against another method's, over the seeds both walked to the end.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Ratio {
    /// The generator.
    pub generator: GeneratorKind,
    /// The method on top (`msza` or `msza-exact`).
    pub method: Method,
    /// The one below.
    pub against: Method,
    /// Seeds compared.
    pub seeds: usize,
    /// Median per-seed ratio.
    pub median: f64,
    /// Smallest.
    pub min: f64,
    /// Largest.
    pub max: f64,
}

/// The arguments that make a campaign: its shards merge only with each other.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Campaign {
    /// The rig's name.
    pub rig: String,
    /// CRC-32 of the checked rig's text: two rigs of one name but different contents differ.
    pub rig_crc32: u32,
    /// The generators walked.
    pub generators: Vec<GeneratorKind>,
    /// The seeds of each.
    pub seeds: Vec<u64>,
    /// The `--param`s as given.
    pub params: Vec<String>,
    /// Steps of each traverse.
    pub steps: u32,
    /// The methods.
    pub methods: Vec<Method>,
}

/// `traverse.json`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TraverseReport {
    /// What was asked: the same in every shard of one campaign.
    pub campaign: Campaign,
    /// This file's shard of the campaign, `I/N` (none: the whole campaign).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<String>,
    /// The rig.
    pub rig: String,
    /// Steps asked of each traverse.
    pub steps: u32,
    /// The methods.
    pub methods: Vec<Method>,
    /// The goal tolerance of each method's levelings, deg.
    pub goal_deg: Vec<(Method, f64)>,
    /// The terrains.
    pub terrains: Vec<TerrainCase>,
    /// Every traverse (of the shard), method-major within each terrain.
    pub traverses: Vec<TraverseRow>,
    /// Cumulative slip ratios (of the whole campaign: none in a shard).
    pub ratios: Vec<Ratio>,
}

/// `timing.json`: what differs from run to run.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Timing {
    /// Seconds since the Unix epoch at the start.
    pub started_unix_s: u64,
    /// Wall time, s.
    pub wall_s: f64,
    /// Emulated time of every traverse together, s.
    pub emulated_s: f64,
    /// Emulated seconds per wall second.
    pub emulated_per_wall_s: f64,
    /// Emulated seconds per wall second per core used.
    pub emulated_per_wall_s_per_core: f64,
    /// Threads the traverses ran on.
    pub jobs: usize,
    /// The shard directories a merge joined (none for a run).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub merged_from: Vec<String>,
    /// Each traverse's wall time, s, in the report's order.
    pub traverse_wall_s: Vec<f64>,
    /// Files written.
    pub files: Vec<String>,
}

fn step_row(rig: &Rig, s: &StepRecord, cumulative: f64) -> StepRow {
    StepRow {
        step: s.index,
        frame: s.frame,
        stride_m: s.stride_m,
        shortened: s.shortened,
        raise_m: s.raise_m,
        distance_m: s.distance_m,
        target_deg: [
            s.target.pitch_rad.to_degrees(),
            s.target.roll_rad.to_degrees(),
        ],
        attitude_error_deg: s.attitude_error_deg,
        levelings: s.levelings,
        within_goal: s.within_goal,
        slip_m: s.slip_m.clone(),
        slip_step_m: s.slip_total_m,
        slip_cumulative_m: cumulative,
        internal_force_n_max: s.internal_force_n_max,
        margin_min_m: s.margin_min_m,
        ticks: s.ticks,
        odometry_error_m: s.odometry_error_m,
        odometry_error_xy_m: s.odometry_error_xy_m,
        footholds: s
            .footholds_m
            .iter()
            .map(|(i, at)| Foothold {
                leg: rig.walker.geometry.name(*i).to_string(),
                at_m: *at,
            })
            .collect(),
    }
}

pub(super) fn row(method: Method, case: &TerrainCase, rig: &Rig, o: &Outcome) -> TraverseRow {
    let mut cumulative = 0.0;
    let steps: Vec<StepRow> = o
        .steps
        .iter()
        .map(|s| {
            cumulative += s.slip_total_m;
            step_row(rig, s, cumulative)
        })
        .collect();
    let errs: Vec<f64> = o.steps.iter().map(|s| s.attitude_error_deg).collect();
    let fold = |f: fn(&StepRecord) -> f64, init: f64, op: fn(f64, f64) -> f64| {
        o.steps.iter().map(f).fold(init, op)
    };
    TraverseRow {
        method,
        generator: case.generator,
        seed: case.seed,
        steps_done: o.steps.len() as u32,
        distance_m: o.steps.last().map_or(0.0, |s| s.distance_m),
        slip_total_m: cumulative,
        slip_step_max_m: fold(|s| s.slip_total_m, 0.0, f64::max),
        internal_force_n_max: fold(|s| s.internal_force_n_max, 0.0, f64::max),
        attitude_error_deg_mean: if errs.is_empty() {
            0.0
        } else {
            errs.iter().sum::<f64>() / errs.len() as f64
        },
        attitude_error_deg_max: errs.iter().copied().fold(0.0, f64::max),
        steps_outside_goal: o
            .steps
            .iter()
            .filter(|s| !s.within_goal)
            .map(|s| s.index)
            .collect(),
        steps_shortened: o.steps.iter().filter(|s| s.shortened).count() as u32,
        margin_min_m: fold(|s| s.margin_min_m, f64::INFINITY, f64::min),
        odometry_error_m_max: fold(|s| s.odometry_error_m, 0.0, f64::max),
        odometry_error_xy_m_max: fold(|s| s.odometry_error_xy_m, 0.0, f64::max),
        emulated_s: o.emulated_s,
        stopped: o.stopped.as_ref().map(|s| StopRow {
            step: s.step,
            phase: s
                .phase
                .map_or_else(|| "plan".to_string(), |p| p.name().to_string()),
            reason: with_leg_name(&s.halt.to_string(), s.halt.leg(), rig),
        }),
        steps,
    }
}

/// `reason` with leg `leg`'s name beside its number (`leg 0 (fl-outer)`).
pub(crate) fn with_leg_name(reason: &str, leg: Option<usize>, rig: &Rig) -> String {
    match leg {
        Some(i) if i < rig.legs() => reason.replacen(
            &format!("leg {i}"),
            &format!("leg {i} ({})", rig.walker.geometry.name(i)),
            1,
        ),
        _ => reason.to_string(),
    }
}

/// A traverse that could not start: the walker cannot stand on the terrain.
pub(super) fn unstarted(method: Method, case: &TerrainCase, why: String) -> TraverseRow {
    TraverseRow {
        method,
        generator: case.generator,
        seed: case.seed,
        steps_done: 0,
        distance_m: 0.0,
        slip_total_m: 0.0,
        slip_step_max_m: 0.0,
        internal_force_n_max: 0.0,
        attitude_error_deg_mean: 0.0,
        attitude_error_deg_max: 0.0,
        steps_outside_goal: Vec::new(),
        steps_shortened: 0,
        margin_min_m: 0.0,
        odometry_error_m_max: 0.0,
        odometry_error_xy_m_max: 0.0,
        emulated_s: 0.0,
        stopped: Some(StopRow {
            step: 0,
            phase: "start".into(),
            reason: why,
        }),
        steps: Vec::new(),
    }
}

/// The median, smallest and largest of `v` (not empty).
fn spread(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let median = if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    };
    (median, v[0], v[n - 1])
}

/// MSZA's (and msza-exact's) cumulative slip against SZA's and IAZA's, per generator, over
/// the seeds where both walked every step.
pub(super) fn ratios(rows: &[TraverseRow], steps: u32, kinds: &[GeneratorKind]) -> Vec<Ratio> {
    let mut out = Vec::new();
    for &g in kinds {
        for top in [Method::Msza, Method::MszaExact] {
            for below in [Method::Sza, Method::Iaza] {
                let full = |m: Method| {
                    rows.iter()
                        .filter(move |r| r.method == m && r.generator == g && r.steps_done == steps)
                };
                let mut v: Vec<f64> = full(top)
                    .filter_map(|t| {
                        let b = full(below).find(|b| b.seed == t.seed)?;
                        (b.slip_total_m > 0.0).then(|| t.slip_total_m / b.slip_total_m)
                    })
                    .collect();
                if v.is_empty() {
                    continue;
                }
                let (median, min, max) = spread(&mut v);
                out.push(Ratio {
                    generator: g,
                    method: top,
                    against: below,
                    seeds: v.len(),
                    median,
                    min,
                    max,
                });
            }
        }
    }
    out
}
