//! `minslip traverse`: the experiment the report's conclusion proposes, a frame walker walking
//! over a variety of terrains with the conventional and the minimum-slip methods leveling it
//! after every step. Every method walks the same seeded terrains from the same start, in
//! process (`minslip_emulator::traverse`: the gait planner and the emulator of the live loop,
//! the true terrain at the footholds, no sensor noise).
//!
//! Writes `traverse.json` (a function of the arguments only: the same arguments give the same
//! bytes), `traverse.csv` (one row per method, terrain and step), `timing.json` (wall times,
//! the files, the date: everything that differs from run to run) and one plot per generator
//! of the cumulative slip against the distance walked.

use crate::cli::TraverseArgs;
use anyhow::{Context, Result, bail};
use minslip_emulator::traverse::{Outcome, Request, StepRecord, traverse};
use minslip_math::generate::{Generator, GeneratorKind};
use minslip_math::{Method, Terrain};
use minslip_names::Named;
use minslip_outfile::Rules;
use minslip_rig::Rig;
use minslip_rig::builder::RigBuilder;
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// The rig `minslip traverse` walks without `--rig`.
pub const DEFAULT_RIG: &str = "dante-walk";

/// One terrain walked: a generator with its parameters and a seed.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TerrainCase {
    /// The generator.
    pub generator: GeneratorKind,
    /// Its seed.
    pub seed: u64,
    /// Its parameters by key.
    pub params: Vec<(String, f64)>,
}

/// Where and why a walk stopped.
#[derive(Debug, Clone, Serialize, PartialEq)]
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
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Foothold {
    /// Leg name.
    pub leg: String,
    /// World position, m.
    pub at_m: [f64; 3],
}

/// One step of one traverse.
#[derive(Debug, Clone, Serialize, PartialEq)]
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
}

/// One method over one terrain.
#[derive(Debug, Clone, Serialize, PartialEq)]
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
    /// Emulated time, s.
    pub emulated_s: f64,
    /// Where it stopped early, if it did.
    pub stopped: Option<StopRow>,
    /// Every step.
    pub steps: Vec<StepRow>,
}

/// MSZA's cumulative slip against another method's, over the seeds both walked to the end.
#[derive(Debug, Clone, Serialize, PartialEq)]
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

/// `traverse.json`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TraverseReport {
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
    /// Every traverse, method-major within each terrain.
    pub traverses: Vec<TraverseRow>,
    /// Cumulative slip ratios.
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
    /// Each traverse's wall time, s, in the report's order.
    pub traverse_wall_s: Vec<f64>,
    /// Files written.
    pub files: Vec<String>,
}

/// The generator `kind` as the arguments set it: the rig's own parameters if it is the rig's
/// generator, else its defaults; then every `--param`.
pub fn generator_for(kind: GeneratorKind, rig: &Rig, params: &[String]) -> Result<Generator> {
    let g = match &rig.walker.terrain {
        Terrain::Generated(r) if r.generator().kind() == kind => *r.generator(),
        _ => Generator::defaults(kind),
    };
    crate::terrain::with_params(g, params)
}

