//! The real five-process group, end to end: what a run must show.

use anyhow::{Context, Result, ensure};
use minslip_tests::{
    CHAIN_HOPS, json, minslip, minslip_run, num, output_within_pid, run_report, scratch, shm_left,
    spawn_group,
};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn run_group(name: &str, args: &[&str]) -> Result<serde_json::Value> {
    let dir = scratch(name)?;
    let dir_s = dir.to_string_lossy().into_owned();
    let mut all = vec!["run", "--report-dir", &dir_s];
    all.extend_from_slice(args);
    // Also checks the run succeeded and left no shared memory.
    let r = run_report(Command::new(minslip()?).args(&all), &dir)?;
    // Every tick accounted: each is on time or a deadline miss.
    let ticks = num(&r, "/ticks")?;
    ensure!(ticks > 0.0, "no ticks");
    ensure!(
        num(&r, "/on_time")? + num(&r, "/deadline_misses")? == ticks,
        "ticks not accounted: {r}"
    );
    ensure!(
        num(&r, "/lost_samples")? == 0.0,
        "lost samples: {}",
        r["lost_samples"]
    );
    for key in ["e2e_us", "chain_us", "jitter_us"] {
        ensure!(num(&r, &format!("/{key}/count"))? > 0.0, "{key} empty");
    }
    for hop in CHAIN_HOPS {
        ensure!(
            num(&r, &format!("/hops/{hop}/p50"))? > 0.0,
            "hop {hop} empty"
        );
    }
    // Where the chain's time goes: every chain stage's parts over every sample it handled
    // (as many as its busy time's), its receive-to-publish time in the chain's samples; and
    // the parts tile the chain, so the means add up (to the histograms' precision).
    let chain_count = num(&r, "/chain_us/count")?;
    for stage in [
        "sensor-ingest",
        "foot-estimator",
        "msza-solver",
        "trajectory",
    ] {
        let busy = num(&r, &format!("/busy_us/{stage}/count"))?;
        for part in [
            "wake_to_recv",
            "compute",
            "loan",
            "write",
            "send_notify",
            "stats",
        ] {
            let n = num(&r, &format!("/stage_parts_us/{stage}/{part}/count"))?;
            ensure!(n == busy, "{stage} {part}: {n} samples, busy {busy}");
        }
        let n = num(&r, &format!("/recv_to_pub_us/{stage}/count"))?;
        ensure!(
            n == chain_count,
            "{stage} recv_to_pub: {n} of {chain_count}"
        );
    }
    let c = &r["chain_parts"];
    let (mean, hops, stages) = (
        num(c, "/chain_mean_us")?,
        num(c, "/hops_mean_sum_us")?,
        num(c, "/stages_mean_sum_us")?,
    );
    ensure!(
        (mean - hops - stages).abs() <= 0.01 * mean,
        "the chain's mean {mean} us is not its parts' {hops} + {stages}"
    );
    ensure!(
        num(c, "/chain_p50_us")? == num(&r, "/chain_us/p50")?,
        "chain_parts' p50 is not chain_us's: {c}"
    );
    // CPU per tick: every loop service counted it, each within one core's period, and the
    // loop's share of its core is their sum over the period.
    let period_us = 1e6 / num(&r, "/rate_hz")?;
    let per = r["cpu_per_tick_us"]
        .as_object()
        .context("cpu_per_tick_us")?;
    let mut loop_us = 0.0;
    for svc in [
        "actuator-emulator",
        "sensor-ingest",
        "foot-estimator",
        "msza-solver",
        "trajectory",
    ] {
        let us = per.get(svc).and_then(serde_json::Value::as_f64);
        let us = us.with_context(|| format!("no CPU per tick for {svc}: {per:?}"))?;
        ensure!(
            us > 0.0 && us < period_us,
            "{svc}: {us} us of CPU per {period_us} us tick"
        );
        loop_us += us;
    }
    let share = num(&r, "/loop_cpu_share")?;
    ensure!(
        share > 0.0 && share < 1.0 && (share - loop_us / period_us).abs() < 1e-6,
        "loop_cpu_share {share} against {loop_us} us per {period_us} us"
    );
    for f in ["report_json", "plot_svg"] {
        let p = r["files"][f].as_str().context("file path")?;
        ensure!(std::path::Path::new(p).exists(), "{p} missing");
    }
    ensure!(
        // e2e, chain, 5 hops, jitter; and the floor with --floor.
        r["files"]["hgrm"]
            .as_array()
            .is_some_and(|a| a.len() == 8 + usize::from(r.get("floor").is_some())),
        "hgrm files"
    );
    Ok(r)
}

