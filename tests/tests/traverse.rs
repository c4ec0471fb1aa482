//! `minslip traverse` as a user meets it: the same arguments give the same bytes, the table,
//! the CSV, the JSON and the plot say the same thing, a walk that cannot go on says where and
//! why and exits 5, and bad arguments are refused before anything is written.

use anyhow::{Context, Result, ensure};
use minslip_tests::{json, minslip, minslip_out, num, scratch};
use std::path::Path;
use std::process::Command;

fn traverse(dir: &Path, args: &[&str]) -> Result<(i32, String, String)> {
    let d = dir.to_string_lossy().into_owned();
    let mut all = vec!["traverse", "--report-dir", d.as_str()];
    all.extend_from_slice(args);
    let out = Command::new(minslip()?)
        .args(&all)
        .output()
        .with_context(|| format!("minslip {}", all.join(" ")))?;
    Ok((
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    ))
}

#[test]
fn a_traverse_is_deterministic_and_its_files_agree() -> Result<()> {
    let dir = scratch("traverse-det")?;
    let args = ["--steps", "3", "--seeds", "2", "--generator", "rough,slope"];
    // On one thread and on two: the same bytes.
    let one = [&args[..], &["--jobs", "1"]].concat();
    let two = [&args[..], &["--jobs", "2"]].concat();
    let (code, table, err) = traverse(&dir.join("a"), &one)?;
    ensure!(code == 0, "exit {code}: {err}");
    let (code, _, err) = traverse(&dir.join("b"), &two)?;
    ensure!(code == 0, "exit {code}: {err}");
    for f in ["traverse.json", "traverse.csv"] {
        let (a, b) = (
            std::fs::read(dir.join("a").join(f))?,
            std::fs::read(dir.join("b").join(f))?,
        );
        ensure!(a == b, "{f} differs between --jobs 1 and --jobs 2");
    }
    ensure!(num(&json(&dir.join("b/timing.json"))?, "/jobs")? == 2.0);
    let r = json(&dir.join("a/traverse.json"))?;
    let ts = r["traverses"].as_array().context("traverses")?;
    // Four methods over two generators of two seeds each.
    ensure!(ts.len() == 16, "{} traverses", ts.len());
    let csv = std::fs::read_to_string(dir.join("a/traverse.csv"))?;
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    ensure!(rows.len() == 16 * 3, "{} CSV rows", rows.len());
    let col = |name: &str| -> Result<usize> {
        csv.lines()
            .next()
            .and_then(|h| h.split(',').position(|c| c == name))
            .with_context(|| format!("CSV column {name}"))
    };
    let (cm, cg, cs, cslip, ccum, cerr) = (
        col("method")?,
        col("generator")?,
        col("seed")?,
        col("slip_step_m")?,
        col("slip_cumulative_m")?,
        col("attitude_error_deg")?,
    );
    for t in ts {
        let (m, g, seed) = (
            t["method"].as_str().context("method")?,
            t["generator"].as_str().context("generator")?,
            t["seed"].as_u64().context("seed")?,
        );
        ensure!(
            t["stopped"].is_null(),
            "{m} {g} {seed} stopped: {}",
            t["stopped"]
        );
        ensure!(num(t, "/steps_done")? == 3.0);
        // The steps: half a stride of the inner frame, then a stride of the body's.
        let steps = t["steps"].as_array().context("steps")?;
        let dist: Vec<f64> = steps
            .iter()
            .map(|s| num(s, "/distance_m"))
            .collect::<Result<_>>()?;
        ensure!(
            dist[0].abs() < 0.01 && (dist[1] - 0.5).abs() < 0.01 && (dist[2] - 0.5).abs() < 0.01,
            "{m} {g}: {dist:?}"
        );
        // The CSV's rows of this traverse add up to its total.
        let mine: Vec<&Vec<&str>> = rows
            .iter()
            .filter(|r| r[cm] == m && r[cg] == g && r[cs] == seed.to_string())
            .collect();
        ensure!(mine.len() == 3);
        let sum: f64 = mine
            .iter()
            .map(|r| r[cslip].parse::<f64>().unwrap_or(f64::NAN))
            .sum();
        let last: f64 = mine[2][ccum].parse()?;
        let total = num(t, "/slip_total_m")?;
        ensure!(
            (sum - total).abs() <= 1e-12 && (last - total).abs() <= 1e-15,
            "{m} {g} {seed}: {sum} {last} {total}"
        );
        for r in &mine {
            let e: f64 = r[cerr].parse()?;
            if m == "msza-exact" {
                ensure!(e <= 0.05, "msza-exact left {e} deg after a leveling");
            }
        }
        ensure!(
            t["steps_outside_goal"]
                .as_array()
                .is_some_and(Vec::is_empty),
            "{t}"
        );
        // The leg odometry drifts in the ground plane by no more than the feet slipped (it
        // averages the planted feet, each off by its own slip), to the springs' 50 um.
        let odo = num(t, "/odometry_error_xy_m_max")?;
        ensure!(
            odo <= total + 5e-5,
            "{m} {g} {seed}: odometry off by {odo} m, slip {total} m"
        );
    }
    // The table says the same: one line per traverse, the ratios of MSZA's slip.
    ensure!(
        table.contains("msza slip / sza slip on slope: median"),
        "{table}"
    );
    for t in ts {
        let line = format!(
            "{:<11} {:<10} {:>5} {:>6}",
            t["method"].as_str().unwrap_or(""),
            t["generator"].as_str().unwrap_or(""),
            t["seed"].as_u64().unwrap_or(u64::MAX),
            t["steps_done"].as_u64().unwrap_or(u64::MAX)
        );
        ensure!(table.contains(&line), "the table lacks '{line}':\n{table}");
    }
    // The ratio is what the traverses give.
    let q = r["ratios"]
        .as_array()
        .and_then(|v| {
            v.iter().find(|q| {
                q["generator"] == "slope" && q["method"] == "msza" && q["against"] == "sza"
            })
        })
        .context("msza/sza ratio on slope")?;
    let slip = |m: &str, s: u64| -> Result<f64> {
        ts.iter()
            .find(|t| t["method"] == m && t["generator"] == "slope" && t["seed"] == s)
            .context("traverse")
            .and_then(|t| num(t, "/slip_total_m"))
    };
    let (r0, r1) = (
        slip("msza", 0)? / slip("sza", 0)?,
        slip("msza", 1)? / slip("sza", 1)?,
    );
    ensure!((num(q, "/median")? - 0.5 * (r0 + r1)).abs() < 1e-12);
    // (To serde_json's parsing, which may miss the last bit without float_roundtrip.)
    ensure!(
        (num(q, "/min")? - r0.min(r1)).abs() < 1e-12
            && (num(q, "/max")? - r0.max(r1)).abs() < 1e-12
    );
    // The plot has a curve per method; timing.json the figures the table prints.
    let svg = std::fs::read_to_string(dir.join("a/slip-slope.svg"))?;
    for m in ["sza", "iaza", "msza", "msza-exact"] {
        ensure!(svg.contains(m), "slip-slope.svg lacks {m}");
    }
    // The profile: a marker for each left foothold of the first walk (two a step), and the
    // legend's two.
    let profile = std::fs::read_to_string(dir.join("a/profile-slope.svg"))?;
    let first = ts
        .iter()
        .find(|t| t["generator"] == "slope")
        .context("a slope walk")?;
    let left = first["steps"]
        .as_array()
        .into_iter()
        .flatten()
        .flat_map(|s| s["footholds"].as_array().into_iter().flatten())
        .filter(|f| f["at_m"][0].as_f64().is_some_and(|x| x < 0.0))
        .count();
    ensure!(
        left == 6 && profile.matches("<circle").count() == left + 2,
        "{left}"
    );
    let t = json(&dir.join("a/timing.json"))?;
    let emulated: f64 = ts
        .iter()
        .map(|x| num(x, "/emulated_s"))
        .sum::<Result<f64>>()?;
    ensure!((num(&t, "/emulated_s")? - emulated).abs() < 1e-9);
    ensure!(t["traverse_wall_s"].as_array().map(Vec::len) == Some(16));
    ensure!(
        !std::fs::read_to_string(dir.join("a/traverse.json"))?.contains(&*dir.to_string_lossy())
    );
    // The same directory again is refused, the files kept.
    let before = std::fs::read(dir.join("a/traverse.json"))?;
    let (code, _, err) = traverse(&dir.join("a"), &one)?;
    ensure!(code == 1 && err.contains("already exists"), "{code}: {err}");
    ensure!(std::fs::read(dir.join("a/traverse.json"))? == before);
    Ok(())
}

