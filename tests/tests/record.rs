//! Record and deterministic replay of the real group: a recorded multi-second run
//! replays byte for byte; a log cut short by kill -9 stays readable up to its last complete
//! record; a corrupted record is found.

use anyhow::{Context, Result, ensure};
use minslip_messages::TopicId;
use minslip_record::{LogWriter, MAGIC, read};
use minslip_tests::{
    json, minslip, minslip_run, num, ok_within, output_within, output_within_pid, scratch,
};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The run's recording account and its pictures against the report: every loop topic's
/// samples recorded as published (the actuator side's raw frames one a tick it ran), the
/// log read back whole; `slip.svg`'s legend gives each foot's slip at the end as the report's
/// `feet.slip_m`, `attitude.svg`'s the final pitch and roll; the run's lock is gone.
fn account_and_pictures(dir: &std::path::Path, r: &serde_json::Value) -> Result<()> {
    let a = &r["recording"];
    ensure!(a["verified"] == true && a["failed_connections"] == 0, "{a}");
    ensure!(num(a, "/records")? == num(r, "/records")?, "{a}");
    // A tick the emulator slept through (an overrun) or did not run (an outage) has no frame.
    let ticks = num(r, "/ticks")? - num(r, "/overrun_misses")? - num(r, "/outage_misses")?;
    let mut sum = 0.0;
    for t in TopicId::RECORDED {
        let t = &a["topics"][t.name()];
        let (p, rec) = (num(t, "/published")?, num(t, "/recorded")?);
        sum += rec;
        ensure!(num(t, "/dropped")? == (p - rec).max(0.0), "{t}");
    }
    ensure!(sum == num(a, "/records")?, "{a}");
    let frames = num(&a["topics"]["raw_frame"], "/published")?;
    ensure!(frames >= ticks, "{a} ({ticks} ticks run)");
    for name in [
        "raw_frame",
        "sensor_sample",
        "foot_estimate",
        "leg_targets",
        "setpoints",
    ] {
        let t = &a["topics"][name];
        // Each stage answers every input; the last few may be in flight when the group stops.
        ensure!(
            num(t, "/published")? <= frames
                && num(t, "/published")? + 20.0 >= ticks
                && num(t, "/recorded")? == num(t, "/published")?,
            "{name}: {t} ({ticks} ticks run, {frames} frames)"
        );
    }
    ensure!(
        num(&a["topics"]["attitude_command"], "/recorded")? >= 1.0,
        "{a}"
    );
    ensure!(!dir.join(".lock").exists(), "the run's lock is left");
    // The default rig's hybrid tick wait spun before ticks, and its cost is a share of a core.
    let share = num(r, "/tick_spin_cpu_share")?;
    let spun = num(r, "/counters/actuator-emulator/spun_ticks")?;
    ensure!(
        share > 0.0 && share < 1.0 && spun > 0.0 && spun <= num(r, "/ticks")? + 1.0,
        "tick_spin_cpu_share {share}, spun_ticks {spun}"
    );
    let slip = std::fs::read_to_string(dir.join("slip.svg"))?;
    for f in r["feet"].as_array().context("feet")? {
        let name = f["name"].as_str().context("name")?;
        let slip_mm = num(f, "/slip_m")? * 1e3;
        let at = slip
            .find(&format!("{name}: "))
            .with_context(|| format!("{name} not in slip.svg's legend"))?;
        let rest = &slip[at + name.len() + 2..];
        if rest.starts_with("in the air") {
            ensure!(
                slip_mm == 0.0,
                "{name} in the air, the report says {slip_mm} mm"
            );
        } else {
            let drawn: f64 = rest
                .split(' ')
                .next()
                .context("value")?
                .parse()
                .with_context(|| format!("{name}: {}", &rest[..20.min(rest.len())]))?;
            ensure!(
                (drawn - slip_mm).abs() <= 0.0006,
                "{name}: drawn {drawn} mm, report {slip_mm} mm"
            );
        }
    }
    let att = std::fs::read_to_string(dir.join("attitude.svg"))?;
    for (axis, key) in [("pitch", "/final_pitch_deg"), ("roll", "/final_roll_deg")] {
        let at = att
            .find(&format!("{axis}: "))
            .with_context(|| format!("{axis} not in attitude.svg's legend"))?;
        let drawn: f64 = att[at + axis.len() + 2..]
            .split(' ')
            .next()
            .context("value")?
            .parse()?;
        ensure!(
            (drawn - num(r, key)?).abs() <= 0.0006,
            "{axis}: drawn {drawn}, report {}",
            num(r, key)?
        );
    }
    ensure!(att.contains("commanded") && att.contains("goal tolerance"));
    Ok(())
}

