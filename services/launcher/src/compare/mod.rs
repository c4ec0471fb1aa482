//! `minslip compare`: the experiment the report proposed as future work. SZA, IAZA, MSZA and
//! msza-exact through the emulator (in-process) over a terrain set (flat, one constant slope,
//! mixed per-foot slopes, a step, low-friction feet) and a set of maneuvers (leveling from an
//! initial tilt, tilting to a target, pitch and roll together), plus the report's planar cases
//! (Table 1 on the two-leg walker, the constant slope) and its Figure 15 set-up computed from
//! the rigid kinematics. Writes a table, `compare.json`, `compare.csv` and SVG plots.

use crate::cli::CompareArgs;
use anyhow::{Context, Result};
use minslip_emulator::evaluate::{Request, evaluate};
use minslip_foot_estimator::Estimator;
use minslip_math::Terrain;
use minslip_math::geometry::Leg;
use minslip_math::slip::planar_outcome;
use minslip_math::slopes::{SlopeContext, ground_feet};
use minslip_math::terrain::Plane;
use minslip_math::{Attitude, Geometry, Method, Problem, SlopeSource, SolverConfig, Stance, solve};
use minslip_messages::foot_estimate::{FootEstimate, map_fallback};
use minslip_outfile::Rules;
use minslip_rig::Rig;
use minslip_rig::builder::{PlaneSpec, RigBuilder};
use minslip_terrain_mapper::scan::{initial_map, initial_sample};
use nalgebra::Vector3;
use plotters::prelude::*;
use serde::Serialize;
use std::io::Write;
use std::path::Path;

mod figures;
use figures::curves;
pub use figures::planar_slip_cm;
pub(crate) use figures::plot_curves;

/// Terrains of the set.
pub const TERRAINS: [&str; 5] = ["flat", "slope", "mixed", "step", "low-friction"];

/// A maneuver: name, from (pitch, roll) deg, to (pitch, roll) deg.
pub type Maneuver = (&'static str, (f64, f64), (f64, f64));

/// Maneuvers of the set.
pub const MANEUVERS: [Maneuver; 3] = [
    ("level", (5.0, -3.0), (0.0, 0.0)),
    ("tilt", (0.0, 0.0), (6.0, 0.0)),
    ("pitch-roll", (0.0, 0.0), (4.0, -4.0)),
];

/// One evaluated case.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Case {
    /// Rig (or variant) name.
    pub rig: String,
    /// Terrain.
    pub terrain: String,
    /// Maneuver.
    pub maneuver: String,
    /// Method.
    pub method: &'static str,
    /// Slope estimate the method used (`solver.slopes`; SZA and IAZA use none).
    pub slopes: &'static str,
    /// Final attitude error, deg.
    pub attitude_error_deg: f64,
    /// Largest slip of one foot (along its path), m.
    pub slip_max_m: f64,
    /// Sum of the feet's slip (along their paths), m.
    pub slip_total_m: f64,
    /// Slip per foot (along the path), m.
    pub slip_per_foot_m: Vec<f64>,
    /// Peak internal force, N.
    pub internal_force_n_max: f64,
    /// Maneuver time (without settling), s.
    pub maneuver_s: f64,
    /// Why it failed, when it did (infeasible, emulator).
    pub error: Option<String>,
}

impl Case {
    /// A case of `rig` that could not be run, and why.
    fn failed(rig: &Rig, terrain: &str, maneuver: &str, method: Method, why: String) -> Self {
        Case {
            rig: rig.name.clone(),
            terrain: terrain.into(),
            maneuver: maneuver.into(),
            method: method.as_str(),
            slopes: rig.walker.solver.config.slope_source.as_str(),
            attitude_error_deg: f64::NAN,
            slip_max_m: f64::NAN,
            slip_total_m: f64::NAN,
            slip_per_foot_m: Vec::new(),
            internal_force_n_max: f64::NAN,
            maneuver_s: f64::NAN,
            error: Some(why),
        }
    }
}

/// A curve of the rigid-kinematics figures: (x, slip cm) per method.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Curve {
    /// Method.
    pub method: &'static str,
    /// Points.
    pub points: Vec<(f64, f64)>,
}

/// The comparison report.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CompareReport {
    /// Base rig of the terrain set.
    pub rig: String,
    /// Every case.
    pub cases: Vec<Case>,
    /// Figure 15: slip (cm) against walker width (cm), legs 20 and 120 cm, 15 deg tilt.
    pub figure15: Vec<Curve>,
    /// Slip (cm) against commanded tilt (deg), Table 1 walker.
    pub slip_vs_tilt: Vec<Curve>,
    /// Files written.
    pub files: Vec<String>,
}

