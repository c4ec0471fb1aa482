//! `minslip bench`: the loop under a matrix of transport x placement x scheduling x load at
//! 1 kHz, plus 500 Hz, 2 kHz and 16 legs for the default configuration, each beside the
//! platform floor measured in the same window. Writes a table, a JSON report, one `.hgrm` per
//! configuration and one combined plot.

pub mod floor;
pub mod wake;

use crate::cli::BenchArgs;
use crate::output::{plot, write_hgrm};
use crate::run::{LoopFigures, RunOptions, RunReport, run};
use anyhow::{Context, Result, bail};
use floor::FloorReport;
use hdrhistogram::Histogram;
use minslip_messages::ServiceId;
use minslip_node::ServiceStats;
use minslip_rig::scenario::Scenario;
use minslip_rig::{Rig, TransportKind};
use minslip_transport::rt;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Process placements the matrix covers.
pub const PLACEMENTS: [&str; 3] = ["one-core", "emulator-own-core", "free"];

/// One configuration of the matrix.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Config {
    /// Unique name, e.g. `iceoryx2/one-core/fifo/idle/1000hz/8legs`.
    pub name: String,
    /// "iceoryx2" or "uds".
    pub transport: &'static str,
    /// One of [`PLACEMENTS`].
    pub placement: &'static str,
    /// "fifo" or "other".
    pub sched: &'static str,
    /// "idle" or "hog".
    pub load: &'static str,
    /// Tick rate.
    pub rate_hz: f64,
    /// Legs of the walker.
    pub legs: usize,
}

/// The matrix, in run order.
pub fn matrix(base_legs: usize) -> Vec<Config> {
    let mut out = Vec::new();
    let mk = |transport, placement, sched, load, rate_hz: f64, legs: usize| Config {
        name: format!("{transport}/{placement}/{sched}/{load}/{rate_hz}hz/{legs}legs"),
        transport,
        placement,
        sched,
        load,
        rate_hz,
        legs,
    };
    for transport in ["iceoryx2", "uds"] {
        for placement in PLACEMENTS {
            for sched in ["fifo", "other"] {
                for load in ["idle", "hog"] {
                    out.push(mk(transport, placement, sched, load, 1000.0, base_legs));
                }
            }
        }
    }
    out.push(mk("iceoryx2", "one-core", "fifo", "idle", 500.0, base_legs));
    out.push(mk(
        "iceoryx2", "one-core", "fifo", "idle", 2000.0, base_legs,
    ));
    out.push(mk("iceoryx2", "one-core", "fifo", "idle", 1000.0, 16));
    out
}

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
    /// The platform floor in the same window.
    pub floor: FloorReport,
    /// e2e p99 over the floor's p99.
    pub e2e_over_floor_p99: f64,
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
}

/// The bench report.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct BenchReport {
    /// Base rig.
    pub rig: String,
    /// CPUs online.
    pub cpus: usize,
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
    /// Files.
    pub plot_svg: String,
    /// The JSON report.
    pub report_json: String,
}

fn cpus_for(placement: &str, service: ServiceId) -> Vec<i64> {
    match placement {
        "one-core" => vec![1],
        "emulator-own-core" if service.is_actuator_side() => vec![0],
        "emulator-own-core" => vec![1],
        _ => vec![0, 1],
    }
}

/// The rig text of a configuration, from the base rig's text.
fn variant(base: &str, base_rig: &Rig, c: &Config) -> Result<String> {
    let mut t: toml::Table = base.parse().context("base rig is not a TOML table")?;
    let mut procs = toml::Table::new();
    procs.insert("sched".into(), c.sched.into());
    for s in base_rig.group() {
        let mut p = toml::Table::new();
        p.insert(
            "cpus".into(),
            toml::Value::Array(
                cpus_for(c.placement, s)
                    .into_iter()
                    .map(toml::Value::from)
                    .collect(),
            ),
        );
        procs.insert(s.name().into(), p.into());
    }
    t.insert("processes".into(), procs.into());
    let mut lp = t
        .get("loop")
        .and_then(|v| v.as_table())
        .cloned()
        .unwrap_or_default();
    lp.insert("rate_hz".into(), c.rate_hz.into());
    lp.remove("deadline_us");
    lp.insert("transport".into(), c.transport.into());
    t.insert("loop".into(), lp.into());
    if c.legs != base_rig.legs() {
        // A longer frame walker: legs in two rows along x, on one sloped plane.
        let stroke = [
            base_rig.walker.geometry.legs()[0].l_min_m,
            base_rig.walker.geometry.legs()[0].l_max_m,
        ];
        let per_side = c.legs.div_ceil(2);
        let mut legs = Vec::new();
        for i in 0..c.legs {
            let (row, k) = (i / per_side, i % per_side);
            let x = -1.5 + 3.0 * k as f64 / (per_side.max(2) - 1) as f64;
            let y = if row == 0 { 1.0 } else { -1.0 };
            let mut l = toml::Table::new();
            l.insert("name".into(), format!("leg{i}").into());
            l.insert("hip_m".into(), toml::Value::Array(vec![x.into(), y.into()]));
            l.insert(
                "stroke_m".into(),
                toml::Value::Array(vec![stroke[0].into(), stroke[1].into()]),
            );
            legs.push(toml::Value::Table(l));
        }
        t.insert("legs".into(), toml::Value::Array(legs));
        let mut terrain = toml::Table::new();
        terrain.insert("kind".into(), "plane".into());
        terrain.insert("pitch_slope_deg".into(), 5.0.into());
        terrain.insert("roll_slope_deg".into(), (-3.0).into());
        t.insert("terrain".into(), terrain.into());
        let mut init = t
            .get("initial")
            .and_then(|v| v.as_table())
            .cloned()
            .unwrap_or_default();
        init.insert(
            "body_height_m".into(),
            (0.5 * (stroke[0] + stroke[1])).into(),
        );
        t.insert("initial".into(), init.into());
    }
    Ok(toml::to_string(&t)?)
}

