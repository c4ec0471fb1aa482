//! `minslip traverse`'s files and table: `traverse.json`, `traverse.csv`, `timing.json`, the
//! slip plots, the table on the terminal; the same for a run, a shard and a merge.

use super::{StepRow, Timing, TraverseReport, TraverseRow};
use anyhow::{Context, Result};
use minslip_math::generate::GeneratorKind;
use minslip_outfile::Rules;
use std::io::Write;

pub(super) fn write_csv(path: &std::path::Path, r: &TraverseReport, rules: &Rules) -> Result<()> {
    let mut w = rules.create(path)?;
    let rows = |w: &mut minslip_outfile::OutFile| -> std::io::Result<()> {
        writeln!(
            w,
            "method,generator,seed,step,frame,stride_m,shortened,raise_m,distance_m,target_pitch_deg,target_roll_deg,attitude_error_deg,within_goal,levelings,slip_step_m,slip_cumulative_m,internal_force_n_max,margin_min_m,ticks,odometry_error_m,odometry_error_xy_m,stopped"
        )?;
        for t in &r.traverses {
            for s in &t.steps {
                writeln!(
                    w,
                    "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},",
                    t.method,
                    t.generator,
                    t.seed,
                    s.step,
                    s.frame,
                    s.stride_m,
                    s.shortened,
                    s.raise_m,
                    s.distance_m,
                    s.target_deg[0],
                    s.target_deg[1],
                    s.attitude_error_deg,
                    s.within_goal,
                    s.levelings,
                    s.slip_step_m,
                    s.slip_cumulative_m,
                    s.internal_force_n_max,
                    s.margin_min_m,
                    s.ticks,
                    s.odometry_error_m,
                    s.odometry_error_xy_m
                )?;
            }
            if let Some(st) = &t.stopped {
                writeln!(
                    w,
                    "{},{},{},{},,,,,,,,,,,,,,,,,,{}: {}",
                    t.method,
                    t.generator,
                    t.seed,
                    st.step,
                    st.phase,
                    st.reason.replace(',', ";")
                )?;
            }
        }
        Ok(())
    };
    rows(&mut w).with_context(|| format!("writing {}", path.display()))?;
    w.commit()?;
    Ok(())
}

/// Per generator: each method's cumulative slip (cm, mean over the seeds that walked that
/// far) against the distance (mean likewise), step by step.
pub(super) fn slip_curves(r: &TraverseReport, g: GeneratorKind) -> Vec<crate::compare::Curve> {
    r.methods
        .iter()
        .map(|&m| {
            let ts: Vec<&TraverseRow> = r
                .traverses
                .iter()
                .filter(|t| t.method == m && t.generator == g)
                .collect();
            let most = ts.iter().map(|t| t.steps.len()).max().unwrap_or(0);
            let mut points = vec![(0.0, 0.0)];
            for k in 0..most {
                let at: Vec<&StepRow> = ts.iter().filter_map(|t| t.steps.get(k)).collect();
                let n = at.len() as f64;
                points.push((
                    at.iter().map(|s| s.distance_m).sum::<f64>() / n,
                    100.0 * at.iter().map(|s| s.slip_cumulative_m).sum::<f64>() / n,
                ));
            }
            crate::compare::Curve {
                method: m.as_str(),
                points,
            }
        })
        .collect()
}

/// The traverses as a table.
pub(super) fn print_table(
    out: &mut impl Write,
    r: &TraverseReport,
    t: &Timing,
) -> std::io::Result<()> {
    writeln!(
        out,
        "minslip traverse: rig {}, {} terrain(s) x {} method(s), {} steps each (emulated, in-process)",
        r.rig,
        r.terrains.len(),
        r.methods.len(),
        r.steps
    )?;
    writeln!(
        out,
        "{:<11} {:<10} {:>5} {:>6} {:>7} {:>10} {:>11} {:>10} {:>10} {:>10} {:>6} {:>8}  stopped",
        "method",
        "terrain",
        "seed",
        "steps",
        "dist_m",
        "slip_cm",
        "step_max_cm",
        "err_mean",
        "err_max",
        "internal_N",
        "short",
        "margin_m"
    )?;
    for x in &r.traverses {
        writeln!(
            out,
            "{:<11} {:<10} {:>5} {:>6} {:>7.2} {:>10.4} {:>11.4} {:>10.5} {:>10.5} {:>10.0} {:>6} {:>8.3}  {}",
            x.method.as_str(),
            x.generator.as_str(),
            x.seed,
            x.steps_done,
            x.distance_m,
            100.0 * x.slip_total_m,
            100.0 * x.slip_step_max_m,
            x.attitude_error_deg_mean,
            x.attitude_error_deg_max,
            x.internal_force_n_max,
            x.steps_shortened,
            x.margin_min_m,
            x.stopped.as_ref().map_or_else(String::new, |s| format!(
                "step {} ({}): {}",
                s.step, s.phase, s.reason
            ))
        )?;
    }
    for q in &r.ratios {
        writeln!(
            out,
            "{} slip / {} slip on {}: median {:.3} (range {:.3} to {:.3}, {} seeds)",
            q.method, q.against, q.generator, q.median, q.min, q.max, q.seeds
        )?;
    }
    writeln!(
        out,
        "{:.1} s emulated in {:.2} s wall ({:.0}x real time{}); files: {}",
        t.emulated_s,
        t.wall_s,
        t.emulated_per_wall_s,
        if t.merged_from.is_empty() {
            format!(
                " on {} thread{}, {:.0}x a thread",
                t.jobs,
                if t.jobs == 1 { "" } else { "s" },
                t.emulated_per_wall_s_per_core
            )
        } else {
            format!(", merging {} shards", t.merged_from.len())
        },
        t.files.join(", ")
    )
}

