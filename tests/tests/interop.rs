//! A run opened with the tools robotics people already have, none written here: the `mcap`
//! reader decoding every message with its protobuf schema, a Foxglove WebSocket client
//! (subprotocol `foxglove.sdk.v1`) subscribed to the live view while the run goes on,
//! python-hdrh's `HistogramLogReader` on the interval log, HdrHistogram's percentile format
//! in the `.hgrm` files, iceoryx2's configuration file for `iox2`. Each figure they read is
//! checked against what minslip itself reports.

use anyhow::{Context, Result, ensure};
use minslip_tests::{
    CHAIN_HOPS, json, minslip, num, ok_within, python, python_json, run_report, scratch, strings,
};
use serde_json::Value;
use std::collections::BTreeMap;
use std::ffi::OsStr;
use std::path::Path;
use std::process::Command;

/// Samples per topic, as `minslip log` counts them.
fn log_counts(log: &Path) -> Result<BTreeMap<String, u64>> {
    let out = Command::new(minslip()?).arg("log").arg(log).output()?;
    ensure!(out.status.success(), "minslip log failed");
    let text = String::from_utf8(out.stdout)?;
    let mut counts = BTreeMap::new();
    for line in text.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        if let [topic, n, "samples", ..] = w.as_slice() {
            counts.insert(format!("/minslip/{topic}"), n.parse()?);
        }
    }
    ensure!(counts.len() >= 6, "no topic counts in: {text}");
    Ok(counts)
}

/// The `.hgrm` percentile format as HdrHistogram writes it: cumulative TotalCount ending at
/// the histogram's count, and the Mean/Max/Buckets footer.
fn check_hgrm(path: &Path, count: u64) -> Result<()> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let rows: Vec<(f64, f64, u64)> = text
        .lines()
        .filter(|l| !l.trim_start().starts_with('#') && !l.contains("Percentile"))
        .filter_map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            Some((
                w.first()?.parse().ok()?,
                w.get(1)?.parse().ok()?,
                w.get(2)?.parse().ok()?,
            ))
        })
        .collect();
    ensure!(rows.len() > 10, "{}: {} rows", path.display(), rows.len());
    for w in rows.windows(2) {
        ensure!(
            w[1].0 >= w[0].0 && w[1].1 >= w[0].1 && w[1].2 >= w[0].2,
            "{}: not cumulative at {:?} -> {:?}",
            path.display(),
            w[0],
            w[1]
        );
    }
    let last = rows.last().context("rows")?;
    ensure!(
        last.2 == count && last.1 == 1.0,
        "{}: ends at {last:?}, not count {count} at 1.0",
        path.display()
    );
    ensure!(text.contains(&format!("Total count    = {count:>12}]")));
    ensure!(
        text.contains("#[Buckets ="),
        "{}: no Buckets footer",
        path.display()
    );
    Ok(())
}

/// Live: Foxglove's protocol, every channel advertised, the loop's topics at its rate.
fn check_live(live: &Value, r: &Value, url: &str) -> Result<()> {
    ensure!(live["server"] == "minslip", "{live}");
    ensure!(live["subprotocol"] == "foxglove.sdk.v1", "{live}");
    let topics = |v: &Value| -> Vec<String> {
        v.as_object()
            .map(|o| o.keys().cloned().collect())
            .unwrap_or_default()
    };
    let advertised = topics(&live["channels"]);
    for t in CHAIN_HOPS {
        let ch = format!("/minslip/{t}");
        ensure!(
            advertised.contains(&ch),
            "{ch} not advertised: {advertised:?}"
        );
        let n = num(live, &format!("/messages/~1minslip~1{t}"))?;
        ensure!(n > 500.0, "{ch}: {n} messages live in ~3 s of a 1 kHz loop");
    }
    for ch in [
        "/tf",
        "/minslip/scene",
        "/minslip/status/sensor-ingest",
        "/minslip/status/msza-solver",
        "/minslip/status/actuator-emulator",
        "/minslip/loop_status",
    ] {
        ensure!(
            live["messages"][ch].as_u64().unwrap_or(0) > 0,
            "{ch}: none live: {live}"
        );
    }
    ensure!(live["channels"]["/tf"][1] == "foxglove.FrameTransform");
    ensure!(live["channels"]["/minslip/scene"][1] == "foxglove.SceneUpdate");
    // One clock a channel: no channel's log time goes back (heartbeats have one channel per
    // service).
    ensure!(
        live.get("out_of_order").is_none(),
        "log times go back: {}",
        live["out_of_order"]
    );
    ensure!(r["foxglove"]["url"] == url, "{}", r["foxglove"]);
    ensure!(r["foxglove"]["clients_max"] == 1, "{}", r["foxglove"]);

    Ok(())
}