/// A log 16 times as long as the run's `log` (its records again and again, ticks, map times
/// and the maps the estimates name moved on by the run's length each time) replays in about
/// the memory the run's own log took (`short_mb`): replay streams. A replay that loaded the
/// log whole would hold 16 times its samples (about 400 MB of maps alone).
fn long_log_in_bounded_memory(
    dir: &std::path::Path,
    log: &std::path::Path,
    short_mb: f64,
) -> Result<()> {
    use minslip_messages::foot_estimate::FootEstimate;
    use minslip_messages::terrain_map::TerrainMap;
    use minslip_messages::{LoopSample, Topic};
    use minslip_record::{bytes_of, from_bytes, from_bytes_boxed};
    let l = read(log)?;
    let seqs = || {
        l.records
            .iter()
            .filter(|r| r.topic == TopicId::RawFrame.tag())
            .filter_map(|r| from_bytes::<minslip_messages::raw_frame::RawFrame>(&r.payload))
            .map(|f| f.env.seq)
    };
    let span = seqs().max().context("frames")? - seqs().min().context("frames")? + 1;
    let span_ns = span * 1_000_000;
    let long = dir.join("long.mslog");
    let mut w = LogWriter::create(
        &long,
        &l.header,
        u64::MAX,
        &minslip_outfile::Rules::default(),
    )?;
    let mut maps = 0;
    for k in 0..16u64 {
        for r in &l.records {
            let mut r = r.clone();
            macro_rules! shift {
                ($t:ty) => {
                    if let Some(mut x) = from_bytes::<$t>(&r.payload) {
                        x.env_mut().seq += k * span;
                        r.payload = bytes_of(&x).to_vec();
                    }
                };
            }
            match TopicId::from_tag(r.topic) {
                Some(TopicId::RawFrame) => shift!(minslip_messages::raw_frame::RawFrame),
                Some(TopicId::SensorSample) => {
                    shift!(minslip_messages::sensor_sample::SensorSample)
                }
                Some(TopicId::LegTargets) => shift!(minslip_messages::leg_targets::LegTargets),
                Some(TopicId::Setpoints) => shift!(minslip_messages::setpoints::Setpoints),
                Some(TopicId::FootEstimate) => {
                    if let Some(mut x) = from_bytes::<FootEstimate>(&r.payload) {
                        x.env.seq += k * span;
                        if x.map_published_ns != 0 {
                            x.map_published_ns += k * span_ns;
                        }
                        r.payload = bytes_of(&x).to_vec();
                    }
                }
                Some(TopicId::TerrainMap) => {
                    if let Some(mut m) = from_bytes_boxed::<TerrainMap>(&r.payload) {
                        m.seq += k * span;
                        m.published_ns += k * span_ns;
                        r.payload = bytes_of(&*m).to_vec();
                        maps += 1;
                    }
                }
                _ => {}
            }
            w.push(&r)?;
        }
    }
    w.write_chunk()?;
    drop(w);
    ensure!(maps > 16 * 20, "{maps} maps");
    let out = output_within(
        Command::new(minslip()?)
            .arg("replay")
            .arg(&long)
            .arg("--json"),
        Duration::from_secs(300),
    )?;
    let rep: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    let _ = std::fs::remove_file(&long);
    // Every tick of every copy was taken.
    for s in rep["stages"].as_array().context("stages")? {
        ensure!(
            num(s, "/compared")? + num(s, "/unchecked")? > 15.0 * 2000.0,
            "{s}"
        );
    }
    let long_mb = num(&rep, "/peak_rss_mb")?;
    ensure!(
        long_mb <= short_mb + 48.0 && long_mb <= 256.0,
        "replaying a log 16 times as long took {long_mb} MB, the run's own {short_mb} MB"
    );
    let _ = <TerrainMap as Topic>::NAME;
    Ok(())
}

