//! Helpers for minslip's end-to-end tests: find the `minslip` binary built by the same
//! `cargo test --workspace`, run it, read its reports, and check `/dev/shm`.

use anyhow::{Context, Result, bail};
use minslip_messages::attitude_command::AttitudeCommand;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The chain's hops as reports name them (a documented contract, so spelled out here rather
/// than taken from the code under test).
pub const CHAIN_HOPS: [&str; 5] = [
    "raw_frame",
    "sensor_sample",
    "foot_estimate",
    "leg_targets",
    "setpoints",
];

/// The `minslip` binary next to the test executable (`target/<profile>/minslip`).
pub fn minslip() -> Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .context("test executable has no target dir")?;
    let bin = dir.join("minslip");
    if !bin.exists() {
        bail!(
            "{} not found: run the tests with `cargo test --release --workspace` (it builds the binary)",
            bin.display()
        );
    }
    Ok(bin)
}

/// A fresh scratch directory for one test.
pub fn scratch(name: &str) -> Result<PathBuf> {
    let d = std::env::temp_dir().join(format!("minslip-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d)?;
    Ok(d)
}

/// Runs `minslip ARGS`, returning its output.
pub fn run(args: &[&str]) -> Result<Output> {
    Command::new(minslip()?)
        .args(args)
        .output()
        .with_context(|| format!("running minslip {}", args.join(" ")))
}

/// Writes `<dir>/<name>.scenario.toml`: level at 0.3 s, then `rest` (more commands and
/// faults, TOML); returns its path.
pub fn level_scenario(dir: &Path, name: &str, rest: &str) -> Result<PathBuf> {
    let path = dir.join(format!("{name}.scenario.toml"));
    let text = format!(
        "name = \"{name}\"\n[[commands]]\nat_s = 0.3\npitch_deg = 0.0\nroll_deg = 0.0\n{rest}"
    );
    std::fs::write(&path, text).with_context(|| format!("{}", path.display()))?;
    Ok(path)
}

/// `minslip run --duration-s SECONDS --report-dir DIR` on the default rig.
pub fn minslip_run(seconds: &str, report_dir: &Path) -> Result<Command> {
    let mut cmd = Command::new(minslip()?);
    cmd.args(["run", "--duration-s", seconds, "--report-dir"])
        .arg(report_dir);
    Ok(cmd)
}

/// The strings of the JSON array at `key`, or an error naming the key.
pub fn strings<'a>(v: &'a serde_json::Value, key: &str) -> Result<Vec<&'a str>> {
    Ok(v[key]
        .as_array()
        .with_context(|| format!("no array {key} in {v}"))?
        .iter()
        .filter_map(serde_json::Value::as_str)
        .collect())
}

/// Starts `cmd` in its own process group (so a test can kill the whole group), its stdout
/// discarded and its stderr to `stderr`.
pub fn spawn_group(
    cmd: &mut Command,
    stderr: impl Into<std::process::Stdio>,
) -> Result<std::process::Child> {
    use std::os::unix::process::CommandExt;
    cmd.stdout(std::process::Stdio::null())
        .stderr(stderr)
        .process_group(0)
        .spawn()
        .with_context(|| format!("starting {cmd:?}"))
}

/// Reads a JSON file.
pub fn json(path: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    Ok(serde_json::from_str(&text)?)
}

/// `/dev/shm` entries starting with `prefix`.
pub fn shm_left(prefix: &str) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(prefix))
                .collect()
        })
        .unwrap_or_default()
}

/// A number from a JSON value by pointer, or an error naming the pointer.
pub fn num(v: &serde_json::Value, ptr: &str) -> Result<f64> {
    v.pointer(ptr)
        .and_then(serde_json::Value::as_f64)
        .with_context(|| format!("no number at {ptr} in {v}"))
}

