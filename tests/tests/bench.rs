//! `minslip bench --quick` end to end: the report is complete and self-consistent (every
//! configuration present, counts add up). Not that it is fast: timings are not asserted.

use anyhow::{Context, Result, ensure};
use minslip_tests::{CHAIN_HOPS, json, minslip, num, ok_within, scratch};
use serde_json::Value;
use std::process::Command;
use std::time::Duration;

/// One benchmark at a time: two would load each other's cores (a FIFO payload peer can keep a
/// configuration's stage from beating its heartbeat, which the group then restarts).
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// `minslip bench ARGS --report-dir DIR`, which must succeed within `limit_s`.
fn bench(args: &[&str], dir: &std::path::Path, limit_s: u64) -> Result<std::process::Output> {
    let _alone = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    ok_within(
        Command::new(minslip()?)
            .arg("bench")
            .args(args)
            .arg("--report-dir")
            .arg(dir),
        Duration::from_secs(limit_s),
    )
}

#[test]
fn quick_bench_report_is_complete_and_consistent() -> Result<()> {
    let dir = scratch("bench")?;
    let out = bench(&["--quick", "--duration-s", "1"], &dir, 900)?;
    let table = String::from_utf8_lossy(&out.stdout);
    let r = json(&dir.join("bench.json"))?;
    let configs = r["configs"].as_array().context("configs")?;
    // 2 transports x 3 placements x 2 schedulers x 2 loads, iceoryx2's own service type on
    // one core (idle, hog), plus 500 Hz, 2 kHz and 16 legs.
    ensure!(configs.len() == 29, "{} configurations", configs.len());
    ensure!(
        r["cpu_model"].as_str().is_some_and(|m| !m.is_empty()),
        "no cpu model"
    );
    let mut names = std::collections::BTreeSet::new();
    for c in configs {
        let name = check_config(c, &r, &table)?;
        ensure!(names.insert(name.clone()), "duplicate {name}");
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
        "iceoryx2-socket/one-core/fifo/idle/1000hz/8legs",
        "iceoryx2-socket/one-core/fifo/hog/1000hz/8legs",
        "iceoryx2/one-core/fifo/idle/500hz/8legs",
        "iceoryx2/one-core/fifo/idle/2000hz/8legs",
        "iceoryx2/one-core/fifo/idle/1000hz/16legs",
    ] {
        ensure!(names.contains(extra), "missing {extra}");
    }
    let ratios = r["ratios"].as_array().context("ratios")?;
    ensure!(ratios.len() == 12, "{} ratios", ratios.len());
    for q in ratios {
        for (ratio, a, b) in [
            ("/uds_over_iceoryx2", "/uds_p99_us", "/iceoryx2_p99_us"),
            ("/p50_uds_over_iceoryx2", "/uds_p50_us", "/iceoryx2_p50_us"),
        ] {
            let want = num(q, a)? / num(q, b)?;
            ensure!(
                (num(q, ratio)? - want).abs() <= 1e-9 * want.abs().max(1.0),
                "ratio inconsistent: {q}"
            );
        }
    }
    ensure!(num(&r, "/ratio_medians/e2e_p50")? > 0.0, "no medians");
    ensure!(std::path::Path::new(r["plot_svg"].as_str().context("plot")?).exists());
    Ok(())
}