/// `log` rewritten into `path` under `header` with valid checksums, one bit of record `k`
/// flipped (inside a setpoints' `length_m[0]`), as a different program would have recorded
/// it; then replayed: its exit code and JSON report.
fn replay_flipped(
    log: &minslip_record::Log,
    header: &minslip_record::Header,
    k: usize,
    path: &std::path::Path,
) -> Result<(Option<i32>, serde_json::Value)> {
    let mut w = LogWriter::create(path, header, u64::MAX, &minslip_outfile::Rules::default())?;
    for (i, r) in log.records.iter().enumerate() {
        let mut r = r.clone();
        if i == k {
            r.payload[100] ^= 0x40;
        }
        w.push(&r)?;
    }
    w.write_chunk()?;
    drop(w);
    let out = output_within(
        Command::new(minslip()?)
            .arg("replay")
            .arg(path)
            .arg("--json"),
        Duration::from_secs(120),
    )?;
    Ok((out.status.code(), serde_json::from_slice(&out.stdout)?))
}

#[test]
fn a_recorded_run_replays_byte_for_byte() -> Result<()> {
    let dir = scratch("replay")?;
    let _out = ok_within(&mut minslip_run("4", &dir)?, Duration::from_secs(120))?;
    let r = json(&dir.join("report.json"))?;
    let log = r["files"]["log"].as_str().context("log path")?.to_string();
    ensure!(num(&r, "/records")? > 10_000.0);
    account_and_pictures(&dir, &r)?;
    let out = ok_within(
        Command::new(minslip()?).args(["replay", &log, "--json"]),
        Duration::from_secs(120),
    )?;
    ensure!(
        out.status.success(),
        "replay: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    let rep: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    ensure!(rep["identical"] == true, "{rep}");
    long_log_in_bounded_memory(&dir, std::path::Path::new(&log), num(&rep, "/peak_rss_mb")?)?;
    // The stages were rebuilt from the run's own checked rig, by the version that wrote it.
    ensure!(
        rep["rig_from"] == "snapshot" && rep["recorded_by"] == env!("CARGO_PKG_VERSION"),
        "{}",
        rep["rig_from"]
    );
    for s in rep["stages"].as_array().context("stages")? {
        ensure!(
            num(s, "/compared")? > 2000.0 && num(s, "/compared")? == num(s, "/identical")?,
            "{s}"
        );
    }
    // Summary and CSV export.
    let out = ok_within(
        Command::new(minslip()?).args(["log", &log]),
        Duration::from_secs(60),
    )?;
    ensure!(out.status.success() && String::from_utf8_lossy(&out.stdout).contains("leg_targets"));
    let csv = dir.join("targets.csv");
    let out = output_within(
        Command::new(minslip()?)
            .args(["log", &log, "--topic", "leg_targets", "--csv"])
            .arg(&csv),
        Duration::from_secs(60),
    )?;
    ensure!(out.status.success());
    let text = std::fs::read_to_string(&csv)?;
    ensure!(text.starts_with("seq,valid,plan_id,command_id,refusal,non_slip_foot,target_m0"));
    ensure!(text.lines().count() > 2000);

    // Live: the recorded frames re-injected into a live group at twice the recorded pace.
    let live_dir = dir.join("live");
    let (out, pid) = output_within_pid(
        Command::new(minslip()?)
            .args([
                "replay",
                &log,
                "--live",
                "--speed",
                "2",
                "--json",
                "--report-dir",
            ])
            .arg(&live_dir),
        Duration::from_secs(120),
    )?;
    let lv: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    let frames = num(&lv, "/frames")?;
    ensure!(frames > 2000.0, "{lv}");
    ensure!(num(&lv, "/setpoints")? >= 0.9 * frames, "{lv}");
    // At twice the pace it takes about half the recorded time.
    ensure!(
        num(&lv, "/duration_s")? > 1.5 && num(&lv, "/duration_s")? < 3.5,
        "{lv}"
    );
    ensure!(minslip_tests::shm_left(&format!("minslip_{pid}_")).is_empty());

    // A changed byte in a recorded output is found, at its tick.
    let parsed = read(std::path::Path::new(&log))?;
    let k = parsed
        .records
        .iter()
        .rposition(|r| r.topic == TopicId::Setpoints.tag())
        .context("a setpoints record")?;
    let (code, rep) = replay_flipped(&parsed, &parsed.header, k, &dir.join("bad.mslog"))?;
    ensure!(code == Some(4), "exit {code:?}");
    ensure!(
        rep["identical"] == false
            && rep["verdict"] == "differ"
            && !rep["stages"][2]["first_difference"].is_null(),
        "{rep}"
    );

    // The same log as another minslip version would have written it: it still reads, its
    // rig comes from its text, and the difference is a version mismatch, not a verdict on
    // this version's stages (exit 5).
    let mut header = parsed.header.clone();
    header.minslip = "0.0.1-older".into();
    let (code, rep) = replay_flipped(&parsed, &header, k, &dir.join("old.mslog"))?;
    ensure!(code == Some(5), "exit {code:?}");
    ensure!(
        rep["verdict"] == "version-mismatch"
            && rep["rig_from"] == "rig-text"
            && rep["recorded_by"] == "0.0.1-older",
        "{rep}"
    );
    Ok(())
}

#[test]
fn a_log_cut_short_by_kill_9_is_readable() -> Result<()> {
    let dir = scratch("killlog")?;
    let mut child = minslip_run("60", &dir)?
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()?;
    let log = dir.join("run.mslog");
    let t0 = Instant::now();
    while std::fs::metadata(&log).map(|m| m.len()).unwrap_or(0) < 200_000 {
        ensure!(t0.elapsed() < Duration::from_secs(20), "no log growing");
        std::thread::sleep(Duration::from_millis(50));
    }
    child.kill()?;
    child.wait()?;
    let l = read(&log)?;
    ensure!(l.records.len() > 100, "{} records", l.records.len());
    ensure!(l.header.rig == "dante");
    // Cut it inside a record: still readable up to the last complete one.
    let bytes = std::fs::read(&log)?;
    ensure!(bytes[..8] == MAGIC);
    let cut = dir.join("cut.mslog");
    std::fs::write(&cut, &bytes[..bytes.len() - 7])?;
    let c = read(&cut)?;
    // What is lost is the torn last chunk: at most 50 ms of the loop (about 250 records at
    // 1 kHz), and what is read is the beginning of the whole log.
    ensure!(
        c.records.len() + 1000 >= l.records.len() && c.records.len() < l.records.len(),
        "{} vs {}",
        c.records.len(),
        l.records.len()
    );
    ensure!(c.records[..] == l.records[..c.records.len()]);
    ensure!(c.torn_bytes > 0);
    let out = output_within(
        Command::new(minslip()?).args(["log"]).arg(&cut),
        Duration::from_secs(60),
    )?;
    ensure!(String::from_utf8_lossy(&out.stdout).contains("torn last record ignored"));
    Ok(())
}

/// CSV as RFC 4180 has it: a leg named `rr,"outer"` is one quoted cell, every row as long as
/// its header (pandas and the `csv` crate read it as written); `t_s` is the sample's own clock
/// (ticks exactly a period apart, from the log's first tick), `recorded_ns` the recorder's.
#[test]
fn csv_quotes_what_needs_it_and_times_rows_by_their_samples() -> Result<()> {
    let dir = scratch("csv-rfc4180")?;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let rig_text = std::fs::read_to_string(root.join("rigs/dante.toml"))?;
    ensure!(rig_text.contains("name = \"rr-outer\""));
    let rig = dir.join("quoted.toml");
    std::fs::write(
        &rig,
        rig_text.replace("name = \"rr-outer\"", "name = 'rr,\"outer\"'"),
    )?;
    // Leg 7 (`rr,"outer"`) stalled and freed: the fault's row names it.
    let scenario = dir.join("stall.scenario.toml");
    std::fs::write(
        &scenario,
        "name = \"stall\"\n[[commands]]\nat_s = 0.5\npitch_deg = 0.0\nroll_deg = 0.0\n\
         [[faults]]\nat_s = 0.8\nkind = \"stall-actuator\"\nleg = 7\n\
         [[faults]]\nat_s = 1.2\nkind = \"unstall-actuator\"\nleg = 7\n",
    )?;
    let run_dir = dir.join("run");
    let r = minslip_tests::run_report(
        Command::new(minslip()?)
            .args(["run", "--duration-s", "2"])
            .arg("--rig")
            .arg(&rig)
            .arg("--scenario")
            .arg(&scenario)
            .arg("--report-dir")
            .arg(&run_dir),
        &run_dir,
    )?;
    let log = r["files"]["log"].as_str().context("log")?;
    let export = |topic: &str| -> Result<csv::Reader<std::fs::File>> {
        let path = dir.join(format!("{topic}.csv"));
        let out = output_within(
            Command::new(minslip()?)
                .args(["log", log, "--topic", topic, "--csv"])
                .arg(&path),
            Duration::from_secs(60),
        )?;
        ensure!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        Ok(csv::Reader::from_path(&path)?)
    };
    let mut faults = export("fault")?;
    let names: Vec<String> = faults
        .records()
        .map(|row| Ok(row?.get(6).unwrap_or_default().to_string()))
        .collect::<Result<_>>()?;
    ensure!(
        names == ["rr,\"outer\"", "rr,\"outer\""],
        "target_name cells: {names:?}"
    );
    let text = std::fs::read_to_string(dir.join("fault.csv"))?;
    ensure!(text.contains(",\"rr,\"\"outer\"\"\","), "{text}");
    // Raw frames: every row whole (the reader refuses a short or long one), t_s the tick's.
    let mut raw = export("raw_frame")?;
    let header = raw.headers()?.clone();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .context(name.to_string())
    };
    let (tick, t_s, rec) = (col("tick_ns")?, col("t_s")?, col("recorded_ns")?);
    let mut first: Option<f64> = None;
    let mut rows = 0;
    for row in raw.records() {
        let row = row?;
        ensure!(row.len() == header.len());
        let get = |k: usize| -> Result<f64> { Ok(row.get(k).unwrap_or_default().parse()?) };
        let (tick_ns, t) = (get(tick)?, get(t_s)?);
        let t0 = *first.get_or_insert(tick_ns);
        ensure!(
            ((tick_ns - t0) / 1e9 - t).abs() < 1e-9,
            "t_s {t} for tick {tick_ns}"
        );
        // A whole number of 1 ms periods from the first tick: the tick's clock, not the
        // recorder's.
        let periods = t * 1e3;
        ensure!((periods - periods.round()).abs() < 1e-6, "t_s {t}");
        ensure!(get(rec)? >= tick_ns, "recorded before its tick");
        rows += 1;
    }
    ensure!(rows > 1500, "{rows} raw frames");
    Ok(())
}
