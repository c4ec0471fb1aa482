//! `compare`'s figures: the report's planar slip as a function of the tilt (Table 1, Figure
//! 15) for each method, and the SVG plots of such curves.

use super::*;

/// Rigid-kinematics slip (cm, magnitude) of the free foot of a level two-leg walker whose feet
/// each stand on flat, level ground (at their own heights), legs `l1`, `l2`, hips `w` apart,
/// commanded to `deg` by `method` (foot 1 fixed). Slip depends only on the length difference,
/// so both legs get a common offset that keeps the strokes out of the way.
pub fn planar_slip_cm(method: Method, l1: f64, l2: f64, w: f64, deg: f64) -> Option<f64> {
    const OFFSET: f64 = 3.0;
    let (l1, l2) = (l1 + OFFSET, l2 + OFFSET);
    let leg = |name: &str, y_m| Leg {
        name: name.into(),
        x_m: 0.0,
        y_m,
        l_min_m: 0.01,
        l_max_m: 10.0,
    };
    let g = Geometry::new(vec![leg("foot1", -w / 2.0), leg("foot2", w / 2.0)]).ok()?;
    let st = Stance::uniform(&[l1, l2], Attitude::default());
    let level = minslip_math::Terrain::Plane(minslip_math::terrain::LEVEL);
    let ctx = SlopeContext {
        source: SlopeSource::TerrainMap,
        terrain: Some(&level),
        body_position_m: Vector3::zeros(),
        degenerate_tol_m: 1e-3,
    };
    let cfg = SolverConfig {
        method,
        nominal_length_m: Some(0.5 * (l1 + l2)),
        ..SolverConfig::default()
    };
    let target = Attitude::from_deg(deg, 0.0);
    let p = solve(&Problem::new(&g, &st, target, &cfg, &ctx), Some(0)).ok()?;
    let o = planar_outcome(w, l1, l2, p.target_m[0], p.target_m[1], 0.0)?;
    Some(o.slip_m.abs() * 100.0)
}

/// Curves this close (relative) are the same curve.
pub(crate) const SAME: f64 = 1e-9;

pub(super) fn curves(f: impl Fn(Method, f64) -> Option<f64>, xs: &[f64]) -> Vec<Curve> {
    [Method::Sza, Method::Iaza, Method::Msza]
        .into_iter()
        .map(|m| Curve {
            method: m.as_str(),
            points: xs.iter().filter_map(|&x| f(m, x).map(|y| (x, y))).collect(),
        })
        .collect()
}

/// Plots `cs`: a curve within `same` (relative) of a later one at every point is drawn wider
/// beneath it, and its legend says so.
pub(crate) fn plot_curves(
    path: &Path,
    title: &str,
    x_desc: &str,
    cs: &[Curve],
    same: f64,
    rules: &Rules,
) -> Result<()> {
    crate::output::svg_file(path, (900, 560), rules, |root| {
        draw_curves(root, title, x_desc, cs, same)
    })
}

fn draw_curves(
    root: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    title: &str,
    x_desc: &str,
    cs: &[Curve],
    tol: f64,
) -> Result<()> {
    let x_max = cs
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.0))
        .fold(1e-9, f64::max);
    let y_max = cs
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.1))
        .fold(1e-9, f64::max)
        * 1.1;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 20))
        .margin(15)
        .margin_right(30)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("slip (cm)")
        .draw()?;
    let colors = [&BLUE, &MAGENTA, &GREEN, &BLACK];
    // Curves drawn later cover earlier ones: a curve equal to a later one is drawn wider
    // beneath it, and the legend says so.
    let same = |a: &Curve, b: &Curve| {
        a.points.len() == b.points.len()
            && a.points.iter().zip(&b.points).all(|(p, q)| {
                (p.0 - q.0).abs() <= tol * p.0.abs().max(1.0)
                    && (p.1 - q.1).abs() <= tol * p.1.abs().max(1.0)
            })
    };
    for (k, c) in cs.iter().enumerate() {
        let color = colors[k % colors.len()];
        let covered_by: Vec<&str> = cs[k + 1..]
            .iter()
            .filter(|o| same(c, o))
            .map(|o| o.method)
            .collect();
        let covers = cs[..k].iter().any(|o| same(c, o));
        let label = if covered_by.is_empty() {
            c.method.to_string()
        } else {
            if tol <= SAME {
                format!("{} (same as {}, under it)", c.method, covered_by.join(", "))
            } else {
                format!(
                    "{} (within {}% of {}, under it)",
                    c.method,
                    100.0 * tol,
                    covered_by.join(", ")
                )
            }
        };
        let width = if covered_by.is_empty() && !covers {
            2
        } else {
            2 + 3 * covered_by.len() as u32
        };
        chart
            .draw_series(LineSeries::new(c.points.clone(), color.stroke_width(width)))?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    crate::output::legend(&mut chart)
}
