//! The terrain mapper in the real group: a run planning with the live map replays
//! byte for byte with its recorded maps; a killed mapper is restarted while the estimator falls
//! back to foot-line (stale map) and then returns to the new mapper's maps; transports that
//! cannot carry a map leave the mapper out and say so.

use anyhow::{Context, Result, ensure};
use minslip_messages::foot_estimate::{FootEstimate, map_fallback};
use minslip_messages::terrain_map::TerrainMap;
use minslip_record::{from_bytes_boxed, read};
use minslip_rig::Rig;
use minslip_tests::{level_scenario, minslip, minslip_run, num, ok_within, run_report, scratch};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// The default rig planning with the live map, its map's age limit `max_age_ms`.
fn map_rig(dir: &Path, max_age_ms: &str) -> Result<PathBuf> {
    let text = Rig::embedded("dante")?.text()?;
    let (slopes, age) = ("slopes = \"foot-line\"", "max_age_ms = 500.0");
    ensure!(text.contains(slopes) && text.contains(age));
    let text = text
        .replace(slopes, "slopes = \"terrain-map\"")
        .replace(age, &format!("max_age_ms = {max_age_ms}"));
    let path = dir.join("dante-map.toml");
    std::fs::write(&path, text)?;
    Ok(path)
}

/// Runs `rig` with `scenario` (TOML) for `secs`; the report.
fn run(dir: &Path, rig: &Path, secs: &str, scenario: &str) -> Result<serde_json::Value> {
    let scn = level_scenario(dir, "map", scenario)?;
    let report = dir.join("report");
    run_report(
        minslip_run(secs, &report)?
            .arg("--rig")
            .arg(rig)
            .arg("--scenario")
            .arg(&scn),
        &report,
    )
}

/// The recorded maps' publish times and the estimates, in tick order.
fn recorded(report: &serde_json::Value) -> Result<(BTreeSet<u64>, Vec<FootEstimate>)> {
    let log = read(Path::new(
        report["files"]["log"].as_str().context("no log")?,
    ))?;
    let maps: BTreeSet<u64> = log
        .records
        .iter()
        .filter(|r| r.topic == minslip_messages::TopicId::TerrainMap.tag())
        .filter_map(|r| from_bytes_boxed::<TerrainMap>(&r.payload))
        .map(|m| m.published_ns)
        .collect();
    let mut est = log.samples::<FootEstimate>();
    est.sort_by_key(|e| e.env.seq);
    Ok((maps, est))
}

#[test]
fn a_run_planning_with_the_live_map_replays_byte_for_byte_with_its_maps() -> Result<()> {
    let dir = scratch("terrain-replay")?;
    let r = run(&dir, &map_rig(&dir, "500.0")?, "4", "")?;
    let m = &r["terrain_map"];
    ensure!(num(m, "/maps_published")? >= 25.0, "{m}");
    ensure!(num(m, "/sample_bytes")? > 500_000.0, "{m}");
    ensure!(num(m, "/hop_us/count")? >= 25.0, "{m}");
    // Every foot of nearly every estimate planned with the map (the first ones had none yet).
    let est = num(&r, "/counters/foot-estimator/samples")?;
    ensure!(num(m, "/map_slopes")? > 0.9 * 8.0 * est, "{m}");
    ensure!(num(&r, "/final_attitude_error_deg")? < 0.25);

    let (maps, est) = recorded(&r)?;
    ensure!(maps.len() >= 25, "{} maps recorded", maps.len());
    let used: Vec<&FootEstimate> = est.iter().filter(|e| e.map_published_ns != 0).collect();
    ensure!(
        used.len() > est.len() * 9 / 10,
        "{} of {}",
        used.len(),
        est.len()
    );
    ensure!(
        used.iter().all(|e| maps.contains(&e.map_published_ns)),
        "an estimate names a map the log does not have"
    );
    // Past the first map (one scan, sparse far from the body), every map covered every foot
    // with enough cells; a map can only have gone stale (a mapper starved by the machine).
    let first_map = maps.iter().next().copied().unwrap_or(0);
    let later: Vec<&&FootEstimate> = used
        .iter()
        .filter(|e| e.map_published_ns != first_map)
        .collect();
    ensure!(
        later.iter().all(|e| e.map_fallback[..8]
            .iter()
            .all(|f| *f == map_fallback::NONE || *f == map_fallback::STALE)),
        "a map did not cover a foot"
    );
    let fresh = later
        .iter()
        .filter(|e| e.map_fallback[..8].iter().all(|f| *f == map_fallback::NONE))
        .count();
    ensure!(
        fresh * 20 >= later.len() * 19,
        "{fresh} of {} fresh",
        later.len()
    );

    let log = r["files"]["log"].as_str().context("log")?.to_string();
    let out = ok_within(
        Command::new(minslip()?).args(["replay", &log, "--json"]),
        Duration::from_secs(120),
    )?;
    let rep: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    ensure!(rep["identical"] == true, "{rep}");
    let e = &rep["stages"][0];
    ensure!(
        e["stage"] == "foot_estimate" && num(e, "/unmatched")? == 0.0,
        "{e}"
    );
    ensure!(num(e, "/compared")? > 2000.0, "{e}");

    // The log summarises the maps and exports them as CSV, one row per map.
    let csv = dir.join("maps.csv");
    ok_within(
        Command::new(minslip()?)
            .args(["log", &log, "--topic", "terrain_map", "--csv"])
            .arg(&csv),
        Duration::from_secs(60),
    )?;
    let text = std::fs::read_to_string(&csv)?;
    ensure!(text.starts_with("seq,published_ns,t_s,recorded_ns,scans,nx,ny,cell_m"));
    ensure!(text.lines().count() == maps.len() + 1);
    Ok(())
}

