//! Hostile and broken inputs, through the built binary: unbounded or never-ending inputs,
//! hostile UDP frames from a fake bridge, a full disk, restarts that run out, two runs on one
//! report directory, corrupted logs. Each case checks the exit status, the message (file,
//! key, value, OS error once) and that figures stay sane.

use anyhow::{Context, Result, bail, ensure};
use minslip_hwproto as hw;
use minslip_tests::{
    json, level_scenario, minslip, minslip_out, minslip_run, num, output_within, scratch,
};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn endless_and_foreign_inputs_are_refused_at_once() -> Result<()> {
    let dir = scratch("hostile-inputs")?;
    let fifo = dir.join("fifo");
    let c = std::ffi::CString::new(fifo.display().to_string())?;
    // SAFETY: mkfifo with a valid path.
    ensure!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) } == 0, "mkfifo");
    let fifo_s = fifo.display().to_string();
    let dir_s = dir.display().to_string();
    for (args, want) in [
        (
            vec!["log", "/dev/zero"],
            "/dev/zero: not a minslip log (bad magic)",
        ),
        (
            vec!["replay", "/dev/urandom"],
            "/dev/urandom: not a minslip log",
        ),
        (
            vec!["log", "--csv", "/dev/null", "/dev/zero"],
            "/dev/zero: not a minslip log",
        ),
        // A FIFO nobody writes to: an empty input, not a hang.
        (vec!["log", &fifo_s], "fifo: empty, not a minslip log"),
        (vec!["replay", &dir_s], "is a directory, not a minslip log"),
    ] {
        let t0 = Instant::now();
        let (code, _, err) = minslip_out(&args)?;
        ensure!(code == 1, "{args:?}: exit {code}: {err}");
        ensure!(err.contains(want), "{args:?}: '{err}' lacks '{want}'");
        ensure!(
            err.matches("os error").count() <= 1,
            "{args:?}: OS error twice: {err}"
        );
        ensure!(
            t0.elapsed() < Duration::from_secs(10),
            "{args:?}: {:?}",
            t0.elapsed()
        );
    }
    // A FIFO fed 200 MB of zeros: refused after its first bytes, not read to the end.
    let writer = std::thread::spawn({
        let fifo = fifo.clone();
        move || -> std::io::Result<()> {
            use std::io::Write;
            let mut f = std::fs::OpenOptions::new().write(true).open(fifo)?;
            let zeros = vec![0u8; 1 << 20];
            for _ in 0..200 {
                if f.write_all(&zeros).is_err() {
                    break; // the reader went away: as it should
                }
            }
            Ok(())
        }
    });
    std::thread::sleep(Duration::from_millis(100));
    let (code, _, err) = minslip_out(&["log", &fifo_s])?;
    ensure!(
        code == 1 && err.contains("not a minslip log (bad magic)"),
        "{err}"
    );
    writer
        .join()
        .map_err(|_| anyhow::anyhow!("writer panicked"))??;
    Ok(())
}

/// A fake hardware bridge on loopback: greets `minslip emulate-hardware`, answers its sensor
/// frames with setpoints, and slips hostile frames in between.
struct FakeBridge {
    sock: UdpSocket,
    to: std::net::SocketAddr,
    seq: u32,
    buf: [u8; hw::MAX_FRAME],
}

impl FakeBridge {
    fn send(&mut self, f: &hw::SetpointFrame) -> Result<()> {
        let n = f.encode(&mut self.buf);
        self.sock.send_to(&self.buf[..n], self.to)?;
        Ok(())
    }

    /// The next sensor frame (tick, lengths).
    fn sensor(&mut self) -> Result<(u64, [f64; hw::MAX_LEGS])> {
        let mut rx = [0u8; 2048];
        loop {
            let (n, _) = self.sock.recv_from(&mut rx)?;
            if let Ok(hw::Frame::Sensor(s)) = hw::decode(&rx[..n]) {
                return Ok((s.tick, s.length_m));
            }
        }
    }

    fn setpoint(&mut self, tick: u64, length_m: [f64; hw::MAX_LEGS]) -> hw::SetpointFrame {
        self.seq = self.seq.wrapping_add(1);
        hw::SetpointFrame {
            seq: self.seq,
            flags: hw::flags::MOVE,
            n_legs: 8,
            tick,
            residence_ns: 1000,
            length_m,
            drive_m: 0.0,
        }
    }
}

