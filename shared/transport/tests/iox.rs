//! The iceoryx2 transport in one process: zero-copy publish/receive with notification, for
//! every iceoryx2 service type the loop runs on, and nothing left in /dev/shm after clean-up.

use anyhow::{Result, ensure};
use iceoryx2::prelude::{ipc, local};
use minslip_messages::setpoints::Setpoints;
use minslip_transport::iox::{Iox, LoopIpc, LoopService};
use minslip_transport::{Publish, Subscribe, Transport, cleanup};
use std::time::Duration;

/// Publishes ticks 1..=3 with leg `leg`'s length set to the tick, waits for the subscriber's
/// wake-up and checks it reads the three in order.
fn three_in_order(
    p: &mut impl Publish<Setpoints>,
    s: &mut impl Subscribe<Setpoints>,
    leg: usize,
) -> Result<()> {
    for k in 1..=3u64 {
        p.publish_with(|x| {
            x.env.seq = k;
            x.length_m[leg] = k as f64;
        })?;
    }
    ensure!(s.wait(Duration::from_secs(2))?, "no wake-up");
    let mut got = Vec::new();
    while let Some(v) = s.recv_with(|x| (x.env.seq, x.length_m[leg]))? {
        got.push(v);
    }
    ensure!(got == vec![(1, 1.0), (2, 2.0), (3, 3.0)], "{got:?}");
    Ok(())
}

/// Publishes ticks 10..=12 and checks that `take_latest` hands over the newest alone, the
/// older ones released, and nothing after it.
fn newest_only(p: &mut impl Publish<Setpoints>, s: &mut impl Subscribe<Setpoints>) -> Result<()> {
    for k in 10..=12u64 {
        p.publish_with(|x| x.env.seq = k)?;
    }
    let got = s.take_latest()?.map(|x| x.env.seq);
    ensure!(got == Some(12), "{got:?}");
    ensure!(s.take_latest()?.is_none(), "older samples left pending");
    Ok(())
}

/// Removes the run `prefix`'s dead nodes and files and checks nothing of it is left.
fn removed_entirely(prefix: &str) -> Result<()> {
    cleanup::remove_dead_nodes(prefix)?;
    cleanup::remove_shm_files(prefix);
    let left = cleanup::shm_files(prefix);
    ensure!(left.is_empty(), "{left:?}");
    Ok(())
}

fn round_trip<S: LoopService>(prefix: &str) -> Result<()> {
    let a = Iox::<S>::new("pub", prefix)?;
    let b = Iox::<S>::new("sub", prefix)?;
    let mut p = a.publisher::<Setpoints>()?;
    let mut s = b.subscriber::<Setpoints>()?;
    let mut side = b.side_subscriber::<Setpoints>()?;
    three_in_order(&mut p, &mut s, 2)?;
    ensure!(side.try_recv()?.map(|x| x.env.seq) == Some(1));
    // No more notifications pending once drained: a short wait times out, having waited.
    s.drain_notifications()?;
    let t0 = std::time::Instant::now();
    ensure!(!s.wait(Duration::from_millis(20))?);
    ensure!(
        t0.elapsed() >= Duration::from_millis(19),
        "{:?}",
        t0.elapsed()
    );
    // A notification arriving mid-wait wakes it, and the wake-up is consumed. (The other
    // publisher stays until the sample is read: a publisher's going takes its samples.)
    let read = std::sync::atomic::AtomicBool::new(false);
    std::thread::scope(|sc| -> Result<()> {
        let h = sc.spawn(|| -> Result<()> {
            let c = Iox::<S>::new("pub2", prefix)?;
            let mut p = c.publisher::<Setpoints>()?;
            std::thread::sleep(Duration::from_millis(30));
            p.publish_with(|x| x.env.seq = 4)?;
            while !read.load(std::sync::atomic::Ordering::Acquire) {
                std::thread::sleep(Duration::from_millis(1));
            }
            Ok(())
        });
        let woke = s.wait(Duration::from_secs(5));
        let got = s.recv_with(|x| x.env.seq);
        read.store(true, std::sync::atomic::Ordering::Release);
        h.join()
            .map_err(|_| anyhow::anyhow!("publisher thread panicked"))??;
        ensure!(woke?, "not woken mid-wait");
        ensure!(got? == Some(4));
        Ok(())
    })?;
    ensure!(!s.wait(Duration::from_millis(5))?, "wake-up not consumed");
    // A side input's newest sample, held in place.
    let mut newest = b.side_subscriber::<Setpoints>()?;
    newest_only(&mut p, &mut newest)?;
    Ok(())
}

#[test]
fn ipc_round_trip_and_cleanup() -> Result<()> {
    let prefix = cleanup::run_prefix("minsliptest", std::process::id(), 1);
    round_trip::<ipc::Service>(&prefix)?;
    removed_entirely(&prefix)?;
    Ok(())
}

#[test]
fn local_round_trip() -> Result<()> {
    round_trip::<local::Service>(&cleanup::run_prefix(
        "minsliptestlocal",
        std::process::id(),
        2,
    ))
}

#[test]
fn stale_runs_of_dead_launchers_are_removed() -> Result<()> {
    // A fake leftover of a launcher pid that cannot exist.
    let prefix = cleanup::run_prefix("minsliptest", 4_000_000, 7);
    let f = std::path::Path::new("/dev/shm").join(format!("{prefix}fake_global_mgmt"));
    std::fs::write(&f, b"0123456789abcdef")?;
    let removed = cleanup::remove_stale_runs("minsliptest");
    ensure!(removed.contains(&prefix), "{removed:?}");
    ensure!(!f.exists());
    Ok(())
}

#[test]
fn uds_round_trip_history_and_late_joiners() -> Result<()> {
    use minslip_transport::uds::Uds;
    let root = Uds::root_for(&cleanup::run_prefix("minsliptest", std::process::id(), 3));
    let t = Uds::new(&root)?;
    let mut s = t.subscriber::<Setpoints>()?;
    let mut p = t.publisher::<Setpoints>()?;
    three_in_order(&mut p, &mut s, 15)?;
    // A late subscriber gets the last sample when the publisher next finds it.
    let mut late = t.subscriber::<Setpoints>()?;
    std::thread::sleep(Duration::from_millis(25));
    p.publish_with(|x| x.env.seq = 4)?;
    ensure!(late.wait(Duration::from_secs(2))?);
    let mut seen = Vec::new();
    while let Some(v) = late.recv_with(|x| x.env.seq)? {
        seen.push(v);
    }
    ensure!(seen == vec![3, 4], "{seen:?}");
    // The newest sample, copied out (after the one the late joiner was given, 4).
    newest_only(&mut p, &mut late)?;
    drop((s, late, p));
    let _ = std::fs::remove_dir_all(&root);
    Ok(())
}

#[test]
fn loop_ipc_round_trip_and_cleanup() -> Result<()> {
    let prefix = cleanup::run_prefix("minsliptestloop", std::process::id(), 3);
    round_trip::<LoopIpc>(&prefix)?;
    removed_entirely(&prefix)?;
    Ok(())
}