/// MCAP: a channel per recorded topic with as many messages as the log, each decoded.
fn check_mcap(dir: &Path, r: &Value) -> Result<()> {
    let mcap = dir.join("run.mcap");
    ensure!(r["files"]["mcap"] == mcap.to_string_lossy().as_ref());
    let m = python_json("read_mcap.py", &[mcap.as_os_str()])?;
    ensure!(m.get("out_of_order").is_none(), "log times go back: {m}");
    for (ch, n) in log_counts(&dir.join("run.mslog"))? {
        let got = m["channels"][&ch].as_u64().unwrap_or(0);
        ensure!(got == n, "{ch}: {got} messages in the MCAP, {n} in the log");
    }
    ensure!(m["decoded"] == m["message_count"], "not all decoded: {m}");
    ensure!(m["schemas"]["/minslip/events"][0] == "foxglove.Log");
    // minslip's own messages: JSON, each schema named and saying its fields' units.
    ensure!(
        m["schemas"]["/minslip/sensor_sample"]
            == serde_json::json!(["minslip.SensorSample", "jsonschema", "json"]),
        "{}",
        m["schemas"]
    );
    let sensor: Value = serde_json::from_str(
        m["first"]["/minslip/sensor_sample"]["text"]
            .as_str()
            .context("sensor text")?,
    )?;
    ensure!(sensor["pitch_deg"].is_f64() && sensor["length_m"].as_array().map(Vec::len) == Some(8));
    let said = &m["descriptions"];
    ensure!(
        said["/minslip/sensor_sample"]["pitch_deg"] == "Pitch, deg.",
        "{said}"
    );
    ensure!(
        said["/minslip/setpoints"]["hop_us"]
            .as_str()
            .is_some_and(|d| d.contains("us")),
        "{said}"
    );
    for (topic, fields) in said.as_object().context("descriptions")? {
        for (field, d) in fields.as_object().context("fields")? {
            ensure!(
                d.as_str().is_some_and(|d| !d.is_empty()),
                "{topic}.{field}: no description"
            );
        }
    }
    // Every deadline-miss event is an event: each recorded frame that held or followed an
    // overrun stall (the report counts them all, recorded or not).
    let misses = strings(&m, "events")?
        .iter()
        .filter(|e| e.contains(": deadline miss: "))
        .count() as f64;
    let frames = m["miss_frames"].as_f64().unwrap_or(0.0);
    ensure!(
        misses == frames,
        "{misses} miss events, {frames} frames with a miss"
    );
    ensure!(
        misses <= num(r, "/deadline_miss_events")?,
        "{misses} miss events in the MCAP, {} in the report",
        r["deadline_miss_events"]
    );
    // Dates: the samples' clocks through the wall anchor, so within this run's minutes.
    let now_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)?
        .as_nanos() as f64;
    let t0 = num(&m, "/first/~1minslip~1raw_frame/log_time_ns")?;
    ensure!(
        (now_ns - t0).abs() < 300e9,
        "first log time {t0} vs now {now_ns}"
    );
    // 4 s of sample time, a scene every 20 ms.
    let scenes = m["channels"]["/minslip/scene"].as_u64().unwrap_or(0);
    ensure!((150..=210).contains(&scenes), "{scenes} scenes");
    let events: Vec<&str> = strings(&m, "events")?;
    ensure!(
        events
            .iter()
            .any(|e| e.starts_with("command 1 from scenario")),
        "{events:?}"
    );
    // The scene is the truth: each foot's drawn slip is the report's, the body at the
    // emulator's height (the world frame's origin under the body's start).
    let scene = &m["last_scene"];
    ensure!(scene["source"]["pose"] == "emulator truth", "{scene}");
    let feet = r["feet"].as_array().context("feet")?;
    ensure!(feet.len() == 8, "{}", r["feet"]);
    for (i, f) in feet.iter().enumerate() {
        let want = num(f, "/slip_m")?;
        let drawn: f64 = scene["feet"][format!("slip_m/{i}")]
            .as_str()
            .context("a foot's slip in the scene")?
            .parse()?;
        ensure!(
            (drawn - want).abs() < 1e-3,
            "foot {i}: drawn {drawn} m, report {want} m"
        );
    }
    let tf_z = num(&m, "/last_tf/2")?;
    let body_z = num(r, "/final_body_position_m/2")?;
    ensure!(
        (tf_z - body_z).abs() < 1e-3,
        "scene body at z {tf_z}, emulator {body_z}"
    );
    ensure!(m["metadata"]["minslip"]["rig"] == "dante");
    ensure!(m["attachments"][0][0] == "rig.toml");

    Ok(())
}

