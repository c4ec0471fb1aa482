//! `minslip bench --payload`: where zero-copy matters. One publisher and one subscriber
//! process at the loop's placement (the loop's CPU, SCHED_FIFO rising from publisher to
//! subscriber, as along the chain) move samples of 64 B to 4 MB, and the subscriber measures
//! each one's one-way latency: from the publisher's clock read just before it fills the sample
//! to the subscriber's, once the whole sample is readable in its address space. Three ways:
//!
//! - `iceoryx2`: a `[u8]` publish-subscribe service of the loop's service type (`LoopIpc`),
//!   the sample loaned and filled in place, a futex event to wake the subscriber, which reads
//!   it in place: no copy on the way;
//! - `uds`: a Unix stream socket (SOCK_SEQPACKET cannot carry 4 MB in one datagram; a stream
//!   is the honest way): the sample filled in the publisher's buffer, copied into the kernel
//!   and out again into the subscriber's;
//! - `zenoh`: the middleware a user would otherwise pick (dora-rs builds on it), two peers on
//!   loopback TCP, congestion control `Block`, express, the sample copied into a message;
//! - `zenoh-shm`: the same peers with zenoh's shared-memory transport: the sample allocated
//!   in zenoh's POSIX shared-memory pool (`ShmProvider`), filled there and put, so a peer on
//!   the same host gets a reference instead of the bytes.
//!
//! Each side's CPU time (user + system, every thread: zenoh's runtime included) over the
//! samples is reported per sample, beside the machine's memcpy bandwidth measured in the same
//! run: the least a copy of the sample must cost.

pub mod peer;

pub use peer::peer_main;

use crate::child::ChildArgs;
use crate::cli::PayloadPeerArgs;
use crate::output::Percentiles;
use anyhow::{Context, Result, bail};
use minslip_outfile::Rules;
use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::Instant;

/// The plot's file in the bench's directory.
pub const SVG: &str = "payload.svg";
/// Sample sizes, bytes.
pub const SIZES: [usize; 6] = [64, 1 << 10, 16 << 10, 256 << 10, 1 << 20, 4 << 20];
/// Transports compared.
pub const TRANSPORTS: &[PeerTransport] = PeerTransport::ALL;
/// Samples measured per size and transport (after [`WARMUP`]; `--quick`: [`QUICK_SAMPLES`]).
pub const SAMPLES: u64 = 500;
/// Samples measured per row with `bench --quick`.
pub const QUICK_SAMPLES: u64 = 100;
/// Samples sent first and not measured (connections, page faults of the first loans).
pub const WARMUP: u64 = 50;
/// Samples per second.
pub const RATE_HZ: f64 = 250.0;
/// One transport at one size (JSON `payload[]`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PayloadRow {
    /// `iceoryx2`, `uds` or `zenoh`.
    pub transport: String,
    /// Sample size, bytes.
    pub bytes: usize,
    /// One-way latency, us (the `e2e_us` keys).
    pub one_way_us: Percentiles,
    /// Publisher's and subscriber's CPU time per sample together, us.
    pub cpu_us_per_sample: f64,
    /// Of it, the publisher's.
    pub publisher_cpu_us: f64,
    /// Of it, the subscriber's.
    pub subscriber_cpu_us: f64,
    /// Samples measured.
    pub samples: u64,
    /// Samples that never arrived (sequence gaps).
    pub lost: u64,
    /// Samples whose bytes were not the ones sent.
    pub corrupt: u64,
    /// What one memcpy of this size costs at the measured bandwidth, us.
    pub memcpy_us: f64,
}

/// The payload benchmark's part of the bench report.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct PayloadReport {
    /// Every transport at every size.
    pub payload: Vec<PayloadRow>,
    /// memcpy bandwidth of this machine in the same run (64 MiB buffers, best of 8), GB/s.
    pub memcpy_gb_s: f64,
    /// Samples measured per row.
    pub payload_samples: u64,
    /// Samples per second.
    pub payload_rate_hz: f64,
    /// The CPU both processes ran on (the loop's).
    pub payload_cpu: usize,
    /// The latency-against-size plot.
    pub payload_svg: String,
}

/// What a peer prints when it ends (JSON on its stdout).
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
pub struct PeerResult {
    /// CPU time over the samples, s.
    pub cpu_s: f64,
    /// Samples received (subscriber) or sent (publisher), measured ones only.
    pub samples: u64,
    /// Sequence gaps (subscriber).
    pub lost: u64,
    /// Wrong bytes (subscriber).
    pub corrupt: u64,
    /// One-way latency, ns: p50, p90, p99, p99.9, p99.99, max (subscriber).
    pub one_way_ns: Vec<u64>,
}