/// CPU hogs: one spinning SCHED_OTHER thread per CPU while alive.
struct Hog {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Hog {
    fn start() -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..rt::cpus_online())
            .map(|cpu| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let _ = rt::set_affinity(&[cpu]);
                    let mut x = 0u64;
                    while !stop.load(Ordering::Relaxed) {
                        x = std::hint::black_box(
                            x.wrapping_mul(6364136223846793005).wrapping_add(1),
                        );
                    }
                })
            })
            .collect();
        Self { stop, threads }
    }

    fn stop(self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads {
            let _ = t.join();
        }
    }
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
    let mut out = std::io::stdout().lock();
    if a.json {
        crate::output::write_json(&mut out, &report)?;
    } else {
        table(&mut out, &report)?;
    }
    Ok(0)
}

/// Runs the matrix.
pub fn bench(a: &BenchArgs) -> Result<BenchReport> {
    let (base_rig, base_text) = base_rig(a.rig.as_deref())?;
    let duration_s = match a.duration_s {
        Some(d) if d.is_finite() && d > 0.0 && d <= 3600.0 => d,
        Some(d) => bail!("--duration-s {d}: must be a finite number of seconds in (0, 3600]"),
        None if a.quick => 2.0,
        None => 10.0,
    };
    let dir = a
        .report_dir
        .clone()
        .unwrap_or_else(|| crate::run::options::default_dir("bench"));
    std::fs::create_dir_all(dir.join("rigs"))
        .with_context(|| format!("creating {}", dir.display()))?;
    let configs = matrix(base_rig.legs());
    let stop = AtomicBool::new(false);
    let mut err = std::io::stderr();
    let ncpu = rt::cpus_online();
    let mut results = Vec::new();
    let mut curves = BTreeMap::new();
    for (k, c) in configs.iter().enumerate() {
        progress(&mut err, k, configs.len(), &c.name)?;
        let file = dir
            .join("rigs")
            .join(format!("{}.toml", c.name.replace('/', "_")));
        std::fs::write(&file, variant(&base_text, &base_rig, c)?)
            .with_context(|| format!("{}", file.display()))?;
        let rig = Rig::load(&file)?;
        let scenario = if rig.name == minslip_rig::DEFAULT_RIG && c.legs == base_rig.legs() {
            Scenario::load(Path::new("level-then-tilt"))?
        } else {
            Scenario::level()
        };
        let run_dir = dir.join("runs").join(c.name.replace('/', "_"));
        let opts = RunOptions {
            transport: TransportKind::parse(c.transport).context("transport")?,
            rig,
            scenario,
            duration_s,
            report_dir: run_dir.clone(),
            record: false,
            record_max_mb: crate::run::options::DEFAULT_RECORD_MAX_MB,
            floor: true,
        };
        let hog = (c.load == "hog").then(Hog::start);
        // The run measures the floor in its own window, at the tick's scheduling.
        let r = run(&opts, &stop, false);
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
        let floor_p = floor.wakeup_us;
        let e2e: Histogram<u64> = ServiceStats::read(&run_dir, ServiceId::ActuatorEmulator)?
            .actuator()
            .map(|a| a.histograms.e2e.0.clone())
            .context("no e2e histogram")?;
        let hgrm = dir.join(format!("{}.hgrm", c.name.replace('/', "_")));
        write_hgrm(&hgrm, &e2e)?;
        if c.rate_hz == 1000.0 && c.legs == base_rig.legs() && c.load == "idle" && c.sched == "fifo"
        {
            curves.insert(format!("{}/{}", c.transport, c.placement), e2e);
            if c.transport == "iceoryx2"
                && c.placement == "one-core"
                && let Some(h) = &r.floor_histogram
            {
                curves.insert(format!("floor ({})", floor.source), h.clone());
            }
        }
        results.push(ConfigReport {
            config: c.clone(),
            duration_s,
            figures: r.figures,
            e2e_over_floor_p99: if floor_p.p99 > 0.0 {
                r.figures.e2e_us.p99 / floor_p.p99
            } else {
                f64::NAN
            },
            floor,
            warnings: r.warnings.clone(),
            hgrm: hgrm.display().to_string(),
        });
    }
    progress(&mut err, configs.len(), configs.len(), "done")?;
    let mut ratios = Vec::new();
    for i in results.iter().filter(|r| {
        r.config.transport == "iceoryx2"
            && r.config.rate_hz == 1000.0
            && r.config.legs == base_rig.legs()
    }) {
        if let Some(u) = results.iter().find(|u| {
            u.config.transport == "uds"
                && u.config.placement == i.config.placement
                && u.config.sched == i.config.sched
                && u.config.load == i.config.load
                && u.config.rate_hz == 1000.0
        }) {
            ratios.push(Ratio {
                config: format!(
                    "{}/{}/{}",
                    i.config.placement, i.config.sched, i.config.load
                ),
                iceoryx2_p99_us: i.figures.e2e_us.p99,
                uds_p99_us: u.figures.e2e_us.p99,
                uds_over_iceoryx2: u.figures.e2e_us.p99 / i.figures.e2e_us.p99,
                chain_uds_over_iceoryx2: u.figures.chain_us.p99 / i.figures.chain_us.p99,
            });
        }
    }
    let svg = dir.join("bench.svg");
    plot(
        &svg,
        &format!(
            "minslip bench on {}: e2e at 1 kHz, SCHED_FIFO, idle",
            base_rig.name
        ),
        &curves,
        base_rig.deploy.control_loop.deadline_us,
    )?;
    let json = dir.join("bench.json");
    let report = BenchReport {
        rig: base_rig.name.clone(),
        cpus: ncpu,
        kernel: std::fs::read_to_string("/proc/sys/kernel/osrelease")
            .unwrap_or_default()
            .trim()
            .to_string(),
        duration_s,
        quick: a.quick,
        configs: results,
        ratios,
        plot_svg: svg.display().to_string(),
        report_json: json.display().to_string(),
    };
    std::fs::write(&json, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("{}", json.display()))?;
    Ok(report)
}

