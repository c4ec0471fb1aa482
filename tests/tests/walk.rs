//! The live traverse: a frame walker walks in the real group (the solver's gait planner, the
//! trajectory passing its phases on, the emulator's drive), its report's `walk` agrees with
//! the in-process `minslip traverse` of the same rig and terrain, and its log replays byte
//! for byte.

use anyhow::{Context, Result, ensure};
use minslip_tests::{minslip, num, ok_within, run_report, scratch};
use std::process::Command;
use std::time::Duration;

const STEPS: usize = 3;

#[test]
fn a_live_walk_matches_the_in_process_traverse_and_replays() -> Result<()> {
    let dir = scratch("walk")?;
    let scenario = dir.join("walk3.scenario.toml");
    std::fs::write(
        &scenario,
        format!(
            "name = \"walk3\"\nduration_s = 16.0\n[[commands]]\nat_s = 0.5\npitch_deg = 0.0\nroll_deg = 0.0\nsteps = {STEPS}\n"
        ),
    )?;
    let run_dir = dir.join("run");
    let mut cmd = Command::new(minslip()?);
    cmd.args(["run", "--rig", "dante-walk", "--scenario"])
        .arg(&scenario)
        .arg("--report-dir")
        .arg(&run_dir);
    let r = run_report(&mut cmd, &run_dir)?;
    let w = &r["walk"];
    ensure!(num(w, "/steps_asked")? == STEPS as f64, "{w}");
    ensure!(num(w, "/steps_done")? == STEPS as f64, "{w}");
    ensure!(w["stopped"].is_null() && w["tip_over"].is_null(), "{w}");
    ensure!(w["steps_outside_goal"] == serde_json::json!([]), "{w}");
    let live = w["steps"].as_array().context("walk.steps")?;
    ensure!(live.len() == STEPS, "{} steps", live.len());

    // The same rig, terrain and method walked in-process.
    let tv = dir.join("traverse");
    let out = ok_within(
        Command::new(minslip()?)
            .args([
                "traverse",
                "--method",
                "msza",
                "--steps",
                &STEPS.to_string(),
                "--json",
            ])
            .arg("--report-dir")
            .arg(&tv),
        Duration::from_secs(120),
    )?;
    let t: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    let reference = t["traverses"][0]["steps"]
        .as_array()
        .context("traverse steps")?;
    ensure!(reference.len() == STEPS);
    let tol_deg = num(&r, "/goal/tolerance_deg")?;
    for (l, p) in live.iter().zip(reference) {
        let k = num(l, "/step")?;
        ensure!(
            l["frame"] == p["frame"],
            "step {k}: {} vs {}",
            l["frame"],
            p["frame"]
        );
        // The planner's choices are the same; the body goes where the in-process walk's did.
        ensure!(
            (num(l, "/stride_m")? - num(p, "/stride_m")?).abs() < 1e-6,
            "step {k}: {l}"
        );
        ensure!(
            (num(l, "/raise_m")? - num(p, "/raise_m")?).abs() < 1e-3,
            "step {k}: {l}"
        );
        ensure!(
            (num(l, "/distance_m")? - num(p, "/distance_m")?).abs() < 2e-3,
            "step {k}: {l} vs {p}"
        );
        // Leveled: by the IMU and in truth, within the goal.
        ensure!(
            l["within_goal"] == true && num(l, "/attitude_error_deg")? <= tol_deg,
            "{l}"
        );
        ensure!(num(l, "/true_attitude_error_deg")? < tol_deg, "{l}");
        // Each foot's true slip, the step's sum, as small as the in-process walk's (both
        // under a millimetre; the live one has the sensors' noise).
        let slips = l["slip_m"].as_array().context("slip_m")?;
        ensure!(slips.len() == 8, "{l}");
        let sum: f64 = slips.iter().filter_map(serde_json::Value::as_f64).sum();
        ensure!((sum - num(l, "/slip_step_m")?).abs() < 1e-12, "{l}");
        ensure!(
            sum < 1e-3 && num(p, "/slip_step_m")? < 1e-3,
            "step {k}: {sum} vs {p}"
        );
        ensure!(num(l, "/margin_min_m")? > 0.1, "{l}");
        ensure!(num(l, "/odometry_error_m")? < 0.02, "{l}");
    }
    // The walker advanced: by the odometry and in truth, as far as the in-process walk.
    let want = num(&t, "/traverses/0/distance_m")?;
    ensure!(want > 0.4, "{t}");
    ensure!((num(w, "/distance_m")? - want).abs() < 2e-3, "{w}");
    ensure!((num(w, "/true_distance_m")? - want).abs() < 2e-3, "{w}");
    // The stages counted the walk; nothing allocated in the loop while walking.
    ensure!(
        num(&r, "/counters/trajectory/walk_ticks")? > 5000.0,
        "{}",
        r["counters"]
    );
    ensure!(num(&r, "/counters/msza-solver/walk_stops")? == 0.0);
    // The rig runs the mapper: the steps were checked on the live map the estimates named
    // (a step begun while the mapper was starved past its age limit falls back, counted).
    let c = &r["counters"]["msza-solver"];
    let (on_map, without) = (
        num(c, "/walk_steps_on_map")?,
        num(c, "/walk_steps_without_map")?,
    );
    ensure!(on_map + without == STEPS as f64 && on_map >= 1.0, "{c}");
    ensure!(
        num(c, "/walk_map_lookups")? > 10.0 * num(c, "/walk_map_fallbacks")?,
        "{c}"
    );
    ensure!(num(&r, "/counters/actuator-emulator/tip_overs")? == 0.0);
    for (svc, a) in r["allocs_per_tick"]
        .as_object()
        .context("allocs_per_tick")?
    {
        ensure!(a.as_f64() == Some(0.0), "{svc}: {a}");
    }
    // Recorded: the walk replays byte for byte (the planner's time is the tick count).
    let log = r["files"]["log"].as_str().context("log")?;
    let out = ok_within(
        Command::new(minslip()?).args(["replay", log, "--json"]),
        Duration::from_secs(180),
    )?;
    let rep: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    ensure!(rep["identical"] == true, "{rep}");
    Ok(())
}

