//! Onboard deployment (issue 8): `minslip install` writes units systemd accepts, the units'
//! commands run the group without a launcher, and `minslip top` watches it from outside.

use anyhow::{Context, Result, ensure};
use minslip_messages::ServiceId;
use minslip_node::ServiceStats;
use minslip_tests::{minslip, num, output_within, scratch, shm_left};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

fn install(dir: &Path) -> Result<Value> {
    let out = output_within(
        Command::new(minslip()?)
            .args(["install", "--rig", "dante", "--json"])
            .args(["--zenoh-listen", "tcp/0.0.0.0:7447", "--prefix"])
            .arg(dir),
        Duration::from_secs(30),
    )?;
    ensure!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    Ok(serde_json::from_slice(&out.stdout)?)
}

#[test]
fn install_writes_units_that_systemd_accepts() -> Result<()> {
    let dir = scratch("install")?;
    let r = install(&dir)?;
    let units: Vec<&str> = r["units"]
        .as_array()
        .context("units")?
        .iter()
        .filter_map(Value::as_str)
        .collect();
    // Five loop services, the zenoh bridge, the target.
    ensure!(units.len() == 7, "{units:?}");
    let target = std::fs::read_to_string(dir.join("lib/systemd/system/minslip.target"))?;
    ensure!(
        target.contains("Wants=minslip-actuator-emulator.service")
            && target.contains("minslip-zenoh-bridge.service"),
        "{target}"
    );
    let env = std::fs::read_to_string(dir.join("etc/minslip/minslip.env"))?;
    ensure!(env.contains("MINSLIP_GROUP=minslip_onboard_"), "{env}");
    // The tool is part of systemd; where it is installed, it must accept every unit without
    // a warning (it reports unknown keys and bad values on stderr with exit code 0).
    if Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .is_ok()
    {
        let out = output_within(
            Command::new("systemd-analyze").arg("verify").args(&units),
            Duration::from_secs(60),
        )?;
        let err = String::from_utf8_lossy(&out.stderr);
        ensure!(
            out.status.success() && err.trim().is_empty(),
            "systemd-analyze verify: {err}"
        );
    }
    Ok(())
}

/// `KEY=value` lines of an environment file.
fn env_of(path: &Path) -> Result<BTreeMap<String, String>> {
    Ok(std::fs::read_to_string(path)?
        .lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect())
}

struct Group(Vec<Child>);

impl Drop for Group {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

#[test]
fn the_installed_units_run_the_group_and_top_watches_it() -> Result<()> {
    let dir = scratch("onboard")?;
    install(&dir)?;
    let mut env = env_of(&dir.join("etc/minslip/minslip.env"))?;
    // This test's own group and state directory, not the machine's onboard group.
    let group = format!("minslip_onboardtest{}_", std::process::id());
    env.insert("MINSLIP_GROUP".into(), group.clone());
    env.insert(
        "MINSLIP_STATE_DIR".into(),
        dir.join("state").display().to_string(),
    );
    std::fs::create_dir_all(dir.join("state"))?;
    let mut g = Group(Vec::new());
    let units = dir.join("lib/systemd/system");
    for svc in [
        "actuator-emulator",
        "sensor-ingest",
        "foot-estimator",
        "msza-solver",
        "trajectory",
    ] {
        let unit = std::fs::read_to_string(units.join(format!("minslip-{svc}.service")))?;
        let exec = unit
            .lines()
            .find_map(|l| l.strip_prefix("ExecStart="))
            .context("ExecStart")?;
        // What systemd does with the line: split, expand ${VAR} from the environment file.
        let argv: Vec<String> = exec
            .split_whitespace()
            .map(
                |w| match w.strip_prefix("${").and_then(|w| w.strip_suffix('}')) {
                    Some(k) => env.get(k).cloned().unwrap_or_default(),
                    None => w.to_string(),
                },
            )
            .collect();
        g.0.push(
            Command::new(&argv[0])
                .args(&argv[1..])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()?,
        );
    }
    std::thread::sleep(Duration::from_millis(1500));
    let out = output_within(
        Command::new(minslip()?).args(["top", "--once", "--json", "--group", &group]),
        Duration::from_secs(30),
    )?;
    ensure!(
        out.status.success(),
        "top: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let top: Value = serde_json::from_slice(&out.stdout)?;
    let services = top["services"].as_array().context("services")?;
    ensure!(services.len() == 5, "{top}");
    for s in services {
        ensure!(s["state"] == "running", "{s}");
        ensure!(num(s, "/rate_hz")? > 100.0, "{s}");
    }
    ensure!(num(&top, "/loop_status/ticks")? > 500.0, "{top}");
    ensure!(num(&top, "/loop_status/e2e_us/count")? > 0.0, "{top}");
    ensure!(top["loop_status"]["length_m"].as_array().map(Vec::len) == Some(8));
    // systemctl stop: SIGTERM to each; each writes its statistics into the state directory.
    for c in &g.0 {
        // SAFETY: signalling our own children.
        unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
    }
    for c in &mut g.0 {
        ensure!(c.wait()?.success());
    }
    let emu = ServiceStats::read(&dir.join("state"), ServiceId::ActuatorEmulator)?;
    ensure!(
        emu.counters().get("ticks").is_some_and(|t| *t > 500),
        "{:?}",
        emu.counters()
    );
    // No launcher cleans this group: the processes' own exit leaves only iceoryx2's
    // management files, which the next start of the group reuses; remove them here.
    for f in shm_left(&group) {
        let _ = std::fs::remove_file(Path::new("/dev/shm").join(f));
    }
    Ok(())
}
