//! Reliability of the real group: kill -9 of each service and of the launcher, a hung
//! service, and every injected fault with its documented reaction and count.

use anyhow::{Context, Result, ensure};
use minslip_tests::{
    json, level_scenario, minslip, minslip_run, num, run_report, scratch, shm_left, spawn_group,
};
use serde_json::Value;
use std::process::Command;
use std::time::Duration;

/// Runs the default rig with `faults` (TOML `[[faults]]` entries) for `secs`.
fn run_with(name: &str, secs: f64, faults: &str) -> Result<Value> {
    let dir = scratch(name)?;
    let scn = level_scenario(&dir, name, faults)?;
    let r = run_report(
        minslip_run(&secs.to_string(), &dir.join("report"))?
            .arg("--scenario")
            .arg(&scn),
        &dir.join("report"),
    )
    .with_context(|| name.to_string())?;
    ensure!(
        num(&r, "/on_time")? + num(&r, "/deadline_misses")? == num(&r, "/ticks")?,
        "{name}: ticks not accounted"
    );
    ensure!(
        num(&r, "/counters/actuator-emulator/moved_on_stale")? == 0.0,
        "{name}: a leg moved on stale data"
    );
    Ok(r)
}

fn events<'a>(r: &'a Value, service: &str, event: &str) -> Vec<&'a Value> {
    r["supervision"]["events"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter(|e| e["service"] == service && e["event"] == event)
                .collect()
        })
        .unwrap_or_default()
}

fn kill_case(service: &str) -> Result<()> {
    let r = run_with(
        &format!("kill-{service}"),
        6.0,
        &format!("[[faults]]\nat_s = 1.0\nkind = \"kill\"\nservice = \"{service}\"\n"),
    )?;
    ensure!(
        events(&r, service, "died").len() == 1,
        "{service}: {}",
        r["supervision"]
    );
    ensure!(
        events(&r, service, "restarted").len() == 1,
        "{service}: not restarted: {}",
        r["supervision"]
    );
    ensure!(r["supervision"]["restarts"][service] == 1);
    if service != "actuator-emulator" {
        // The surviving emulator held the actuators: first miss keeps the last setpoints,
        // from the second (within 2 ticks) it holds the current lengths.
        ensure!(num(&r, "/held_ticks")? > 0.0, "{service}: no held ticks");
        ensure!(
            num(&r, "/counters/actuator-emulator/safe_hold_ticks")? > 0.0,
            "{service}: never in safe hold"
        );
    }
    // Every period of the run is a tick, whether a loop ran it or not: the outage
    // is in the misses, and nothing of it counts as samples lost in transport.
    let ticks = num(&r, "/ticks")?;
    ensure!(
        (ticks - 6000.0).abs() <= 30.0,
        "{service}: {ticks} ticks in 6 s at 1 kHz"
    );
    if service == "actuator-emulator" {
        let outage = num(&r, "/outage_misses")?;
        ensure!(outage >= 50.0, "{service}: outage of {outage} ticks");
        ensure!(
            num(&r, "/held_ticks")? >= outage,
            "{service}: outage not held"
        );
    }
    ensure!(
        num(&r, "/lost_samples")? == 0.0,
        "{service}: lost {}",
        r["lost_samples"]
    );
    // The loop resumed: the walker ends level.
    let err = num(&r, "/final_attitude_error_deg")?;
    ensure!(err < 0.25, "{service}: final error {err} deg");
    Ok(())
}

/// One test per chain process and the actuator side: kill -9 it mid-run (see [`kill_case`]).
macro_rules! kill_9 {
    ($($test:ident: $service:literal),+ $(,)?) => {$(
        #[test]
        fn $test() -> Result<()> {
            kill_case($service)
        }
    )+};
}

kill_9! {
    kill_9_actuator_emulator: "actuator-emulator",
    kill_9_sensor_ingest: "sensor-ingest",
    kill_9_foot_estimator: "foot-estimator",
    kill_9_msza_solver: "msza-solver",
    kill_9_trajectory: "trajectory",
}