const SETTLE_S: f64 = 0.3;

/// The base rig on `terrain` (flat, a slope, mixed per-foot planes, a step, low friction
/// under every other foot), starting at attitude `from` (deg) with its legs on the ground.
fn terrain_variant(rig: &Rig, terrain: &str, from: (f64, f64)) -> Result<RigBuilder> {
    let legs = rig.walker.geometry.legs();
    let mid = rig.walker.geometry.mid_stroke_m();
    let plane = |pitch_slope_deg, roll_slope_deg, x, y, z| PlaneSpec {
        point_m: [x, y, z],
        pitch_slope_deg,
        roll_slope_deg,
    };
    let mut b = RigBuilder::from_rig(rig)?
        .name(&format!("{}-{terrain}", rig.name))
        .initial_lengths_from_terrain();
    let mut height = mid;
    b = match terrain {
        "flat" => b.terrain_plane(PlaneSpec::default()),
        "slope" | "low-friction" => b.terrain_plane(plane(8.0, -4.0, 0.0, 0.0, 0.0)),
        "mixed" => {
            let (ps, rs, zs) = (
                [12.0, 6.0, 9.0, 3.0, -2.0, 8.0, 14.0, 4.0],
                [-4.0, 2.0, -6.0, 0.0, 5.0, -3.0, 1.0, -8.0],
                [0.05, 0.0, -0.05, 0.02, -0.04, 0.03, 0.0, -0.06],
            );
            let feet: Vec<PlaneSpec> = legs
                .iter()
                .enumerate()
                .map(|(i, l)| plane(ps[i % 8], rs[i % 8], l.x_m, l.y_m, zs[i % 8]))
                .collect();
            b.terrain_per_foot(&feet)
        }
        _ => {
            // A step: the front feet (x > 0) stand 0.15 m higher.
            let feet: Vec<PlaneSpec> = legs
                .iter()
                .map(|l| plane(0.0, 0.0, l.x_m, l.y_m, if l.x_m > 0.0 { 0.15 } else { 0.0 }))
                .collect();
            height = mid + 0.075;
            b.terrain_per_foot(&feet)
        }
    };
    if terrain == "low-friction" {
        for i in (0..legs.len()).step_by(2) {
            b = b.leg_mu(i, 0.25);
        }
    }
    Ok(b.initial(from.0, from.1, Some(height)))
}

/// The per-foot planes the estimator fits to the terrain mapper's map of `rig`'s terrain
/// (ten scans, 1 s at 10 Hz, from the initial stance, the rig's range noise), as a terrain in
/// world coordinates: what `slopes = "terrain-map"` plans with in the loop. `None` when the
/// map gives some foot no plane.
fn live_map_planes(rig: &Rig) -> Option<Terrain> {
    let mut r = rig.clone();
    r.walker.mapper.enabled = true;
    r.walker.solver.config.slope_source = SlopeSource::TerrainMap;
    let map = initial_map(&r, 10).ok()??;
    let s = initial_sample(&r, 1000);
    let mut out = FootEstimate::default();
    Estimator::new(&r).on_sample(&s, Some(&map), &mut out);
    let st = minslip_node::convert::stance(&s);
    let mut feet = [Vector3::zeros(); minslip_math::MAX_LEGS];
    ground_feet(&r.walker.geometry, &st, &mut feet);
    let b = r.walker.initial.body_position_m;
    (0..r.legs())
        .map(|i| {
            (out.map_fallback[i] == map_fallback::NONE).then_some(())?;
            Plane::from_slopes(
                b + feet[i],
                f64::from(out.map_pitch_slope_rad[i]),
                f64::from(out.map_roll_slope_rad[i]),
            )
            .ok()
        })
        .collect::<Option<Vec<Plane>>>()
        .map(Terrain::PerFoot)
}

fn run_case(
    rig: &Rig,
    terrain: &str,
    maneuver: &str,
    method: Method,
    slopes: Option<SlopeSource>,
    target: Attitude,
    slope_terrain: Option<Terrain>,
) -> Case {
    let slope_source = slopes.unwrap_or(rig.walker.solver.config.slope_source);
    let config = SolverConfig {
        method,
        slope_source,
        ..rig.walker.solver.config
    };
    let req = Request {
        slope_terrain,
        ..Request::new(config, target, SETTLE_S)
    };
    let mut c = Case::failed(rig, terrain, maneuver, method, String::new());
    c.slopes = slope_source.as_str();
    c.error = None;
    match evaluate(rig, &req) {
        Ok(e) => {
            c.attitude_error_deg = e.attitude_error_deg;
            c.slip_per_foot_m = e.feet.iter().map(|f| f.slip_path_m).collect();
            c.slip_max_m = c.slip_per_foot_m.iter().copied().fold(0.0, f64::max);
            c.slip_total_m = c.slip_per_foot_m.iter().sum();
            c.internal_force_n_max = e.internal_force_n_max;
            c.maneuver_s = e.duration_s - SETTLE_S;
        }
        Err(e) => c.error = Some(e.to_string()),
    }
    c
}

