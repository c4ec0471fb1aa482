//! `minslip bench`: the loop under the benchmark matrix ([`matrix`]), each configuration
//! beside the platform's timer floor and wake-up floor measured in its own window
//! ([`floor`], [`wake`]); a table ([`table`]), a JSON report, one `.hgrm` per configuration
//! and one combined plot.

pub mod floor;
pub mod load;
pub mod matrix;
pub mod payload;
pub mod table;
pub mod wake;

use crate::cli::BenchArgs;
use crate::output::{plot, write_hgrm};
use crate::run::{LoopFigures, RunOptions, RunReport, run};
use anyhow::{Context, Result, bail};
use floor::FloorReport;
use hdrhistogram::Histogram;
use matrix::{Config, matrix, variant};
use minslip_messages::ServiceId;
use minslip_names::Named;
use minslip_node::ServiceStats;
use minslip_outfile::Rules;
use minslip_rig::deploy::Sched;
use minslip_rig::scenario::Scenario;
use minslip_rig::{Rig, TransportKind};
use minslip_transport::rt;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// One configuration's results.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ConfigReport {
    /// The configuration.
    #[serde(flatten)]
    pub config: Config,
    /// Seconds run.
    pub duration_s: f64,
    /// Deadline accounting and end-to-end latency (the run report's figures).
    #[serde(flatten)]
    pub figures: LoopFigures,
    /// The platform floors in the same window (timer wake-ups, and `hop_us`: one wake-up).
    pub floor: FloorReport,
    /// e2e p99 over the timer floor's p99 (of the probe-on windows).
    pub e2e_over_floor_p99: f64,
    /// Each hop's p50 over the wake-up floor's p50.
    pub hop_over_floor_p50: BTreeMap<String, f64>,
    /// The chain's p50 over five wake-up floors plus the chain's computation.
    pub chain_over_floor_p50: Option<f64>,
    /// The loop's figures in the probe-on and the probe-off windows (the floors, and the
    /// ratios to them, are of the probe-on windows; the top-level figures the whole run's).
    pub windows: Option<crate::run::windows::WindowsReport>,
    /// Heap allocations per loop iteration after start-up, per service.
    pub allocs_per_tick: BTreeMap<String, Option<f64>>,
    /// Processing time per sample, per service.
    pub busy_us: BTreeMap<String, crate::output::Percentiles>,
    /// Placement warnings.
    pub warnings: Vec<String>,
    /// The configuration's e2e `.hgrm`.
    pub hgrm: String,
}

/// iceoryx2 against UDS for one placement/scheduling/load.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Ratio {
    /// `placement/sched/load`.
    pub config: String,
    /// iceoryx2 e2e p99, us.
    pub iceoryx2_p99_us: f64,
    /// UDS e2e p99, us.
    pub uds_p99_us: f64,
    /// UDS p99 over iceoryx2 p99 (how many times lower iceoryx2 is).
    pub uds_over_iceoryx2: f64,
    /// Same for the chain (no wake-up) p99.
    pub chain_uds_over_iceoryx2: f64,
    /// iceoryx2 e2e p50, us.
    pub iceoryx2_p50_us: f64,
    /// UDS e2e p50, us.
    pub uds_p50_us: f64,
    /// UDS p50 over iceoryx2 p50.
    pub p50_uds_over_iceoryx2: f64,
    /// Same for the chain p50.
    pub chain_p50_uds_over_iceoryx2: f64,
}

/// The medians over the ratios' configurations.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Default)]
pub struct RatioMedians {
    /// Median of `p50_uds_over_iceoryx2`.
    pub e2e_p50: f64,
    /// Median of `uds_over_iceoryx2` (p99).
    pub e2e_p99: f64,
    /// Median of `chain_p50_uds_over_iceoryx2`.
    pub chain_p50: f64,
}

/// The bench report.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct BenchReport {
    /// Base rig.
    pub rig: String,
    /// CPUs online.
    pub cpus: usize,
    /// The CPU (`/proc/cpuinfo`'s model name).
    pub cpu_model: String,
    /// Kernel release.
    pub kernel: String,
    /// Seconds per configuration.
    pub duration_s: f64,
    /// Whether `--quick`.
    pub quick: bool,
    /// Every configuration, in run order.
    pub configs: Vec<ConfigReport>,
    /// iceoryx2 / UDS pairs.
    pub ratios: Vec<Ratio>,
    /// Their medians.
    pub ratio_medians: RatioMedians,
    /// The payload benchmark (`payload`, `memcpy_gb_s`, ...): in the full bench and with
    /// `--payload`.
    #[serde(flatten)]
    pub payload: Option<payload::PayloadReport>,
    /// Files.
    pub plot_svg: String,
    /// The JSON report.
    pub report_json: String,
}

/// The CPU's model name.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("model name"))
        .and_then(|l| l.split_once(':'))
        .map_or_else(|| "unknown".to_string(), |(_, v)| v.trim().to_string())
}

/// The kernel's release.
pub fn kernel() -> String {
    std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .unwrap_or_default()
        .trim()
        .to_string()
}