#[test]
fn a_walk_that_cannot_go_on_says_where_and_why_and_exits_5() -> Result<()> {
    let dir = scratch("traverse-stop")?;
    // A 22 deg incline walked with a level body: the front legs run out of stroke to lift
    // their feet clear of the ground ahead, with no room to raise the body (the rear legs are
    // near the end of theirs).
    let (code, table, err) = traverse(
        &dir,
        &[
            "--generator",
            "slope",
            "--param",
            "along_deg=22",
            "--steps",
            "12",
            "--method",
            "msza",
        ],
    )?;
    ensure!(code == 5, "exit {code}: {err}");
    ensure!(
        err.contains("1 of 1 traverses stopped before step 12"),
        "{err}"
    );
    let r = json(&dir.join("traverse.json"))?;
    let t = &r["traverses"][0];
    let stop = &t["stopped"];
    let step = num(stop, "/step")?;
    ensure!(step == num(t, "/steps_done")? && step < 12.0, "{t}");
    let why = stop["reason"].as_str().context("reason")?;
    ensure!(
        stop["phase"] == "plan"
            && why.contains("would need")
            && why.contains("outside its stroke [0.5, 1.7]"),
        "{why}"
    );
    // Named by leg, as in the rig file.
    ensure!(why.contains("-outer)") || why.contains("-inner)"), "{why}");
    ensure!(
        table.contains(&format!("step {step} (plan): leg")),
        "{table}"
    );
    // The steps it did are all there.
    let csv = std::fs::read_to_string(dir.join("traverse.csv"))?;
    ensure!(csv.lines().count() == 1 + step as usize + 1, "{csv}");
    ensure!(
        csv.lines().last().is_some_and(|l| l.contains("plan: leg")),
        "{csv}"
    );
    // 25 deg: the walker cannot even stand on it with a level body; the report says so.
    let d2 = dir.join("steep");
    let (code, _, err) = traverse(
        &d2,
        &[
            "--generator",
            "slope",
            "--param",
            "along_deg=25",
            "--steps",
            "2",
            "--method",
            "sza",
        ],
    )?;
    ensure!(code == 5, "exit {code}: {err}");
    let t = &json(&d2.join("traverse.json"))?["traverses"][0];
    ensure!(
        t["stopped"]["phase"] == "start" && num(t, "/steps_done")? == 0.0,
        "{t}"
    );
    let why = t["stopped"]["reason"].as_str().context("reason")?;
    ensure!(
        why.contains("initial.body_height_m") && why.contains("outside its stroke"),
        "{why}"
    );
    Ok(())
}

