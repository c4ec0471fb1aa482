//! What minslip writes and what it says, at its trust boundaries: no error path removes or
//! overwrites a file minslip did not make (device nodes, the input log, a previous run, a
//! user's file), every run writes its report, a partial replay is never "identical", the log's
//! summary, CSV and MCAP agree on a damaged log, and an attacher to a group that does not
//! exist fails and leaves nothing in `/dev/shm`.

use anyhow::{Context, Result, ensure};
use minslip_record::{LogWriter, read};
use minslip_tests::{json, minslip_out, minslip_run, num, output_within, scratch, shm_left};
use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A short recorded run in `dir/r` (its log).
fn recorded(dir: &Path, secs: &str) -> Result<PathBuf> {
    let report = dir.join("r");
    let out = output_within(&mut minslip_run(secs, &report)?, Duration::from_secs(90))?;
    ensure!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    Ok(report.join("run.mslog"))
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// CRC-32 of a file, to see that it did not change.
fn sum(p: &Path) -> Result<u32> {
    Ok(crc32fast::hash(&std::fs::read(p).with_context(|| s(p))?))
}

#[test]
fn no_export_removes_or_overwrites_what_it_did_not_make() -> Result<()> {
    let dir = scratch("trust-exports")?;
    let log = recorded(&dir, "2")?;
    let before = sum(&log)?;
    // Device nodes: refused, with or without --force, and still device nodes afterwards.
    for dev in ["/dev/null", "/dev/full"] {
        for force in [false, true] {
            let mut args = vec!["log", log.to_str().context("path")?, "--mcap", dev];
            if force {
                args.push("--force");
            }
            let (code, _, err) = minslip_out(&args)?;
            ensure!(
                code == 1 && err.contains(dev) && err.contains("not a regular file"),
                "{args:?}: {code} {err}"
            );
            let (code, _, err) =
                minslip_out(&["log", &s(&log), "--topic", "setpoints", "--csv", dev])?;
            ensure!(code == 1 && err.contains("not a regular file"), "{err}");
            ensure!(
                std::fs::symlink_metadata(dev).is_ok_and(|m| m.file_type().is_char_device()),
                "{dev} is gone or no longer a device"
            );
        }
    }
    // The log itself, by its name and by a hard link: refused, the log unchanged.
    let link = dir.join("link.mcap");
    std::fs::hard_link(&log, &link)?;
    for target in [&log, &link] {
        let (code, _, err) = minslip_out(&["log", &s(&log), "--mcap", &s(target), "--force"])?;
        ensure!(
            code == 1 && err.contains("same file as the input"),
            "{code} {err}"
        );
    }
    ensure!(sum(&log)? == before, "the log changed");
    // A user's file: kept without --force, replaced whole with it.
    let csv = dir.join("mine.csv");
    std::fs::write(&csv, "the user's own data\n")?;
    let (code, _, err) =
        minslip_out(&["log", &s(&log), "--topic", "setpoints", "--csv", &s(&csv)])?;
    ensure!(code == 1 && err.contains("--force"), "{err}");
    ensure!(std::fs::read_to_string(&csv)? == "the user's own data\n");
    let (code, _, err) = minslip_out(&[
        "log",
        &s(&log),
        "--topic",
        "setpoints",
        "--csv",
        &s(&csv),
        "--force",
    ])?;
    ensure!(code == 0, "{err}");
    let written = std::fs::read_to_string(&csv)?;
    // `-` is standard output: the same bytes.
    let (code, stdout, _) = minslip_out(&["log", &s(&log), "--topic", "setpoints", "--csv", "-"])?;
    ensure!(
        code == 0 && stdout == written,
        "stdout differs from the file"
    );
    ensure!(
        written
            .lines()
            .next()
            .is_some_and(|h| h.starts_with("seq,")),
        "{written:.200}"
    );
    // An MCAP written, then a second refused (the first kept), then replaced with --force.
    let mcap = dir.join("out.mcap");
    let (code, _, err) = minslip_out(&["log", &s(&log), "--mcap", &s(&mcap)])?;
    ensure!(code == 0, "{err}");
    let first = sum(&mcap)?;
    let (code, _, err) = minslip_out(&["log", &s(&log), "--mcap", &s(&mcap)])?;
    ensure!(code == 1 && err.contains("already exists"), "{err}");
    ensure!(sum(&mcap)? == first, "the first MCAP changed");
    // No temporary file of any of these is left beside the targets.
    let left: Vec<String> = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    ensure!(left.is_empty(), "temporary files left: {left:?}");
    Ok(())
}

#[test]
fn a_second_run_into_a_report_directory_is_refused_unless_forced() -> Result<()> {
    let dir = scratch("trust-rerun")?;
    let report = dir.join("r");
    let out = output_within(
        minslip_run("2", &report)?.arg("--mcap"),
        Duration::from_secs(90),
    )?;
    ensure!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let kept: Vec<(&str, u32)> = ["run.mcap", "run.mslog", "report.json", "latency.hlog"]
        .into_iter()
        .map(|f| Ok((f, sum(&report.join(f))?)))
        .collect::<Result<_>>()?;
    // Refused at once (no run), naming --force; the first run's files are as they were.
    let again = output_within(
        minslip_run("2", &report)?.args(["--mcap", "--json"]),
        Duration::from_secs(30),
    )?;
    let err = String::from_utf8_lossy(&again.stderr);
    ensure!(again.status.code() == Some(1), "{err}");
    ensure!(
        err.contains("already holds a run") && err.contains("--force"),
        "{err}"
    );
    // The report on stdout says it never started and was not written over the first's.
    let r: serde_json::Value = serde_json::from_slice(&again.stdout)?;
    ensure!(
        r["started"] == false && r["report_error"].is_string(),
        "{r}"
    );
    for (f, crc) in &kept {
        ensure!(sum(&report.join(f))? == *crc, "{f} changed");
    }
    // With --force the run replaces them.
    let forced = output_within(
        minslip_run("2", &report)?.args(["--mcap", "--force"]),
        Duration::from_secs(90),
    )?;
    ensure!(
        forced.status.success(),
        "{}",
        String::from_utf8_lossy(&forced.stderr)
    );
    ensure!(
        sum(&report.join("run.mcap"))? != kept[0].1,
        "run.mcap not replaced"
    );
    let r = json(&report.join("report.json"))?;
    ensure!(r["started"] == true && num(&r, "/ticks")? > 1000.0, "{r}");
    Ok(())
}

#[test]
fn a_run_that_cannot_start_still_writes_its_report() -> Result<()> {
    let dir = scratch("trust-nostart")?;
    let report = dir.join("r");
    // The log's name taken by a directory of the user's: refused, never removed.
    std::fs::create_dir_all(report.join("run.mslog"))?;
    std::fs::write(report.join("run.mslog").join("keep"), "mine")?;
    let out = output_within(
        minslip_run("2", &report)?.arg("--json"),
        Duration::from_secs(30),
    )?;
    let err = String::from_utf8_lossy(&out.stderr);
    ensure!(out.status.code() == Some(1), "{err}");
    ensure!(
        err.contains("run.mslog") && err.contains("a directory"),
        "{err}"
    );
    // The same report on stdout and in report.json: not started, why, nothing measured.
    let printed: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    let r = json(&report.join("report.json"))?;
    for v in [&printed, &r] {
        ensure!(v["started"] == false, "{v}");
        ensure!(
            v["failure"]
                .as_str()
                .is_some_and(|f| f.contains("run.mslog")),
            "{v}"
        );
        ensure!(num(v, "/ticks")? == 0.0, "{v}");
    }
    ensure!(std::fs::read_to_string(report.join("run.mslog").join("keep"))? == "mine");
    Ok(())
}

/// `src` rewritten into `dst` with every terrain map after the first third cut to 1000 bytes
/// (checksums valid: a writer wrote them so).
fn with_short_maps(src: &Path, dst: &Path) -> Result<u64> {
    let log = read(src)?;
    let maps = log.records.iter().filter(|r| r.topic == 10).count();
    let mut w = LogWriter::create(
        dst,
        &log.header,
        u64::MAX,
        &minslip_outfile::Rules::default(),
    )?;
    let (mut seen, mut cut) = (0, 0u64);
    for r in &log.records {
        let mut r = r.clone();
        if r.topic == 10 {
            seen += 1;
            if seen > maps / 3 {
                r.payload.truncate(1000);
                cut += 1;
            }
        }
        w.push(&r)?;
    }
    w.write_chunk()?;
    Ok(cut)
}

#[test]
fn a_damaged_log_reads_the_same_everywhere_and_replays_as_partial() -> Result<()> {
    let dir = scratch("trust-partial")?;
    let log = recorded(&dir, "3")?;
    let bad = dir.join("short-maps.mslog");
    let cut = with_short_maps(&log, &bad)?;
    ensure!(cut >= 10, "only {cut} maps cut");
    // The replay names what it could not compare and exits 5; what it compared is identical.
    let (code, so, se) = minslip_out(&["replay", &s(&bad), "--json"])?;
    ensure!(code == 5, "{code} {so}{se}");
    let r: serde_json::Value = serde_json::from_str(&so)?;
    ensure!(r["verdict"] == "partial" && r["identical"] == false, "{r}");
    let est = &r["stages"][0];
    ensure!(est["stage"] == "foot_estimate", "{est}");
    ensure!(num(est, "/unchecked")? > 500.0, "{est}");
    ensure!(num(est, "/identical")? == num(est, "/compared")?, "{est}");
    ensure!(
        est["unchecked_first"][0]["reason"] == "no-map",
        "{}",
        est["unchecked_first"]
    );
    let damage = r["damage"].as_array().context("damage")?;
    ensure!(
        damage.iter().any(|d| d["what"]
            .as_str()
            .is_some_and(|w| w.contains("terrain_map records of the wrong size"))
            && d["records_lost"] == cut),
        "{damage:?}"
    );
    let (code, text, _) = minslip_out(&["replay", &s(&bad)])?;
    ensure!(
        code == 5 && text.contains("PARTIAL REPLAY") && !text.contains("byte-identical"),
        "{text}"
    );
    // The summary, the CSV and the MCAP hold the same maps: those of the right size.
    let (code, summary, _) = minslip_out(&["log", &s(&bad)])?;
    ensure!(
        code == 0 && summary.contains("of the wrong size"),
        "{summary}"
    );
    let maps: u64 = summary
        .lines()
        .find(|l| l.trim_start().starts_with("terrain_map"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|n| n.parse().ok())
        .context(summary.clone())?;
    let all = read(&log)?.records.iter().filter(|r| r.topic == 10).count() as u64;
    ensure!(
        maps == all - cut,
        "{maps} maps in the summary, {all} - {cut} expected"
    );
    let (code, csv, err) = minslip_out(&["log", &s(&bad), "--topic", "terrain_map", "--csv", "-"])?;
    ensure!(code == 0 && err.contains("of the wrong size"), "{err}");
    ensure!(
        csv.lines().count() as u64 == maps + 1,
        "{} CSV lines",
        csv.lines().count()
    );
    let mcap = dir.join("short.mcap");
    let (code, text, _) = minslip_out(&["log", &s(&bad), "--mcap", &s(&mcap)])?;
    let in_mcap: u64 = text
        .lines()
        .find(|l| l.trim_start().starts_with("/minslip/terrain_map"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|n| n.parse().ok())
        .context(text.clone())?;
    ensure!(code == 0 && in_mcap == maps, "{text}");
    Ok(())
}

#[test]
fn an_attacher_to_a_group_that_is_not_there_fails_and_leaves_nothing() -> Result<()> {
    let group = format!("minslip_typo{}_", std::process::id());
    let g = group.as_str();
    for args in [
        vec!["top", "--group", g, "--once"],
        vec![
            "foxglove",
            "--group",
            g,
            "--listen",
            "127.0.0.1:0",
            "--duration-s",
            "1",
        ],
        vec!["zenoh-bridge", "--group", g, "--duration-s", "1"],
    ] {
        let (code, _, err) = minslip_out(&args)?;
        ensure!(code == 1 && err.contains(g), "{args:?}: {code} {err}");
    }
    ensure!(shm_left(g).is_empty(), "{:?}", shm_left(g));
    Ok(())
}

/// A peer's clock is not trusted: a command a foreign publisher on the group's shared memory
/// dates 1000 s ahead is refused by every stage that takes commands (counted), and the next
/// command of the scenario is still the one in force at the end.
#[test]
fn a_command_from_the_future_is_refused_and_locks_nothing_out() -> Result<()> {
    use minslip_messages::attitude_command::AttitudeCommand;
    use minslip_transport::{Publish, Transport};
    let dir = scratch("trust-future")?;
    let report = dir.join("r");
    let scn = minslip_tests::level_scenario(
        &dir,
        "future",
        "[[commands]]\nat_s = 3.0\npitch_deg = 1.0\nroll_deg = 0.0\n",
    )?;
    let mut run = minslip_tests::spawn_group(
        minslip_run("6", &report)?.arg("--scenario").arg(&scn),
        std::process::Stdio::null(),
    )?;
    let prefix = minslip_tests::run_prefix(&report)?;
    std::thread::sleep(Duration::from_millis(1500));
    {
        let t =
            minslip_transport::iox::Iox::<minslip_transport::iox::LoopIpc>::new("future", &prefix)?;
        let mut publ = t.publisher::<AttitudeCommand>()?;
        publ.publish(&minslip_tests::station_command(77, 4.0, 1_000_000_000_000))?;
        // Held a moment, so the stages' subscribers get it.
        std::thread::sleep(Duration::from_millis(300));
    }
    ensure!(run.wait()?.success(), "run failed");
    let r = json(&report.join("report.json"))?;
    ensure!(
        r["target_source"] == "scenario" && (num(&r, "/target_pitch_deg")? - 1.0).abs() < 1e-9,
        "the command in force at the end: {} from {}",
        r["target_pitch_deg"],
        r["target_source"]
    );
    for stage in ["msza-solver", "foot-estimator"] {
        ensure!(
            num(&r, &format!("/counters/{stage}/future_commands"))? >= 1.0,
            "{stage}: {}",
            r["counters"][stage]
        );
    }
    Ok(())
}

/// A free TCP port on loopback (bound and released).
fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// Waits until something listens on `port`.
fn listening(port: u16) -> Result<()> {
    let t0 = std::time::Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        ensure!(
            t0.elapsed() < Duration::from_secs(30),
            "nothing listens on {port}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}

/// The pid of the `minslip foxglove` process `parent` started.
fn view_pid(parent: u32) -> Result<u32> {
    let t0 = std::time::Instant::now();
    loop {
        for e in std::fs::read_dir("/proc")?.filter_map(|e| e.ok()) {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
            let ppid = stat
                .rsplit(')')
                .next()
                .and_then(|r| r.split_whitespace().nth(1))
                .and_then(|p| p.parse::<u32>().ok());
            let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            if ppid == Some(parent) && cmd.split(|b| *b == 0).any(|a| a == b"foxglove") {
                return Ok(pid);
            }
        }
        ensure!(
            t0.elapsed() < Duration::from_secs(20),
            "no view of {parent}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Resident memory of `pid`, bytes (0 once it is gone).
fn rss(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse::<u64>().ok())
        .map_or(0, |kb| kb * 1024)
}

/// `foxglove_load.py MODE` against `port`: its JSON.
fn load(mode: &str, port: u16, n: u32, secs: f64) -> Result<serde_json::Value> {
    let url = format!("ws://127.0.0.1:{port}");
    let args: Vec<std::ffi::OsString> = [mode, &url, &n.to_string(), &secs.to_string()]
        .iter()
        .map(Into::into)
        .collect();
    let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
    minslip_tests::python_json("foxglove_load.py", &args)
}

/// Outside clients of the live view are bounded: clients that subscribe to the terrain map and
/// never read hold at most their byte budget each (the oldest dropped and counted, the view's
/// memory bounded), connections past the cap get a 503, silent clients and unfinished
/// handshakes are closed on time, and the run's report says all of it.
#[test]
fn the_live_views_outside_clients_are_bounded() -> Result<()> {
    let dir = scratch("trust-clients")?;
    let report = dir.join("r");
    let port = free_port()?;
    let listen = format!("127.0.0.1:{port}");
    let mut run = minslip_tests::spawn_group(
        minslip_run("24", &report)?.args([
            "--no-record",
            "--foxglove",
            &listen,
            "--foxglove-client-buffer-mb",
            "2",
            "--foxglove-max-clients",
            "6",
            "--foxglove-idle-timeout-s",
            "6",
            "--foxglove-handshake-timeout-s",
            "2",
            "--foxglove-allow-origin",
            "https://app.foxglove.dev",
        ]),
        std::process::Stdio::null(),
    )?;
    listening(port)?;
    let view = view_pid(run.id())?;
    // A browser on a page elsewhere is refused; on this machine, or the origin allowed, taken.
    for (o, status) in [
        ("http://evil.example", 403),
        ("http://localhost:3000", 101),
        ("https://app.foxglove.dev", 101),
    ] {
        let url = format!("ws://127.0.0.1:{port}");
        let args = ["origin", &url, "1", "0", o];
        let args: Vec<&std::ffi::OsStr> = args.iter().map(std::ffi::OsStr::new).collect();
        let got = minslip_tests::python_json("foxglove_load.py", &args)?;
        ensure!(got["status"] == status, "{o}: {got}");
    }
    std::thread::sleep(Duration::from_millis(500));
    let before = rss(view);
    // Four clients on the map and the scene that read nothing for 5 s (within the idle
    // timeout), the view's memory sampled meanwhile.
    let sampling = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let s2 = sampling.clone();
    let peak = std::thread::spawn(move || {
        let mut peak = 0;
        while s2.load(std::sync::atomic::Ordering::SeqCst) {
            peak = peak.max(rss(view));
            std::thread::sleep(Duration::from_millis(100));
        }
        peak
    });
    let slow = load("slow", port, 4, 5.0)?;
    sampling.store(false, std::sync::atomic::Ordering::SeqCst);
    let peak = peak
        .join()
        .map_err(|_| anyhow::anyhow!("sampler panicked"))?;
    ensure!(slow["connected"] == 4, "{slow}");
    // The view sees them go.
    std::thread::sleep(Duration::from_secs(1));
    // Eight silent clients past a cap of six: two refused (and closed); the six closed for
    // silence.
    let silent = load("silent", port, 8, 8.0)?;
    ensure!(
        silent["connected"] == 6 && silent["refused"] == 2,
        "{silent}"
    );
    ensure!(silent["closed"] == 8, "{silent}");
    // Three that never finish their handshake: closed within it.
    let half = load("half", port, 3, 3.5)?;
    ensure!(half["closed"] == 3, "{half}");
    ensure!(run.wait()?.success(), "run failed");
    let r = json(&report.join("report.json"))?;
    let v = &r["foxglove"];
    ensure!(num(v, "/clients_max")? >= 4.0, "{v}");
    ensure!(
        num(v, "/dropped_bytes")? > 0.0 && num(v, "/dropped_messages")? > 0.0,
        "{v}"
    );
    ensure!(num(v, "/clients_refused")? >= 2.0, "{v}");
    ensure!(num(v, "/idle_timeouts")? >= 6.0, "{v}");
    ensure!(num(v, "/handshake_timeouts")? >= 3.0, "{v}");
    ensure!(num(v, "/origins_refused")? == 1.0, "{v}");
    // Four clients of 2 MB each, and the server's own: the view grew by tens of MB at most.
    let grown = peak.saturating_sub(before);
    ensure!(
        grown < 64 << 20,
        "the view grew by {} MB (from {} MB)",
        grown >> 20,
        before >> 20
    );
    Ok(())
}

/// The view outlives running out of file descriptors: with `RLIMIT_NOFILE` lowered, a crowd
/// of connections that never shake hands exhausts them (each failed `accept` counted), and
/// once they are gone a client connects and gets data, by the SDK's protocol name and by the
/// older `foxglove.websocket.v1` alike.
#[test]
fn the_live_view_outlives_running_out_of_file_descriptors() -> Result<()> {
    use std::os::unix::process::CommandExt;
    let dir = scratch("trust-emfile")?;
    let report = dir.join("r");
    let mut run = minslip_tests::spawn_group(
        minslip_run("60", &report)?.arg("--no-record"),
        std::process::Stdio::null(),
    )?;
    let prefix = minslip_tests::run_prefix(&report)?;
    let port = free_port()?;
    let mut cmd = std::process::Command::new(minslip_tests::minslip()?);
    cmd.args(["foxglove", "--group", &prefix, "--listen"])
        .arg(format!("127.0.0.1:{port}"))
        .args([
            "--foxglove-max-clients",
            "1000",
            "--foxglove-handshake-timeout-s",
            "60",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::fs::File::create(dir.join("view.log"))?);
    // SAFETY: setrlimit between fork and exec, on the child's own limits.
    unsafe {
        cmd.pre_exec(|| {
            let lim = libc::rlimit {
                rlim_cur: 128,
                rlim_max: 128,
            };
            if libc::setrlimit(libc::RLIMIT_NOFILE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let view = cmd.spawn()?;
    listening(port)?;
    std::thread::sleep(Duration::from_millis(500));
    // More than its free descriptors and its listen backlog take: accept fails (EMFILE) while
    // they are held.
    let crowd = load("half", port, 150, 3.0)?;
    let mut got = Vec::new();
    for subprotocol in ["foxglove.websocket.v1", "foxglove.sdk.v1"] {
        let url = format!("ws://127.0.0.1:{port}");
        let args = [url.as_str(), "2", subprotocol];
        let args: Vec<&std::ffi::OsStr> = args.iter().map(std::ffi::OsStr::new).collect();
        got.push(minslip_tests::python_json("foxglove_client.py", &args)?);
    }
    // Both stopped as Ctrl-C would (the view then reports).
    // SAFETY: signals to our own children.
    unsafe {
        libc::kill(view.id() as i32, libc::SIGTERM);
        libc::kill(run.id() as i32, libc::SIGINT);
    }
    let out = view.wait_with_output()?;
    run.wait()?;
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    ensure!(
        num(&v, "/accept_errors")? > 0.0,
        "no accept failed: {v} ({crowd})"
    );
    for (h, want) in got.iter().zip(["foxglove.websocket.v1", "foxglove.sdk.v1"]) {
        ensure!(h["subprotocol"] == want && h["server"] == "minslip", "{h}");
        ensure!(
            num(h, "/messages/~1minslip~1sensor_sample")? > 100.0,
            "{want}: {}",
            h["messages"]
        );
    }
    Ok(())
}