#[test]
fn a_walk_on_a_standing_rig_is_refused_naming_the_key() -> Result<()> {
    let dir = scratch("walk-refused")?;
    let out = Command::new(minslip()?)
        .args([
            "run",
            "--rig",
            "dante",
            "--scenario",
            "traverse",
            "--report-dir",
        ])
        .arg(dir.join("run"))
        .output()?;
    let err = String::from_utf8_lossy(&out.stderr);
    ensure!(
        out.status.code() == Some(1),
        "exit {:?}: {err}",
        out.status.code()
    );
    ensure!(
        err.contains("commands[0].steps = 6") && err.contains("no frame walker"),
        "{err}"
    );
    ensure!(
        !dir.join("run").exists(),
        "a refused run wrote {}",
        dir.display()
    );
    Ok(())
}

#[test]
fn a_walk_the_run_cuts_short_exits_5_saying_how_far_it_got() -> Result<()> {
    let dir = scratch("walk-short")?;
    let run_dir = dir.join("run");
    let mut cmd = Command::new(minslip()?);
    cmd.args([
        "run",
        "--rig",
        "dante-walk",
        "--scenario",
        "traverse",
        "--duration-s",
        "6",
    ])
    .arg("--report-dir")
    .arg(&run_dir);
    let r = minslip_tests::run_report_exit(&mut cmd, &run_dir, 5)?;
    let w = &r["walk"];
    // Step 0 (the half stride) takes about 3 s, the next about 4.3 s: one step done in 6 s.
    ensure!(num(w, "/steps_asked")? == 6.0, "{w}");
    ensure!(num(w, "/steps_done")? == 1.0, "{w}");
    ensure!(w["stopped"].is_null(), "{w}");
    Ok(())
}