/// Runs `cmd`, a `minslip run` writing its report into `report_dir`, for at most two minutes;
/// checks it succeeded and left nothing of the run in `/dev/shm`; returns `report.json`.
pub fn run_report(cmd: &mut Command, report_dir: &Path) -> Result<serde_json::Value> {
    run_report_exit(cmd, report_dir, 0)
}

/// [`run_report`] for a run that must end with exit code `code` (its report is written on
/// every path).
pub fn run_report_exit(
    cmd: &mut Command,
    report_dir: &Path,
    code: i32,
) -> Result<serde_json::Value> {
    let out = output_within(cmd, std::time::Duration::from_secs(120))?;
    if out.status.code() != Some(code) {
        bail!(
            "{:?} exited with {:?}, not {code}: {}",
            cmd,
            out.status.code(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let r = json(&report_dir.join("report.json"))?;
    let prefix = r["prefix"].as_str().context("report has no prefix")?;
    let left = shm_left(prefix);
    if !left.is_empty() {
        bail!("{}: shared memory left: {left:?}", report_dir.display());
    }
    Ok(r)
}

/// Runs `cmd` in its own process group and waits at most `limit`; on time-out the whole group
/// is killed and the call fails (a hung loop must fail the test, not hang the run).
pub fn output_within(cmd: &mut Command, limit: std::time::Duration) -> Result<Output> {
    output_within_pid(cmd, limit).map(|(o, _)| o)
}

/// [`output_within`], also returning the child's pid (its run prefix is `minslip_<pid>_`).
pub fn output_within_pid(cmd: &mut Command, limit: std::time::Duration) -> Result<(Output, u32)> {
    use std::io::Read;
    use std::os::unix::process::CommandExt;
    use std::process::Stdio;
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()?;
    let mut so = child.stdout.take().context("stdout")?;
    let mut se = child.stderr.take().context("stderr")?;
    let out_t = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = so.read_to_end(&mut v);
        v
    });
    let err_t = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = se.read_to_end(&mut v);
        v
    });
    let t0 = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break s;
        }
        if t0.elapsed() > limit {
            // SAFETY: killing the process group we created.
            unsafe { libc::kill(-(child.id() as i32), libc::SIGKILL) };
            let _ = child.wait();
            bail!("timed out after {limit:?}");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let stdout = out_t.join().unwrap_or_default();
    let stderr = err_t.join().unwrap_or_default();
    Ok((
        Output {
            status,
            stdout,
            stderr,
        },
        child.id(),
    ))
}

/// A Python with the third-party readers of `tests/python/requirements.txt` (MCAP,
/// HdrHistogram, a Foxglove WebSocket client): `$MINSLIP_PYTHON` when set, else the venv
/// `target/minslip-pyenv`, made (once, from the package registry) when missing.
pub fn python() -> Result<PathBuf> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    if let Some(p) = std::env::var_os("MINSLIP_PYTHON") {
        return Ok(PathBuf::from(p));
    }
    let _held = LOCK
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let reqs = root.join("python").join("requirements.txt");
    let venv = minslip()?
        .parent()
        .and_then(Path::parent)
        .context("no target dir")?
        .join("minslip-pyenv");
    let py = venv.join("bin").join("python");
    let stamp = venv.join("requirements.txt");
    let want = std::fs::read_to_string(&reqs).with_context(|| format!("{}", reqs.display()))?;
    if std::fs::read_to_string(&stamp).ok().as_deref() == Some(want.as_str()) && py.exists() {
        return Ok(py);
    }
    let ok = |c: &mut Command, what: &str| -> Result<()> {
        let o = c.output().with_context(|| what.to_string())?;
        if !o.status.success() {
            bail!("{what} failed: {}", String::from_utf8_lossy(&o.stderr));
        }
        Ok(())
    };
    ok(
        Command::new("python3").args(["-m", "venv"]).arg(&venv),
        "python3 -m venv (install python3-venv, or set MINSLIP_PYTHON)",
    )?;
    ok(
        Command::new(&py)
            .args(["-m", "pip", "install", "-q", "-r"])
            .arg(&reqs),
        "pip install -r tests/python/requirements.txt",
    )?;
    std::fs::write(&stamp, want)?;
    Ok(py)
}

