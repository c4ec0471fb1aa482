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
