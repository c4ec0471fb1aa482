//! Onboard deployment: `minslip install` writes units systemd accepts, the units'
//! commands run the group without a launcher, and `minslip top` watches it from outside.

use anyhow::{Context, Result, ensure};
use minslip_messages::ServiceId;
use minslip_node::ServiceStats;
use minslip_tests::{minslip, num, ok_within, output_within, scratch, shm_left, strings};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

fn install(dir: &Path) -> Result<Value> {
    let out = ok_within(
        Command::new(minslip()?)
            .args(["install", "--rig", "dante", "--json"])
            .args(["--zenoh-listen", "tcp/0.0.0.0:7447", "--prefix"])
            .arg(dir),
        Duration::from_secs(30),
    )?;
    Ok(serde_json::from_slice(&out.stdout)?)
}

#[test]
fn install_writes_units_that_systemd_accepts() -> Result<()> {
    let dir = scratch("install")?;
    let r = install(&dir)?;
    let units: Vec<&str> = strings(&r, "units")?;
    // Five loop services, the terrain mapper (the default rig's ground is uneven), the zenoh
    // bridge, the target.
    ensure!(units.len() == 8, "{units:?}");
    ensure!(
        units
            .iter()
            .any(|u| u.ends_with("minslip-terrain-mapper.service"))
    );
    let mapper =
        std::fs::read_to_string(dir.join("lib/systemd/system/minslip-terrain-mapper.service"))?;
    // Off the loop's CPU, and never given the loop's real-time priority.
    ensure!(
        mapper.contains("CPUAffinity=0") && !mapper.contains("LimitRTPRIO"),
        "{mapper}"
    );
    let target = std::fs::read_to_string(dir.join("lib/systemd/system/minslip.target"))?;
    ensure!(
        target.contains("Wants=minslip-actuator-emulator.service")
            && target.contains("minslip-zenoh-bridge.service"),
        "{target}"
    );
    let env = std::fs::read_to_string(dir.join("etc/minslip/minslip.env"))?;
    ensure!(env.contains("MINSLIP_GROUP=minslip_onboard_"), "{env}");
    // zenoh: a configuration with authentication and access control, its users made once,
    // both root-only, the passwords in the install's own output.
    use std::os::unix::fs::PermissionsExt;
    let zcfg = dir.join("etc/minslip/zenoh.json5");
    let users = dir.join("etc/minslip/zenoh-users.txt");
    for f in [&zcfg, &users] {
        let mode = std::fs::metadata(f)?.permissions().mode() & 0o777;
        ensure!(mode == 0o600, "{}: mode {mode:o}", f.display());
    }
    let zt = std::fs::read_to_string(&zcfg)?;
    ensure!(
        zt.contains("access_control")
            && zt.contains("dictionary_file")
            && zt.contains("tcp/0.0.0.0:7447"),
        "{zt}"
    );
    let made: Vec<&str> = r["zenoh_users"]
        .as_array()
        .context("zenoh_users")?
        .iter()
        .filter_map(|u| u["user"].as_str())
        .collect();
    ensure!(made == ["ground", "viewer"], "{made:?}");
    let zunit =
        std::fs::read_to_string(dir.join("lib/systemd/system/minslip-zenoh-bridge.service"))?;
    ensure!(
        zunit.contains(&format!("--zenoh-config {}", zcfg.display())),
        "{zunit}"
    );
    let users_before = std::fs::read_to_string(&users)?;
    // A second install over the first is refused whole (naming --force), the first's files as
    // they were; with --force it replaces them.
    let env_path = dir.join("etc/minslip/minslip.env");
    std::fs::write(&env_path, format!("{env}# the operator's note\n"))?;
    let again = Command::new(minslip()?)
        .args(["install", "--rig", "dante", "--prefix"])
        .arg(&dir)
        .output()?;
    let err = String::from_utf8_lossy(&again.stderr);
    ensure!(
        again.status.code() == Some(1) && err.contains("already exists") && err.contains("--force"),
        "{err}"
    );
    ensure!(std::fs::read_to_string(&env_path)?.ends_with("# the operator's note\n"));
    let forced = ok_within(
        Command::new(minslip()?)
            .args(["install", "--rig", "dante", "--force", "--json"])
            .args(["--zenoh-listen", "tcp/0.0.0.0:7447", "--prefix"])
            .arg(&dir),
        Duration::from_secs(30),
    )?;
    ensure!(std::fs::read_to_string(&env_path)? == env, "not replaced");
    // The users and their passwords are kept, and said to be.
    let f: Value = serde_json::from_slice(&forced.stdout)?;
    ensure!(
        f["zenoh_users"].as_array().is_some_and(Vec::is_empty),
        "{f}"
    );
    ensure!(
        std::fs::read_to_string(&users)? == users_before,
        "the users were made again"
    );
    // The tool is part of systemd; where it is installed, it must accept every unit without
    // a warning (it reports unknown keys and bad values on stderr with exit code 0).
    if Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .is_ok()
    {
        let out = ok_within(
            Command::new("systemd-analyze").arg("verify").args(&units),
            Duration::from_secs(60),
        )?;
        let err = String::from_utf8_lossy(&out.stderr);
        ensure!(
            out.status.success() && err.trim().is_empty(),
            "systemd-analyze verify: {err}"
        );
        // The sandboxing: systemd's own exposure score of every service unit (0 safest,
        // 10 none at all; 9.6 before the units were sandboxed). README.md gives the figures.
        for u in units.iter().filter(|u| u.ends_with(".service")) {
            let out = output_within(
                Command::new("systemd-analyze").args(["security", "--offline=true", u]),
                Duration::from_secs(60),
            )?;
            let text = String::from_utf8_lossy(&out.stdout);
            let score: f64 = text
                .lines()
                .find_map(|l| l.split("Overall exposure level for ").nth(1))
                .and_then(|l| l.split(": ").nth(1))
                .and_then(|l| l.split_whitespace().next())
                .and_then(|x| x.parse().ok())
                .with_context(|| format!("no exposure score for {u}: {text}"))?;
            let limit = if u.ends_with("zenoh-bridge.service") {
                3.0
            } else {
                2.0
            };
            ensure!(score <= limit, "{u}: exposure {score} over {limit}");
        }
    }
    Ok(())
}