/// The terrains the arguments name.
pub fn terrain_cases(a: &TraverseArgs, rig: &Rig) -> Result<Vec<(TerrainCase, Generator)>> {
    let rig_gen = match &rig.walker.terrain {
        Terrain::Generated(g) => Some((g.generator().kind(), g.seed())),
        _ => None,
    };
    let kinds = if a.generator.is_empty() {
        vec![GeneratorKind::Rough]
    } else {
        a.generator.clone()
    };
    if let Some(k) = kinds
        .iter()
        .enumerate()
        .find_map(|(i, k)| kinds[..i].contains(k).then_some(k))
    {
        bail!("--generator {k}: given twice");
    }
    let seeds: Vec<u64> = match (a.seeds, a.seed) {
        (Some(k), _) => (0..k).collect(),
        (None, Some(s)) => vec![s],
        (None, None) => vec![rig_gen.map_or(0, |(_, s)| s)],
    };
    let mut out = Vec::new();
    for &kind in &kinds {
        let g = generator_for(kind, rig, &a.params)?;
        for &seed in &seeds {
            out.push((
                TerrainCase {
                    generator: kind,
                    seed,
                    params: g.params().into_iter().map(|(k, v)| (k.into(), v)).collect(),
                },
                g,
            ));
        }
    }
    Ok(out)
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

fn row(method: Method, case: &TerrainCase, rig: &Rig, o: &Outcome) -> TraverseRow {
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
fn with_leg_name(reason: &str, leg: Option<usize>, rig: &Rig) -> String {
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
fn unstarted(method: Method, case: &TerrainCase, why: String) -> TraverseRow {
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
fn ratios(rows: &[TraverseRow], steps: u32, kinds: &[GeneratorKind]) -> Vec<Ratio> {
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

/// What the arguments ask for, checked: the rig, the terrains, the methods.
#[derive(Debug)]
pub struct Plan {
    rig: Rig,
    cases: Vec<(TerrainCase, Generator)>,
    methods: Vec<Method>,
    steps: u32,
}

/// Checks the arguments (before anything is written).
pub fn plan(a: &TraverseArgs) -> Result<Plan> {
    let rig = match a.rig.as_deref() {
        Some(p) => Rig::load(p)?,
        None => Rig::embedded(DEFAULT_RIG)?,
    };
    if rig.walker.frames.is_none() {
        bail!(
            "rig {} ({}) is no frame walker: give its legs a frame (legs[].frame) and a [frame_drive], or walk --rig {DEFAULT_RIG}",
            rig.name,
            rig.source.display()
        );
    }
    let cases = terrain_cases(a, &rig)?;
    Ok(Plan {
        rig,
        cases,
        methods: a.method.methods(),
        steps: a.steps,
    })
}

/// Runs the traverses; the report and the wall time of each.
pub fn run(p: &Plan) -> Result<(TraverseReport, Vec<f64>)> {
    let Plan {
        rig,
        cases,
        methods,
        steps,
    } = p;
    let steps = *steps;
    let mut rows = Vec::with_capacity(cases.len() * methods.len());
    let mut walls = Vec::with_capacity(rows.capacity());
    for (case, g) in cases {
        let walked = RigBuilder::from_rig(rig)
            .and_then(|b| {
                b.terrain_generated(g, case.seed)
                    .initial_lengths_from_terrain()
                    .build()
            })
            .map_err(|e| e.to_string());
        for &m in methods {
            let t0 = Instant::now();
            let r = match &walked {
                Ok(wr) => {
                    let o = traverse(wr, &Request { method: m, steps })?;
                    row(m, case, wr, &o)
                }
                Err(why) => unstarted(m, case, why.clone()),
            };
            walls.push(t0.elapsed().as_secs_f64());
            rows.push(r);
        }
    }
    let kinds: Vec<GeneratorKind> =
        cases
            .iter()
            .map(|(c, _)| c.generator)
            .fold(Vec::new(), |mut v, k| {
                if !v.contains(&k) {
                    v.push(k);
                }
                v
            });
    let report = TraverseReport {
        rig: rig.name.clone(),
        steps,
        goal_deg: methods
            .iter()
            .map(|&m| {
                (
                    m,
                    Request {
                        method: m,
                        steps: 0,
                    }
                    .goal_rad(rig)
                    .to_degrees(),
                )
            })
            .collect(),
        methods: methods.clone(),
        terrains: cases.iter().map(|(c, _)| c.clone()).collect(),
        ratios: ratios(&rows, steps, &kinds),
        traverses: rows,
    };
    Ok((report, walls))
}

fn write_csv(path: &std::path::Path, r: &TraverseReport, rules: &Rules) -> Result<()> {
    let mut w = rules.create(path)?;
    let rows = |w: &mut minslip_outfile::OutFile| -> std::io::Result<()> {
        writeln!(
            w,
            "method,generator,seed,step,frame,stride_m,shortened,raise_m,distance_m,target_pitch_deg,target_roll_deg,attitude_error_deg,within_goal,levelings,slip_step_m,slip_cumulative_m,internal_force_n_max,margin_min_m,ticks,stopped"
        )?;
        for t in &r.traverses {
            for s in &t.steps {
                writeln!(
                    w,
                    "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},",
                    t.method,
                    t.generator,
                    t.seed,
                    s.step,
                    s.frame,
                    s.stride_m,
                    s.shortened,
                    s.raise_m,
                    s.distance_m,
                    s.target_deg[0],
                    s.target_deg[1],
                    s.attitude_error_deg,
                    s.within_goal,
                    s.levelings,
                    s.slip_step_m,
                    s.slip_cumulative_m,
                    s.internal_force_n_max,
                    s.margin_min_m,
                    s.ticks
                )?;
            }
            if let Some(st) = &t.stopped {
                writeln!(
                    w,
                    "{},{},{},{},,,,,,,,,,,,,,,,{}: {}",
                    t.method,
                    t.generator,
                    t.seed,
                    st.step,
                    st.phase,
                    st.reason.replace(',', ";")
                )?;
            }
        }
        Ok(())
    };
    rows(&mut w).with_context(|| format!("writing {}", path.display()))?;
    w.commit()?;
    Ok(())
}

/// Per generator: each method's cumulative slip (cm, mean over the seeds that walked that
/// far) against the distance (mean likewise), step by step.
fn slip_curves(r: &TraverseReport, g: GeneratorKind) -> Vec<crate::compare::Curve> {
    r.methods
        .iter()
        .map(|&m| {
            let ts: Vec<&TraverseRow> = r
                .traverses
                .iter()
                .filter(|t| t.method == m && t.generator == g)
                .collect();
            let most = ts.iter().map(|t| t.steps.len()).max().unwrap_or(0);
            let mut points = vec![(0.0, 0.0)];
            for k in 0..most {
                let at: Vec<&StepRow> = ts.iter().filter_map(|t| t.steps.get(k)).collect();
                let n = at.len() as f64;
                points.push((
                    at.iter().map(|s| s.distance_m).sum::<f64>() / n,
                    100.0 * at.iter().map(|s| s.slip_cumulative_m).sum::<f64>() / n,
                ));
            }
            crate::compare::Curve {
                method: m.as_str(),
                points,
            }
        })
        .collect()
}

/// Runs `minslip traverse` and writes its files; the report and the timing.
pub fn traverse_cmd(a: &TraverseArgs) -> Result<(TraverseReport, Timing)> {
    let started = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let plan = plan(a)?;
    let dir = crate::run::options::report_dir(a.report_dir.as_deref(), "traverse")?;
    let rules = Rules::force(a.force);
    let kinds: Vec<GeneratorKind> = if a.generator.is_empty() {
        vec![GeneratorKind::Rough]
    } else {
        a.generator.clone()
    };
    let (json, csv, timing) = (
        dir.join("traverse.json"),
        dir.join("traverse.csv"),
        dir.join("timing.json"),
    );
    let plots: Vec<PathBuf> = kinds
        .iter()
        .map(|k| dir.join(format!("slip-{k}.svg")))
        .collect();
    // A directory that holds a traverse is refused before the work, not after it.
    for p in [&json, &csv, &timing].into_iter().chain(&plots) {
        rules.check(p)?;
    }
    let t0 = Instant::now();
    let (report, walls) = run(&plan)?;
    let wall_s = t0.elapsed().as_secs_f64();
    let mut body = serde_json::to_vec_pretty(&report)?;
    body.push(b'\n');
    rules.write(&json, &body)?;
    write_csv(&csv, &report, &rules)?;
    for (k, p) in kinds.iter().zip(&plots) {
        crate::compare::plot_curves(
            p,
            &format!(
                "{}: cumulative slip of all feet, {k} (mean over seeds)",
                report.rig
            ),
            "distance walked (m)",
            &slip_curves(&report, *k),
            &rules,
        )?;
    }
    let emulated_s: f64 = report.traverses.iter().map(|t| t.emulated_s).sum();
    let jobs = 1;
    let t = Timing {
        started_unix_s: started,
        wall_s,
        emulated_s,
        emulated_per_wall_s: emulated_s / wall_s.max(1e-9),
        emulated_per_wall_s_per_core: emulated_s / wall_s.max(1e-9) / jobs as f64,
        jobs,
        traverse_wall_s: walls,
        files: [&json, &csv, &timing]
            .into_iter()
            .chain(&plots)
            .map(|p| p.display().to_string())
            .collect(),
    };
    let mut body = serde_json::to_vec_pretty(&t)?;
    body.push(b'\n');
    rules.write(&timing, &body)?;
    Ok((report, t))
}

/// `minslip traverse`: exit 5 when a walk stopped before its last step.
pub fn main(a: &TraverseArgs) -> Result<u8> {
    let (r, t) = traverse_cmd(a)?;
    let stopped = r.traverses.iter().filter(|t| t.stopped.is_some()).count();
    crate::output::emit(a.json, &r, |w, r| print_table(w, r, &t))?;
    if stopped > 0 {
        let _ = writeln!(
            std::io::stderr(),
            "minslip traverse: {stopped} of {} traverses stopped before step {} (see the table's last column and traverse.json)",
            r.traverses.len(),
            r.steps
        );
        return Ok(crate::run::EXIT_GOAL);
    }
    Ok(0)
}

/// The traverses as a table.
fn print_table(out: &mut impl Write, r: &TraverseReport, t: &Timing) -> std::io::Result<()> {
    writeln!(
        out,
        "minslip traverse: rig {}, {} terrain(s) x {} method(s), {} steps each (emulated, in-process)",
        r.rig,
        r.terrains.len(),
        r.methods.len(),
        r.steps
    )?;
    writeln!(
        out,
        "{:<11} {:<10} {:>5} {:>6} {:>7} {:>10} {:>11} {:>10} {:>10} {:>10} {:>6} {:>8}  stopped",
        "method",
        "terrain",
        "seed",
        "steps",
        "dist_m",
        "slip_cm",
        "step_max_cm",
        "err_mean",
        "err_max",
        "internal_N",
        "short",
        "margin_m"
    )?;
    for x in &r.traverses {
        writeln!(
            out,
            "{:<11} {:<10} {:>5} {:>6} {:>7.2} {:>10.4} {:>11.4} {:>10.5} {:>10.5} {:>10.0} {:>6} {:>8.3}  {}",
            x.method.as_str(),
            x.generator.as_str(),
            x.seed,
            x.steps_done,
            x.distance_m,
            100.0 * x.slip_total_m,
            100.0 * x.slip_step_max_m,
            x.attitude_error_deg_mean,
            x.attitude_error_deg_max,
            x.internal_force_n_max,
            x.steps_shortened,
            x.margin_min_m,
            x.stopped.as_ref().map_or_else(String::new, |s| format!(
                "step {} ({}): {}",
                s.step, s.phase, s.reason
            ))
        )?;
    }
    for q in &r.ratios {
        writeln!(
            out,
            "{} slip / {} slip on {}: median {:.3} (range {:.3} to {:.3}, {} seeds)",
            q.method, q.against, q.generator, q.median, q.min, q.max, q.seeds
        )?;
    }
    writeln!(
        out,
        "{:.1} s emulated in {:.2} s wall ({:.0}x real time on {} core); files: {}",
        t.emulated_s,
        t.wall_s,
        t.emulated_per_wall_s,
        t.jobs,
        t.files.join(", ")
    )
}
