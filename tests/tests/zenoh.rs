//! Cross-host over zenoh: a running group, the zenoh bridge attached to it, and a
//! ground-station peer on loopback that knows no walker name. It finds the walker by its
//! liveliness token, queries its state, sends a refused and an accepted command and reads both
//! replies; state crosses to the ground, the ground's attitude command crosses to the walker,
//! which levels to it, and the run report measures against it. The loop stays on iceoryx2.

use anyhow::{Context, Result, ensure};
use minslip_tests::{
    json, level_scenario, minslip, minslip_run, num, output_within, run_prefix, scratch, shm_left,
    spawn_group,
};
use serde_json::Value;
use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};
use std::time::Duration;

/// What the ground saw: the walker found by its token alone, its state, and a reply to every
/// command (two refusals with their reasons, then the accepted one, returned).
fn check_ground(g: &Value) -> Result<Value> {
    ensure!(
        g["walker"] == "dante" && g["found_by"] == "liveliness",
        "{g}"
    );
    ensure!(num(g, "/state_replies")? >= 6.0, "{g}");
    for s in ["actuator-emulator", "sensor-ingest", "msza-solver"] {
        ensure!(
            g["services"]
                .as_array()
                .is_some_and(|v| v.iter().any(|x| x == s)),
            "state query lacks {s}: {g}"
        );
    }
    // State crossed to the ground: heartbeats, loop statuses (2 Hz), foot estimates (10 Hz).
    ensure!(num(g, "/status")? > 10.0, "{g}");
    ensure!(num(g, "/loop_status")? >= 4.0, "{g}");
    ensure!(num(g, "/foot_estimate")? > 10.0, "{g}");
    // Every command got its reply: the two refusals with their reasons, then the accepted one.
    let replies = g["replies"].as_array().context("replies")?;
    ensure!(replies.len() >= 3 && num(g, "/unanswered")? == 0.0, "{g}");
    ensure!(
        replies[0]["accepted"] == false && replies[0]["refusal"] == "not-an-object",
        "{g}"
    );
    ensure!(
        replies[1]["accepted"] == false
            && replies[1]["refusal"] == "out-of-range"
            && replies[1]["reason"]
                .as_str()
                .is_some_and(|r| r.contains("pitch_deg = 80")),
        "{g}"
    );
    let accepted = replies[2..]
        .iter()
        .find(|r| r["accepted"] == true)
        .context("no accepted reply")?;
    ensure!(num(accepted, "/pitch_deg")? == 1.5, "{accepted}");
    Ok(accepted.clone())
}

#[test]
fn commands_and_state_cross_between_two_zenoh_peers() -> Result<()> {
    let dir = scratch("zenoh")?;
    // The launcher levels at 0.3 s; the ground then asks for another attitude.
    let (mut run, bridge, endpoint) = walker_on_zenoh(&dir, "dante", 12)?;
    // No --walker: the ground finds it by liveliness. Two refused commands by query (an
    // array, a tilt out of range), the accepted one by put (re-sent until in force).
    let ground = output_within(
        Command::new(minslip()?).args([
            "ground",
            "--connect",
            &endpoint,
            "--send",
            "[3, -1]",
            "--send",
            r#"{"pitch_deg": 80, "roll_deg": 0, "request_id": 5}"#,
            "--pitch-deg",
            "1.5",
            "--roll-deg",
            "0.5",
            "--watch-s",
            "8",
            "--json",
        ]),
        Duration::from_secs(60),
    );
    let run_status = run.wait()?;
    let bridge_out = bridge.wait_with_output()?;
    let ground = ground?;
    ensure!(run_status.success(), "run failed");
    ensure!(bridge_out.status.success(), "zenoh-bridge failed");
    let g: Value = serde_json::from_slice(&ground.stdout)
        .with_context(|| String::from_utf8_lossy(&ground.stderr).into_owned())?;
    let accepted = check_ground(&g)?;
    // The command crossed to the walker and is in force there.
    ensure!(g["acknowledged"] == true, "{g}");
    let b: Value = serde_json::from_slice(&bridge_out.stdout)?;
    ensure!(
        num(&b, "/commands_in")? >= 1.0 && num(&b, "/commands_refused")? == 2.0,
        "{b}"
    );
    ensure!(
        num(&b, "/replies_out")? >= 3.0 && num(&b, "/queries_answered")? >= 1.0,
        "{b}"
    );
    // The walker levelled to the ground's command, not the launcher's (re-sent) one.
    let r = json(&dir.join("report").join("report.json"))?;
    let (p, q) = (num(&r, "/final_pitch_deg")?, num(&r, "/final_roll_deg")?);
    ensure!(
        (p - 1.5).hypot(q - 0.5) < 0.25,
        "ended at pitch {p}, roll {q}"
    );
    ensure!(num(&r, "/lost_samples")? == 0.0);
    // The report measures against the ground's command, the last in force.
    ensure!(
        r["target_source"] == "ground"
            && (num(&r, "/target_pitch_deg")? - 1.5).abs() < 1e-9
            && (num(&r, "/target_roll_deg")? - 0.5).abs() < 1e-9
            && r["target_command_id"] == accepted["command_id"],
        "target {} {} from {} (id {})",
        r["target_pitch_deg"],
        r["target_roll_deg"],
        r["target_source"],
        r["target_command_id"]
    );
    ensure!(
        num(&r, "/final_attitude_error_deg")? < 0.25,
        "{}",
        r["final_attitude_error_deg"]
    );
    let prefix = r["prefix"].as_str().context("prefix")?;
    ensure!(shm_left(prefix).is_empty(), "shared memory left");
    Ok(())
}