/// Runs the comparison.
pub fn compare(a: &CompareArgs) -> Result<CompareReport> {
    let base_rig = crate::bench::base_rig(a.rig.as_deref())?;
    let dir = crate::run::options::report_dir(a.report_dir.as_deref(), "compare")?;
    let rules = Rules::force(a.force);
    let (f15, svt, csv, json) = (
        dir.join("figure15.svg"),
        dir.join("slip-vs-tilt.svg"),
        dir.join("compare.csv"),
        dir.join("compare.json"),
    );
    // A directory that holds a comparison is refused before the work, not after it.
    for p in [&f15, &svt, &csv, &json] {
        rules.check(p)?;
    }
    let mut cases = terrain_cases(&dir, &base_rig)?;
    cases.extend(planar_cases()?);
    let widths: Vec<f64> = (1..=50).map(|k| k as f64 * 0.05).collect();
    let figure15 = curves(|m, w| planar_slip_cm(m, 0.2, 1.2, w, 15.0), &widths)
        .into_iter()
        .map(|c| Curve {
            method: c.method,
            points: c.points.into_iter().map(|(w, s)| (w * 100.0, s)).collect(),
        })
        .collect::<Vec<_>>();
    let tilts: Vec<f64> = (1..=50).map(|k| k as f64 * 0.5).collect();
    let slip_vs_tilt = curves(|m, d| planar_slip_cm(m, 0.5, 0.5, 0.5, d), &tilts);
    plot_curves(
        &f15,
        "Figure 15 set-up: 15 deg tilt, legs 20 and 120 cm",
        "walker width (cm)",
        &figure15,
        figures::SAME,
        &rules,
    )?;
    plot_curves(
        &svt,
        "Table 1 walker: slip against commanded tilt",
        "commanded tilt (deg)",
        &slip_vs_tilt,
        figures::SAME,
        &rules,
    )?;
    write_csv(&csv, &cases, &rules)?;
    let files = [f15, svt, csv, json.clone()]
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    let report = CompareReport {
        rig: base_rig.name.clone(),
        cases,
        figure15,
        slip_vs_tilt,
        files,
    };
    rules.write(
        &json,
        (serde_json::to_string_pretty(&report)? + "\n").as_bytes(),
    )?;
    Ok(report)
}

/// Every terrain x maneuver on the base rig, by every method, and the minimum-slip methods
/// again with the other estimate from foot positions, and (3-D rigs) with the live map's.
fn terrain_cases(dir: &Path, base_rig: &Rig) -> Result<Vec<Case>> {
    let mut cases = Vec::new();
    let planar = base_rig.walker.emulator.planar.is_some();
    for terrain in TERRAINS {
        for (name, from, to) in MANEUVERS {
            if planar && (from.1 != 0.0 || to.1 != 0.0) {
                continue;
            }
            let variant = terrain_variant(base_rig, terrain, from)?
                .at(&dir.join(format!("{terrain}-{name}.toml")));
            let rig = match variant.build() {
                Ok(r) => r,
                // The base rig cannot stand on this terrain at this start: its cases fail,
                // the comparison goes on.
                Err(e) => {
                    let again = [Method::Msza, Method::MszaExact];
                    let live = if planar { &[][..] } else { &again[..] };
                    let all = Method::ALL.iter().copied().chain(again).map(|m| (m, None));
                    let live = live.iter().map(|m| (*m, Some(SlopeSource::TerrainMap)));
                    for (m, slopes) in all.chain(live) {
                        let mut c = Case::failed(base_rig, terrain, name, m, e.to_string());
                        c.rig = format!("{}-{terrain}", base_rig.name);
                        if let Some(s) = slopes {
                            c.slopes = s.as_str();
                        }
                        cases.push(c);
                    }
                    continue;
                }
            };
            let to = Attitude::from_deg(to.0, to.1);
            for &m in Method::ALL {
                cases.push(run_case(&rig, terrain, name, m, None, to, None));
            }
            // The report's Eq 9 / 31, or minslip's line-between-the-feet reading of them.
            let other = match rig.walker.solver.config.slope_source {
                SlopeSource::FootLine => SlopeSource::FootPositions,
                _ => SlopeSource::FootLine,
            };
            for m in [Method::Msza, Method::MszaExact] {
                cases.push(run_case(&rig, terrain, name, m, Some(other), to, None));
            }
            // And with the slopes of the terrain mapper's live map (3-D rigs: a planar rig's
            // walker has no second axis for the map's planes to add).
            if !planar {
                let live = live_map_planes(&rig);
                for m in [Method::Msza, Method::MszaExact] {
                    let src = Some(SlopeSource::TerrainMap);
                    cases.push(match &live {
                        Some(t) => run_case(&rig, terrain, name, m, src, to, Some(t.clone())),
                        None => {
                            let why = "the live map gave some foot no plane".to_string();
                            let mut c = Case::failed(&rig, terrain, name, m, why);
                            c.slopes = SlopeSource::TerrainMap.as_str();
                            c
                        }
                    });
                }
            }
        }
    }
    Ok(cases)
}

