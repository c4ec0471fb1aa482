//! `minslip terrain`: what the walker walks on, drawn. The rig's terrain (or a generator's,
//! from the command line) sampled on a grid and written as a height-map CSV (the rig's own
//! `kind = "height-map"` format: it loads back as a terrain), a shaded-relief PNG (north, +y,
//! up; lit from the north-west; coloured by height; with `--traverse`, the footholds of a
//! walk over it) and `terrain.json` with the figures.

use crate::cli::TerrainArgs;
use anyhow::{Context, Result, bail};
use minslip_math::Terrain;
use minslip_math::elevation::surface_plane;
use minslip_math::generate::{Generated, Generator};
use minslip_outfile::Rules;
use serde::Serialize;
use std::io::Write;

/// The most grid points drawn (a 4096 x 4096 picture).
pub const MAX_POINTS: usize = 1 << 24;

/// What `minslip terrain` wrote and measured.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TerrainReport {
    /// The rig whose terrain (or whose base) it is.
    pub rig: String,
    /// The terrain's kind: `plane`, `per-foot`, `height-map` or the generator's name.
    pub terrain: String,
    /// The generator's seed and parameters (generated terrains).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Its parameters by key.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub params: Vec<(String, f64)>,
    /// The grid's first point (x, y), m.
    pub origin_m: [f64; 2],
    /// Its spacing, m.
    pub spacing_m: f64,
    /// Points across (x) and along (y).
    pub nx: usize,
    /// Points along y.
    pub ny: usize,
    /// Lowest and highest height, m.
    pub height_min_m: f64,
    /// Highest height, m.
    pub height_max_m: f64,
    /// The steepest the surface is at any grid point, deg.
    pub slope_max_deg: f64,
    /// The share of the grid points steeper than 30 deg (Dante's limit).
    pub steeper_than_30_deg: f64,
    /// Footholds drawn from `--traverse` (and how many fell outside the picture).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub footholds: Option<Footholds>,
    /// Files written.
    pub csv: String,
    /// The picture.
    pub png: String,
    /// This report.
    pub json: String,
}

/// The footholds `--traverse` drew.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Footholds {
    /// The traverse file.
    pub file: String,
    /// The method whose walk they are.
    pub method: String,
    /// Footholds drawn.
    pub drawn: usize,
    /// Footholds outside the picture's extent.
    pub outside: usize,
}

/// A foothold: frame, world x, y.
type Foot = (String, f64, f64);

/// The footholds of the first walk in a `traverse.json` over `t` (its generator and seed):
/// the method and every foothold.
fn footholds_of(path: &std::path::Path, t: &Terrain) -> Result<(String, Vec<Foot>)> {
    let file = path.display();
    let Terrain::Generated(g) = t else {
        bail!("--traverse {file}: a traverse walks a generated terrain; this one is not");
    };
    let text = minslip_rig::read_bounded(path, minslip_rig::MAX_ATTACHMENT_BYTES)
        .with_context(|| format!("--traverse {file}"))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("--traverse {file}: not JSON"))?;
    let ts = v["traverses"].as_array().with_context(|| {
        format!("--traverse {file}: no traverses array: not a minslip traverse.json")
    })?;
    let (name, seed) = (g.generator().name(), g.seed());
    let walk = ts
        .iter()
        .find(|w| w["generator"] == name && w["seed"] == seed)
        .with_context(|| {
            format!("--traverse {file}: no walk over {name} seed {seed} (pick the terrain with --generator and --seed)")
        })?;
    let method = walk["method"].as_str().unwrap_or("?").to_string();
    let mut feet = Vec::new();
    for (k, step) in walk["steps"].as_array().into_iter().flatten().enumerate() {
        let frame = step["frame"].as_str().unwrap_or("").to_string();
        for f in step["footholds"].as_array().into_iter().flatten() {
            let at = |i: usize| f["at_m"][i].as_f64();
            let (Some(x), Some(y)) = (at(0), at(1)) else {
                bail!(
                    "--traverse {file}: traverses[..].steps[{k}].footholds: at_m is not [x, y, z]"
                );
            };
            feet.push((frame.clone(), x, y));
        }
    }
    Ok((method, feet))
}