#[test]
fn bad_traverse_arguments_are_refused_before_anything_is_written() -> Result<()> {
    let dir = scratch("traverse-bad")?;
    let out = dir.join("out");
    let o = out.to_string_lossy().into_owned();
    let cases: [(&[&str], i32, &str); 11] = [
        (
            &["--shard", "3/2"],
            2,
            "the shard must be 1 to N of N >= 1 (got 3 of 2)",
        ),
        (&["--shard", "0/2"], 2, "got 0 of 2"),
        (&["--shard", "two"], 2, "give I/N"),
        (&["--jobs", "0"], 2, "0 is not in 1..=1024"),
        (&["--steps", "0"], 2, "0 is not in 1..=100000"),
        (&["--seeds", "2", "--seed", "1"], 2, "cannot be used with"),
        (&["--generator", "lava"], 2, "lava"),
        (
            &["--generator", "rough,rough"],
            1,
            "--generator rough: given twice",
        ),
        (
            &["--param", "amplitude_m=3"],
            1,
            "--param amplitude_m=3: must be within 0 ..= 0.5",
        ),
        (&["--method", "fast"], 2, "fast"),
        (
            &["--rig", "dante"],
            1,
            "rig dante (<embedded>/dante.toml) is no frame walker",
        ),
    ];
    for (args, want, says) in cases {
        let mut all = vec!["traverse", "--report-dir", o.as_str()];
        all.extend_from_slice(args);
        let (code, _, err) = minslip_out(&all)?;
        ensure!(
            code == want && err.contains(says),
            "{args:?}: exit {code}: {err}"
        );
        ensure!(!out.exists(), "{args:?} created {}", out.display());
    }
    Ok(())
}