#[test]
fn hostile_setpoint_frames_are_refused_and_counted_sanely() -> Result<()> {
    let mut child = Command::new(minslip()?)
        .args([
            "emulate-hardware",
            "--rig",
            "dante",
            "--listen",
            "127.0.0.1:0",
        ])
        .args(["--duration-s", "4", "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()?;
    let mut err = BufReader::new(child.stderr.take().context("stderr")?);
    let mut line = String::new();
    err.read_line(&mut line)?;
    let to: std::net::SocketAddr = line
        .trim()
        .rsplit(' ')
        .next()
        .context("address")?
        .parse()
        .with_context(|| line.clone())?;
    let sock = UdpSocket::bind("127.0.0.1:0")?;
    sock.set_read_timeout(Some(Duration::from_secs(2)))?;
    // The frame counter starts near its top, so it wraps during the run.
    let mut b = FakeBridge {
        sock,
        to,
        seq: u32::MAX - 600,
        buf: [0; hw::MAX_FRAME],
    };
    let n = hw::HelloFrame {
        seq: 1,
        n_legs: 8,
        session: 7,
    }
    .encode(&mut b.buf);
    b.sock.send_to(&b.buf[..n], to)?;
    let t0 = Instant::now();
    let mut k = 0u64;
    while t0.elapsed() < Duration::from_millis(3000) {
        let (tick, lengths) = b.sensor()?;
        k += 1;
        // The hostile frame first, then the good one (with the next frame count).
        match k {
            // One leg NaN, CRC-valid, MOVE set: refused, the leg never goes NaN.
            300 => {
                let mut l = lengths;
                l[3] = f64::NAN;
                let f = b.setpoint(tick, l);
                b.send(&f)?;
            }
            // A tick far in the future: a jump, not 2^63 lost.
            600 => {
                let f = b.setpoint(1 << 63, lengths);
                b.send(&f)?;
            }
            // 200 copies of one frame: 199 duplicates, nothing lost.
            900 => {
                let good = b.setpoint(tick, lengths);
                for _ in 0..200 {
                    b.send(&good)?;
                }
                continue;
            }
            // A frame counter going back: reordered, dropped from the counts.
            1200 => {
                let mut f = b.setpoint(tick, lengths);
                f.seq = f.seq.wrapping_sub(50);
                b.send(&f)?;
            }
            // A NaN drive setpoint (version 2, CRC-valid): refused at the wire.
            1500 => {
                let mut f = b.setpoint(tick, lengths);
                f.flags |= hw::flags::DRIVE;
                f.drive_m = f64::NAN;
                b.send(&f)?;
            }
            // A drive setpoint to a walker without a drive: the legs move, the drive is
            // refused and counted.
            1800 => {
                let mut f = b.setpoint(tick, lengths);
                f.flags |= hw::flags::DRIVE;
                f.drive_m = 0.25;
                b.send(&f)?;
                continue;
            }
            _ => {}
        }
        let good = b.setpoint(tick, lengths);
        b.send(&good)?;
    }
    let out = child.wait_with_output()?;
    ensure!(out.status.success(), "emulate-hardware failed");
    let r: Value = serde_json::from_slice(&out.stdout)?;
    let c = &r["counters"];
    let get = |k: &str| c[k].as_u64().with_context(|| format!("counter {k}: {c}"));
    ensure!(get("refused_not_finite")? == 2, "{c}");
    ensure!(get("refused_drive_setpoints")? == 1, "{c}");
    ensure!(get("setpoint_duplicates")? >= 199, "{c}");
    ensure!(get("sequence_jumps")? >= 1, "{c}");
    ensure!(get("setpoint_reordered")? == 1, "{c}");
    // Nothing absurd: every counter is at most the frames that came.
    let frames = get("setpoint_frames")? + 1000;
    for (k, v) in c.as_object().context("counters")? {
        let v = v.as_u64().unwrap_or(0);
        ensure!(v <= frames.max(10_000), "counter {k} = {v} ({c})");
    }
    ensure!(get("setpoint_frames_lost")? < 50, "{c}");
    // Every leg ends at a real length.
    for f in r["feet"].as_array().context("feet")? {
        ensure!(f["length_m"].as_f64().is_some_and(f64::is_finite), "{f}");
    }
    Ok(())
}

/// A small tmpfs mounted on `dir` (unmounted on drop).
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(dir: &Path, size: &str) -> Result<Self> {
        std::fs::create_dir_all(dir)?;
        let st = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .status()?;
        if !st.success() {
            bail!(
                "cannot mount a {size} tmpfs on {} (needs root)",
                dir.display()
            );
        }
        Ok(Self(dir.to_path_buf()))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_stops_recording_cleanly_and_keeps_or_names_the_report() -> Result<()> {
    let dir = scratch("hostile-disk")?;
    // 200 KB: recording stops at once (the recorder keeps 4 MB free), the report is written,
    // and a run that recorded nothing is a failed run (exit 1), saying why.
    let small = Tmpfs::mount(&dir.join("small"), "200k")?;
    let report = small.0.join("r");
    let out = output_within(&mut minslip_run("2", &report)?, Duration::from_secs(60))?;
    let so = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    ensure!(out.status.code() == Some(1), "{so}{err}");
    ensure!(
        so.contains("recording stopped early") && so.contains("KB free"),
        "{so}"
    );
    ensure!(
        err.contains("holds no record") && err.contains("run.mslog") && err.contains("KB free"),
        "{err}"
    );
    let r = json(&report.join("report.json"))?;
    ensure!(
        r["notes"].as_array().is_some_and(|n| n.iter().any(|n| n
            .as_str()
            .is_some_and(|s| s.contains("recording stopped early")))),
        "{}",
        r["notes"]
    );
    ensure!(
        r["recording"]["records"] == 0
            && r["recording"]["topics"]["raw_frame"]["dropped"].as_f64() > Some(1000.0),
        "{}",
        r["recording"]
    );
    ensure!(num(&r, "/ticks")? > 1000.0);
    // The log that was started is still a log: it reads (no records, no damage).
    let (code, lo, le) = minslip_out(&["log", &report.join("run.mslog").display().to_string()])?;
    ensure!(code == 0, "{lo}{le}");
    // `log --csv` onto the full disk: the partial CSV is removed, the error names it once.
    let fill = small.0.join("fill");
    let _ = std::fs::write(&fill, vec![0u8; 1 << 20]);
    let csv = small.0.join("out.csv");
    let (code, _, err) = minslip_out(&[
        "log",
        "--csv",
        &csv.display().to_string(),
        "--topic",
        "raw_frame",
        &report.join("run.mslog").display().to_string(),
    ])?;
    if code != 0 {
        ensure!(
            err.contains("out.csv") && err.matches("os error 28").count() == 1,
            "{err}"
        );
        ensure!(!csv.exists(), "partial CSV left");
    }
    drop(small);
    // 128 KB: the loop's figures and report.json fit; the interval log, the log, the curves
    // and the plot leave them the room (each said in the notes), so the goal is the loop's, not
    // `no-link` for want of the statistics. A run's directory needs about 24 blocks of 4 KiB
    // before any curve (lock, rig snapshot, iceoryx2 config, six stats files of 56 KB in all,
    // the log's header, report.json of 17 KB), so 96 KB is at the edge of it fitting.
    let mid = Tmpfs::mount(&dir.join("mid"), "128k")?;
    let report = mid.0.join("r");
    let out = output_within(&mut minslip_run("2", &report)?, Duration::from_secs(60))?;
    let r = json(&report.join("report.json"))?;
    ensure!(
        r["goal"]["status"] != "no-link" && num(&r, "/ticks")? > 1000.0,
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let notes = r["notes"].to_string();
    ensure!(
        notes.contains("interval log") && notes.contains("kept for the run's statistics"),
        "{notes}"
    );
    drop(mid);
    // 16 KB: nothing fits. The run says so, naming the report's path and the OS error once,
    // exits 1, and leaves no empty report.json.
    let tiny = Tmpfs::mount(&dir.join("tiny"), "16k")?;
    let report = tiny.0.join("r");
    let out = output_within(&mut minslip_run("1", &report)?, Duration::from_secs(60))?;
    let err = String::from_utf8_lossy(&out.stderr);
    let so = String::from_utf8_lossy(&out.stdout);
    ensure!(out.status.code() == Some(1), "{so}{err}");
    ensure!(
        err.contains("report could not be written")
            && err.contains("report.json: No space left on device"),
        "{err}"
    );
    ensure!(so.contains("report: NOT WRITTEN"), "{so}");
    ensure!(
        !report.join("report.json").exists(),
        "an empty report.json was left"
    );
    // Each OS error is said once (a line may hold two different ones: the launcher's and
    // the service log's).
    for line in err.lines() {
        for code in ["(os error 2)", "(os error 28)"] {
            ensure!(line.matches(code).count() <= 1, "{code} twice: {line}");
        }
    }
    drop(tiny);
    Ok(())
}

/// A rig file: the default rig with `extra` appended.
fn rig_with(dir: &Path, name: &str, extra: &str) -> Result<PathBuf> {
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, format!("{}\n{extra}", minslip_rig::EMBEDDED[0].2))?;
    Ok(p)
}

#[test]
fn restarts_that_run_out_still_write_the_report() -> Result<()> {
    let dir = scratch("hostile-restarts")?;
    let scn = level_scenario(
        &dir,
        "k",
        "[[faults]]\nat_s = 1.0\nkind = \"kill\"\nservice = \"msza-solver\"\n\
         [[faults]]\nat_s = 2.0\nkind = \"kill\"\nservice = \"msza-solver\"\n",
    )?;
    for (rig, extra, says) in [
        (
            "never",
            "[supervision]\nrestart = \"never\"\n",
            "restart policy never",
        ),
        (
            "max1",
            "[supervision]\nmax_restarts = 1\n",
            "max restarts reached (1 of 1)",
        ),
    ] {
        let rig = rig_with(&dir, rig, extra)?;
        let report = dir.join(format!("out-{}", rig.display().to_string().len()));
        let out = output_within(
            minslip_run("4", &report)?
                .arg("--rig")
                .arg(&rig)
                .arg("--scenario")
                .arg(&scn),
            Duration::from_secs(60),
        )?;
        let err = String::from_utf8_lossy(&out.stderr);
        ensure!(out.status.code() == Some(1), "{err}");
        ensure!(err.contains(says), "{err}");
        let r = json(&report.join("report.json"))?;
        ensure!(
            r["failure"].as_str().is_some_and(|f| f.contains(says)),
            "{}",
            r["failure"]
        );
        let events = r["supervision"]["events"].as_array().context("events")?;
        ensure!(
            events
                .iter()
                .any(|e| e["event"] == "gave-up" && e["service"] == "msza-solver"),
            "{events:?}"
        );
        ensure!(events.iter().any(|e| e["event"] == "died"), "{events:?}");
    }
    Ok(())
}

#[test]
fn a_report_dir_in_use_is_refused() -> Result<()> {
    let dir = scratch("hostile-lock")?;
    let report = dir.join("r");
    let first = minslip_run("3", &report)?
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()?;
    // Until the first holds the lock.
    let t0 = Instant::now();
    while !report.join(".lock").exists() && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    let (code, _, err) = minslip_out(&[
        "run",
        "--duration-s",
        "1",
        "--report-dir",
        &report.display().to_string(),
    ])?;
    ensure!(code == 1, "second run: exit {code}: {err}");
    ensure!(
        err.contains("is in use by another run") && err.contains("pid"),
        "{err}"
    );
    let out = first.wait_with_output()?;
    ensure!(out.status.success(), "first run failed");
    // The first run's log is whole: it replays.
    let (code, so, se) = minslip_out(&["replay", &report.join("run.mslog").display().to_string()])?;
    ensure!(code == 0, "{so}{se}");
    Ok(())
}

#[test]
fn corrupted_logs_are_read_around_their_damage() -> Result<()> {
    let dir = scratch("hostile-logs")?;
    let report = dir.join("r");
    let _out = output_within(&mut minslip_run("2", &report)?, Duration::from_secs(60))?;
    let good = std::fs::read(report.join("run.mslog"))?;
    let first_chunk = good
        .windows(4)
        .position(|w| w == b"MSCK")
        .context("no chunk")?;
    let write = |name: &str, bytes: &[u8]| -> Result<String> {
        let p = dir.join(name);
        std::fs::write(&p, bytes)?;
        Ok(p.display().to_string())
    };
    // Four 0xFF bytes mid-file: found by the checksums, the chunk's records before them
    // salvaged, the rest of the log read; replay still matches what was read.
    let mut ff = good.clone();
    let mid = ff.len() / 2;
    ff[mid..mid + 4].copy_from_slice(&[0xFF; 4]);
    let ff = write("ff.mslog", &ff)?;
    // The first chunk's length field corrupted: that chunk is skipped, not the whole log.
    let mut len = good.clone();
    len[first_chunk + 4..first_chunk + 8].copy_from_slice(&[0xFF, 0xFF, 0xFF, 0x7F]);
    let len = write("len.mslog", &len)?;
    let lines = |args: &[&str]| -> Result<(i32, String)> {
        let (code, so, se) = minslip_out(args)?;
        Ok((code, format!("{so}{se}")))
    };
    for (log, skipped) in [(&ff, "checksum mismatch"), (&len, "bad chunk header")] {
        let (code, text) = lines(&["log", log])?;
        ensure!(
            code == 0 && text.contains("skipped at byte") && text.contains(skipped),
            "{text}"
        );
        let samples: u64 = text
            .lines()
            .find(|l| l.trim_start().starts_with("raw_frame"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|n| n.parse().ok())
            .context(text.clone())?;
        ensure!(samples > 1500, "only {samples} raw frames read: {text}");
        // Records were lost with the damage: a partial replay, never "identical" (exit 5),
        // and what it could compare is identical.
        let (code, text) = lines(&["replay", log])?;
        ensure!(
            code == 5 && text.contains("PARTIAL REPLAY") && !text.contains("DIFFER"),
            "{text}"
        );
    }
    // The header only: nothing to replay says so (not "outputs differ").
    let hdr = write("hdr.mslog", &good[..first_chunk])?;
    let (code, text) = lines(&["replay", &hdr])?;
    ensure!(code == 1 && text.contains("nothing to replay"), "{text}");
    ensure!(!text.contains("DIFFER"), "{text}");
    // A record of a topic this minslip does not know: counted and said, the rest read.
    let h = minslip_record::read(Path::new(&report.join("run.mslog")))?;
    let p = dir.join("unknown.mslog");
    let mut w = minslip_record::LogWriter::create(
        &p,
        &h.header,
        u64::MAX,
        &minslip_outfile::Rules::default(),
    )?;
    for (i, r) in h.records.iter().enumerate() {
        if i == 10 {
            w.push(&minslip_record::Record {
                topic: 99,
                recorded_ns: r.recorded_ns,
                payload: vec![1, 2, 3],
            })?;
        }
        w.push(r)?;
    }
    w.write_chunk()?;
    drop(w);
    let (code, text) = lines(&["log", &p.display().to_string()])?;
    ensure!(
        code == 0 && text.contains("1 records of topics this minslip does not know"),
        "{text}"
    );
    Ok(())
}

/// Another user than the owner of iceoryx2's `/tmp/iceoryx2` cannot create nodes: the error
/// says why and what to do, and the recorder's reason is not lost.
#[test]
fn a_foreign_iceoryx2_root_is_explained() -> Result<()> {
    // Make sure the root exists, as this (root) user's.
    let prefix = minslip_transport::cleanup::run_prefix("minsliptestroot", std::process::id(), 9);
    drop(minslip_transport::iox::Iox::<
        minslip_transport::iox::LoopIpc,
    >::new("probe", &prefix)?);
    let dir = scratch("hostile-nobody")?;
    let exe = dir.join("minslip");
    std::fs::copy(minslip()?, &exe)?;
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777))?;
    std::fs::set_permissions(&exe, std::fs::Permissions::from_mode(0o755))?;
    let out = output_within(
        Command::new("setpriv")
            .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .arg(&exe)
            .args(["run", "--duration-s", "1", "--report-dir"])
            .arg(dir.join("r")),
        Duration::from_secs(60),
    )?;
    let err = String::from_utf8_lossy(&out.stderr);
    ensure!(out.status.code() == Some(1), "{err}");
    ensure!(
        err.contains("/tmp/iceoryx2 is not writable by this user") && err.contains("uid 0"),
        "{err}"
    );
    minslip_transport::cleanup::remove_shm_files(&prefix);
    Ok(())
}

/// The log's size limit stops recording cleanly, said in the summary and the report; the log
/// stays readable; the records are compressed.
#[test]
fn recording_stops_at_its_size_limit() -> Result<()> {
    let dir = scratch("hostile-cap")?;
    let report = dir.join("r");
    let out = output_within(
        Command::new(minslip()?)
            .args([
                "run",
                "--duration-s",
                "8",
                "--record-max-mb",
                "1",
                // Loop samples only: the estimate of their bytes below is theirs.
                "--no-mapper",
                "--report-dir",
            ])
            .arg(&report),
        Duration::from_secs(60),
    )?;
    let so = String::from_utf8_lossy(&out.stdout);
    ensure!(out.status.success(), "{so}");
    ensure!(so.contains("size limit (1 MB)"), "{so}");
    let r = json(&report.join("report.json"))?;
    let note = r["notes"]
        .as_array()
        .and_then(|n| {
            n.iter()
                .find_map(|n| n.as_str().filter(|s| s.contains("size limit")))
        })
        .context("no size-limit note")?;
    ensure!(note.contains("not recorded"), "{note}");
    let size = std::fs::metadata(report.join("run.mslog"))?.len();
    ensure!(size <= 1_000_000, "{size} bytes");
    let (code, text, _) = minslip_out(&["log", &report.join("run.mslog").display().to_string()])?;
    ensure!(code == 0, "{text}");
    // Compressed: more sample bytes than file bytes.
    let records = num(&r, "/records")?;
    ensure!(
        records * 200.0 > size as f64,
        "{records} records in {size} bytes"
    );
    Ok(())
}