/// Marks each foothold on the picture (RGB, `nx` x `ny`, the first row the grid's last): a
/// 5-pixel square, blue for the inner frame, red for the outer. Returns how many fell outside.
fn mark(px: &mut [u8], nx: usize, ny: usize, origin: [f64; 2], d: f64, feet: &[Foot]) -> usize {
    let mut outside = 0;
    for (frame, x, y) in feet {
        let (fx, fy) = ((x - origin[0]) / d, (y - origin[1]) / d);
        if !(fx >= 0.0 && fy >= 0.0 && fx <= (nx - 1) as f64 && fy <= (ny - 1) as f64) {
            outside += 1;
            continue;
        }
        let (cx, cy) = (fx.round() as i64, (ny - 1) as i64 - fy.round() as i64);
        let colour = if frame == "inner" {
            [30, 60, 230]
        } else {
            [220, 30, 30]
        };
        for row in (cy - 2).max(0)..=(cy + 2).min(ny as i64 - 1) {
            for col in (cx - 2).max(0)..=(cx + 2).min(nx as i64 - 1) {
                let i = (row as usize * nx + col as usize) * 3;
                px[i..i + 3].copy_from_slice(&colour);
            }
        }
    }
    outside
}

/// The terrain the arguments name: the rig's, or a generator's (`--generator`), or the rig's
/// generator with `--seed` / `--param` over it.
fn terrain_of(a: &TerrainArgs, rig: &minslip_rig::Rig) -> Result<Terrain> {
    let base = &rig.walker.terrain;
    let (mut generator, mut seed) = match (a.generator, base) {
        (Some(kind), _) => (Generator::defaults(kind), 0),
        (None, Terrain::Generated(g)) => (*g.generator(), g.seed()),
        (None, _) if a.seed.is_some() || !a.params.is_empty() => bail!(
            "--seed and --param change a generated terrain: rig {}'s is not; give --generator",
            rig.name
        ),
        (None, t) => return Ok(t.clone()),
    };
    if let Some(s) = a.seed {
        seed = s;
    }
    generator = with_params(generator, &a.params)?;
    Ok(Terrain::Generated(Generated::new(generator, seed)?))
}

/// `generator` with every `--param KEY=VALUE` set, checked against its ranges.
pub(crate) fn with_params(mut generator: Generator, params: &[String]) -> Result<Generator> {
    for p in params {
        let Some((key, value)) = p.split_once('=') else {
            bail!("--param {p}: give KEY=VALUE");
        };
        let v: f64 = value
            .trim()
            .parse()
            .with_context(|| format!("--param {p}: {value} is not a number"))?;
        generator
            .set(key.trim(), v)
            .with_context(|| format!("--param {p}"))?;
    }
    generator.checked().map_err(|e| {
        anyhow::anyhow!(
            "--param {}={}: must be within {} ..= {} for generator {}",
            e.name,
            e.value,
            e.lo,
            e.hi,
            generator.name()
        )
    })
}

/// The grid: origin, spacing, points across and along.
fn grid(a: &TerrainArgs) -> Result<([f64; 2], f64, usize, usize)> {
    let d = a.spacing_m;
    if !(d.is_finite() && (0.001..=10.0).contains(&d)) {
        bail!("--spacing-m {d}: must be within 0.001 ..= 10 m");
    }
    let [x0, x1, y0, y1] = match a.extent_m.as_deref() {
        None => [-5.0, 5.0, -5.0, 25.0],
        Some(&[x0, x1, y0, y1]) => [x0, x1, y0, y1],
        Some(v) => bail!("--extent-m {v:?}: give XMIN,XMAX,YMIN,YMAX"),
    };
    let ok = |lo: f64, hi: f64| lo.is_finite() && hi.is_finite() && lo < hi;
    if !(ok(x0, x1) && ok(y0, y1)) || [x0, x1, y0, y1].iter().any(|v| v.abs() > 1e4) {
        bail!(
            "--extent-m {x0},{x1},{y0},{y1}: each range must be finite, within +-10 km and low < high"
        );
    }
    let nx = ((x1 - x0) / d).round() as usize + 1;
    let ny = ((y1 - y0) / d).round() as usize + 1;
    if nx.saturating_mul(ny) > MAX_POINTS {
        bail!(
            "--extent-m {x0},{x1},{y0},{y1} at --spacing-m {d}: {nx} x {ny} points, more than {MAX_POINTS}"
        );
    }
    Ok(([x0, y0], d, nx.max(2), ny.max(2)))
}