#[test]
fn default_rig_levels_from_its_initial_tilt() -> Result<()> {
    let r = run_group("default", &["--duration-s", "5", "--floor"])?;
    ensure!(r["rig"] == "dante" && r["scenario"] == "level-then-tilt");
    let err = num(&r, "/final_attitude_error_deg")?;
    ensure!(err < 0.1, "final attitude error {err} deg");
    // `--floor`: the probe ran in the loop's window, one thread per CPU at the loop's period,
    // and its histogram is among the files.
    let f = &r["floor"];
    let cpus = std::thread::available_parallelism()?.get() as f64;
    ensure!(num(f, "/threads")? == cpus, "floor threads: {f}");
    ensure!(num(f, "/period_us")? == 1000.0, "floor period: {f}");
    // The probes ran in the probe-on windows alone (seconds 1-2 and 3-4 of five): every
    // period of every probe thread in them is a wake-up or one it slept through (exactly for
    // the built-in probe; to within the periods cyclictest's threads take to start).
    let periods = num(f, "/wakeup_us/count")? + num(f, "/missed_periods")?;
    ensure!(
        (periods - 2000.0 * cpus).abs() <= 100.0 * cpus,
        "floor accounted {periods} periods of {}: {f}",
        2000.0 * cpus
    );
    check_windows(&r)?;
    let hgrm = r["files"]["hgrm"].as_array().context("hgrm")?;
    ensure!(
        hgrm.iter()
            .any(|h| h.as_str().is_some_and(|h| h.ends_with("floor.hgrm"))),
        "no floor.hgrm"
    );
    Ok(())
}

/// A five-second `--floor` run's windows: a warm-up second, then probe-on and probe-off
/// seconds in turn, each kind's ticks those seconds' less their first tenth, both kinds with
/// their figures, the counts adding up to the run's; and the interval log's intervals tagged
/// with the kind of their ticks, in the same order in time.
fn check_windows(r: &serde_json::Value) -> Result<()> {
    let w = &r["windows"];
    ensure!(
        num(w, "/window_s")? == 1.0 && num(w, "/switch_s")? == 0.1,
        "{w}"
    );
    let (on, off) = (&w["probes_on"], &w["probes_off"]);
    for k in [on, off] {
        ensure!(num(k, "/windows")? == 2.0, "windows: {k}");
        let ticks = num(k, "/ticks")?;
        ensure!((ticks - 1800.0).abs() <= 2.0, "ticks {ticks}: {k}");
        ensure!(num(k, "/on_time")? + num(k, "/deadline_misses")? == ticks);
        // Every tick woke (its lateness), less those it slept through; setpoints came for
        // every tick but those missed (late ones count too).
        let (misses, overran) = (num(k, "/deadline_misses")?, num(k, "/overrun_misses")?);
        let jitter = num(k, "/jitter_us/count")?;
        ensure!(
            jitter <= ticks + 2.0 && jitter + overran + 2.0 >= ticks,
            "{jitter} wake-ups: {k}"
        );
        for h in ["/e2e_us", "/chain_us", "/hops/setpoints"] {
            let count = num(k, &format!("{h}/count"))?;
            ensure!(
                count <= ticks + 2.0 && count + misses + 2.0 >= ticks,
                "{h} count {count}: {k}"
            );
            ensure!(num(k, &format!("{h}/p50"))? <= num(k, &format!("{h}/p99"))?);
        }
        // The chain is a part of end to end.
        ensure!(num(k, "/chain_us/p50")? < num(k, "/e2e_us/p50")?, "{k}");
    }
    let measured = num(on, "/ticks")? + num(off, "/ticks")?;
    ensure!(
        measured + num(w, "/unmeasured_ticks")? == num(r, "/ticks")?,
        "windows' ticks do not add up: {w}"
    );
    // The ratios to the floor are the probe-on windows'.
    ensure!(r["hop_over_floor_p50"] == on["hop_over_floor_p50"], "{r}");
    ensure!(on.get("hop_over_floor_p50").is_some() && off.get("hop_over_floor_p50").is_none());
    // The interval log: every e2e interval tagged by kind, the kinds in the windows' order.
    let hlog = std::fs::read_to_string(r["files"]["hlog"].as_str().context("hlog")?)?;
    let mut kinds: Vec<(f64, String)> = hlog
        .lines()
        .filter_map(|l| {
            let rest = l.strip_prefix("Tag=e2e.")?;
            let mut f = rest.split(',');
            let kind = f.next()?.to_string();
            Some((f.next()?.parse().ok()?, kind))
        })
        .collect();
    ensure!(
        !hlog.lines().any(|l| l.starts_with("Tag=e2e,")),
        "an untagged interval"
    );
    kinds.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (t, kind) in &kinds {
        // Each interval starts inside the window of its kind (its start, s from tick 0).
        let (second, into) = (t.floor(), t - t.floor());
        let want = match (second as u64, into < 0.0995) {
            (0, _) => "warmup",
            (5.., _) => "after",
            (_, true) => "switch",
            (s, false) if s % 2 == 1 => "probes_on",
            _ => "probes_off",
        };
        ensure!(kind == want, "interval at {t} s tagged {kind}, not {want}");
    }
    for want in ["warmup", "switch", "probes_on", "probes_off"] {
        ensure!(kinds.iter().any(|(_, k)| k == want), "no {want} interval");
    }
    Ok(())
}

