//! Cross-host over zenoh (issue 8): a running group, the zenoh bridge attached to it, and a
//! ground-station peer on loopback. State crosses to the ground, the ground's attitude command
//! crosses to the walker, which levels to it; the loop itself stays on iceoryx2.

use anyhow::{Context, Result, ensure};
use minslip_tests::{json, minslip, num, output_within, scratch, shm_left};
use serde_json::Value;
use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};
use std::time::Duration;

#[test]
fn commands_and_state_cross_between_two_zenoh_peers() -> Result<()> {
    let dir = scratch("zenoh")?;
    let scn = dir.join("s.scenario.toml");
    // The launcher levels at 0.3 s; the ground then asks for another attitude.
    std::fs::write(
        &scn,
        "name = \"ground\"\n[[commands]]\nat_s = 0.3\npitch_deg = 0.0\nroll_deg = 0.0\n",
    )?;
    let mut run = Command::new(minslip()?)
        .args(["run", "--duration-s", "12", "--scenario"])
        .arg(&scn)
        .arg("--report-dir")
        .arg(dir.join("report"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let bridge = Command::new(minslip()?)
        .args([
            "zenoh-bridge",
            "--walker",
            "dante",
            "--duration-s",
            "11",
            "--listen",
            &endpoint,
        ])
        .args(["--group", &run.id().to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()?;
    let ground = output_within(
        Command::new(minslip()?).args([
            "ground",
            "--walker",
            "dante",
            "--connect",
            &endpoint,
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
    // State crossed to the ground: heartbeats, loop statuses (2 Hz), foot estimates (10 Hz).
    ensure!(num(&g, "/status")? > 10.0, "{g}");
    ensure!(num(&g, "/loop_status")? >= 4.0, "{g}");
    ensure!(num(&g, "/foot_estimate")? > 10.0, "{g}");
    // The command crossed to the walker and is in force there.
    ensure!(g["acknowledged"] == true, "{g}");
    let b: Value = serde_json::from_slice(&bridge_out.stdout)?;
    ensure!(
        num(&b, "/commands_in")? >= 1.0 && num(&b, "/commands_refused")? == 0.0,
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
    let prefix = r["prefix"].as_str().context("prefix")?;
    ensure!(shm_left(prefix).is_empty(), "shared memory left");
    Ok(())
}