/// The terrain's name in the report.
fn kind_name(t: &Terrain) -> String {
    match t {
        Terrain::Plane(_) => "plane".into(),
        Terrain::PerFoot(_) => "per-foot".into(),
        Terrain::HeightMap(_) => "height-map".into(),
        Terrain::Generated(g) => g.generator().name().into(),
    }
}

/// A height's colour: green low, brown, near white high (`t` in 0..=1).
fn tint(t: f64) -> [f64; 3] {
    let stops = [
        (0.0, [70.0, 120.0, 70.0]),
        (0.5, [160.0, 135.0, 95.0]),
        (1.0, [240.0, 236.0, 226.0]),
    ];
    let t = t.clamp(0.0, 1.0);
    let (a, b) = if t <= 0.5 {
        (stops[0], stops[1])
    } else {
        (stops[1], stops[2])
    };
    let u = (t - a.0) / (b.0 - a.0);
    std::array::from_fn(|i| a.1[i] + u * (b.1[i] - a.1[i]))
}

/// Heights and normals on the grid, row-major along y.
struct Sampled {
    heights: Vec<f64>,
    normals: Vec<nalgebra::Vector3<f64>>,
}

fn sample(t: &Terrain, origin: [f64; 2], d: f64, nx: usize, ny: usize) -> Sampled {
    let mut heights = Vec::with_capacity(nx * ny);
    let mut normals = Vec::with_capacity(nx * ny);
    for iy in 0..ny {
        for ix in 0..nx {
            let (x, y) = (origin[0] + ix as f64 * d, origin[1] + iy as f64 * d);
            let p = surface_plane(t, x, y);
            heights.push(p.height_at(x, y));
            normals.push(p.normal);
        }
    }
    Sampled { heights, normals }
}

/// The shaded relief, RGB, `nx` x `ny`, the first row the grid's last (north up).
pub fn relief(heights: &[f64], normals: &[nalgebra::Vector3<f64>], nx: usize) -> Vec<u8> {
    let (lo, hi) = heights
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(*v), h.max(*v))
        });
    let span = (hi - lo).max(1e-9);
    let light = nalgebra::Vector3::new(-1.0, 1.0, std::f64::consts::SQRT_2).normalize();
    let ny = heights.len() / nx.max(1);
    let mut px = Vec::with_capacity(nx * ny * 3);
    for row in (0..ny).rev() {
        for ix in 0..nx {
            let i = row * nx + ix;
            let shade = 0.35 + 0.65 * normals[i].dot(&light).max(0.0);
            let c = tint((heights[i] - lo) / span);
            px.extend(
                c.iter()
                    .map(|v| (v * shade).round().clamp(0.0, 255.0) as u8),
            );
        }
    }
    px
}

fn png_bytes(rgb: &[u8], nx: usize, ny: usize) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, nx as u32, ny as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().context("encoding the PNG")?;
        w.write_image_data(rgb).context("encoding the PNG")?;
    }
    Ok(out)
}