#[test]
fn planar2_table1_maneuver_slips_as_predicted() -> Result<()> {
    let r = run_group(
        "planar2",
        &[
            "--rig",
            "planar2",
            "--scenario",
            "table1",
            "--duration-s",
            "3",
        ],
    )?;
    ensure!(
        (num(&r, "/final_pitch_deg")? - 15.0).abs() < 0.1,
        "pitch {}",
        r["final_pitch_deg"]
    );
    // Foot 1 is anchored (the report's premise); foot 2 slides by Table 1's 1.76 cm.
    let slip = num(&r, "/feet/1/slip_m")?;
    let pred = num(&r, "/feet/1/predicted_slip_m")?;
    ensure!((pred * 100.0 - 1.76).abs() < 0.01, "predicted {pred}");
    ensure!(
        (slip - pred).abs() <= 0.1 * pred,
        "emulated {slip} vs predicted {pred}"
    );
    ensure!(num(&r, "/feet/0/slip_m")? < 1e-4);
    Ok(())
}

#[test]
fn ctrl_c_stops_everything_and_leaves_no_shared_memory() -> Result<()> {
    let dir = scratch("ctrlc")?;
    let mut child = spawn_group(&mut minslip_run("60", &dir)?, Stdio::piped())?;
    // Wait until the loop runs (services write their logs at start), then Ctrl-C the group.
    std::thread::sleep(Duration::from_secs(3));
    let pgid = child.id() as i32;
    // SAFETY: signalling the process group we created.
    unsafe { libc::kill(-pgid, libc::SIGINT) };
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break s;
        }
        ensure!(
            t0.elapsed() < Duration::from_secs(15),
            "launcher did not stop after Ctrl-C"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    ensure!(status.success(), "exit {status}");
    let r = json(&dir.join("report.json"))?;
    ensure!(r["interrupted"] == true);
    ensure!(num(&r, "/ticks")? > 500.0);
    let prefix = r["prefix"].as_str().context("prefix")?;
    ensure!(shm_left(prefix).is_empty(), "left: {:?}", shm_left(prefix));
    // No process of the group survives.
    // SAFETY: probing the (now empty) process group.
    let alive = unsafe { libc::kill(-pgid, 0) } == 0;
    ensure!(!alive, "processes of the group still alive");
    Ok(())
}

#[test]
fn a_service_that_fails_to_start_is_named() -> Result<()> {
    let dir = scratch("failstart")?;
    let t0 = Instant::now();
    let (out, pid) = output_within_pid(
        minslip_run("5", &dir)?.env("MINSLIP_FAIL_START", "foot-estimator"),
        Duration::from_secs(60),
    )?;
    ensure!(
        t0.elapsed() < Duration::from_secs(20),
        "took {:?}",
        t0.elapsed()
    );
    ensure!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    ensure!(
        err.contains("service foot-estimator exited before it was ready"),
        "{err}"
    );
    ensure!(err.contains("start failure injected"), "{err}");
    let prefix = format!("minslip_{pid}_");
    ensure!(
        shm_left(&prefix).is_empty(),
        "left: {:?}",
        shm_left(&prefix)
    );
    Ok(())
}