/// Names and paths that are not safe in a unit file or a zenoh key are refused, naming them.
#[test]
fn install_refuses_what_would_inject_into_the_units() -> Result<()> {
    let dir = scratch("install-bad")?;
    let rig_with = |name: &str| -> Result<String> {
        let text =
            minslip_rig::EMBEDDED[0]
                .2
                .replacen("name = \"dante\"", &format!("name = {name}"), 1);
        ensure!(text != minslip_rig::EMBEDDED[0].2, "rig name not replaced");
        let p = dir.join(format!("r{}.toml", text.len()));
        std::fs::write(&p, text)?;
        Ok(p.display().to_string())
    };
    let exe = dir.join("min slip");
    std::fs::copy(minslip()?, &exe)?;
    let exe_nl = dir.join("minslip\nExecStartPre=x");
    std::fs::copy(minslip()?, &exe_nl)?;
    let prefix = dir.join("root").display().to_string();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "--rig".into(),
                rig_with("\"dan\\nExecStartPre=/bin/false\\nte\"")?,
            ],
            "name = \"dan\\nExecStartPre=/bin/false\\nte\": must be one line",
        ),
        (
            vec!["--rig".into(), rig_with("\"a/**/b\"")?],
            "name: walker name \"a/**/b\": only ASCII letters",
        ),
        (
            vec!["--rig".into(), rig_with("\"dante 2\"")?],
            "name: walker name \"dante 2\"",
        ),
        (
            vec![
                "--rig".into(),
                "dante".into(),
                "--exe".into(),
                exe.display().to_string(),
            ],
            "cannot go into a systemd unit",
        ),
        (
            vec![
                "--rig".into(),
                "dante".into(),
                "--exe".into(),
                exe_nl.display().to_string(),
            ],
            "'\\n' cannot go into a systemd unit",
        ),
    ];
    for (args, want) in cases {
        let out = Command::new(minslip()?)
            .arg("install")
            .args(&args)
            .args(["--prefix", &prefix])
            .output()?;
        let err = String::from_utf8_lossy(&out.stderr);
        ensure!(
            out.status.code() == Some(1),
            "{args:?}: {:?} {err}",
            out.status
        );
        ensure!(err.contains(want), "{args:?}: '{err}' lacks '{want}'");
    }
    // Nothing was written by the refused installs.
    ensure!(!dir.join("root").exists(), "a refused install wrote files");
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
