//! `minslip bench --quick` end to end: the report is complete and self-consistent (every
//! configuration present, counts add up). Not that it is fast: timings are not asserted.

use anyhow::{Context, Result, ensure};
use minslip_tests::{json, minslip, num, output_within, scratch};
use std::process::Command;
use std::time::Duration;

#[test]
fn quick_bench_report_is_complete_and_consistent() -> Result<()> {
    let dir = scratch("bench")?;
    let out = output_within(
        Command::new(minslip()?)
            .args(["bench", "--quick", "--duration-s", "1", "--report-dir"])
            .arg(&dir),
        Duration::from_secs(900),
    )?;
    ensure!(
        out.status.success(),
        "bench failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8_lossy(&out.stdout);
    let r = json(&dir.join("bench.json"))?;
    let configs = r["configs"].as_array().context("configs")?;
    // 2 transports x 3 placements x 2 schedulers x 2 loads, plus 500 Hz, 2 kHz and 16 legs.
    ensure!(configs.len() == 27, "{} configurations", configs.len());
    let mut names = std::collections::BTreeSet::new();
    for c in configs {
        let name = c["name"].as_str().context("name")?;
        ensure!(names.insert(name.to_string()), "duplicate {name}");
        ensure!(table.contains(name), "table lacks {name}");
        let ticks = num(c, "/ticks")?;
        ensure!(ticks > 0.0, "{name}: no ticks");
        ensure!(
            num(c, "/on_time")? + num(c, "/deadline_misses")? == ticks,
            "{name}: ticks do not add up"
        );
        ensure!(
            num(c, "/held_ticks")? >= num(c, "/deadline_misses")?,
            "{name}: misses not held"
        );
        ensure!(
            num(c, "/e2e_us/count")? > 0.0 && num(c, "/floor/wakeup_us/count")? > 0.0,
            "{name}: empty histograms"
        );
        ensure!(
            num(c, "/e2e_us/p50")? <= num(c, "/e2e_us/p99")?
                && num(c, "/e2e_us/p99")? <= num(c, "/e2e_us/max")?,
            "{name}: percentiles out of order"
        );
        // The miss breakdown: overruns and events are parts of the misses; any miss is in an
        // event, and an event holds at least one miss.
        let (misses, overrun, events) = (
            num(c, "/deadline_misses")?,
            num(c, "/overrun_misses")?,
            num(c, "/deadline_miss_events")?,
        );
        ensure!(
            overrun <= misses && events <= misses && (misses == 0.0) == (events == 0.0),
            "{name}: misses {misses}, overrun {overrun}, events {events}"
        );
        // The floor: one thread per CPU at the loop's period; per-thread figures are the
        // totals shared out.
        let threads = num(c, "/floor/threads")?;
        ensure!(
            threads == num(&r, "/cpus")?,
            "{name}: {threads} floor threads"
        );
        ensure!(
            (num(c, "/floor/period_us")? - 1e6 / num(c, "/rate_hz")?).abs() < 1e-6,
            "{name}: floor period differs from the loop's"
        );
        for (total, per) in [
            ("/floor/over_deadline", "/floor/over_deadline_per_thread"),
            ("/floor/missed_periods", "/floor/missed_periods_per_thread"),
        ] {
            ensure!(
                (num(c, total)? - num(c, per)? * threads).abs() < 1e-6,
                "{name}: {per} is not {total} per thread"
            );
        }
        let hgrm = c["hgrm"].as_str().context("hgrm")?;
        ensure!(std::path::Path::new(hgrm).exists(), "{hgrm} missing");
    }
    for t in ["iceoryx2", "uds"] {
        for p in ["one-core", "emulator-own-core", "free"] {
            for s in ["fifo", "other"] {
                for l in ["idle", "hog"] {
                    let n = format!("{t}/{p}/{s}/{l}/1000hz/8legs");
                    ensure!(names.contains(&n), "missing {n}");
                }
            }
        }
    }
    for extra in [
        "iceoryx2/one-core/fifo/idle/500hz/8legs",
        "iceoryx2/one-core/fifo/idle/2000hz/8legs",
        "iceoryx2/one-core/fifo/idle/1000hz/16legs",
    ] {
        ensure!(names.contains(extra), "missing {extra}");
    }
    let ratios = r["ratios"].as_array().context("ratios")?;
    ensure!(ratios.len() == 12, "{} ratios", ratios.len());
    for q in ratios {
        let want = num(q, "/uds_p99_us")? / num(q, "/iceoryx2_p99_us")?;
        ensure!(
            (num(q, "/uds_over_iceoryx2")? - want).abs() <= 1e-9 * want.abs().max(1.0),
            "ratio inconsistent: {q}"
        );
    }
    ensure!(std::path::Path::new(r["plot_svg"].as_str().context("plot")?).exists());
    Ok(())
}