/// memcpy bandwidth, GB/s: 64 MiB, best of 8.
pub fn memcpy_gb_s() -> f64 {
    let n = 64 << 20;
    let src = vec![0x5au8; n];
    let mut dst = vec![0u8; n];
    let mut best = f64::INFINITY;
    for _ in 0..8 {
        let t = Instant::now();
        dst.copy_from_slice(std::hint::black_box(&src));
        std::hint::black_box(&dst);
        best = best.min(t.elapsed().as_secs_f64());
    }
    n as f64 / best / 1e9
}

minslip_names::named! {
    /// Which end of a payload pair a peer is.
    pub enum PeerRole: "peer role" {
        /// The publisher.
        Pub = "pub",
        /// The subscriber.
        Sub = "sub",
    }
}

minslip_names::named! {
    /// What the payload benchmark carries its samples over.
    pub enum PeerTransport: "payload transport" {
        /// iceoryx2 shared memory.
        Iceoryx2 = "iceoryx2",
        /// Unix domain sockets.
        Uds = "uds",
        /// zenoh over TCP on loopback.
        Zenoh = "zenoh",
        /// zenoh with its shared-memory transport.
        ZenohShm = "zenoh-shm",
    }
}

/// A peer process.
struct Pair<'a> {
    transport: PeerTransport,
    bytes: usize,
    name: &'a str,
    port: u16,
    cpu: usize,
    samples: u64,
}

fn spawn(p: &Pair<'_>, role: PeerRole, priority: i32) -> Result<Child> {
    let exe = std::env::current_exe().context("finding the minslip executable")?;
    PayloadPeerArgs {
        role,
        transport: p.transport,
        bytes: p.bytes,
        name: p.name.to_string(),
        port: p.port,
        cpu: p.cpu,
        priority,
        rate_hz: RATE_HZ,
        samples: p.samples,
    }
    .command(&exe)
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .with_context(|| format!("starting the {} {role}", p.transport))
}

fn finish(mut c: Child, what: &str) -> Result<PeerResult> {
    let mut out = String::new();
    if let Some(mut o) = c.stdout.take() {
        o.read_to_string(&mut out)?;
    }
    let mut err = String::new();
    if let Some(mut e) = c.stderr.take() {
        e.read_to_string(&mut err)?;
    }
    let st = c.wait()?;
    let json = out.lines().filter(|l| *l != "ready").collect::<String>();
    serde_json::from_str(&json)
        .with_context(|| format!("{what} ended {st} without its result: {}", err.trim()))
}

/// One row: a subscriber, then a publisher, at `bytes`.
fn row(
    transport: PeerTransport,
    bytes: usize,
    cpu: usize,
    samples: u64,
    memcpy: f64,
) -> Result<PayloadRow> {
    let name = format!("minslip_payload_{}_{bytes}_", std::process::id());
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let pair = Pair {
        transport,
        bytes,
        name: &name,
        port,
        cpu,
        samples,
    };
    let mut sub = spawn(&pair, PeerRole::Sub, 72)?;
    // The subscriber says "ready" once it listens.
    let mut line = String::new();
    if let Some(o) = sub.stdout.take() {
        let mut r = BufReader::new(o);
        r.read_line(&mut line)?;
        sub.stdout = Some(r.into_inner());
    }
    if line.trim() != "ready" {
        let _ = sub.kill();
        let r = finish(sub, "subscriber");
        bail!("the {transport} subscriber did not start: {r:?}");
    }
    let publ = spawn(&pair, PeerRole::Pub, 71)?;
    let p = finish(publ, &format!("the {transport} publisher"));
    if p.is_err() {
        let _ = sub.kill();
    }
    let s = finish(sub, &format!("the {transport} subscriber"))?;
    let p = p?;
    minslip_transport::cleanup::remove_shm_files(&name);
    if transport == PeerTransport::ZenohShm {
        // zenoh leaves its peers' pool segments in /dev/shm after they exit.
        zenoh::shm::cleanup_orphaned_shm_segments();
    }
    let us = |i: usize| s.one_way_ns.get(i).copied().unwrap_or(0) as f64 / 1e3;
    let per = |c: f64, n: u64| if n > 0 { c * 1e6 / n as f64 } else { 0.0 };
    let (pc, sc) = (per(p.cpu_s, p.samples), per(s.cpu_s, s.samples));
    Ok(PayloadRow {
        transport: transport.to_string(),
        bytes,
        one_way_us: Percentiles {
            count: s.samples,
            p50: us(0),
            p90: us(1),
            p99: us(2),
            p999: us(3),
            p9999: us(4),
            max: us(5),
        },
        cpu_us_per_sample: pc + sc,
        publisher_cpu_us: pc,
        subscriber_cpu_us: sc,
        samples: s.samples,
        lost: s.lost,
        corrupt: s.corrupt,
        memcpy_us: bytes as f64 / (memcpy * 1e9) * 1e6,
    })
}