fn progress(w: &mut impl Write, k: usize, n: usize, name: &str) -> std::io::Result<()> {
    let width = 30;
    let done = k * width / n.max(1);
    writeln!(
        w,
        "[{}{}] {k:>2}/{n} {name}",
        "#".repeat(done),
        "-".repeat(width - done)
    )?;
    w.flush()
}

/// `minslip bench`.
pub fn main(a: &BenchArgs) -> Result<u8> {
    let report = bench(a)?;
    crate::output::emit(a.json, &report, table::table)?;
    Ok(0)
}

/// Where a bench writes, and what it runs.
struct Plan {
    base_rig: Rig,
    dir: PathBuf,
    duration_s: f64,
    /// How its files are written.
    rules: Rules,
    /// `--force`, for each configuration's run.
    force: bool,
}

/// Runs configuration `c`; its report and its e2e histogram.
fn run_config(
    p: &Plan,
    c: &Config,
) -> Result<(ConfigReport, Histogram<u64>, Option<Histogram<u64>>)> {
    let stem = c.name.replace('/', "_");
    let file = p.dir.join("rigs").join(format!("{stem}.toml"));
    // The configuration's rig, checked once; its text beside the results, to read or run again.
    let b = variant(&p.base_rig, c)?.at(&file);
    p.rules.write(&file, b.text()?.as_bytes())?;
    let mut rig = b.build()?;
    // Transports compared on the same group: the mapper (which UDS cannot carry) stays out;
    // `run` with and without it measures what it costs the loop.
    let transport = c.transport;
    let notes = crate::run::options::without_mapper(&mut rig, true, transport)
        .into_iter()
        .collect();
    let scenario = if rig.name == minslip_rig::DEFAULT_RIG && c.legs == p.base_rig.legs() {
        Scenario::load(Path::new("level-then-tilt"))?
    } else {
        Scenario::level()
    };
    let run_dir = p.dir.join("runs").join(&stem);
    let opts = RunOptions {
        transport,
        rig,
        notes,
        scenario,
        duration_s: p.duration_s,
        report_dir: run_dir.clone(),
        force: p.force,
        record: false,
        record_max_mb: crate::run::options::DEFAULT_RECORD_MAX_MB,
        mcap: false,
        foxglove: None,
        foxglove_limits: Default::default(),
        floor: true,
    };
    let hog = (c.load == "hog").then(load::Hog::start);
    // The run measures the floors in its own window, at the tick's scheduling.
    let r = run(&opts, &AtomicBool::new(false), false);
    if let Some(h) = hog {
        h.stop();
    }
    let r: RunReport = r.with_context(|| format!("configuration {}", c.name))?;
    if let Some(f) = &r.failure {
        bail!("configuration {}: {f}", c.name);
    }
    let floor = r
        .floor
        .clone()
        .with_context(|| format!("configuration {}: no floor measured", c.name))?;
    let e2e: Histogram<u64> = ServiceStats::read(&run_dir, ServiceId::ActuatorEmulator)?
        .actuator()
        .map(|a| a.histograms.e2e.0.clone())
        .context("no e2e histogram")?;
    let hgrm = p.dir.join(format!("{stem}.hgrm"));
    write_hgrm(&hgrm, &e2e, &p.rules)?;
    let report = ConfigReport {
        config: c.clone(),
        duration_s: p.duration_s,
        figures: r.figures,
        // The floor ran in the probe-on windows: their e2e is what it is set beside.
        e2e_over_floor_p99: if floor.wakeup_us.p99 > 0.0 {
            r.windows
                .as_ref()
                .map_or(r.figures.e2e_us.p99, |w| w.probes_on.figures.e2e_us.p99)
                / floor.wakeup_us.p99
        } else {
            f64::NAN
        },
        floor,
        hop_over_floor_p50: r.hop_over_floor_p50.clone(),
        chain_over_floor_p50: r.chain_over_floor_p50,
        windows: r.windows.clone(),
        allocs_per_tick: r.allocs_per_tick.clone(),
        busy_us: r.busy_us.clone(),
        warnings: r.warnings.clone(),
        hgrm: hgrm.display().to_string(),
    };
    Ok((report, e2e, r.floor_histogram))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// iceoryx2 against UDS, configuration by configuration, and the medians.
fn ratios(results: &[ConfigReport], legs: usize) -> (Vec<Ratio>, RatioMedians) {
    let mut out = Vec::new();
    let base = |r: &&ConfigReport, t: TransportKind| {
        r.config.transport == t && r.config.rate_hz == 1000.0 && r.config.legs == legs
    };
    for i in results.iter().filter(|r| base(r, TransportKind::Iceoryx2)) {
        let Some(u) = results.iter().find(|u| {
            base(u, TransportKind::Uds)
                && u.config.placement == i.config.placement
                && u.config.sched == i.config.sched
                && u.config.load == i.config.load
        }) else {
            continue;
        };
        let (a, b) = (&i.figures, &u.figures);
        out.push(Ratio {
            config: format!(
                "{}/{}/{}",
                i.config.placement,
                i.config.sched.name(),
                i.config.load
            ),
            iceoryx2_p99_us: a.e2e_us.p99,
            uds_p99_us: b.e2e_us.p99,
            uds_over_iceoryx2: b.e2e_us.p99 / a.e2e_us.p99,
            chain_uds_over_iceoryx2: b.chain_us.p99 / a.chain_us.p99,
            iceoryx2_p50_us: a.e2e_us.p50,
            uds_p50_us: b.e2e_us.p50,
            p50_uds_over_iceoryx2: b.e2e_us.p50 / a.e2e_us.p50,
            chain_p50_uds_over_iceoryx2: b.chain_us.p50 / a.chain_us.p50,
        });
    }
    let medians = RatioMedians {
        e2e_p50: median(out.iter().map(|r| r.p50_uds_over_iceoryx2).collect()),
        e2e_p99: median(out.iter().map(|r| r.uds_over_iceoryx2).collect()),
        chain_p50: median(out.iter().map(|r| r.chain_p50_uds_over_iceoryx2).collect()),
    };
    (out, medians)
}

/// Runs the matrix.
pub fn bench(a: &BenchArgs) -> Result<BenchReport> {
    let base_rig = base_rig(a.rig.as_deref())?;
    let duration_s = match a.duration_s {
        Some(d) if d.is_finite() && d > 0.0 && d <= 3600.0 => d,
        Some(d) => bail!("--duration-s {d}: must be a finite number of seconds in (0, 3600]"),
        None if a.quick => 2.0,
        None => 10.0,
    };
    let dir = crate::run::options::report_dir(a.report_dir.as_deref(), "bench")?;
    std::fs::create_dir_all(dir.join("rigs"))
        .with_context(|| format!("creating {}", dir.display()))?;
    let rules = Rules::force(a.force);
    // A directory that holds a bench is refused before the runs, not after them.
    for f in ["bench.json", "bench.svg", payload::SVG] {
        rules.check(&dir.join(f))?;
    }
    let plan = Plan {
        base_rig,
        dir,
        duration_s,
        rules,
        force: a.force,
    };
    let configs = if a.payload {
        Vec::new()
    } else {
        matrix(plan.base_rig.legs())
    };
    let mut err = std::io::stderr();
    let mut results = Vec::new();
    let mut curves = BTreeMap::new();
    for (k, c) in configs.iter().enumerate() {
        progress(&mut err, k, configs.len(), &c.name)?;
        let (r, e2e, floor) = run_config(&plan, c)?;
        if c.rate_hz == 1000.0
            && c.legs == plan.base_rig.legs()
            && c.load == "idle"
            && c.sched == Sched::Fifo
        {
            curves.insert(format!("{}/{}", c.transport.name(), c.placement), e2e);
            if c.transport == TransportKind::Iceoryx2
                && c.placement == "one-core"
                && let Some(h) = floor
            {
                curves.insert(format!("floor ({})", r.floor.source), h);
            }
        }
        results.push(r);
    }
    progress(&mut err, configs.len(), configs.len(), "done")?;
    // The payload benchmark on the loop's CPU (the emulator's first), in the full bench.
    let payload = if a.payload || !a.quick {
        let samples = if a.quick {
            payload::QUICK_SAMPLES
        } else {
            payload::SAMPLES
        };
        let cpu = plan
            .base_rig
            .deploy
            .processes
            .list
            .iter()
            .find(|p| p.service == plan.base_rig.actuator())
            .and_then(|p| p.cpus.first().copied())
            .unwrap_or(rt::cpus_online().saturating_sub(1));
        Some(payload::run(
            &plan.dir,
            cpu,
            samples,
            &mut err,
            &plan.rules,
        )?)
    } else {
        None
    };
    let (ratios, ratio_medians) = ratios(&results, plan.base_rig.legs());
    let svg = plan.dir.join("bench.svg");
    if !curves.is_empty() {
        plot(
            &svg,
            &format!(
                "minslip bench on {}: e2e at 1 kHz, SCHED_FIFO, idle",
                plan.base_rig.name
            ),
            &curves,
            plan.base_rig.deploy.control_loop.deadline_us,
            &plan.rules,
        )?;
    }
    let json = plan.dir.join("bench.json");
    let report = BenchReport {
        rig: plan.base_rig.name.clone(),
        cpus: rt::cpus_online(),
        cpu_model: cpu_model(),
        kernel: kernel(),
        duration_s,
        quick: a.quick,
        configs: results,
        ratios,
        ratio_medians,
        payload,
        plot_svg: svg.display().to_string(),
        report_json: json.display().to_string(),
    };
    plan.rules.write(
        &json,
        (serde_json::to_string_pretty(&report)? + "\n").as_bytes(),
    )?;
    Ok(report)
}

/// The base rig: the file given, or the default rig.
pub(crate) fn base_rig(path: Option<&Path>) -> Result<Rig> {
    Ok(match path {
        Some(p) => Rig::load(p)?,
        None => Rig::default_rig()?,
    })
}