#[test]
fn a_run_opens_in_foxglove_mcap_hdrhistogram_and_iox2_tools() -> Result<()> {
    let py = python()?;
    let dir = scratch("interop")?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let listen = format!("127.0.0.1:{port}");
    let url = format!("ws://{listen}");
    // The client connects while the run starts, stays 3 s, and counts what it got; the
    // command it tries is not taken (no `--foxglove-commands`).
    let client = std::thread::spawn({
        let url = url.clone();
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/foxglove_client.py");
        move || {
            Command::new(py)
                .arg(script)
                .args([
                    url.as_str(),
                    "4",
                    "foxglove.sdk.v1",
                    r#"[{"pitch_deg": 3.0, "roll_deg": 0.0, "request_id": 9}]"#,
                ])
                .output()
        }
    });
    let mut cmd = Command::new(minslip()?);
    cmd.args(["run", "--duration-s", "4", "--mcap", "--foxglove", &listen])
        .arg("--report-dir")
        .arg(&dir);
    let r = run_report(&mut cmd, &dir)?;
    let out = client
        .join()
        .map_err(|_| anyhow::anyhow!("client thread"))??;
    ensure!(
        out.status.success(),
        "foxglove client: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let live: Value = serde_json::from_slice(&out.stdout)?;
    ensure!(
        !strings(&live, "capabilities")?.contains(&"clientPublish"),
        "{live}"
    );
    ensure!(r["target_source"] == "scenario", "{}", r["target_source"]);
    ensure!(
        num(&r, "/foxglove/commands_in")? == 0.0,
        "{}",
        r["foxglove"]
    );

    check_live(&live, &r, &url)?;
    check_mcap(&dir, &r)?;
    // The interval log: python-hdrh reads every interval; its counts add up to the report's.
    let hlog = dir.join("latency.hlog");
    ensure!(r["files"]["hlog"] == hlog.to_string_lossy().as_ref());
    let h = python_json("read_hlog.py", &[hlog.as_os_str()])?;
    let e2e_count = num(&r, "/e2e_us/count")?;
    let tags = &h["tags"];
    ensure!(num(tags, "/e2e/count")? == e2e_count, "{h} vs {e2e_count}");
    ensure!(num(tags, "/e2e/intervals")? >= 6.0, "{h}");
    ensure!(num(tags, "/raw_frame/count")? == e2e_count, "{h}");
    for (tag, key) in [("chain", "/chain_us/count"), ("jitter", "/jitter_us/count")] {
        ensure!(
            num(tags, &format!("/{tag}/count"))? == num(&r, key)?,
            "{tag}: {h}"
        );
    }
    ensure!(num(&h, "/base_time_s")? > 1.7e9, "{h}");

    // .hgrm as HdrHistogram writes it.
    check_hgrm(&dir.join("e2e.hgrm"), e2e_count as u64)?;
    check_hgrm(&dir.join("hop-raw_frame.hgrm"), e2e_count as u64)?;

    // iceoryx2's tools find the group through the configuration beside the report.
    let cfg = std::fs::read_to_string(dir.join("config/iceoryx2.toml"))?;
    let prefix = r["prefix"].as_str().context("prefix")?;
    ensure!(cfg.contains(&format!("prefix = \"{prefix}\"")), "{cfg}");
    Ok(())
}

#[test]
fn a_recorded_log_converts_to_mcap_and_a_bad_one_leaves_none() -> Result<()> {
    let dir = scratch("interop-log")?;
    let mut cmd = Command::new(minslip()?);
    cmd.args(["run", "--duration-s", "1.5"])
        .arg("--report-dir")
        .arg(&dir);
    run_report(&mut cmd, &dir)?;
    let log = dir.join("run.mslog");
    let out_path = dir.join("again.mcap");
    let _out = ok_within(
        Command::new(minslip()?)
            .arg("log")
            .arg(&log)
            .arg("--mcap")
            .arg(&out_path),
        std::time::Duration::from_secs(60),
    )?;
    let m = python_json("read_mcap.py", &[OsStr::new(&out_path)])?;
    for (ch, n) in log_counts(&log)? {
        ensure!(m["channels"][&ch].as_u64().unwrap_or(0) == n, "{ch}: {m}");
    }
    // A log that is not one: a clear error, and no MCAP file left behind.
    let bad = dir.join("bad.mslog");
    std::fs::write(&bad, b"not a minslip log at all")?;
    let bad_out = dir.join("bad.mcap");
    let out = Command::new(minslip()?)
        .arg("log")
        .arg(&bad)
        .arg("--mcap")
        .arg(&bad_out)
        .output()?;
    let err = String::from_utf8_lossy(&out.stderr);
    ensure!(out.status.code() == Some(1), "{err}");
    ensure!(err.contains("bad.mslog"), "{err}");
    ensure!(!bad_out.exists(), "a half-written MCAP was left");
    // An MCAP path that cannot be written: named, exit 1.
    let out = Command::new(minslip()?)
        .arg("log")
        .arg(&log)
        .args(["--mcap", "/nonexistent-dir/x.mcap"])
        .output()?;
    let err = String::from_utf8_lossy(&out.stderr);
    ensure!(
        out.status.code() == Some(1) && err.contains("/nonexistent-dir/x.mcap"),
        "{err}"
    );
    Ok(())
}

#[test]
fn a_busy_foxglove_port_is_refused_before_the_run() -> Result<()> {
    let dir = scratch("interop-busy")?;
    let busy = std::net::TcpListener::bind("127.0.0.1:0")?;
    let listen = busy.local_addr()?.to_string();
    let out = Command::new(minslip()?)
        .args(["run", "--duration-s", "1", "--foxglove", &listen])
        .arg("--report-dir")
        .arg(&dir)
        .output()?;
    let err = String::from_utf8_lossy(&out.stderr);
    ensure!(out.status.code() == Some(1), "{err}");
    ensure!(
        err.contains(&format!("--foxglove {listen}: cannot listen there")),
        "{err}"
    );
    // Refused before the run: its report says it never started.
    let r = json(&dir.join("report.json"))?;
    ensure!(
        r["started"] == false && r["ticks"] == 0,
        "a run started: {r}"
    );
    Ok(())
}

/// With `--foxglove-commands`, a Foxglove client commands the walker: `@foxglove/ws-protocol`'s
/// own client at its defaults (subprotocol `foxglove.websocket.v1`) and the Python client on
/// `foxglove.sdk.v1`; every command is answered with a status message naming the client's
/// `request_id`, the bad ones refused with the zenoh bridge's reasons, and the last one taken
/// is in force at the end.
#[test]
fn foxglove_clients_command_the_walker_on_either_subprotocol() -> Result<()> {
    let py = python()?;
    let node_modules = minslip_tests::node_env()?.join("node_modules");
    let dir = scratch("foxglove-commands")?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let listen = format!("127.0.0.1:{port}");
    let url = format!("ws://{listen}");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let python_client = std::thread::spawn({
        let (url, script) = (url.clone(), root.join("python/foxglove_client.py"));
        move || {
            Command::new(py)
                .arg(script)
                .args([
                    url.as_str(),
                    "3",
                    "foxglove.sdk.v1",
                    r#"[{"pitch_deg": 2.0, "roll_deg": -1.0, "request_id": 41},
                        {"pitch_deg": 90.0, "roll_deg": 0.0, "request_id": 42}, [1, 2]]"#,
                ])
                .output()
        }
    });
    // The Node client commands last: 3.5 s after it connects.
    let node_client = std::thread::spawn({
        let (url, script) = (url.clone(), root.join("node/foxglove_command.js"));
        move || {
            Command::new("node")
                .arg(script)
                .args([
                    url.as_str(),
                    "3.5",
                    r#"[{"pitch_deg": 1.5, "roll_deg": 0.5, "request_id": 43}]"#,
                    "4.5",
                ])
                .env("NODE_PATH", node_modules)
                .output()
        }
    });
    let mut cmd = Command::new(minslip()?);
    cmd.args([
        "run",
        // Before the default scenario's second command (at 8 s).
        "--duration-s",
        "7",
        "--foxglove",
        &listen,
        "--foxglove-commands",
    ])
    .arg("--report-dir")
    .arg(&dir);
    let r = run_report(&mut cmd, &dir)?;
    let output = |h: std::thread::JoinHandle<std::io::Result<std::process::Output>>,
                  who: &str|
     -> Result<Value> {
        let o = h.join().map_err(|_| anyhow::anyhow!("{who} thread"))??;
        ensure!(
            o.status.success(),
            "{who}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        Ok(serde_json::from_slice(&o.stdout)?)
    };
    let py_out = output(python_client, "python client")?;
    let node_out = output(node_client, "node client")?;
    let replies = |v: &Value| -> Result<Vec<Value>> {
        v["status"]
            .as_array()
            .context("status")?
            .iter()
            .map(|s| {
                Ok(serde_json::from_str(
                    s["message"].as_str().context("status message")?,
                )?)
            })
            .collect()
    };
    // Node: its defaults, told of client publishing, its command taken.
    ensure!(
        node_out["subprotocol"] == "foxglove.websocket.v1",
        "{node_out}"
    );
    ensure!(
        strings(&node_out, "capabilities")?.contains(&"clientPublish"),
        "{node_out}"
    );
    let node_replies = replies(&node_out)?;
    ensure!(node_replies.len() == 1, "{node_out}");
    let taken = &node_replies[0];
    ensure!(
        taken["accepted"] == true && taken["request_id"] == 43,
        "{taken}"
    );
    // Python: one taken, two refused with their reasons (the array names no request); the
    // replies are matched by the client's `request_id`, as a client would.
    let py_replies = replies(&py_out)?;
    ensure!(py_replies.len() == 3, "{py_out}");
    let by_request = |id: Value| py_replies.iter().find(|r| r["request_id"] == id);
    let r41 = by_request(41.into()).context("no reply to request 41")?;
    ensure!(r41["accepted"] == true && r41["pitch_deg"] == 2.0, "{r41}");
    let r42 = by_request(42.into()).context("no reply to request 42")?;
    ensure!(
        r42["accepted"] == false && r42["refusal"] == "out-of-range",
        "{r42}"
    );
    let rnull = by_request(Value::Null).context("no reply to the array")?;
    ensure!(rnull["refusal"] == "not-an-object", "{rnull}");
    // The Node client's command is the one in force at the end, from `foxglove`, reached.
    ensure!(r["target_source"] == "foxglove", "{}", r["target_source"]);
    ensure!(r["target_command_id"] == taken["command_id"], "{r}");
    ensure!(
        (num(&r, "/target_pitch_deg")? - 1.5).abs() < 1e-9
            && (num(&r, "/target_roll_deg")? - 0.5).abs() < 1e-9
    );
    ensure!(r["goal"]["status"] == "reached", "{}", r["goal"]);
    ensure!(
        num(&r, "/foxglove/commands_in")? == 2.0,
        "{}",
        r["foxglove"]
    );
    ensure!(
        num(&r, "/foxglove/commands_refused")? == 2.0,
        "{}",
        r["foxglove"]
    );
    Ok(())
}