/// Runs every transport at every size on `cpu`, `samples` per row, writing the plot into
/// `dir`.
pub fn run(
    dir: &Path,
    cpu: usize,
    samples: u64,
    progress: &mut impl Write,
    rules: &Rules,
) -> Result<PayloadReport> {
    let memcpy = memcpy_gb_s();
    writeln!(progress, "payload: memcpy {memcpy:.1} GB/s")?;
    let mut rows = Vec::new();
    for bytes in SIZES {
        for &t in TRANSPORTS {
            writeln!(progress, "payload: {t} {bytes} B")?;
            rows.push(row(t, bytes, cpu, samples, memcpy)?);
        }
    }
    let svg = dir.join(SVG);
    plot(&svg, &rows, rules)?;
    Ok(PayloadReport {
        payload: rows,
        memcpy_gb_s: memcpy,
        payload_samples: samples,
        payload_rate_hz: RATE_HZ,
        payload_cpu: cpu,
        payload_svg: svg.display().to_string(),
    })
}

fn plot(path: &Path, rows: &[PayloadRow], rules: &Rules) -> Result<()> {
    crate::output::svg_file(path, (1000, 640), rules, |root| plot_on(root, rows))
}

fn plot_on(
    root: &plotters::prelude::DrawingArea<
        plotters::prelude::SVGBackend<'_>,
        plotters::coord::Shift,
    >,
    rows: &[PayloadRow],
) -> Result<()> {
    use plotters::prelude::*;
    let y = |r: &PayloadRow| r.one_way_us.p50.max(r.memcpy_us).max(0.01);
    let y_max = rows
        .iter()
        .map(|r| y(r).max(r.one_way_us.p99))
        .fold(1.0, f64::max)
        * 2.0;
    let y_min = rows
        .iter()
        .map(|r| r.one_way_us.p50.min(r.memcpy_us).max(0.001))
        .fold(f64::INFINITY, f64::min)
        / 2.0;
    let title = "one-way latency against sample size (p50, p99 dashed)";
    let mut chart = crate::output::log_log_chart(root, title)
        .build_cartesian_2d((32f64..8e6).log_scale(), (y_min..y_max).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("sample size (bytes)")
        .y_desc("latency (us)")
        .x_label_formatter(&|b| match *b {
            b if b >= 1e6 => format!("{:.0} MB", b / 1e6),
            b if b >= 1e3 => format!("{:.0} KB", b / 1e3),
            b => format!("{b:.0} B"),
        })
        .draw()?;
    let colors = [RED, BLUE, GREEN, MAGENTA];
    for (t, c) in TRANSPORTS.iter().zip(colors) {
        let pts = |f: fn(&PayloadRow) -> f64| -> Vec<(f64, f64)> {
            rows.iter()
                .filter(|r| r.transport == t.as_str())
                .map(|r| (r.bytes as f64, f(r).max(y_min)))
                .collect()
        };
        chart
            .draw_series(LineSeries::new(
                pts(|r| r.one_way_us.p50),
                c.stroke_width(2),
            ))?
            .label(format!("{t} p50"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2)));
        chart.draw_series(DashedLineSeries::new(
            pts(|r| r.one_way_us.p99),
            6,
            4,
            c.stroke_width(1),
        ))?;
    }
    let memcpy: Vec<(f64, f64)> = SIZES
        .iter()
        .filter_map(|b| rows.iter().find(|r| r.bytes == *b))
        .map(|r| (r.bytes as f64, r.memcpy_us.max(y_min)))
        .collect();
    chart
        .draw_series(LineSeries::new(memcpy, BLACK.stroke_width(1)))?
        .label("one memcpy")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.stroke_width(1)));
    crate::output::legend(&mut chart)
}
