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
        file: None,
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

/// zenoh's own authentication and access control, by user and password as `minslip install`
/// configures them by default, and by mutual TLS with the certificates of `minslip
/// zenoh-keys`: a `ground` station commands the walker; a viewer reads its state but its
/// commands are dropped by zenoh and never reach the bridge or the loop; a peer without
/// credentials sees nothing. Two bridges on one group, one of each kind, every station at once.
#[test]
fn only_the_ground_stations_may_command_the_walker() -> Result<()> {
    use std::os::unix::fs::PermissionsExt;
    let dir = scratch("zenoh-acl")?;
    let free = || -> Result<u16> {
        Ok(std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port())
    };
    let (pw_ep, tls_ep) = (
        format!("tcp/127.0.0.1:{}", free()?),
        format!("tls/127.0.0.1:{}", free()?),
    );
    // User and password: install's default configuration and its users.
    let install = output_within(
        Command::new(minslip()?)
            .args([
                "install",
                "--rig",
                "dante",
                "--json",
                "--zenoh-listen",
                &pw_ep,
            ])
            .arg("--prefix")
            .arg(dir.join("root")),
        Duration::from_secs(30),
    )?;
    ensure!(
        install.status.success(),
        "{}",
        String::from_utf8_lossy(&install.stderr)
    );
    let inst: Value = serde_json::from_slice(&install.stdout)?;
    let pw_config = inst["zenoh_config"]
        .as_str()
        .context("zenoh_config")?
        .to_string();
    for f in [
        pw_config.as_str(),
        inst["zenoh_users_file"].as_str().unwrap_or_default(),
    ] {
        let mode = std::fs::metadata(f)?.permissions().mode() & 0o777;
        ensure!(mode & 0o077 == 0, "{f} is mode {mode:o}");
    }
    let station = |user: &str| -> Result<std::path::PathBuf> {
        let pw = inst["zenoh_users"]
            .as_array()
            .and_then(|u| u.iter().find(|x| x["user"] == user))
            .and_then(|x| x["password"].as_str())
            .with_context(|| format!("no {user} in {inst}"))?;
        let p = dir.join(format!("{user}.json5"));
        let text =
            minslip_zenoh_bridge::security::ground_config(std::slice::from_ref(&pw_ep), user, pw);
        std::fs::write(&p, text)?;
        Ok(p)
    };
    // Mutual TLS: zenoh-keys' CA, certificates and configurations.
    let keys = output_within(
        Command::new(minslip()?)
            .args([
                "zenoh-keys",
                "--json",
                "--listen",
                &tls_ep,
                "--viewer",
                "look",
                "--out",
            ])
            .arg(dir.join("tls")),
        Duration::from_secs(30),
    )?;
    ensure!(
        keys.status.success(),
        "{}",
        String::from_utf8_lossy(&keys.stderr)
    );
    let tls = dir.join("tls");
    for k in ["ca.key", "walker.key", "ground.key", "look.key"] {
        let mode = std::fs::metadata(tls.join(k))?.permissions().mode() & 0o777;
        ensure!(mode == 0o600, "{k} is mode {mode:o}");
    }
    let scn = level_scenario(&dir, "acl", "")?;
    let mut run = spawn_group(
        minslip_run("14", &dir.join("report"))?
            .arg("--scenario")
            .arg(&scn),
        Stdio::null(),
    )?;
    let bridge = |walker: &str, config: &std::path::Path| {
        Command::new(minslip()?)
            .args(["zenoh-bridge", "--walker", walker, "--duration-s", "13"])
            .arg("--zenoh-config")
            .arg(config)
            .args(["--group", &run.id().to_string()])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn()
            .context("zenoh-bridge")
    };
    let pw_bridge = bridge("dante", std::path::Path::new(&pw_config))?;
    let tls_bridge = bridge("dante-tls", &tls.join("walker.json5"))?;
    // Every station at once: (name, walker, its configuration or none, pitch).
    let stations: Vec<(&str, &str, Option<std::path::PathBuf>, &str)> = vec![
        ("viewer", "dante", Some(station("viewer")?), "-1.0"),
        ("ground", "dante", Some(station("ground")?), "1.2"),
        (
            "tls-look",
            "dante-tls",
            Some(tls.join("look.json5")),
            "-2.0",
        ),
        (
            "tls-ground",
            "dante-tls",
            Some(tls.join("ground.json5")),
            "0.8",
        ),
        ("anonymous", "dante", None, "0.5"),
    ];
    let pw_ep2 = pw_ep.clone();
    let handles: Vec<_> = stations
        .into_iter()
        .map(|(name, walker, cfg, pitch)| {
            let ep = pw_ep2.clone();
            std::thread::spawn(move || -> Result<(String, Option<i32>, Value)> {
                std::thread::sleep(Duration::from_secs(2));
                let mut c = Command::new(minslip()?);
                c.args([
                    "ground",
                    "--walker",
                    walker,
                    "--pitch-deg",
                    pitch,
                    "--roll-deg",
                    "0",
                ]);
                c.args(["--watch-s", "6", "--json"]);
                match &cfg {
                    Some(cfg) => c.arg("--zenoh-config").arg(cfg),
                    None => c.args(["--connect", &ep]),
                };
                let o = output_within(&mut c, Duration::from_secs(40))?;
                let v: Value = serde_json::from_slice(&o.stdout)
                    .with_context(|| String::from_utf8_lossy(&o.stderr).into_owned())?;
                Ok((name.to_string(), o.status.code(), v))
            })
        })
        .collect();
    let mut seen = std::collections::BTreeMap::new();
    for h in handles {
        let (name, code, v) = h
            .join()
            .map_err(|_| anyhow::anyhow!("a station panicked"))??;
        seen.insert(name, (code, v));
    }
    let run_ok = run.wait()?.success();
    let (pw_b, tls_b) = (
        pw_bridge.wait_with_output()?,
        tls_bridge.wait_with_output()?,
    );
    for name in ["ground", "tls-ground"] {
        let (code, v) = &seen[name];
        ensure!(*code == Some(0) && v["acknowledged"] == true, "{name}: {v}");
    }
    // The viewers read the walker's state (the ground's replies among it); their commands
    // were dropped by zenoh: none answered, none in force (exit 5).
    for name in ["viewer", "tls-look"] {
        let (code, v) = &seen[name];
        ensure!(*code == Some(5), "{name} exited {code:?}: {v}");
        ensure!(
            v["acknowledged"] == false
                && v["command_ids"].as_array().is_some_and(Vec::is_empty)
                && num(v, "/commands_sent")? >= 1.0
                && num(v, "/loop_status")? >= 4.0,
            "{name}: {v}"
        );
    }
    // Without credentials nothing of the walker is seen.
    let (code, v) = &seen["anonymous"];
    ensure!(*code == Some(5), "anonymous exited {code:?}");
    ensure!(
        v["walkers"].as_array().is_some_and(Vec::is_empty) && num(v, "/loop_status")? == 0.0,
        "anonymous: {v}"
    );
    ensure!(run_ok, "run failed");
    // Only the ground stations' commands reached the bridges (and so the loop).
    for (b, name) in [(&pw_b, "ground"), (&tls_b, "tls-ground")] {
        let bs: Value = serde_json::from_slice(&b.stdout)?;
        ensure!(
            num(&bs, "/commands_in")? == num(&seen[name].1, "/commands_sent")?
                && num(&bs, "/commands_refused")? == 0.0,
            "{name}'s bridge {bs}"
        );
    }
    let r = json(&dir.join("report").join("report.json"))?;
    let target = num(&r, "/target_pitch_deg")?;
    ensure!(
        r["target_source"] == "ground" && [1.2, 0.8].iter().any(|p| (target - p).abs() < 1e-9),
        "{target} from {}",
        r["target_source"]
    );
    Ok(())
}