#[test]
fn the_terrain_picture_shows_where_the_walk_put_its_feet() -> Result<()> {
    let dir = scratch("traverse-feet")?;
    let walk = dir.join("walk");
    let (code, _, err) = traverse(&walk, &["--steps", "4", "--method", "msza"])?;
    ensure!(code == 0, "exit {code}: {err}");
    let pic = dir.join("pic");
    let tj = walk.join("traverse.json");
    let (code, out, err) = minslip_out(&[
        "terrain",
        "--rig",
        "dante-walk",
        "--traverse",
        &tj.to_string_lossy(),
        "--extent-m=-3,3,-3,5",
        "--spacing-m",
        "0.02",
        "--out",
        &pic.to_string_lossy(),
        "--json",
    ])?;
    ensure!(code == 0, "exit {code}: {err}");
    let r: serde_json::Value = serde_json::from_str(&out)?;
    // Four steps of four feet each.
    ensure!(
        num(&r, "/footholds/drawn")? == 16.0 && num(&r, "/footholds/outside")? == 0.0,
        "{r}"
    );
    ensure!(r["footholds"]["method"] == "msza");
    // Each foothold is a marker of its frame's colour at its place: x = -3 + 0.02 col, and the
    // first row is the grid's last (y = 5).
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(
        pic.join("terrain.png"),
    )?));
    let mut reader = dec.read_info()?;
    let mut px = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut px)?;
    let w = info.width as usize;
    let t = json(&tj)?;
    let mut seen = 0;
    for step in t["traverses"][0]["steps"].as_array().context("steps")? {
        let colour: [u8; 3] = if step["frame"] == "inner" {
            [30, 60, 230]
        } else {
            [220, 30, 30]
        };
        for f in step["footholds"].as_array().context("footholds")? {
            let (x, y) = (num(f, "/at_m/0")?, num(f, "/at_m/1")?);
            let (col, row) = (
                ((x + 3.0) / 0.02).round() as usize,
                ((5.0 - y) / 0.02).round() as usize,
            );
            let i = (row * w + col) * 3;
            ensure!(
                px[i..i + 3] == colour,
                "no {colour:?} marker at ({x}, {y}): {:?}",
                &px[i..i + 3]
            );
            seen += 1;
        }
    }
    ensure!(seen == 16);
    // A terrain the walk did not walk is refused, naming the file.
    let (code, _, err) = minslip_out(&[
        "terrain",
        "--rig",
        "dante-walk",
        "--seed",
        "7",
        "--traverse",
        &tj.to_string_lossy(),
        "--out",
        &dir.join("pic2").to_string_lossy(),
    ])?;
    ensure!(
        code == 1 && err.contains("no walk over rough seed 7"),
        "{code}: {err}"
    );
    ensure!(!dir.join("pic2").exists());
    Ok(())
}

