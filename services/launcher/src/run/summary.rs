//! The human summary of a run (`minslip run` without `--json`).

use super::report::RunReport;
use crate::output::Percentiles;
use minslip_messages::Hop;
use std::io::Write;

fn row(w: &mut impl Write, name: &str, p: &Percentiles) -> std::io::Result<()> {
    writeln!(
        w,
        "  {name:<16} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9}",
        p.p50, p.p90, p.p99, p.p999, p.p9999, p.max, p.count
    )
}

fn leveling(w: &mut impl Write, r: &RunReport) -> std::io::Result<()> {
    writeln!(
        w,
        "leveling: final pitch {:.3} deg, roll {:.3} deg (command {:.3}, {:.3} from the {}); error {:.4} deg: {} (tolerance {:.2} deg)",
        r.final_pitch_deg,
        r.final_roll_deg,
        r.target_pitch_deg,
        r.target_roll_deg,
        r.target_source,
        r.final_attitude_error_deg,
        r.goal.status,
        r.goal.tolerance_deg
    )?;
    let feet = r.feet.iter().map(|f| {
        let (slip, path, predicted) = (f.slip_m, f.slip_path_m, f.predicted_slip_m);
        (f.index, f.name.as_str(), slip, path, predicted)
    });
    crate::output::write_feet(w, "  ", feet)?;
    if let Some(n) = r.internal_force_n_max {
        writeln!(w, "  peak internal force {n:.1} N")?;
    }
    Ok(())
}

fn latency(w: &mut impl Write, r: &RunReport) -> std::io::Result<()> {
    writeln!(
        w,
        "latency (us)         {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "p50", "p90", "p99", "p99.9", "p99.99", "max", "count"
    )?;
    row(w, "end-to-end", &r.figures.e2e_us)?;
    row(w, "chain (no wake)", &r.figures.chain_us)?;
    for h in Hop::ALL {
        if let Some(p) = r.hops.get(h.name()) {
            row(w, h.name(), p)?;
        }
    }
    row(w, "tick jitter", &r.jitter_us)
}

/// Where the chain's time goes: the chain against its parts, and each stage's parts.
fn chain_parts(w: &mut impl Write, r: &RunReport) -> std::io::Result<()> {
    let Some(c) = &r.chain_parts else {
        return Ok(());
    };
    writeln!(
        w,
        "chain: p50 {:.1} us against its parts' p50s summed {:.1} us (x {:.2}); mean {:.1} us = hops {:.1} + stages' receive to publish {:.1}",
        c.chain_p50_us,
        c.parts_p50_sum_us,
        c.chain_over_parts_p50,
        c.chain_mean_us,
        c.hops_mean_sum_us,
        c.stages_mean_sum_us
    )?;
    let parts = minslip_node::stage::StagePart::ALL;
    write!(w, "  {:<16}", "p50 (us)")?;
    for p in parts {
        write!(w, " {:>12}", p.name())?;
    }
    writeln!(w, " {:>12}", "recv_to_pub")?;
    for s in minslip_messages::ServiceId::CHAIN {
        let Some(by) = r.stage_parts_us.get(s.name()) else {
            continue;
        };
        write!(w, "  {:<16}", s.name())?;
        for p in parts {
            write!(w, " {:>12.2}", by.get(p.name()).map_or(f64::NAN, |x| x.p50))?;
        }
        let rp = r.recv_to_pub_us.get(s.name()).map_or(f64::NAN, |x| x.p50);
        writeln!(w, " {rp:>12.2}")?;
    }
    Ok(())
}

