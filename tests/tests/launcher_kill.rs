//! kill -9 of the launcher: no service or probe outlives it and the next run starts cleanly.
//! In a test binary of its own, so no other test's run cleans the stale files first.

use anyhow::{Result, ensure};
use minslip_tests::{minslip, ok_within, scratch, shm_left};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What a run of `prefix` on `transport` leaves: its shared memory files, and its UDS
/// directories.
fn left(transport: &str, prefix: &str) -> Vec<String> {
    let mut v = shm_left(prefix);
    if transport == "uds" {
        v.extend(
            std::fs::read_dir("/tmp/minslip-uds")
                .map(|d| {
                    d.filter_map(|e| e.ok()?.file_name().into_string().ok())
                        .filter(|n| n.starts_with(prefix))
                        .collect::<Vec<_>>()
                })
                .unwrap_or_default(),
        );
    }
    v
}

/// The processes whose parent is `pid`, with their command lines.
fn children(pid: u32) -> Vec<(u32, String)> {
    let Ok(d) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    d.filter_map(|e| {
        let e = e.ok()?;
        let p: u32 = e.file_name().to_str()?.parse().ok()?;
        let stat = std::fs::read_to_string(e.path().join("stat")).ok()?;
        // After the command's closing parenthesis: the state, then the parent's pid.
        let ppid: u32 = stat[stat.rfind(')')? + 2..]
            .split(' ')
            .nth(1)?
            .parse()
            .ok()?;
        let cmd = std::fs::read(e.path().join("cmdline")).ok()?;
        (ppid == pid).then(|| (p, String::from_utf8_lossy(&cmd).replace('\0', " ")))
    })
    .collect()
}

/// Whether `pid` runs (a zombie does not).
fn running(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| Some(s[s.rfind(')')? + 2..].starts_with('Z')))
        .is_some_and(|zombie| !zombie)
}

#[test]
fn kill_9_of_the_launcher_then_the_next_run_starts_cleanly() -> Result<()> {
    // One after the other: a run cleans every dead run's leftovers, the other case's too.
    for transport in ["iceoryx2", "uds"] {
        case(transport)?;
    }
    Ok(())
}

fn case(transport: &str) -> Result<()> {
    let dir = scratch(&format!("killlauncher-{transport}"))?;
    let mut child = Command::new(minslip()?)
        .args([
            "run",
            "--transport",
            transport,
            "--duration-s",
            "60",
            "--floor",
            "--report-dir",
        ])
        .arg(dir.join("a"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()?;
    let pid = child.id();
    let prefix = format!("minslip_{pid}_");
    // Let the group come up, then SIGKILL the launcher alone.
    let t0 = Instant::now();
    while left(transport, &prefix).is_empty() && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
    }
    // The floor's probes start with the loop: the wake-up probe is a process of its own (and
    // so is cyclictest, where it is installed).
    let mut kids = children(pid);
    while !kids.iter().any(|(_, c)| c.contains("wake-probe")) {
        ensure!(
            t0.elapsed() < Duration::from_secs(20),
            "{transport}: no wake-up probe among the launcher's children: {kids:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
        kids = children(pid);
    }
    std::thread::sleep(Duration::from_secs(1));
    let kids = children(pid);
    ensure!(
        kids.iter().filter(|(_, c)| c.contains(&prefix)).count() >= 5,
        "{transport}: expected the group's services among {kids:?}"
    );
    child.kill()?;
    child.wait()?;
    // No service or probe outlives its launcher (they get SIGTERM on its death).
    let t1 = Instant::now();
    loop {
        let orphans: Vec<_> = kids.iter().filter(|(p, _)| running(*p)).collect();
        if orphans.is_empty() {
            break;
        }
        ensure!(
            t1.elapsed() < Duration::from_secs(10),
            "{transport}: these outlived the launcher: {orphans:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    ensure!(
        !left(transport, &prefix).is_empty(),
        "{transport}: expected stale files of the killed run"
    );
    let out = ok_within(
        Command::new(minslip()?)
            .args([
                "run",
                "--transport",
                transport,
                "--duration-s",
                "1",
                "--report-dir",
            ])
            .arg(dir.join("b")),
        Duration::from_secs(60),
    )?;
    let err = String::from_utf8_lossy(&out.stderr);
    ensure!(err.contains("removed stale shared memory"), "{err}");
    ensure!(
        left(transport, &prefix).is_empty(),
        "{transport}: stale files remain: {:?}",
        left(transport, &prefix)
    );
    Ok(())
}
