//! The bench's table: one row per configuration beside its floors, then iceoryx2 against UDS.

use super::BenchReport;
use std::io::Write;

fn opt(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_string(), |v| format!("{v:.2}"))
}

/// Prints the bench table.
pub fn table(w: &mut impl Write, r: &BenchReport) -> std::io::Result<()> {
    writeln!(
        w,
        "minslip bench: rig {}, {} s per configuration, {} CPUs ({}), kernel {}",
        r.rig, r.duration_s, r.cpus, r.cpu_model, r.kernel
    )?;
    if r.configs.is_empty() {
        if let Some(p) = &r.payload {
            payload(w, p)?;
        }
        return writeln!(w, "report: {}", r.report_json);
    }
    writeln!(
        w,
        "{:<48} {:>7} {:>8} {:>9} {:>9} {:>6} {:>7} {:>6} {:>6} {:>8} {:>6} {:>7} {:>5} {:>7} {:>6} {:>6}",
        "configuration",
        "p50",
        "p99",
        "p99.9",
        "max",
        "misses",
        "overrun",
        "chain",
        "events",
        "flrP/thr",
        "floor>",
        "flr>/thr",
        "lost",
        "wake50",
        "hop/wk",
        "chn/wk"
    )?;
    for c in &r.configs {
        let f = &c.figures;
        let worst_hop = c
            .hop_over_floor_p50
            .values()
            .copied()
            .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))));
        writeln!(
            w,
            "{:<48} {:>7.1} {:>8.1} {:>9.1} {:>9.1} {:>6} {:>7} {:>6} {:>6} {:>8.1} {:>6} {:>7.1} {:>5} {:>7.1} {:>6} {:>6}",
            c.config.name,
            f.e2e_us.p50,
            f.e2e_us.p99,
            f.e2e_us.p999,
            f.e2e_us.max,
            f.deadline_misses,
            f.overrun_misses,
            f.chain_misses(),
            f.deadline_miss_events,
            c.floor.missed_periods_per_thread,
            c.floor.over_deadline,
            c.floor.over_deadline_per_thread,
            f.lost_samples,
            c.floor.hop_us.map_or(f64::NAN, |h| h.p50),
            opt(worst_hop),
            opt(c.chain_over_floor_p50)
        )?;
    }
    windows(w, r)?;
    if let Some(p) = &r.payload {
        payload(w, p)?;
    }
    writeln!(w)?;
    writeln!(
        w,
        "{:<32} {:>10} {:>10} {:>8} {:>10} {:>10} {:>8} {:>10}",
        "iceoryx2 vs uds (1 kHz)",
        "iox p50",
        "uds p50",
        "p50 x",
        "iox p99",
        "uds p99",
        "p99 x",
        "chain p50x"
    )?;
    for q in &r.ratios {
        writeln!(
            w,
            "{:<32} {:>10.1} {:>10.1} {:>8.2} {:>10.1} {:>10.1} {:>8.2} {:>10.2}",
            q.config,
            q.iceoryx2_p50_us,
            q.uds_p50_us,
            q.p50_uds_over_iceoryx2,
            q.iceoryx2_p99_us,
            q.uds_p99_us,
            q.uds_over_iceoryx2,
            q.chain_p50_uds_over_iceoryx2
        )?;
    }
    let m = &r.ratio_medians;
    writeln!(
        w,
        "medians over the configurations: e2e p50 {:.2} x, e2e p99 {:.2} x, chain p50 {:.2} x lower with iceoryx2",
        m.e2e_p50, m.e2e_p99, m.chain_p50
    )?;
    writeln!(
        w,
        "latency in us. Periods: misses = the loop's deadline misses, overrun = those the tick itself slept through, chain = those the chain itself was late for, flrP/thr = periods one floor-probe thread slept through. Wake-ups: events = the loop's wake-ups with a miss (a stall of N periods counts once), floor> = the probe's wake-ups later than the deadline (all threads), flr>/thr = per thread. wake50 = one wake-up between two processes (p50), hop/wk = the worst hop's p50 over it, chn/wk = the chain's p50 over five wake-ups and the computation. The floors are measured in the probe-on windows, and the ratios set them beside those windows' figures; p50 to max and the misses are the whole run's."
    )?;
    writeln!(w, "report: {} (plot {})", r.report_json, r.plot_svg)?;
    Ok(())
}

/// Every configuration's probe-on and probe-off windows side by side.
fn windows(w: &mut impl Write, r: &BenchReport) -> std::io::Result<()> {
    writeln!(w)?;
    writeln!(
        w,
        "{:<48} {:>15} {:>17} {:>15} {:>17} {:>13} {:>11} {:>13}",
        "probe windows: on | off",
        "e2e p50",
        "e2e p99",
        "chain p50",
        "chain p99",
        "jitter p50",
        "misses",
        "ticks"
    )?;
    let pair = |a: f64, b: f64| format!("{a:.1} | {b:.1}");
    for c in &r.configs {
        let Some(ws) = &c.windows else { continue };
        let (on, off) = (&ws.probes_on.figures, &ws.probes_off.figures);
        writeln!(
            w,
            "{:<48} {:>15} {:>17} {:>15} {:>17} {:>13} {:>11} {:>13}",
            c.config.name,
            pair(on.e2e_us.p50, off.e2e_us.p50),
            pair(on.e2e_us.p99, off.e2e_us.p99),
            pair(on.chain_us.p50, off.chain_us.p50),
            pair(on.chain_us.p99, off.chain_us.p99),
            pair(ws.probes_on.jitter_us.p50, ws.probes_off.jitter_us.p50),
            format!("{} | {}", on.deadline_misses, off.deadline_misses),
            format!("{} | {}", on.ticks, off.ticks),
        )?;
    }
    writeln!(
        w,
        "the same runs split by window: the floor probes run in every other {} s window and sleep in the others (what a plain run gets); the first window and each window's first 0.1 s are in neither.",
        r.configs
            .iter()
            .find_map(|c| c.windows.as_ref())
            .map_or(1.0, |ws| ws.window_s)
    )
}

/// The payload benchmark's table: one-way latency per size and transport, beside memcpy.
fn payload(w: &mut impl Write, p: &super::payload::PayloadReport) -> std::io::Result<()> {
    writeln!(w)?;
    writeln!(
        w,
        "payload: one publisher and one subscriber on CPU {}, {} samples at {} Hz per row; memcpy {:.1} GB/s",
        p.payload_cpu, p.payload_samples, p.payload_rate_hz, p.memcpy_gb_s
    )?;
    writeln!(
        w,
        "{:<10} {:>9} {:>10} {:>10} {:>10} {:>10} {:>10} {:>6} {:>7}",
        "transport", "bytes", "p50", "p99", "max", "cpu/smp", "memcpy", "lost", "corrupt"
    )?;
    for r in &p.payload {
        writeln!(
            w,
            "{:<10} {:>9} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>10.2} {:>6} {:>7}",
            r.transport,
            r.bytes,
            r.one_way_us.p50,
            r.one_way_us.p99,
            r.one_way_us.max,
            r.cpu_us_per_sample,
            r.memcpy_us,
            r.lost,
            r.corrupt
        )?;
    }
    writeln!(
        w,
        "one-way latency and CPU time (publisher + subscriber) per sample in us; memcpy = one copy of the sample at the measured bandwidth. Plot: {}",
        p.payload_svg
    )
}
