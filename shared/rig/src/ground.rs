//! The terrain table and the starting state: planes, per-foot planes, a height map (whose
//! CSV the loader reads and hands in: parsing does no IO) or a seeded generator's ground, and
//! the initial leg lengths that put every foot on the terrain.

use crate::check::{Ctx, Num};
use crate::walker::Initial;
use crate::{Attachments, RigError, raw};
use minslip_math::generate::{Generated, Generator};
use minslip_math::terrain::{HeightMap, Plane};
use minslip_math::{Attitude, Geometry, Terrain, rotation};
use nalgebra::Vector3;

/// Most cells a height map may have (a 4096 x 4096 grid).
pub const MAX_CELLS: usize = 1 << 24;

fn plane(c: &Ctx<'_>, key: &str, p: &raw::RawPlane) -> Result<Plane, RigError> {
    let point = c.vec3(&format!("{key}.point_m"), &p.point_m)?;
    let ps = c.angle(&format!("{key}.pitch_slope_deg"), p.pitch_slope_deg, 80.0)?;
    let rs = c.angle(&format!("{key}.roll_slope_deg"), p.roll_slope_deg, 80.0)?;
    Plane::from_slopes(point, ps, rs)
        .map_err(|e| c.err(key, format!("{:?}", p.point_m), e.to_string()))
}

/// The heights of a CSV text (rows along y, `#` comments), each checked.
pub(crate) fn parse_csv(
    c: &Ctx<'_>,
    key: &str,
    name: &str,
    text: &str,
) -> Result<Vec<f64>, RigError> {
    let mut out = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        for (col, cell) in line.split(',').enumerate() {
            let at = format!("{name}:{}:{}", ln + 1, col + 1);
            let v: f64 = cell.trim().parse().map_err(|_| {
                c.err(
                    key,
                    format!("\"{name}\""),
                    format!("{at}: '{}' is not a number", cell.trim()),
                )
            })?;
            if !v.is_finite() || v.abs() > crate::check::MAX_DISTANCE_M {
                return Err(c.err(
                    key,
                    format!("\"{name}\""),
                    format!(
                        "{at}: height {v} must be finite and within +-{} m",
                        crate::check::MAX_DISTANCE_M
                    ),
                ));
            }
            if out.len() == MAX_CELLS {
                return Err(c.err(
                    key,
                    format!("\"{name}\""),
                    format!("{at}: more than {MAX_CELLS} heights"),
                ));
            }
            out.push(v);
        }
    }
    Ok(out)
}

pub(crate) fn terrain(
    c: &Ctx<'_>,
    t: &raw::RawTerrain,
    legs: usize,
    files: &Attachments,
) -> Result<Terrain, RigError> {
    Ok(match t {
        raw::RawTerrain::Plane(p) => Terrain::Plane(plane(c, "terrain", p)?),
        raw::RawTerrain::PerFoot { feet } => {
            if feet.len() != legs {
                return Err(c.err(
                    "terrain.feet",
                    format!("{} planes", feet.len()),
                    format!("needs one plane per leg ({legs})"),
                ));
            }
            Terrain::PerFoot(
                feet.iter()
                    .enumerate()
                    .map(|(i, p)| plane(c, &format!("terrain.feet[{i}]"), p))
                    .collect::<Result<_, _>>()?,
            )
        }
        raw::RawTerrain::HeightMap(m) => Terrain::HeightMap(height_map(c, m, files)?),
        raw::RawTerrain::Generated(g) => Terrain::Generated(generated(c, g)?),
    })
}

/// A generated terrain: the generator's defaults, the file's parameters over them, each
/// checked (a key not of the generator, a value out of its range: refused by name).
fn generated(c: &Ctx<'_>, g: &raw::RawGenerated) -> Result<Generated, RigError> {
    let mut generator = Generator::defaults(g.generator);
    for (key, v) in &g.params {
        generator
            .set(key, *v)
            .map_err(|e| c.err(format!("terrain.{key}"), Num(*v), e.to_string()))?;
    }
    Generated::new(generator, g.seed).map_err(|e| {
        c.err(
            format!("terrain.{}", e.name),
            Num(e.value),
            format!(
                "must be within {} ..= {} for generator {}",
                e.lo, e.hi, g.generator
            ),
        )
    })
}