/// One configuration's figures: present, and consistent with each other and the report's.
fn check_config(c: &Value, r: &Value, table: &str) -> Result<String> {
    let name = c["name"].as_str().context("name")?;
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
        threads == num(r, "/cpus")?,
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
    // The wake-up floor beside it, and every hop's ratio to it; the chain's.
    let wake = num(c, "/floor/hop_us/p50")?;
    ensure!(
        wake > 0.0 && num(c, "/floor/hop_us/count")? > 0.0,
        "{name}: no wake-up floor"
    );
    for hop in CHAIN_HOPS {
        let ratio = num(c, &format!("/hop_over_floor_p50/{hop}"))?;
        ensure!(
            ratio > 0.0 && ratio.is_finite(),
            "{name}: {hop} ratio {ratio}"
        );
    }
    ensure!(
        num(c, "/chain_over_floor_p50")? > 0.0,
        "{name}: no chain ratio"
    );
    // Both kinds of window, their ticks a part of the run's with the warm-up and the
    // switches (five windows in a run under five seconds: two of each kind).
    let w = &c["windows"];
    let mut measured = 0.0;
    for kind in ["probes_on", "probes_off"] {
        let k = &w[kind];
        let ticks = num(k, "/ticks")?;
        ensure!(
            num(k, "/windows")? == 2.0 && ticks > 0.0 && num(k, "/e2e_us/count")? > 0.0,
            "{name}: {kind} {k}"
        );
        ensure!(num(k, "/on_time")? + num(k, "/deadline_misses")? == ticks);
        measured += ticks;
    }
    ensure!(
        measured + num(w, "/unmeasured_ticks")? == ticks,
        "{name}: windows' ticks do not add up: {w}"
    );
    ensure!(
        table.contains("probe windows: on | off"),
        "no windows table"
    );
    // Allocations were counted in every service.
    let allocs = c["allocs_per_tick"]
        .as_object()
        .context("allocs_per_tick")?;
    ensure!(
        allocs.len() == 5 && allocs.values().all(|v| v.is_number()),
        "{name}: {allocs:?}"
    );
    let hgrm = c["hgrm"].as_str().context("hgrm")?;
    ensure!(std::path::Path::new(hgrm).exists(), "{hgrm} missing");
    Ok(name.to_string())
}

#[test]
fn payload_bench_moves_every_size_whole_on_every_transport() -> Result<()> {
    let dir = scratch("bench-payload")?;
    let before: Vec<String> = std::fs::read_dir("/dev/shm")?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    let out = bench(&["--payload", "--quick", "--json"], &dir, 600)?;
    let r: Value = serde_json::from_slice(&out.stdout)?;
    // The bench report's other keys stay.
    for k in [
        "rig",
        "cpu_model",
        "kernel",
        "configs",
        "ratios",
        "report_json",
    ] {
        ensure!(r.get(k).is_some(), "no {k}");
    }
    let rows = r["payload"].as_array().context("payload")?;
    ensure!(rows.len() == 24, "{} rows", rows.len());
    let memcpy = num(&r, "/memcpy_gb_s")?;
    ensure!(memcpy > 0.0, "memcpy {memcpy}");
    for t in ["iceoryx2", "uds", "zenoh", "zenoh-shm"] {
        for bytes in [64u64, 1024, 16384, 262_144, 1_048_576, 4_194_304] {
            let row = rows
                .iter()
                .find(|x| x["transport"] == t && x["bytes"] == bytes)
                .with_context(|| format!("no {t} {bytes}"))?;
            let what = format!("{t} {bytes} B: {row}");
            // Every sample arrived, whole, and was timed.
            ensure!(row["samples"] == 100 && row["lost"] == 0, "{what}");
            ensure!(row["corrupt"] == 0, "{what}");
            ensure!(num(row, "/one_way_us/count")? == 100.0, "{what}");
            let (p50, p99, max) = (
                num(row, "/one_way_us/p50")?,
                num(row, "/one_way_us/p99")?,
                num(row, "/one_way_us/max")?,
            );
            ensure!(0.0 < p50 && p50 <= p99 && p99 <= max, "{what}");
            ensure!(num(row, "/cpu_us_per_sample")? > 0.0, "{what}");
            let copy = num(row, "/memcpy_us")?;
            ensure!(
                (copy - bytes as f64 / (memcpy * 1e3)).abs() < 1e-6 * copy.max(1.0),
                "{what}"
            );
        }
    }
    let svg = r["payload_svg"].as_str().context("payload_svg")?;
    ensure!(std::fs::read_to_string(svg)?.contains("iceoryx2 p50"));
    // Nothing of the pairs stays in shared memory (zenoh's pools included).
    ensure!(minslip_tests::shm_left("minslip_payload_").is_empty());
    let zenoh_left: Vec<String> = std::fs::read_dir("/dev/shm")?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".zenoh"))
        .filter(|n| before.iter().all(|b| b != n))
        .collect();
    ensure!(zenoh_left.is_empty(), "zenoh left {zenoh_left:?}");
    Ok(())
}