/// Draws the terrain; the report.
pub fn terrain(a: &TerrainArgs) -> Result<TerrainReport> {
    let rig = crate::bench::base_rig(a.rig.as_deref())?;
    let t = terrain_of(a, &rig)?;
    let (origin, d, nx, ny) = grid(a)?;
    let walk = match &a.traverse {
        Some(p) => Some((p, footholds_of(p, &t)?)),
        None => None,
    };
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut rules = Rules::force(a.force);
    if let Some(p) = &a.traverse {
        rules = rules.input(p);
    }
    let (csv, png_path, json) = (
        a.out.join("terrain.csv"),
        a.out.join("terrain.png"),
        a.out.join("terrain.json"),
    );
    for p in [&csv, &png_path, &json] {
        rules.check(p)?;
    }
    let s = sample(&t, origin, d, nx, ny);
    let (generator, seed) = match &t {
        Terrain::Generated(g) => (Some(*g.generator()), Some(g.seed())),
        _ => (None, None),
    };
    let params: Vec<(String, f64)> = generator
        .map(|g| g.params())
        .unwrap_or_default()
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
    let mut text = format!(
        "# minslip terrain: rig {}, terrain {}{}\n# as a rig's terrain: kind = \"height-map\", origin_m = [{}, {}], spacing_m = [{d}, {d}], nx = {nx}, ny = {ny}, csv = \"terrain.csv\"\n# one row per y, from the lowest; heights in m\n",
        rig.name,
        kind_name(&t),
        seed.map_or_else(String::new, |s| format!(", seed {s}")),
        origin[0],
        origin[1],
    );
    for row in s.heights.chunks(nx) {
        let line: Vec<String> = row.iter().map(|h| format!("{h:.6}")).collect();
        text.push_str(&line.join(","));
        text.push('\n');
    }
    rules.write(&csv, text.as_bytes())?;
    let mut px = relief(&s.heights, &s.normals, nx);
    let footholds = walk.map(|(p, (method, feet))| {
        let outside = mark(&mut px, nx, ny, origin, d, &feet);
        Footholds {
            file: p.display().to_string(),
            method,
            drawn: feet.len() - outside,
            outside,
        }
    });
    rules.write(&png_path, &png_bytes(&px, nx, ny)?)?;
    let slope = |n: &nalgebra::Vector3<f64>| n.z.clamp(-1.0, 1.0).acos().to_degrees();
    let steep = s.normals.iter().filter(|n| slope(n) > 30.0).count();
    let report = TerrainReport {
        rig: rig.name.clone(),
        terrain: kind_name(&t),
        seed,
        params,
        origin_m: origin,
        spacing_m: d,
        nx,
        ny,
        height_min_m: s.heights.iter().copied().fold(f64::INFINITY, f64::min),
        height_max_m: s.heights.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        slope_max_deg: s.normals.iter().map(slope).fold(0.0, f64::max),
        steeper_than_30_deg: steep as f64 / s.normals.len().max(1) as f64,
        footholds,
        csv: csv.display().to_string(),
        png: png_path.display().to_string(),
        json: json.display().to_string(),
    };
    let mut body = serde_json::to_vec_pretty(&report)?;
    body.push(b'\n');
    rules.write(&json, &body)?;
    Ok(report)
}

/// `minslip terrain`.
pub fn main(a: &TerrainArgs) -> Result<u8> {
    let r = terrain(a)?;
    crate::output::emit(a.json, &r, |w, r| {
        writeln!(
            w,
            "minslip terrain: rig {}, terrain {}{}",
            r.rig,
            r.terrain,
            r.seed.map_or_else(String::new, |s| format!(", seed {s}"))
        )?;
        if !r.params.is_empty() {
            let p: Vec<String> = r.params.iter().map(|(k, v)| format!("{k} {v}")).collect();
            writeln!(w, "  {}", p.join(", "))?;
        }
        writeln!(
            w,
            "  {} x {} points every {} m from ({}, {}); heights {:.3} to {:.3} m; steepest {:.1} deg, {:.1} % over 30 deg",
            r.nx,
            r.ny,
            r.spacing_m,
            r.origin_m[0],
            r.origin_m[1],
            r.height_min_m,
            r.height_max_m,
            r.slope_max_deg,
            100.0 * r.steeper_than_30_deg
        )?;
        if let Some(f) = &r.footholds {
            writeln!(
                w,
                "  {} footholds of {}'s walk in {} drawn (inner frame blue, outer red){}",
                f.drawn,
                f.method,
                f.file,
                if f.outside > 0 {
                    format!(", {} outside the picture", f.outside)
                } else {
                    String::new()
                }
            )?;
        }
        writeln!(w, "  {} (height map), {} (shaded relief)", r.csv, r.png)
    })?;
    Ok(0)
}