/// The bridge started before (or without) its group waits for it, says so, and still stops
/// on time and on SIGTERM; a launcher pid that is not running is refused at once.
#[test]
fn the_bridge_waits_for_its_group_but_stops_when_told() -> Result<()> {
    // A live process that never starts a group.
    let mut sleeper = Command::new("sleep").arg("30").spawn()?;
    let pid = sleeper.id().to_string();
    let bridge = |extra: &[&str]| -> Result<std::process::Child> {
        Ok(Command::new(minslip()?)
            .args(["zenoh-bridge", "--walker", "dante", "--group", &pid])
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()?)
    };
    let t0 = std::time::Instant::now();
    let out = bridge(&["--duration-s", "1"])?.wait_with_output()?;
    let took = t0.elapsed();
    let err = String::from_utf8_lossy(&out.stderr);
    ensure!(out.status.code() == Some(1), "exit {:?}: {err}", out.status);
    ensure!(err.contains("waiting for group"), "{err}");
    ensure!(
        err.contains(&format!("group {pid} did not appear")),
        "{err}"
    );
    ensure!(took < Duration::from_secs(8), "took {took:?}");
    // SIGTERM while waiting.
    let child = bridge(&[])?;
    std::thread::sleep(Duration::from_millis(700));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let out = output_within_child(child, Duration::from_secs(10))?;
    ensure!(
        out.status.code() == Some(1),
        "after SIGTERM: {:?}",
        out.status
    );
    // A pid that is not running: refused at once.
    let out = Command::new(minslip()?)
        .args(["zenoh-bridge", "--group", "999999", "--duration-s", "5"])
        .output()?;
    let err = String::from_utf8_lossy(&out.stderr);
    ensure!(
        out.status.code() == Some(1)
            && err.contains("--group 999999: no process 999999 is running"),
        "{err}"
    );
    // A walker name that is not one key chunk: refused.
    let out = Command::new(minslip()?)
        .args(["zenoh-bridge", "--walker", "a/**/b", "--duration-s", "1"])
        .output()?;
    let err = String::from_utf8_lossy(&out.stderr);
    ensure!(
        out.status.code() == Some(1) && err.contains("--walker: walker name \"a/**/b\""),
        "{err}"
    );
    // An endpoint that is not one: refused by its flag before any group is waited for.
    for args in [
        [
            "zenoh-bridge",
            "--listen",
            "0.0.0.0:7447",
            "--duration-s",
            "30",
        ],
        ["ground", "--connect", "tcp/a b", "--watch-s", "30"],
    ] {
        let out = Command::new(minslip()?).args(args).output()?;
        let err = String::from_utf8_lossy(&out.stderr);
        let want = format!("{} '{}': expected a zenoh endpoint", args[1], args[2]);
        ensure!(
            out.status.code() == Some(1) && err.contains(&want),
            "{args:?}: {err}"
        );
    }
    sleeper.kill()?;
    sleeper.wait()?;
    Ok(())
}