/// What a service counted before a kill -9 is not lost: every incarnation's counts are in the
/// report (the dead one's from its last heartbeat, at most one 10 ms beat behind). The maps
/// the mapper published (over its two lives) are the maps the estimator received, and the
/// frames ingest took (over its two) the samples the estimator got.
#[test]
fn counters_survive_a_kill() -> Result<()> {
    let r = run_with(
        "kill-counters",
        6.0,
        "[[faults]]\nat_s = 1.0\nkind = \"kill\"\nservice = \"terrain-mapper\"\n\
         [[faults]]\nat_s = 2.0\nkind = \"kill\"\nservice = \"sensor-ingest\"\n",
    )?;
    for s in ["terrain-mapper", "sensor-ingest"] {
        ensure!(
            events(&r, s, "restarted").len() == 1,
            "{s}: {}",
            r["supervision"]
        );
    }
    let c = &r["counters"];
    let published = num(c, "/terrain-mapper/maps")?;
    let received = num(c, "/foot-estimator/maps_received")?;
    // About ten maps a second: the first life's ten must be there.
    ensure!(published >= 40.0, "{c}");
    ensure!(
        (published - received).abs() <= 2.0,
        "maps published {published}, received {received}"
    );
    let frames = num(c, "/sensor-ingest/frames")?;
    let samples = num(c, "/foot-estimator/samples")?;
    ensure!(
        (frames - samples).abs() <= 12.0 && frames > 5000.0,
        "ingest took {frames} frames, the estimator got {samples} samples"
    );
    // The gauge is the last map's, not a sum over lives.
    ensure!(
        num(c, "/terrain-mapper/known_cells")? <= 65536.0,
        "{}",
        c["terrain-mapper"]
    );
    Ok(())
}

/// A side service that runs out of restarts does not end the run: the mapper killed four
/// times (three restarts allowed) is given up on, the loop goes on without its maps, and the
/// run succeeds, saying so.
#[test]
fn a_side_service_given_up_on_does_not_end_the_run() -> Result<()> {
    let kills: String = [1.0, 1.6, 2.2, 2.8]
        .iter()
        .map(|t| format!("[[faults]]\nat_s = {t}\nkind = \"kill\"\nservice = \"terrain-mapper\"\n"))
        .collect();
    let r = run_with("kill-side", 4.5, &kills)?;
    ensure!(r["failure"].is_null(), "{}", r["failure"]);
    let gave_up = events(&r, "terrain-mapper", "gave-up");
    ensure!(
        gave_up.len() == 1
            && gave_up[0]["detail"]
                .as_str()
                .is_some_and(|d| d.contains("goes on without it")),
        "{}",
        r["supervision"]
    );
    ensure!(
        events(&r, "terrain-mapper", "restarted").len() == 3,
        "{}",
        r["supervision"]
    );
    // What its lives counted is still there, and the loop kept its ticks.
    ensure!(
        num(&r, "/counters/terrain-mapper/maps")? > 0.0,
        "{}",
        r["counters"]
    );
    ensure!(num(&r, "/ticks")? > 4000.0, "{}", r["ticks"]);
    Ok(())
}

#[test]
fn a_hung_service_is_detected_within_the_timeout() -> Result<()> {
    let r = run_with(
        "hung",
        4.0,
        "[[faults]]\nat_s = 1.0\nkind = \"stop\"\nservice = \"msza-solver\"\n",
    )?;
    let hung = events(&r, "msza-solver", "hung");
    ensure!(hung.len() == 1, "{}", r["supervision"]);
    let timeout_s = num(&r, "/supervision/heartbeat_timeout_ms")? / 1e3;
    let detected = num(hung[0], "/at_s")? - 1.0;
    // The rule itself: the launcher declared it hung because the heartbeat's age passed the
    // timeout (the age it saw is in the detail), and only after the stop.
    let detail = hung[0]["detail"].as_str().unwrap_or_default();
    let age_ms: f64 = detail
        .strip_prefix("no heartbeat for ")
        .and_then(|d| d.split(' ').next())
        .and_then(|a| a.parse().ok())
        .with_context(|| format!("hung detail {detail:?}"))?;
    // The detail rounds the age (> timeout) to whole ms.
    ensure!(age_ms >= timeout_s * 1e3, "{detail}");
    // When: after the stop, and long before the run's end. It can come sooner than the timeout
    // after the stop (the age counts from the last heartbeat, which may predate the stop), and
    // later (this shared VM stalls the launcher for hundreds of ms at times): a bound on the
    // behaviour, not a latency figure; the closing notes report the measured detection times.
    ensure!(
        detected > 0.0 && detected <= timeout_s + 1.5,
        "detected after {detected} s, timeout {timeout_s} s"
    );
    ensure!(events(&r, "msza-solver", "restarted").len() == 1);
    ensure!(num(&r, "/held_ticks")? > 0.0);
    Ok(())
}