/// The ground of `case` (its generator with its parameters, its seed).
fn ground_of(case: &super::TerrainCase) -> Result<minslip_math::generate::Generated> {
    let mut g = minslip_math::generate::Generator::defaults(case.generator);
    for (k, v) in &case.params {
        g.set(k, *v)
            .with_context(|| format!("terrain {} parameter {k}", case.generator))?;
    }
    minslip_math::generate::Generated::new(g, case.seed)
        .with_context(|| format!("terrain {} seed {}", case.generator, case.seed))
}

/// The terrain profile of the first walk over generator `g` in the report, along the walking
/// direction: the ground under the lines of the left feet of each frame, and where each of
/// those feet came down (the inner frame's blue, the outer's red).
pub(super) fn plot_profile(
    path: &std::path::Path,
    r: &TraverseReport,
    g: GeneratorKind,
    rules: &Rules,
) -> Result<()> {
    use plotters::prelude::*;
    let walk = r.traverses.iter().find(|t| t.generator == g);
    let case = walk.and_then(|w| {
        r.terrains
            .iter()
            .find(|c| c.generator == w.generator && c.seed == w.seed)
    });
    // The left feet's footholds by frame: (x, y, z).
    let mut feet: Vec<(bool, [f64; 3])> = Vec::new();
    for s in walk.map_or(&[][..], |w| &w.steps[..]) {
        for f in &s.footholds {
            if f.at_m[0] < 0.0 {
                feet.push((s.frame == minslip_rig::FrameName::Inner, f.at_m));
            }
        }
    }
    let title = match walk {
        Some(w) => format!(
            "{}: {} seed {}, {}'s walk: ground under the left feet, footholds",
            r.rig, w.generator, w.seed, w.method
        ),
        None => format!("{}: no walk over {g} here", r.rig),
    };
    let (y0, y1) = feet
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, f| {
            (a.0.min(f.1[1]), a.1.max(f.1[1]))
        });
    let (y0, y1) = if y0 <= y1 {
        (y0 - 0.5, y1 + 0.5)
    } else {
        (0.0, 1.0)
    };
    let mean_x = |inner: bool| {
        let xs: Vec<f64> = feet
            .iter()
            .filter(|f| f.0 == inner)
            .map(|f| f.1[0])
            .collect();
        (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
    };
    let ground = case.map(ground_of).transpose()?;
    let mut lines: Vec<(bool, Vec<(f64, f64)>)> = Vec::new();
    if let Some(gr) = &ground {
        for inner in [false, true] {
            if let Some(x) = mean_x(inner) {
                let n = (((y1 - y0) / 0.01).ceil() as usize).clamp(2, 100_000);
                let pts = (0..=n)
                    .map(|k| {
                        let y = y0 + (y1 - y0) * k as f64 / n as f64;
                        (y, gr.height_at(x, y))
                    })
                    .collect();
                lines.push((inner, pts));
            }
        }
    }
    let (z0, z1) = lines
        .iter()
        .flat_map(|l| l.1.iter().map(|p| p.1))
        .chain(feet.iter().map(|f| f.1[2]))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, z| {
            (a.0.min(z), a.1.max(z))
        });
    let (z0, z1) = if z0 <= z1 {
        let pad = ((z1 - z0) * 0.15).max(0.02);
        (z0 - pad, z1 + pad)
    } else {
        (-0.1, 0.1)
    };
    crate::output::svg_file(path, (1000, 420), rules, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(&title, ("sans-serif", 18))
            .margin(15)
            .margin_right(30)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(y0..y1, z0..z1)?;
        chart
            .configure_mesh()
            .x_desc("along the walk, y (m)")
            .y_desc("height (m)")
            .draw()?;
        let (inner_c, outer_c) = (RGBColor(30, 60, 230), RGBColor(220, 30, 30));
        for (inner, pts) in &lines {
            let (c, name) = if *inner {
                (inner_c.mix(0.5), "ground under the inner frame's left feet")
            } else {
                (outer_c.mix(0.5), "ground under the outer frame's left feet")
            };
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))?
                .label(name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        for inner in [false, true] {
            let c = if inner { inner_c } else { outer_c };
            let name = if inner {
                "inner frame's footholds"
            } else {
                "outer frame's footholds"
            };
            chart
                .draw_series(
                    feet.iter()
                        .filter(|f| f.0 == inner)
                        .map(|f| Circle::new((f.1[1], f.1[2]), 4, c.filled())),
                )?
                .label(name)
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
        }
        crate::output::legend(&mut chart)
    })
}
