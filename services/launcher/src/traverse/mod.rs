//! `minslip traverse`: the experiment the report's conclusion proposes, a frame walker walking
//! over a variety of terrains with the conventional and the minimum-slip methods leveling it
//! after every step. Every method walks the same seeded terrains from the same start, in
//! process (`minslip_emulator::traverse`: the gait planner, the emulator the live loop runs,
//! the true terrain at the footholds, no sensor noise).
//!
//! Writes `traverse.json` (a function of the arguments only: the same arguments give the same
//! bytes), `traverse.csv` (one row per method, terrain and step), `timing.json` (wall times,
//! the files, the date: everything that differs from run to run) and, per generator, a plot
//! of the cumulative slip against the distance walked and the terrain profile with the
//! footholds. The traverses run on a thread pool (`--jobs`); a campaign may be split into
//! shards (`--shard I/N`) and joined again (`--merge`, [`merge`]) into the same bytes.

use crate::cli::TraverseArgs;
use anyhow::{Context, Result, bail};
use minslip_emulator::traverse::{Request, traverse};
use minslip_math::generate::{Generator, GeneratorKind};
use minslip_math::{Method, Terrain};
use minslip_outfile::Rules;
use minslip_rig::Rig;
use minslip_rig::builder::RigBuilder;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

mod files;
mod merge;
mod report;

pub(crate) use report::with_leg_name;
pub use report::{
    Campaign, Foothold, Ratio, StepRow, StopRow, TerrainCase, Timing, TraverseReport, TraverseRow,
};
use report::{ratios, row, unstarted};

/// The rig `minslip traverse` walks without `--rig`.
pub const DEFAULT_RIG: &str = "dante-walk";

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

/// What the arguments ask for, checked: the rig, the terrains, the methods, the shard.
#[derive(Debug)]
pub struct Plan {
    rig: Rig,
    campaign: Campaign,
    cases: Vec<(TerrainCase, Generator)>,
    methods: Vec<Method>,
    steps: u32,
    /// `(index from 1, count)`.
    shard: Option<(u32, u32)>,
    jobs: usize,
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
    let methods = a.method.methods();
    let mut generators = Vec::new();
    let mut seeds = Vec::new();
    for (c, _) in &cases {
        if !generators.contains(&c.generator) {
            generators.push(c.generator);
        }
        if !seeds.contains(&c.seed) {
            seeds.push(c.seed);
        }
    }
    let campaign = Campaign {
        rig: rig.name.clone(),
        rig_crc32: crc32fast::hash(rig.text()?.as_bytes()),
        generators,
        seeds,
        params: a.params.clone(),
        steps: a.steps,
        methods: methods.clone(),
    };
    let jobs = match a.jobs {
        Some(j) => usize::from(j),
        None => std::thread::available_parallelism().map_or(1, std::num::NonZero::get),
    };
    Ok(Plan {
        rig,
        campaign,
        cases,
        methods,
        steps: a.steps,
        shard: a.shard,
        jobs,
    })
}

/// `--shard I/N`: the I-th (from 1) of N shards.
pub fn parse_shard(s: &str) -> std::result::Result<(u32, u32), String> {
    let (i, n) = s
        .split_once('/')
        .ok_or_else(|| format!("{s}: give I/N, the I-th of N shards (1 <= I <= N)"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| format!("{s}: {v} is not a whole number (give I/N, 1 <= I <= N)"))
    };
    let (i, n) = (num(i)?, num(n)?);
    if n == 0 || i == 0 || i > n {
        return Err(format!(
            "{s}: the shard must be 1 to N of N >= 1 (got {i} of {n})"
        ));
    }
    Ok((i, n))
}