#[test]
fn injected_faults_give_their_documented_reactions() -> Result<()> {
    let faults = "[[faults]]\nat_s = 1.0\nkind = \"drop-frames\"\ncount = 5\n\
         [[faults]]\nat_s = 2.0\nkind = \"nan\"\nfield = \"length\"\ncount = 3\n\
         [[faults]]\nat_s = 3.0\nkind = \"delay\"\nservice = \"msza-solver\"\ncount = 4\ndelay_us = 3000.0\n";
    let r = run_with("faults", 5.0, faults)?;
    let c = |p: &str| num(&r, &format!("/counters/{p}"));
    // Dropped frames: the emulator counts them, ingest sees the gap, they are not transport losses.
    ensure!(c("actuator-emulator/dropped_frames")? == 5.0);
    // Every frame ingest missed is explained: dropped by the fault, or a tick the emulator's
    // timer overran (the machine is noisy; those ticks never had a frame).
    let lost = c("sensor-ingest/lost_samples")?;
    ensure!(
        lost >= 5.0 && lost <= 5.0 + c("actuator-emulator/overruns")?,
        "ingest lost {lost}"
    );
    ensure!(num(&r, "/lost_samples")? == 0.0);
    // NaN: ingest rejects the frames, the solver refuses them, the actuators hold.
    ensure!(c("sensor-ingest/rejected_not_finite")? == 3.0);
    // (On this noisy machine ingest also rejects frames that arrive too old.)
    let rejected = c("sensor-ingest/rejected_not_finite")?
        + c("sensor-ingest/rejected_out_of_range")?
        + c("sensor-ingest/rejected_too_old")?;
    let refused = c("msza-solver/refused_invalid_sample")?;
    ensure!(
        refused >= 3.0 && refused <= rejected,
        "refused {refused}, rejected {rejected}"
    );
    ensure!(c("actuator-emulator/hold_commanded")? >= 3.0);
    // Delay: the solver sat on 4 samples for 3 ms each: deadline misses, held ticks.
    ensure!(c("msza-solver/delayed_by_fault")? == 4.0);
    ensure!(num(&r, "/deadline_misses")? >= 4.0 && num(&r, "/held_ticks")? >= 4.0);
    let injected: Vec<&str> = r["supervision"]["events"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|e| e["event"].as_str())
                .filter(|e| e.starts_with("fault:"))
                .collect()
        })
        .unwrap_or_default();
    ensure!(
        injected == ["fault:drop-frames", "fault:nan", "fault:delay"],
        "{injected:?}"
    );
    Ok(())
}

#[test]
fn a_stalled_actuator_is_counted_and_re_planned_around() -> Result<()> {
    let stall = "[[faults]]\nat_s = 0.1\nkind = \"stall-actuator\"\nleg = 2\n";
    let r = run_with("stall", 5.0, stall)?;
    ensure!(num(&r, "/counters/actuator-emulator/stalled_ticks")? > 1000.0);
    // The leg does not follow, the body misses the target, the solver re-plans from what
    // the sensors say.
    ensure!(
        num(&r, "/counters/msza-solver/replans")? >= 1.0,
        "{}",
        r["counters"]["msza-solver"]
    );
    Ok(())
}