#[test]
fn shards_merge_into_the_unsharded_campaign_and_refuse_to_mix() -> Result<()> {
    let dir = scratch("traverse-shards")?;
    let args = ["--steps", "2", "--seeds", "2", "--generator", "rough,steps"];
    let (code, _, err) = traverse(&dir.join("whole"), &args)?;
    ensure!(code == 0, "exit {code}: {err}");
    // Three shards of the 16 traverses, each on one thread.
    let mut shard_dirs = Vec::new();
    for i in 1..=3 {
        let d = dir.join(format!("s{i}"));
        let s = format!("{i}/3");
        let a = [&args[..], &["--shard", &s, "--jobs", "1"]].concat();
        let (code, _, err) = traverse(&d, &a)?;
        ensure!(code == 0, "shard {s}: exit {code}: {err}");
        let r = json(&d.join("traverse.json"))?;
        ensure!(r["shard"] == s.as_str(), "{}", r["shard"]);
        // Every third traverse from the i-th: 6, 5 and 5 of them.
        let n = r["traverses"].as_array().map_or(0, Vec::len);
        ensure!(n == [6, 5, 5][i - 1], "shard {s} holds {n}");
        ensure!(r["ratios"].as_array().is_some_and(Vec::is_empty));
        shard_dirs.push(d);
    }
    // Joined (in any order) they are the whole campaign, byte for byte.
    let merged = dir.join("merged");
    let m = merged.to_string_lossy().into_owned();
    let (s1, s2, s3) = (
        shard_dirs[0].to_string_lossy().into_owned(),
        shard_dirs[1].to_string_lossy().into_owned(),
        shard_dirs[2].to_string_lossy().into_owned(),
    );
    let (code, _, err) = minslip_out(&["traverse", "--merge", &s3, &s1, &s2, "--report-dir", &m])?;
    ensure!(code == 0, "merge: exit {code}: {err}");
    for f in ["traverse.json", "traverse.csv"] {
        ensure!(
            std::fs::read(merged.join(f))? == std::fs::read(dir.join("whole").join(f))?,
            "the merged {f} is not the unsharded one"
        );
    }
    let t = json(&merged.join("timing.json"))?;
    ensure!(t["merged_from"].as_array().map(Vec::len) == Some(3));
    // A missing shard, one given twice, a whole campaign, a shard of other arguments.
    let other = dir.join("other");
    let (code, _, err) = traverse(
        &other,
        &[
            "--steps",
            "3",
            "--seeds",
            "2",
            "--generator",
            "rough,steps",
            "--shard",
            "2/3",
        ],
    )?;
    ensure!(code == 0, "exit {code}: {err}");
    let o = other.to_string_lossy().into_owned();
    let whole = dir.join("whole").to_string_lossy().into_owned();
    let refusals: [(&[&str], &str); 4] = [
        (&[&s1, &s2], "shard(s) 3/3 missing"),
        (&[&s1, &s2, &s2, &s3], "shard 2/3 given twice"),
        (&[&whole], "a whole campaign, not a shard"),
        (
            &[&s1, &o, &s3],
            "--steps is 2 in the first and 3 in the second",
        ),
    ];
    for (k, (dirs, says)) in refusals.iter().enumerate() {
        let out = dir.join(format!("bad{k}"));
        let mut all = vec!["traverse", "--merge"];
        all.extend_from_slice(dirs);
        let od = out.to_string_lossy().into_owned();
        all.extend_from_slice(&["--report-dir", &od]);
        let (code, _, err) = minslip_out(&all)?;
        ensure!(
            code == 1 && err.contains(says),
            "{dirs:?}: exit {code}: {err}"
        );
        ensure!(
            !out.exists(),
            "{dirs:?}: a refused merge created {}",
            out.display()
        );
    }
    // A merge takes no campaign arguments.
    let (code, _, err) = minslip_out(&[
        "traverse",
        "--merge",
        &s1,
        "--steps",
        "2",
        "--rig",
        "dante-walk",
    ])?;
    ensure!(
        code == 2 && err.contains("cannot be used with"),
        "{code}: {err}"
    );
    Ok(())
}
