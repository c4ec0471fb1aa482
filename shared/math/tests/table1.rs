//! Report Table 1 (leveling-math.md §10): a level two-leg planar walker on flat ground, legs
//! 0.50 m, hips 0.50 m apart. Each row commands a tilt; each method's lengths are turned into
//! the resulting tilt (Eq 60 and the rigid kinematics of §10) and the slip of the free foot.

use anyhow::{Context, Result, ensure};
use minslip_math::geometry::Leg;
use minslip_math::slip::{eq60_tilt, planar_outcome};
use minslip_math::slopes::SlopeContext;
use minslip_math::{Attitude, Geometry, Method, Problem, SlopeSource, SolverConfig, Stance, solve};
use nalgebra::Vector3;

/// (commanded, SZA tilt, SZA slip cm, IAZA tilt, IAZA slip cm, MSZA tilt, MSZA slip cm).
const TABLE1: [[f64; 7]; 7] = [
    [15.00, 14.51, 1.65, 15.00, 1.76, 15.00, 1.76],
    [15.50, 14.96, 1.75, 15.50, 1.89, 15.50, 1.89],
    [15.51, 14.97, 1.76, 15.51, 1.89, 15.51, 1.89],
    [15.52, 14.98, 1.76, 15.52, 1.89, 15.52, 1.89],
    [15.53, 14.99, 1.76, 15.53, 1.89, 15.53, 1.89],
    [15.54, 15.00, 1.76, 15.54, 1.90, 15.54, 1.90],
    [15.55, 15.01, 1.77, 15.55, 1.90, 15.55, 1.90],
];

fn walker() -> Result<Geometry> {
    let leg = |name: &str, y_m| Leg::new(name, (0.0, y_m), (0.1, 1.0));
    // Foot 1 (index 0, the fixed one) on the right, foot 2 on the left: W = y2 - y1 = 0.5.
    Ok(Geometry::new(vec![
        leg("foot1", -0.25),
        leg("foot2", 0.25),
    ])?)
}

/// Resulting tilt (deg) and slip of foot 2 (cm) for `method` commanding `deg`.
fn outcome(method: Method, deg: f64) -> Result<(f64, f64, f64)> {
    let g = walker()?;
    let stance = Stance::uniform(&[0.5, 0.5], Attitude::default());
    let cfg = SolverConfig {
        method,
        ..SolverConfig::default()
    };
    let ctx = SlopeContext {
        source: SlopeSource::FootPositions,
        terrain: None,
        body_position_m: Vector3::zeros(),
        degenerate_tol_m: 0.01,
    };
    let target = Attitude::from_deg(deg, 0.0);
    let plan = solve(&Problem::new(&g, &stance, target, &cfg, &ctx), Some(0))
        .with_context(|| format!("{} at {deg} deg", method.as_str()))?;
    let (l1, l2) = (plan.target_m[0], plan.target_m[1]);
    let o = planar_outcome(0.5, 0.5, 0.5, l1, l2, 0.0).context("no rigid outcome")?;
    Ok((
        eq60_tilt(0.5, l1, l2).to_degrees(),
        o.t2_rad.to_degrees(),
        o.slip_m * 100.0,
    ))
}

fn check(row: &[f64; 7]) -> Result<()> {
    let methods = [
        (Method::Sza, 1),
        (Method::Iaza, 3),
        (Method::Msza, 5),
        (Method::MszaExact, 5),
    ];
    for (method, col) in methods {
        let (eq60, rigid, slip_cm) = outcome(method, row[0])?;
        let (want_tilt, want_slip) = (row[col], row[col + 1]);
        ensure!(
            (eq60 - want_tilt).abs() <= 0.01,
            "{} {}: Eq 60 tilt {eq60:.4} != {want_tilt}",
            method.as_str(),
            row[0]
        );
        ensure!(
            (rigid - want_tilt).abs() <= 0.01,
            "{} {}: rigid tilt {rigid:.4} != {want_tilt}",
            method.as_str(),
            row[0]
        );
        ensure!(
            (slip_cm - want_slip).abs() <= 0.01,
            "{} {}: slip {slip_cm:.4} cm != {want_slip}",
            method.as_str(),
            row[0]
        );
    }
    Ok(())
}

#[test]
fn table1_every_row_every_method() -> Result<()> {
    for row in &TABLE1 {
        check(row)?;
    }
    Ok(())
}

#[test]
fn predicted_slip_equals_the_rigid_slip_for_minimum_slip_methods() -> Result<()> {
    // For MSZA the body reaches the command, so the vector-form prediction is Eq 20's slip.
    let g = walker()?;
    let stance = Stance::uniform(&[0.5, 0.5], Attitude::default());
    let ctx = SlopeContext {
        source: SlopeSource::FootPositions,
        terrain: None,
        body_position_m: Vector3::zeros(),
        degenerate_tol_m: 0.01,
    };
    for row in &TABLE1 {
        let (target, cfg) = (Attitude::from_deg(row[0], 0.0), SolverConfig::default());
        let plan = solve(&Problem::new(&g, &stance, target, &cfg, &ctx), Some(0))?;
        ensure!(
            (plan.predicted_slip_m[1] * 100.0 - row[6]).abs() <= 0.01,
            "row {}: {}",
            row[0],
            plan.predicted_slip_m[1]
        );
        ensure!(plan.off_terrain_m[1].abs() < 1e-12);
        ensure!(plan.predicted_slip_m[0] == 0.0);
    }
    Ok(())
}