#[test]
fn a_killed_mapper_is_restarted_and_the_estimator_falls_back_then_returns() -> Result<()> {
    let dir = scratch("terrain-kill")?;
    // A map is stale after 150 ms: the restart's gap (backoff, start-up, first scan) is longer.
    let rig = map_rig(&dir, "150.0")?;
    let r = run(
        &dir,
        &rig,
        "5",
        "[[faults]]\nat_s = 2.0\nkind = \"kill\"\nservice = \"terrain-mapper\"\n",
    )?;
    let ev = r["supervision"]["events"].as_array().context("events")?;
    let of = |what: &str| {
        ev.iter()
            .filter(|e| e["service"] == "terrain-mapper" && e["event"] == what)
            .count()
    };
    ensure!(
        of("died") == 1 && of("restarted") == 1,
        "{}",
        r["supervision"]
    );
    ensure!(
        num(&r, "/counters/foot-estimator/map_fallback_stale")? > 0.0,
        "{}",
        r["counters"]
    );
    // The loop went on planning: it levelled.
    ensure!(num(&r, "/final_attitude_error_deg")? < 0.25);

    let (maps, est) = recorded(&r)?;
    let fresh = |e: &FootEstimate| e.map_fallback[..8].iter().all(|f| *f == map_fallback::NONE);
    // The kill is the longest pause between two maps (at 10 Hz they come 100 ms apart; the
    // restart's backoff alone is 100 ms): the old mapper's last map, the new one's first.
    let maps: Vec<u64> = maps.into_iter().collect();
    let (gap, k) = maps
        .windows(2)
        .enumerate()
        .map(|(k, w)| (w[1] - w[0], k))
        .max()
        .context("fewer than two maps")?;
    ensure!(
        gap > 150_000_000,
        "no outage between maps: longest gap {gap} ns"
    );
    let (last_old, first_new) = (maps[k], maps[k + 1]);
    // Meanwhile the estimator held the old map, went stale on it and fell back...
    let held = est.iter().filter(|e| e.map_published_ns == last_old);
    ensure!(
        held.clone()
            .any(|e| e.map_fallback[0] == map_fallback::STALE),
        "never stale on the last map before the kill"
    );
    ensure!(held.clone().any(fresh), "the last old map was never fresh");
    // ... and then returned to the new mapper's maps.
    let after: Vec<&FootEstimate> = est
        .iter()
        .filter(|e| e.map_published_ns >= first_new)
        .collect();
    ensure!(
        after.len() > 1000,
        "only {} estimates after the restart",
        after.len()
    );
    let n_fresh = after.iter().filter(|e| fresh(e)).count();
    ensure!(
        n_fresh * 10 >= after.len() * 9,
        "{n_fresh} of {} fresh",
        after.len()
    );
    ensure!(after.iter().all(|e| maps.contains(&e.map_published_ns)));
    Ok(())
}

#[test]
fn transports_that_cannot_carry_a_map_leave_the_mapper_out_and_say_so() -> Result<()> {
    for (flag, why) in [("--no-mapper", "(--no-mapper)"), ("uds", "uds transport")] {
        let dir = scratch(&format!("terrain-out-{}", flag.trim_start_matches('-')))?;
        let report = dir.join("r");
        let mut cmd = Command::new(minslip()?);
        cmd.args(["run", "--duration-s", "1.5", "--no-record", "--report-dir"])
            .arg(&report);
        if flag == "uds" {
            cmd.args(["--transport", "uds"]);
        } else {
            cmd.arg(flag);
        }
        let r = run_report(&mut cmd, &report)?;
        ensure!(
            r["cpus"].get("terrain-mapper").is_none(),
            "{flag}: {}",
            r["cpus"]
        );
        let notes = r["notes"].to_string();
        ensure!(notes.contains(why), "{flag}: {notes}");
        // The estimator of a mapped rig had no map: every foot of every estimate said so.
        let c = "/counters/foot-estimator";
        let estimates =
            num(&r, &format!("{c}/samples"))? - num(&r, &format!("{c}/estimate_failures"))?;
        ensure!(
            num(&r, &format!("{c}/map_fallback_no_map"))? == 8.0 * estimates,
            "{flag}: {}",
            r["counters"]["foot-estimator"]
        );
    }
    Ok(())
}
