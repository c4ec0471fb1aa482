//! kill -9 of the launcher: no service outlives it and the next run starts cleanly. In a test
//! binary of its own, so no other test's run cleans the stale files first.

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
    std::thread::sleep(Duration::from_secs(2));
    child.kill()?;
    child.wait()?;
    // No service outlives its launcher (they get SIGTERM on its death).
    let t1 = Instant::now();
    loop {
        let orphans = std::fs::read_dir("/proc")?
            .filter_map(|e| e.ok())
            .filter_map(|e| std::fs::read(e.path().join("cmdline")).ok())
            .filter(|c| String::from_utf8_lossy(c).contains(&prefix))
            .count();
        if orphans == 0 {
            break;
        }
        ensure!(
            t1.elapsed() < Duration::from_secs(10),
            "{orphans} services outlived the launcher"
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