fn height_map(
    c: &Ctx<'_>,
    m: &raw::RawHeightMap,
    files: &Attachments,
) -> Result<HeightMap, RigError> {
    let heights = match (&m.heights_m, &m.csv) {
        (Some(h), None) => {
            for (i, v) in h.iter().enumerate() {
                c.coordinate(&format!("terrain.heights_m[{i}]"), *v)?;
            }
            h.clone()
        }
        (None, Some(name)) => match files.get(name) {
            Some(Ok(text)) => parse_csv(c, "terrain.csv", name, text)?,
            Some(Err(why)) => {
                return Err(c.err("terrain.csv", format!("\"{name}\""), why.clone()));
            }
            None => {
                return Err(c.err(
                    "terrain.csv",
                    format!("\"{name}\""),
                    "cannot read: the rig text was given without the files it names",
                ));
            }
        },
        _ => {
            return Err(c.err(
                "terrain",
                "height-map",
                "give exactly one of heights_m and csv",
            ));
        }
    };
    let [sx, sy] = c.coords::<2>("terrain.spacing_m", &m.spacing_m)?;
    c.positive("terrain.spacing_m[0]", sx)?;
    c.positive("terrain.spacing_m[1]", sy)?;
    let [ox, oy] = c.coords::<2>("terrain.origin_m", &m.origin_m)?;
    let len = heights.len();
    let cells = m.nx.checked_mul(m.ny).filter(|n| *n <= MAX_CELLS);
    if cells.is_none() {
        return Err(c.err(
            "terrain.nx * terrain.ny",
            format!("{} * {}", m.nx, m.ny),
            format!("at most {MAX_CELLS} cells"),
        ));
    }
    HeightMap::new((ox, oy), (sx, sy), (m.nx, m.ny), heights).map_err(|e| {
        c.err(
            "terrain.nx * terrain.ny",
            format!("{} * {} ({len} heights)", m.nx, m.ny),
            e.to_string(),
        )
    })
}

/// Leg length putting foot `i` on the terrain with the body at `p`, attitude `a`.
fn touching_length(g: &Geometry, t: &Terrain, i: usize, p: Vector3<f64>, a: Attitude) -> f64 {
    let r = rotation(a);
    let down = r * Vector3::new(0.0, 0.0, -1.0);
    let hip = p + r * g.hip(i);
    // Fixed point on the foot's xy: l such that hip + l * down lies on the terrain.
    let mut l = hip.z - t.height_at(i, hip.x, hip.y);
    for _ in 0..50 {
        let f = hip + l * down;
        let pl = t.plane_at(i, f.x, f.y);
        let den = pl.normal.dot(&down);
        if den.abs() < 1e-9 {
            break;
        }
        let next = pl.normal.dot(&(pl.point - hip)) / den;
        if (next - l).abs() < 1e-13 {
            l = next;
            break;
        }
        l = next;
    }
    l
}

pub(crate) fn initial(
    c: &Ctx<'_>,
    r: &raw::RawRig,
    g: &Geometry,
    terrain: &Terrain,
) -> Result<Initial, RigError> {
    let n = g.len();
    let attitude = Attitude {
        pitch_rad: c.angle("initial.pitch_deg", r.initial.pitch_deg, 60.0)?,
        roll_rad: c.angle("initial.roll_deg", r.initial.roll_deg, 60.0)?,
    };
    let [bx, by] = c.coords::<2>("initial.body_xy_m", &r.initial.body_xy_m)?;
    let given: Vec<Option<f64>> = r.legs.iter().map(|l| l.initial_length_m).collect();
    if given.iter().all(Option::is_some) {
        if let Some(h) = r.initial.body_height_m {
            return Err(c.err(
                "initial.body_height_m",
                h,
                "give either body_height_m or every legs[].initial_length_m, not both",
            ));
        }
        let ls: Vec<f64> = given.iter().map(|v| v.unwrap_or_default()).collect();
        // Body height from the mean of the heights each leg would need.
        let z = (0..n)
            .map(|i| ls[i] + terrain.height_at(i, bx + g.legs()[i].x_m, by + g.legs()[i].y_m))
            .sum::<f64>()
            / n as f64;
        return Ok(Initial {
            attitude,
            lengths_m: ls,
            body_position_m: Vector3::new(bx, by, z),
        });
    }
    if let Some(i) = given
        .iter()
        .position(Option::is_none)
        .filter(|_| given.iter().any(Option::is_some))
    {
        return Err(c.err(
            format!("legs[{i}].initial_length_m"),
            "(missing)",
            "give initial_length_m for every leg or for none",
        ));
    }
    let ground = terrain.height_at(0, bx, by);
    let h = match r.initial.body_height_m {
        Some(h) => c.coordinate("initial.body_height_m", h)?,
        None => ground + g.mid_stroke_m(),
    };
    let p = Vector3::new(bx, by, h);
    let ls: Vec<f64> = (0..n)
        .map(|i| touching_length(g, terrain, i, p, attitude))
        .collect();
    for (i, (l, leg)) in ls.iter().zip(g.legs()).enumerate() {
        if !(l.is_finite() && *l >= leg.l_min_m && *l <= leg.l_max_m) {
            return Err(c.err(
                "initial.body_height_m",
                h,
                format!(
                    "leg {i} ({}) would need length {l:.4} m to touch the terrain, outside its stroke [{}, {}]",
                    leg.name, leg.l_min_m, leg.l_max_m
                ),
            ));
        }
    }
    Ok(Initial {
        attitude,
        lengths_m: ls,
        body_position_m: p,
    })
}
