//! Generated terrain, as a user meets it: `minslip terrain` writes a height map that is the
//! generator's and a picture that shows it; a rig on a generated terrain is checked key by key;
//! the real group levels on one with the terrain mapper scanning it.

use anyhow::{Context, Result, ensure};
use minslip_math::generate::{Generated, Generator, GeneratorKind};
use minslip_rig::Rig;
use minslip_rig::builder::RigBuilder;
use minslip_tests::{json, minslip, num, ok_within, run_report, scratch};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// `minslip terrain ARGS --out DIR --json`: its report.
fn draw(dir: &Path, args: &[&str]) -> Result<serde_json::Value> {
    let out = ok_within(
        Command::new(minslip()?)
            .arg("terrain")
            .args(args)
            .arg("--out")
            .arg(dir)
            .arg("--json"),
        Duration::from_secs(60),
    )?;
    Ok(serde_json::from_slice(&out.stdout)?)
}

/// The CSV's heights, row by row (comments skipped).
fn heights(path: &Path) -> Result<Vec<Vec<f64>>> {
    let text = std::fs::read_to_string(path)?;
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            l.split(',')
                .map(|v| v.trim().parse::<f64>().context("a height"))
                .collect()
        })
        .collect()
}

/// The PNG's rows of RGB pixels, top first.
fn pixels(path: &Path) -> Result<(u32, u32, Vec<u8>)> {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path)?));
    let mut reader = dec.read_info()?;
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf)?;
    ensure!(
        info.color_type == png::ColorType::Rgb,
        "{:?}",
        info.color_type
    );
    buf.truncate(info.buffer_size());
    Ok((info.width, info.height, buf))
}

#[test]
fn a_staircase_drawn_is_the_generators_in_the_csv_and_the_picture() -> Result<()> {
    let dir = scratch("terrain-steps")?;
    let r = draw(
        &dir,
        &[
            "--generator",
            "steps",
            "--param",
            "height_m=0.2",
            "--param",
            "amplitude_m=0",
            "--param",
            "run_m=1",
            "--param",
            "first_m=1",
            "--extent-m",
            "-1,1,-1,6",
            "--spacing-m",
            "0.02",
        ],
    )?;
    ensure!(r["terrain"] == "steps", "{r}");
    ensure!(num(&r, "/nx")? == 101.0 && num(&r, "/ny")? == 351.0, "{r}");
    // Five risers of 0.2 m between y = 1 and y = 6.
    ensure!((num(&r, "/height_max_m")? - 1.0).abs() < 1e-9, "{r}");
    ensure!(num(&r, "/height_min_m")?.abs() < 1e-9, "{r}");
    // The riser ramps (0.03 m, the default edge) are steeper than 30 deg.
    ensure!(num(&r, "/slope_max_deg")? > 30.0, "{r}");
    let h = heights(&dir.join("terrain.csv"))?;
    ensure!(h.len() == 351 && h.iter().all(|row| row.len() == 101));
    // Row iy is y = -1 + 0.02 iy: mid-tread of the third step (y = 3.5) is 0.6 m across.
    ensure!(
        h[225].iter().all(|v| (v - 0.6).abs() < 1e-6),
        "{:?}",
        &h[225][..3]
    );
    // Every point is the generator's.
    let mut generator = Generator::defaults(GeneratorKind::Steps);
    for (k, v) in [
        ("height_m", 0.2),
        ("amplitude_m", 0.0),
        ("run_m", 1.0),
        ("first_m", 1.0),
    ] {
        generator.set(k, v)?;
    }
    let g = Generated::new(generator, 0)?;
    for (iy, row) in h.iter().enumerate().step_by(7) {
        for (ix, v) in row.iter().enumerate().step_by(5) {
            let (x, y) = (-1.0 + 0.02 * ix as f64, -1.0 + 0.02 * iy as f64);
            ensure!((v - g.height_at(x, y)).abs() < 1e-6, "({x}, {y}): {v}");
        }
    }
    // The picture: one pixel per point, north (+y) up; higher is lighter, tread by tread.
    let (w, hgt, px) = pixels(&dir.join("terrain.png"))?;
    ensure!((w, hgt) == (101, 351), "{w} x {hgt}");
    let row_sum = |iy: usize| -> u64 {
        let top = (350 - iy) * 101 * 3;
        px[top..top + 101 * 3].iter().map(|v| u64::from(*v)).sum()
    };
    let treads: Vec<u64> = [25, 125, 175, 225, 275, 325]
        .iter()
        .map(|&iy| row_sum(iy))
        .collect();
    ensure!(
        treads.windows(2).all(|p| p[0] < p[1]),
        "tread brightness not rising with height: {treads:?}"
    );
    // A riser faces south, away from the north-western light: darker than the treads around.
    let riser = row_sum(151);
    ensure!(
        riser < row_sum(125) && riser < row_sum(175),
        "riser {riser}: {treads:?}"
    );
    // Drawn again, the files are refused without --force, kept as they were.
    let before = std::fs::read(dir.join("terrain.csv"))?;
    let again = Command::new(minslip()?)
        .args(["terrain", "--generator", "rough", "--out"])
        .arg(&dir)
        .output()?;
    ensure!(!again.status.success(), "overwrote without --force");
    ensure!(std::fs::read(dir.join("terrain.csv"))? == before);
    Ok(())
}