/// The base rig and its TOML text: the file given, or the default rig.
pub(crate) fn base_rig(path: Option<&Path>) -> Result<(Rig, String)> {
    let rig = match path {
        Some(p) => Rig::load(p)?,
        None => Rig::default_rig()?,
    };
    let text = rig.text()?;
    Ok((rig, text))
}

/// Prints the bench table.
pub fn table(w: &mut impl Write, r: &BenchReport) -> std::io::Result<()> {
    writeln!(
        w,
        "minslip bench: rig {}, {} s per configuration, {} CPUs, kernel {}",
        r.rig, r.duration_s, r.cpus, r.kernel
    )?;
    writeln!(
        w,
        "{:<46} {:>8} {:>8} {:>9} {:>9} {:>7} {:>7} {:>8} {:>6} {:>7} {:>8} {:>5} {:>8} {:>8}",
        "configuration",
        "p50",
        "p99",
        "p99.9",
        "max",
        "misses",
        "overrun",
        "flrP/thr",
        "events",
        "floor>",
        "flr>/thr",
        "lost",
        "floor99",
        "e2e/flr"
    )?;
    for c in &r.configs {
        writeln!(
            w,
            "{:<46} {:>8.1} {:>8.1} {:>9.1} {:>9.1} {:>7} {:>7} {:>8.1} {:>6} {:>7} {:>8.1} {:>5} {:>8.1} {:>8.2}",
            c.config.name,
            c.figures.e2e_us.p50,
            c.figures.e2e_us.p99,
            c.figures.e2e_us.p999,
            c.figures.e2e_us.max,
            c.figures.deadline_misses,
            c.figures.overrun_misses,
            c.floor.missed_periods_per_thread,
            c.figures.deadline_miss_events,
            c.floor.over_deadline,
            c.floor.over_deadline_per_thread,
            c.figures.lost_samples,
            c.floor.wakeup_us.p99,
            c.e2e_over_floor_p99
        )?;
    }
    writeln!(w)?;
    writeln!(
        w,
        "{:<32} {:>14} {:>12} {:>10} {:>12}",
        "iceoryx2 vs uds (1 kHz)", "iceoryx2 p99", "uds p99", "uds/iox", "chain ratio"
    )?;
    for q in &r.ratios {
        writeln!(
            w,
            "{:<32} {:>14.1} {:>12.1} {:>10.2} {:>12.2}",
            q.config,
            q.iceoryx2_p99_us,
            q.uds_p99_us,
            q.uds_over_iceoryx2,
            q.chain_uds_over_iceoryx2
        )?;
    }
    writeln!(
        w,
        "latency in us. Periods: misses = the loop's deadline misses, overrun = those the tick itself slept through, flrP/thr = periods one floor-probe thread slept through. Wake-ups: events = the loop's wake-ups with a miss (a stall of N periods counts once), floor> = the probe's wake-ups later than the deadline (all threads), flr>/thr = per thread. Same window."
    )?;
    writeln!(w, "report: {} (plot {})", r.report_json, r.plot_svg)?;
    Ok(())
}