fn deadlines(w: &mut impl Write, r: &RunReport) -> std::io::Result<()> {
    let f = &r.figures;
    let accounted = f.on_time + f.deadline_misses;
    writeln!(
        w,
        "ticks {} (on time {}, deadline misses {}: {}), deadline {:.0} us, held ticks {}, lost samples {}",
        f.ticks,
        f.on_time,
        f.deadline_misses,
        if accounted == f.ticks {
            "all accounted"
        } else {
            "NOT all accounted"
        },
        f.deadline_us,
        f.held_ticks,
        f.lost_samples
    )?;
    if f.deadline_misses > 0 {
        writeln!(
            w,
            "  misses: {} wake-ups with a miss (a stall of N periods counts once); {} periods the tick itself overran, {} no actuator side ran (outage), {} woke over half the deadline late, {} the chain was late for",
            f.deadline_miss_events,
            f.overrun_misses,
            f.outage_misses,
            f.late_wake_misses,
            f.chain_misses()
        )?;
    }
    if let Some(fl) = &r.floor {
        writeln!(
            w,
            "floor ({}, {}, {} thread(s) every {:.0} us): p50 {:.1}, p99 {:.1}, p99.9 {:.1}, max {:.1} us; per thread {:.1} wake-ups > deadline (loop: {} miss events), {:.1} periods slept through (loop: {} misses, {} overrun)",
            fl.source,
            if r.windows.is_some() {
                "probe-on windows"
            } else {
                "same window"
            },
            fl.threads,
            fl.period_us,
            fl.wakeup_us.p50,
            fl.wakeup_us.p99,
            fl.wakeup_us.p999,
            fl.wakeup_us.max,
            fl.over_deadline_per_thread,
            f.deadline_miss_events,
            fl.missed_periods_per_thread,
            f.deadline_misses,
            f.overrun_misses
        )?;
        if let Some(h) = &fl.hop_us {
            let ratios: Vec<String> = Hop::CHAIN
                .iter()
                .filter_map(|hop| {
                    r.hop_over_floor_p50
                        .get(hop.name())
                        .map(|x| format!("{} {x:.2}", hop.name()))
                })
                .collect();
            writeln!(
                w,
                "wake-up floor (eventfd ping-pong on the loop's core, {}): p50 {:.1}, p99 {:.1}, max {:.1} us; hop p50 / floor p50: {}; chain p50 / (5 floors + computation) {}",
                if r.windows.is_some() {
                    "probe-on windows, beside their hops"
                } else {
                    "same window"
                },
                h.p50,
                h.p99,
                h.max,
                ratios.join(", "),
                r.chain_over_floor_p50
                    .map_or_else(|| "-".to_string(), |x| format!("{x:.2}"))
            )?;
        }
    }
    Ok(())
}

/// The probe-on and probe-off windows side by side.
fn windows(w: &mut impl Write, r: &RunReport) -> std::io::Result<()> {
    let Some(ws) = &r.windows else {
        return Ok(());
    };
    let (on, off) = (&ws.probes_on, &ws.probes_off);
    writeln!(
        w,
        "probe windows ({:.0} s each after a warm-up window, the first {:.2} s of each not counted; {} ticks in neither):",
        ws.window_s, ws.switch_s, ws.unmeasured_ticks
    )?;
    writeln!(
        w,
        "  {:<18} {:>23} {:>23}",
        "p50 / p99 (us)", "probes on", "probes off"
    )?;
    let pair = |p: &Percentiles| format!("{:.1} / {:.1}", p.p50, p.p99);
    let mut line = |name: &str, a: String, b: String| writeln!(w, "  {name:<18} {a:>23} {b:>23}");
    line("windows", on.windows.to_string(), off.windows.to_string())?;
    line(
        "ticks",
        on.figures.ticks.to_string(),
        off.figures.ticks.to_string(),
    )?;
    line(
        "end-to-end",
        pair(&on.figures.e2e_us),
        pair(&off.figures.e2e_us),
    )?;
    line(
        "chain (no wake)",
        pair(&on.figures.chain_us),
        pair(&off.figures.chain_us),
    )?;
    for h in Hop::CHAIN {
        let get = |f: &super::windows::WindowFigures| {
            f.hops.get(h.name()).map_or_else(|| "-".into(), pair)
        };
        line(h.name(), get(on), get(off))?;
    }
    line("tick jitter", pair(&on.jitter_us), pair(&off.jitter_us))?;
    line(
        "deadline misses",
        on.figures.deadline_misses.to_string(),
        off.figures.deadline_misses.to_string(),
    )?;
    line(
        "  of them chain's",
        on.figures.chain_misses().to_string(),
        off.figures.chain_misses().to_string(),
    )
}

fn supervision(w: &mut impl Write, r: &RunReport) -> std::io::Result<()> {
    let sv = &r.supervision;
    if sv.events.is_empty() && sv.stalls == 0 {
        return Ok(());
    }
    writeln!(
        w,
        "supervision: restart {}, heartbeat timeout {:.0} ms, {} launcher stall(s) (longest {:.0} ms, not counted against heartbeats)",
        sv.restart, sv.heartbeat_timeout_ms, sv.stalls, sv.stall_max_ms
    )?;
    for e in &sv.events {
        writeln!(
            w,
            "  {:>7.3} s  {:<18} {:<14} {}",
            e.at_s, e.service, e.event, e.detail
        )?;
    }
    Ok(())
}