#[test]
fn a_rig_on_generated_ground_is_checked_key_by_key() -> Result<()> {
    let dir = scratch("terrain-rig")?;
    let base = Rig::embedded("dante")?;
    let generator = Generator::defaults(GeneratorKind::Boulders);
    let text = RigBuilder::from_rig(&base)?
        .name("dante-boulders")
        .terrain_generated(&generator, 42)
        .initial_lengths_from_terrain()
        .text()?;
    let rig = dir.join("boulders.toml");
    std::fs::write(&rig, &text)?;
    // It loads, and `minslip terrain` draws its ground: its seed and parameters.
    let r = draw(
        &dir,
        &["--rig", &rig.to_string_lossy(), "--spacing-m", "0.1"],
    )?;
    ensure!(
        r["terrain"] == "boulders" && num(&r, "/seed")? == 42.0,
        "{r}"
    );
    ensure!(num(&r, "/height_max_m")? > 0.1, "no boulder: {r}");
    // Each bad value is refused with the file, the key and the value.
    for (edit, want) in [
        ("height_m = 0.9", "terrain.height_m"),
        (
            "run_m = 1.0",
            "run_m is not a parameter of generator boulders",
        ),
        ("generator = \"lava\"", "crater-rim"),
        ("radius_m = 1.2", "terrain.radius_m"),
        ("octaves = 2.5", "must be a whole number"),
    ] {
        let key = edit.split(" = ").next().unwrap_or_default();
        let bad: String = text
            .lines()
            .filter(|l| !l.starts_with(&format!("{key} = ")))
            .map(|l| {
                if l == "kind = \"generated\"" {
                    format!("{l}\n{edit}")
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        let path = dir.join("bad.toml");
        std::fs::write(&path, &bad)?;
        let e = match Rig::load(&path) {
            Ok(_) => anyhow::bail!("{edit}: accepted"),
            Err(e) => e.to_string(),
        };
        ensure!(e.contains("bad.toml") && e.contains(want), "{edit}: {e}");
    }
    // On the command line too.
    for (args, want) in [
        (
            vec!["--generator", "rough", "--param", "amplitude_m=2"],
            "amplitude_m",
        ),
        (
            vec!["--generator", "rough", "--param", "spacing_m=1"],
            "spacing_m is not",
        ),
        (vec!["--seed", "3"], "give --generator"),
        (
            vec!["--generator", "rough", "--extent-m", "1,0,0,1"],
            "--extent-m",
        ),
        (
            vec!["--generator", "rough", "--spacing-m", "0"],
            "--spacing-m",
        ),
    ] {
        let out = Command::new(minslip()?)
            .arg("terrain")
            .args(&args)
            .arg("--out")
            .arg(dir.join("refused"))
            .output()?;
        let err = String::from_utf8_lossy(&out.stderr);
        ensure!(
            !out.status.success() && err.contains(want),
            "{args:?}: {err}"
        );
    }
    Ok(())
}

#[test]
fn the_group_levels_on_rough_ground_with_the_mapper_scanning_it() -> Result<()> {
    let dir = scratch("terrain-rough-run")?;
    let base = Rig::embedded("dante")?;
    let mut generator = Generator::defaults(GeneratorKind::Rough);
    generator.set("amplitude_m", 0.08)?;
    let text = RigBuilder::from_rig(&base)?
        .name("dante-rough")
        .terrain_generated(&generator, 7)
        .initial_lengths_from_terrain()
        .text()?
        .replace("slopes = \"foot-line\"", "slopes = \"terrain-map\"");
    ensure!(text.contains("slopes = \"terrain-map\""), "{text}");
    // The flat rigs' scanner (0.5 deg, 79,000 rays a scan) costs more than its period on an
    // analytic field: refused at load, naming the key and the resolution it needs. Without
    // the key, a generated terrain's default (1.2 deg) fits.
    let rig = dir.join("rough.toml");
    let fine = text.replace("[mapper]\n", "[mapper]\nresolution_deg = 0.5\n");
    std::fs::write(&rig, &fine)?;
    let e = Rig::load(&rig)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    ensure!(
        e.contains("mapper.resolution_deg") && e.contains("on a generated terrain"),
        "{e}"
    );
    std::fs::write(&rig, &text)?;
    let run_dir = dir.join("run");
    let r = run_report(
        Command::new(minslip()?)
            .args(["run", "--no-record", "--duration-s", "4", "--rig"])
            .arg(&rig)
            .arg("--report-dir")
            .arg(&run_dir),
        &run_dir,
    )?;
    ensure!(r["goal"]["status"] == "reached", "{}", r["goal"]);
    // The mapper scanned the generated ground and the estimator fitted its feet's planes
    // from the map.
    let m = &r["terrain_map"];
    ensure!(num(m, "/maps_published")? >= 20.0, "{m}");
    ensure!(num(m, "/map_slopes")? > 0.0, "{m}");
    let written = json(&run_dir.join("report.json"))?;
    ensure!(written["rig"] == "dante-rough");
    Ok(())
}