/// The campaign's cases in order (terrain-major, then method) with their index: the order of
/// `traverse.json`, and what a shard `I/N` takes (the indices `k` with `k % N = I - 1`).
fn cases(p: &Plan) -> Vec<(usize, &TerrainCase, &Generator, Method)> {
    let mut out = Vec::with_capacity(p.cases.len() * p.methods.len());
    for (case, g) in &p.cases {
        for &m in &p.methods {
            out.push((out.len(), case, g, m));
        }
    }
    match p.shard {
        Some((i, n)) => out
            .into_iter()
            .filter(|(k, ..)| *k as u64 % u64::from(n) == u64::from(i - 1))
            .collect(),
        None => out,
    }
}

/// One traverse: the rig on its terrain, walked with `m`; the row and its wall time.
fn walk(rig: &Rig, case: &TerrainCase, g: &Generator, m: Method, steps: u32) -> (TraverseRow, f64) {
    let t0 = Instant::now();
    let walked = RigBuilder::from_rig(rig).and_then(|b| {
        b.terrain_generated(g, case.seed)
            .initial_lengths_from_terrain()
            .build()
    });
    let r = match walked {
        Ok(wr) => match traverse(&wr, &Request { method: m, steps }) {
            Ok(o) => row(m, case, &wr, &o),
            Err(e) => unstarted(m, case, e.to_string()),
        },
        Err(e) => unstarted(m, case, e.to_string()),
    };
    (r, t0.elapsed().as_secs_f64())
}

/// A progress bar on standard error when it is a terminal; hidden otherwise.
fn progress(n: usize) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(n as u64);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{prefix} [{bar:30}] {pos}/{len} traverses, {elapsed} (eta {eta}) {msg}",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_prefix("minslip traverse");
    bar
}

/// Runs the plan's traverses (its shard's) on `jobs` threads; the report and the wall time of
/// each. The rows come in the campaign's order whatever the threads do.
pub fn run(p: &Plan) -> Result<(TraverseReport, Vec<f64>)> {
    use rayon::prelude::*;
    let todo = cases(p);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(p.jobs)
        .build()
        .context("starting the traverses' threads")?;
    let bar = progress(todo.len());
    let done: Vec<(TraverseRow, f64)> = pool.install(|| {
        todo.par_iter()
            .map(|(_, case, g, m)| {
                let out = walk(&p.rig, case, g, *m, p.steps);
                bar.set_message(format!(
                    "{} {} seed {}",
                    m.as_str(),
                    case.generator,
                    case.seed
                ));
                bar.inc(1);
                out
            })
            .collect()
    });
    bar.finish_and_clear();
    let (rows, walls): (Vec<TraverseRow>, Vec<f64>) = done.into_iter().unzip();
    let report = report(p, rows);
    Ok((report, walls))
}

/// The report of the plan over `rows` (the ratios only over a whole campaign).
fn report(p: &Plan, rows: Vec<TraverseRow>) -> TraverseReport {
    TraverseReport {
        campaign: p.campaign.clone(),
        shard: p.shard.map(|(i, n)| format!("{i}/{n}")),
        rig: p.rig.name.clone(),
        steps: p.steps,
        goal_deg: p
            .methods
            .iter()
            .map(|&m| {
                (
                    m,
                    Request {
                        method: m,
                        steps: 0,
                    }
                    .goal_rad(&p.rig)
                    .to_degrees(),
                )
            })
            .collect(),
        methods: p.methods.clone(),
        terrains: p.cases.iter().map(|(c, _)| c.clone()).collect(),
        ratios: if p.shard.is_none() {
            ratios(&rows, p.steps, &p.campaign.generators)
        } else {
            Vec::new()
        },
        traverses: rows,
    }
}

/// The files of a traverse report in `dir`: the JSON, the CSV, the timing, per generator the
/// slip plot and the terrain profile with the footholds.
struct Files {
    json: PathBuf,
    csv: PathBuf,
    timing: PathBuf,
    plots: Vec<(GeneratorKind, PathBuf)>,
    profiles: Vec<(GeneratorKind, PathBuf)>,
}