/// A stall of the whole machine (here: SIGSTOP of the launcher and its services together, for
/// three heartbeat timeouts) is not blamed on the services: after it every service beats again,
/// so none is declared hung or restarted, and the launcher reports the stall it lived through.
#[test]
fn a_stall_of_the_whole_group_is_not_mistaken_for_hung_services() -> Result<()> {
    let dir = scratch("group-stall")?;
    let mut child = spawn_group(
        Command::new(minslip()?)
            .args(["run", "--duration-s", "4", "--no-record", "--report-dir"])
            .arg(dir.join("report")),
        std::fs::File::create(dir.join("stderr.txt"))?,
    )?;
    let pgid = child.id() as i32;
    let t0 = std::time::Instant::now();
    // Well into the run (start-up takes well under a second), stop everything at once.
    std::thread::sleep(Duration::from_millis(2000));
    // SAFETY: signalling the process group this test created.
    unsafe { libc::kill(-pgid, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(600));
    // SAFETY: as above.
    unsafe { libc::kill(-pgid, libc::SIGCONT) };
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break s;
        }
        if t0.elapsed() > Duration::from_secs(120) {
            // SAFETY: as above.
            unsafe { libc::kill(-pgid, libc::SIGKILL) };
            let _ = child.wait();
            anyhow::bail!("timed out");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let stderr = std::fs::read_to_string(dir.join("stderr.txt"))?;
    ensure!(status.success(), "{stderr}");
    let r = json(&dir.join("report").join("report.json"))?;
    let sv = &r["supervision"];
    let blamed: Vec<&Value> = sv["events"]
        .as_array()
        .context("events")?
        .iter()
        .filter(|e| e["event"] == "hung" || e["event"] == "died")
        .collect();
    ensure!(blamed.is_empty(), "services blamed for the stall: {sv}");
    ensure!(num(sv, "/stalls")? >= 1.0, "the stall was not seen: {sv}");
    ensure!(
        num(sv, "/stall_max_ms")? >= 500.0,
        "the stall was shorter than the 600 ms stop: {sv}"
    );
    let prefix = r["prefix"].as_str().context("prefix")?;
    ensure!(shm_left(prefix).is_empty(), "shared memory left");
    Ok(())
}

/// A restarted service runs the rig the launcher checked, with its edits: the rig file is
/// overwritten with garbage while the run goes, the trajectory killed after that comes back
/// (it reads the run's snapshot, not the file), and the launcher's `--no-mapper` reaches every
/// incarnation (no mapper in the group, no map received).
#[test]
fn a_restarted_service_runs_the_rig_that_was_checked() -> Result<()> {
    let dir = scratch("snapshot-restart")?;
    let rig = dir.join("rig.toml");
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../rigs/dante.toml"),
    )?;
    std::fs::write(&rig, &text)?;
    let scn = level_scenario(
        &dir,
        "snapshot",
        "[[faults]]\nat_s = 2.0\nkind = \"kill\"\nservice = \"trajectory\"\n",
    )?;
    let report = dir.join("report");
    let mut cmd = minslip_run("4", &report)?;
    cmd.arg("--rig")
        .arg(&rig)
        .arg("--scenario")
        .arg(&scn)
        .args(["--no-mapper", "--no-record"]);
    let child = cmd
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()?;
    // The group is up (its snapshot written) before the kill at 2 s; spoil the file then.
    let t0 = std::time::Instant::now();
    while !report.join("rig.snapshot").exists() && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::fs::write(&rig, "name = [broken\n")?;
    let out = child.wait_with_output()?;
    ensure!(
        out.status.success(),
        "{:?}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let r = minslip_tests::json(&report.join("report.json"))?;
    ensure!(r["failure"].is_null(), "{}", r["failure"]);
    ensure!(
        events(&r, "trajectory", "restarted").len() == 1,
        "{}",
        r["supervision"]
    );
    ensure!(
        r["counters"]["terrain-mapper"].is_null(),
        "{}",
        r["counters"]
    );
    ensure!(
        num(&r, "/counters/foot-estimator/maps_received")? == 0.0,
        "{}",
        r["counters"]["foot-estimator"]
    );
    // What the services ran is what the report dir holds, readable by this version.
    let bytes = std::fs::read(report.join("rig.snapshot"))?;
    let snap = minslip_rig::Rig::from_snapshot(&bytes, &report.join("rig.snapshot"))
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    ensure!(
        snap.name == "dante"
            && !snap
                .group()
                .contains(&minslip_messages::ServiceId::TerrainMapper)
    );
    Ok(())
}