/// A `node_modules` with the third-party JavaScript clients of `tests/node/package.json`
/// (`@foxglove/ws-protocol`): `target/minslip-nodeenv`, installed (once, from the npm
/// registry) when missing; `node` and `npm` from the system (`.ci/run` installs them).
pub fn node_env() -> Result<PathBuf> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _held = LOCK
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let pkg = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("node")
        .join("package.json");
    let env = minslip()?
        .parent()
        .and_then(Path::parent)
        .context("no target dir")?
        .join("minslip-nodeenv");
    let stamp = env.join("package.json");
    let want = std::fs::read_to_string(&pkg).with_context(|| format!("{}", pkg.display()))?;
    if std::fs::read_to_string(&stamp).ok().as_deref() == Some(want.as_str())
        && env.join("node_modules").join("@foxglove").exists()
    {
        return Ok(env);
    }
    std::fs::create_dir_all(&env)?;
    std::fs::write(&stamp, &want)?;
    let o = Command::new("npm")
        .args(["install", "--no-audit", "--no-fund", "--prefix"])
        .arg(&env)
        .output()
        .context("npm install (install nodejs and npm)")?;
    if !o.status.success() {
        let _ = std::fs::remove_file(&stamp);
        bail!("npm install failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    Ok(env)
}

/// Runs `tests/python/<script>` with [`python`], returning its JSON output.
pub fn python_json(script: &str, args: &[&std::ffi::OsStr]) -> Result<serde_json::Value> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("python")
        .join(script);
    let o = Command::new(python()?)
        .arg(&path)
        .args(args)
        .output()
        .with_context(|| format!("running {}", path.display()))?;
    if !o.status.success() {
        bail!(
            "{script} failed: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        );
    }
    serde_json::from_slice(&o.stdout).with_context(|| format!("{script}: output is not JSON"))
}

/// The run's iceoryx2 prefix, from the configuration it writes for iceoryx2's tools.
pub fn run_prefix(report: &Path) -> Result<String> {
    let t0 = std::time::Instant::now();
    loop {
        if let Ok(text) = std::fs::read_to_string(report.join("config").join("iceoryx2.toml"))
            && let Some(p) = text
                .split('"')
                .find(|w| w.starts_with("minslip_") && w.ends_with('_'))
        {
            return Ok(p.to_string());
        }
        if t0.elapsed() > std::time::Duration::from_secs(20) {
            bail!("no prefix in {}", report.display());
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

/// An attitude command of another ground station (id `(1 << 32) + n`, `pitch_deg`), dated
/// `ahead_ns` after this clock: what a foreign publisher on a group's shared memory sends.
pub fn station_command(n: u64, pitch_deg: f64, ahead_ns: u64) -> AttitudeCommand {
    AttitudeCommand {
        command_id: (1 << 32) + n,
        issued_ns: minslip_transport::clock::monotonic_ns() + ahead_ns,
        pitch_rad: pitch_deg.to_radians(),
        roll_rad: 0.0,
        source: minslip_messages::attitude_command::source::GROUND,
        steps: 0,
    }
}

/// `minslip ARGS` within 30 s: (exit code, stdout, stderr).
pub fn minslip_out(args: &[&str]) -> Result<(i32, String, String)> {
    let out = output_within(
        Command::new(minslip()?).args(args),
        std::time::Duration::from_secs(30),
    )?;
    Ok((
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    ))
}

/// [`output_within`] for a command that must succeed: its stderr is the error otherwise.
pub fn ok_within(cmd: &mut Command, limit: std::time::Duration) -> Result<Output> {
    let out = output_within(cmd, limit)?;
    if !out.status.success() {
        bail!(
            "{cmd:?} exited with {:?}: {}",
            out.status.code(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(out)
}