/// The report's planar cases, on the shipped planar rigs.
fn planar_cases() -> Result<Vec<Case>> {
    let mut cases = Vec::new();
    for (rig_name, terrain, maneuver, deg) in [
        ("planar2", "flat", "table1-15deg", 15.0),
        ("planar3-slope", "slope", "tilt-8deg", 8.0),
    ] {
        let rig = Rig::embedded(rig_name)?;
        for &m in Method::ALL {
            let to = Attitude::from_deg(deg, 0.0);
            cases.push(run_case(&rig, terrain, maneuver, m, None, to, None));
        }
    }
    Ok(cases)
}

fn write_csv(path: &Path, cases: &[Case], rules: &Rules) -> Result<()> {
    let mut w = rules.create(path)?;
    let rows = |w: &mut minslip_outfile::OutFile| -> std::io::Result<()> {
        writeln!(
            w,
            "rig,terrain,maneuver,method,attitude_error_deg,slip_max_m,slip_total_m,internal_force_n_max,maneuver_s,error,slopes"
        )?;
        for c in cases {
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{}",
                c.rig,
                c.terrain,
                c.maneuver,
                c.method,
                c.attitude_error_deg,
                c.slip_max_m,
                c.slip_total_m,
                c.internal_force_n_max,
                c.maneuver_s,
                c.error.as_deref().unwrap_or("").replace(',', ";"),
                c.slopes
            )?;
        }
        Ok(())
    };
    rows(&mut w).with_context(|| format!("writing {}", path.display()))?;
    w.commit()?;
    Ok(())
}

/// `minslip compare`.
pub fn main(a: &CompareArgs) -> Result<u8> {
    let r = compare(a)?;
    let failed = r.cases.iter().filter(|c| c.error.is_some()).count();
    // Cases that could not be run: the comparison is not what was asked for.
    let code = if failed > 0 {
        let _ = writeln!(
            std::io::stderr(),
            "minslip compare: {failed} of {} cases failed",
            r.cases.len()
        );
        crate::run::EXIT_GOAL
    } else {
        0
    };
    crate::output::emit(a.json, &r, print_compare)?;
    Ok(code)
}

/// The comparison as a table.
fn print_compare(out: &mut impl Write, r: &CompareReport) -> std::io::Result<()> {
    writeln!(
        out,
        "minslip compare: base rig {}, {} cases (emulated, in-process)",
        r.rig,
        r.cases.len()
    )?;
    writeln!(
        out,
        "{:<16} {:<13} {:<13} {:<11} {:<15} {:>10} {:>11} {:>11} {:>11} {:>8}",
        "rig",
        "terrain",
        "maneuver",
        "method",
        "slopes",
        "error_deg",
        "slip_max_m",
        "slip_tot_m",
        "internal_N",
        "time_s"
    )?;
    for c in &r.cases {
        match &c.error {
            None => writeln!(
                out,
                "{:<16} {:<13} {:<13} {:<11} {:<15} {:>10.4} {:>11.5} {:>11.5} {:>11.1} {:>8.2}",
                c.rig,
                c.terrain,
                c.maneuver,
                c.method,
                c.slopes,
                c.attitude_error_deg,
                c.slip_max_m,
                c.slip_total_m,
                c.internal_force_n_max,
                c.maneuver_s
            )?,
            Some(e) => writeln!(
                out,
                "{:<16} {:<13} {:<13} {:<11} {:<15} failed: {e}",
                c.rig, c.terrain, c.maneuver, c.method, c.slopes
            )?,
        }
    }
    writeln!(out, "files: {}", r.files.join(", "))
}