/// Prints the human summary of a run.
pub fn summary(w: &mut impl Write, r: &RunReport) -> std::io::Result<()> {
    writeln!(
        w,
        "minslip run: rig {}, scenario {}, {:.1} s at {} Hz, transport {}{}",
        r.rig,
        r.scenario,
        r.duration_s,
        r.rate_hz,
        r.transport,
        if r.interrupted { " (interrupted)" } else { "" }
    )?;
    writeln!(w)?;
    if !r.started {
        // Refused or failed before the first tick: no figures, only why and the report.
        if let Some(f) = &r.failure {
            writeln!(w, "FAILED: {f}")?;
        }
        return match &r.report_error {
            Some(e) => writeln!(w, "report: NOT WRITTEN: {e}"),
            None => writeln!(w, "report: {}", r.files.report_json),
        };
    }
    leveling(w, r)?;
    if let Some(walk) = &r.walk {
        walk.summary(w)?;
    } else if let Some(t) = &r.tip_over {
        writeln!(w, "TIPPED OVER: {t}")?;
    }
    writeln!(w)?;
    latency(w, r)?;
    chain_parts(w, r)?;
    writeln!(w)?;
    deadlines(w, r)?;
    windows(w, r)?;
    if let Some(m) = &r.terrain_map {
        m.summary(w)?;
    }
    if let Some(m) = &r.memory {
        m.summary(w)?;
    }
    if let Some(share) = r.loop_cpu_share {
        let per: Vec<String> = r
            .cpu_per_tick_us
            .iter()
            .filter_map(|(s, us)| Some(format!("{s} {:.1}", (*us)?)))
            .collect();
        writeln!(
            w,
            "CPU per tick after warm-up, us: {}; the loop's services {:.1} % of one core",
            per.join(", "),
            100.0 * share
        )?;
    }
    supervision(w, r)?;
    for (svc, cpus) in &r.cpus {
        writeln!(
            w,
            "  {svc:<18} cpus {cpus:?} sched {} prio {} allocs/tick {} page faults in the loop {}",
            r.sched.get(svc).map_or("", String::as_str),
            r.priority.get(svc).copied().unwrap_or(0),
            r.allocs_per_tick
                .get(svc)
                .copied()
                .flatten()
                .map_or_else(|| "-".to_string(), |a| format!("{a:.3}")),
            r.page_faults_in_loop
                .get(svc)
                .copied()
                .flatten()
                .map_or_else(|| "-".to_string(), |n| n.to_string())
        )?;
    }
    for wn in &r.warnings {
        writeln!(w, "  warning: {wn}")?;
    }
    for n in &r.notes {
        writeln!(w, "  note: {n}")?;
    }
    if let Some(f) = &r.failure {
        writeln!(w, "FAILED: {f}")?;
    }
    match &r.report_error {
        Some(e) => writeln!(w, "report: NOT WRITTEN: {e}")?,
        None => {
            let plot = if r.files.plot_svg.is_empty() {
                "no plot".to_string()
            } else {
                format!("plot {}", r.files.plot_svg)
            };
            writeln!(
                w,
                "report: {} ({plot}, {} .hgrm files)",
                r.files.report_json,
                r.files.hgrm.len()
            )?;
        }
    }
    if let Some(l) = &r.files.log {
        let account = r.recording.as_ref().map_or(String::new(), |a| {
            let short = a.topics.values().filter(|t| t.dropped > 0).count();
            let whole = match a.verified {
                Some(true) => "read back whole",
                Some(false) => "DAMAGED",
                None => "not read back",
            };
            format!(
                ", {:.1} MB at {:.2} MB/s, {}, {}",
                a.bytes as f64 / 1e6,
                a.bytes_per_s / 1e6,
                if short == 0 {
                    "every published sample recorded".to_string()
                } else {
                    format!("{short} topic(s) short: see the warnings")
                },
                whole
            )
        });
        writeln!(
            w,
            "log: {l} ({} records{account}; `minslip replay {l}` checks it)",
            r.records
        )?;
    }
    for p in [&r.files.attitude_svg, &r.files.slip_svg]
        .into_iter()
        .flatten()
    {
        writeln!(w, "picture: {p}")?;
    }
    if let Some(m) = &r.files.mcap {
        writeln!(w, "mcap: {m} (open it in Foxglove)")?;
    }
    if let Some(h) = &r.files.hlog {
        writeln!(w, "latency over time: {h} (HdrHistogram interval log)")?;
    }
    if let Some(v) = &r.foxglove {
        let sent: u64 = v.messages.values().sum();
        writeln!(
            w,
            "foxglove: served {} ({} messages, at most {} clients)",
            v.url, sent, v.clients_max
        )?;
    }
    Ok(())
}