/// A run of `secs` on the default rig into `dir/report` (levelled at 0.3 s) and a zenoh
/// bridge attached to it as walker `walker`, for one second less, listening on a free loopback
/// port: (the run, the bridge, the endpoint).
fn walker_on_zenoh(
    dir: &std::path::Path,
    walker: &str,
    secs: u32,
) -> Result<(std::process::Child, std::process::Child, String)> {
    let scn = level_scenario(dir, walker, "")?;
    let run = spawn_group(
        minslip_run(&secs.to_string(), &dir.join("report"))?
            .arg("--scenario")
            .arg(&scn),
        Stdio::null(),
    )?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let bridge = Command::new(minslip()?)
        .args(["zenoh-bridge", "--walker", walker, "--listen", &endpoint])
        .args(["--duration-s", &(secs - 1).to_string()])
        .args(["--group", &run.id().to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()?;
    Ok((run, bridge, endpoint))
}

/// A station acknowledges only its own command: while another source keeps a newer command
/// in force, a ground's accepted command is never in force, and it says so (exit 5); once
/// that source stops, the next ground's command is in force and acknowledged (exit 0).
#[test]
fn a_ground_acknowledges_only_its_own_command() -> Result<()> {
    use minslip_messages::attitude_command::AttitudeCommand;
    use minslip_transport::{Publish, Transport};
    let dir = scratch("zenoh-own")?;
    let (mut run, bridge, endpoint) = walker_on_zenoh(&dir, "own", 16)?;
    let prefix = run_prefix(&dir.join("report"))?;
    // Another station on the group's shared memory, always 40 ms ahead of the clock: its
    // ground command is always the newest.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let s2 = stop.clone();
    let p2 = prefix.clone();
    let other = std::thread::spawn(move || -> Result<()> {
        let t = minslip_transport::iox::Iox::<minslip_transport::iox::LoopIpc>::new("other", &p2)?;
        let mut publ = t.publisher::<AttitudeCommand>()?;
        while !s2.load(std::sync::atomic::Ordering::SeqCst) {
            publ.publish(&minslip_tests::station_command(999_999, 2.0, 40_000_000))?;
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(())
    });
    let ground = |pitch: &str| {
        output_within(
            Command::new(minslip()?).args([
                "ground",
                "--walker",
                "own",
                "--connect",
                &endpoint,
                "--pitch-deg",
                pitch,
                "--roll-deg",
                "0",
                "--watch-s",
                "4",
                "--json",
            ]),
            Duration::from_secs(40),
        )
    };
    let b = ground("-1");
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    let other = other.join();
    let c = ground("1");
    let run_status = run.wait()?;
    let _ = bridge.wait_with_output()?;
    other.map_err(|_| anyhow::anyhow!("the other station panicked"))??;
    let (b, c) = (b?, c?);
    let gb: Value = serde_json::from_slice(&b.stdout)
        .with_context(|| String::from_utf8_lossy(&b.stderr).into_owned())?;
    // B's command was accepted by the bridge (it has an id) but never in force.
    ensure!(
        b.status.code() == Some(5),
        "B exited {:?}: {gb}",
        b.status.code()
    );
    ensure!(
        gb["acknowledged"] == false
            && gb["in_force_at_end"] == false
            && gb["command_ids"].as_array().is_some_and(|v| !v.is_empty()),
        "{gb}"
    );
    ensure!(
        gb["last"]["ground_command_id"] == (1u64 << 32) + 999_999,
        "{}",
        gb["last"]
    );
    let gc: Value = serde_json::from_slice(&c.stdout)
        .with_context(|| String::from_utf8_lossy(&c.stderr).into_owned())?;
    ensure!(
        c.status.code() == Some(0),
        "C exited {:?}: {gc}",
        c.status.code()
    );
    ensure!(
        gc["acknowledged"] == true && gc["in_force_at_end"] == true,
        "{gc}"
    );
    ensure!(
        gc["command_ids"]
            .as_array()
            .is_some_and(|v| v.contains(&gc["last"]["ground_command_id"])),
        "{gc}"
    );
    ensure!(run_status.success(), "run failed");
    Ok(())
}

fn output_within_child(
    mut child: std::process::Child,
    limit: Duration,
) -> Result<std::process::Output> {
    let t0 = std::time::Instant::now();
    while child.try_wait()?.is_none() {
        if t0.elapsed() > limit {
            child.kill()?;
            anyhow::bail!("still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(child.wait_with_output()?)
}

/// A flood of commands is held to the bridge's rate, and every command is still answered:
/// the ones over the rate with `refusal: "rate"` (none sent to the walker), and the bridge
/// says so in a line a second, not a line per command.
#[test]
fn a_command_flood_is_held_to_the_rate_and_every_command_answered() -> Result<()> {
    use std::sync::atomic::{AtomicU64, Ordering};
    use zenoh::Wait;
    let dir = scratch("zenoh-flood")?;
    let (mut run, bridge, endpoint) = walker_on_zenoh(&dir, "flood", 14)?;
    let session = minslip_zenoh_bridge::open(&minslip_zenoh_bridge::ZenohConfig {
        listen: Vec::new(),
        connect: vec![endpoint],
        multicast: false,
    })?;
    // The walker is there once its token is.
    let t0 = std::time::Instant::now();
    loop {
        let found = session
            .liveliness()
            .get("minslip/flood")
            .timeout(Duration::from_millis(300))
            .wait()
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .recv()
            .is_ok();
        if found {
            break;
        }
        ensure!(t0.elapsed() < Duration::from_secs(20), "no walker on zenoh");
    }
    let (replies, accepted, rate) = (
        std::sync::Arc::new(AtomicU64::new(0)),
        std::sync::Arc::new(AtomicU64::new(0)),
        std::sync::Arc::new(AtomicU64::new(0)),
    );
    let (r2, a2, q2) = (replies.clone(), accepted.clone(), rate.clone());
    let _sub = session
        .declare_subscriber("minslip/flood/command/reply")
        .callback(move |s| {
            let v: Value = serde_json::from_slice(&s.payload().to_bytes()).unwrap_or_default();
            r2.fetch_add(1, Ordering::SeqCst);
            if v["accepted"] == true {
                a2.fetch_add(1, Ordering::SeqCst);
            } else if v["refusal"] == "rate" && v["request_id"].is_u64() {
                q2.fetch_add(1, Ordering::SeqCst);
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let sent = 3000u64;
    let started = std::time::Instant::now();
    for i in 0..sent {
        session
            .put(
                "minslip/flood/command/attitude",
                format!(r#"{{"pitch_deg": 0.5, "roll_deg": 0, "request_id": {i}}}"#),
            )
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    let spent = started.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    while replies.load(Ordering::SeqCst) < sent && t1.elapsed() < Duration::from_secs(8) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let (n, ok, over) = (
        replies.load(Ordering::SeqCst),
        accepted.load(Ordering::SeqCst),
        rate.load(Ordering::SeqCst),
    );
    drop(_sub);
    let _ = session.close().wait();
    ensure!(run.wait()?.success(), "run failed");
    let out = bridge.wait_with_output()?;
    // Every command answered; at most the burst and the rate over the flood's time taken.
    ensure!(
        n == sent && ok + over == sent,
        "{n} replies: {ok} accepted, {over} over the rate"
    );
    let most = 100.0 + 100.0 * (spent + t1.elapsed().as_secs_f64()) + 5.0;
    ensure!((ok as f64) <= most, "{ok} accepted in {spent:.2} s");
    ensure!(over > 0, "no command refused for the rate");
    let b: Value = serde_json::from_slice(&out.stdout)?;
    ensure!(num(&b, "/commands_over_rate")? == over as f64, "{b}");
    // One line a second at most about it, never one per command.
    let err = String::from_utf8_lossy(&out.stderr);
    let lines = err
        .lines()
        .filter(|l| l.contains("command(s) refused"))
        .count();
    ensure!((1..=16).contains(&lines), "{lines} lines: {err}");
    Ok(())
}