impl Files {
    fn in_dir(dir: &std::path::Path, generators: &[GeneratorKind]) -> Self {
        Files {
            json: dir.join("traverse.json"),
            csv: dir.join("traverse.csv"),
            timing: dir.join("timing.json"),
            plots: generators
                .iter()
                .map(|k| (*k, dir.join(format!("slip-{k}.svg"))))
                .collect(),
            profiles: generators
                .iter()
                .map(|k| (*k, dir.join(format!("profile-{k}.svg"))))
                .collect(),
        }
    }

    fn all(&self) -> impl Iterator<Item = &PathBuf> {
        [&self.json, &self.csv, &self.timing]
            .into_iter()
            .chain(self.plots.iter().map(|(_, p)| p))
            .chain(self.profiles.iter().map(|(_, p)| p))
    }

    /// Refuses a directory that holds a traverse before the work, not after it.
    fn check(&self, rules: &Rules) -> Result<()> {
        for p in self.all() {
            rules.check(p)?;
        }
        Ok(())
    }

    /// Writes the report, the CSV and the plots, then the timing (its `files` filled in).
    fn write(&self, r: &TraverseReport, t: &mut Timing, rules: &Rules) -> Result<()> {
        let mut body = serde_json::to_vec_pretty(r)?;
        body.push(b'\n');
        rules.write(&self.json, &body)?;
        files::write_csv(&self.csv, r, rules)?;
        for (k, p) in &self.plots {
            crate::compare::plot_curves(
                p,
                &format!(
                    "{}: cumulative slip of all feet, {k} (mean over seeds)",
                    r.rig
                ),
                "distance walked (m)",
                &files::slip_curves(r, *k),
                // Methods whose slips agree to 0.1 % would hide each other.
                1e-3,
                rules,
            )?;
        }
        for (k, p) in &self.profiles {
            files::plot_profile(p, r, *k, rules)?;
        }
        t.files = self.all().map(|p| p.display().to_string()).collect();
        let mut body = serde_json::to_vec_pretty(t)?;
        body.push(b'\n');
        rules.write(&self.timing, &body)?;
        Ok(())
    }
}

fn timing(started: u64, wall_s: f64, emulated_s: f64, jobs: usize, walls: Vec<f64>) -> Timing {
    Timing {
        started_unix_s: started,
        wall_s,
        emulated_s,
        emulated_per_wall_s: emulated_s / wall_s.max(1e-9),
        emulated_per_wall_s_per_core: emulated_s / wall_s.max(1e-9) / jobs.max(1) as f64,
        jobs,
        merged_from: Vec::new(),
        traverse_wall_s: walls,
        files: Vec::new(),
    }
}

fn unix_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// Runs `minslip traverse` (or `--merge`) and writes its files; the report and the timing.
pub fn traverse_cmd(a: &TraverseArgs) -> Result<(TraverseReport, Timing)> {
    let started = unix_now();
    if !a.merge.is_empty() {
        return merge::merge_cmd(a, started);
    }
    let plan = plan(a)?;
    let dir = crate::run::options::report_dir(a.report_dir.as_deref(), "traverse")?;
    let rules = Rules::force(a.force);
    let files = Files::in_dir(&dir, &plan.campaign.generators);
    files.check(&rules)?;
    let t0 = Instant::now();
    let (report, walls) = run(&plan)?;
    let emulated_s: f64 = report.traverses.iter().map(|t| t.emulated_s).sum();
    let mut t = timing(
        started,
        t0.elapsed().as_secs_f64(),
        emulated_s,
        plan.jobs,
        walls,
    );
    files.write(&report, &mut t, &rules)?;
    Ok((report, t))
}

/// `minslip traverse`: exit 5 when a walk stopped before its last step.
pub fn main(a: &TraverseArgs) -> Result<u8> {
    let (r, t) = traverse_cmd(a)?;
    let stopped = r.traverses.iter().filter(|t| t.stopped.is_some()).count();
    crate::output::emit(a.json, &r, |w, r| files::print_table(w, r, &t))?;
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
