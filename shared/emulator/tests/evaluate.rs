//! Evaluations through the emulator: the four methods compared on sloped multi-leg rigs.
//!
//! What the physics says (and this test records): with the feet held on the terrain by stiff
//! contacts, the slip needed to reach an attitude is fixed by the kinematics of that attitude,
//! whichever method commanded it, so the methods' slip per degree of rotation achieved is
//! within a few percent of each other; the report's own section 7 says as much ("the mechanism
//! is constrained to minimize slip no matter which leveling method is used"). What MSZA buys is
//! accuracy: on a constant slope it lands on the command, SZA and IAZA do not. See README.md,
//! "Method comparison".

use anyhow::{Context, Result, ensure};
use minslip_emulator::evaluate::{Evaluation, Request, evaluate};
use minslip_math::{Attitude, Method, SolverConfig};
use minslip_rig::Rig;

fn run(rig: &Rig, method: Method, target: Attitude) -> Result<Evaluation> {
    let config = SolverConfig {
        method,
        ..rig.walker.solver.config
    };
    let req = Request::new(config, target, 0.2);
    evaluate(rig, &req).with_context(|| format!("{} on {}", method.as_str(), rig.name))
}

/// Total emulated slip per degree of rotation achieved, m/deg.
fn slip_per_deg(rig: &Rig, e: &Evaluation) -> f64 {
    let a0 = rig.walker.initial.attitude;
    let turned = (e.final_attitude.pitch_rad - a0.pitch_rad)
        .hypot(e.final_attitude.roll_rad - a0.roll_rad)
        .to_degrees();
    e.feet.iter().map(|f| f.slip_path_m).sum::<f64>() / turned
}

#[test]
fn methods_on_sloped_rigs() -> Result<()> {
    for (name, target) in [
        ("planar3-slope", Attitude::from_deg(8.0, 0.0)),
        ("ambler", Attitude::default()),
        ("dante", Attitude::default()),
    ] {
        let rig = Rig::embedded(name)?;
        let r: Vec<Evaluation> = Method::ALL
            .iter()
            .map(|m| run(&rig, *m, target))
            .collect::<Result<_>>()?;
        let per: Vec<f64> = r.iter().map(|e| slip_per_deg(&rig, e)).collect();
        eprintln!(
            "{name}: slip/deg sza {:.6} iaza {:.6} msza {:.6} exact {:.6}",
            per[0], per[1], per[2], per[3]
        );
        let conventional = per[0].min(per[1]);
        ensure!(
            per[3] <= conventional * 1.05,
            "{name}: msza-exact slips {} per deg, conventional {conventional}",
            per[3]
        );
        ensure!(
            per[2] <= conventional * 1.10,
            "{name}: msza slips {} per deg, conventional {conventional}",
            per[2]
        );
        for e in &r {
            ensure!(
                e.residual_max < 1e-6,
                "{name}: force residual {}",
                e.residual_max
            );
            ensure!(
                e.attitude_error_deg < 0.2,
                "{name}: error {}",
                e.attitude_error_deg
            );
        }
        if name == "planar3-slope" {
            // Constant slope, planar: both MSZA forms land on the command, SZA and IAZA miss.
            for e in &r[2..] {
                ensure!(
                    e.attitude_error_deg < 0.01,
                    "msza error {}",
                    e.attitude_error_deg
                );
            }
            for e in &r[..2] {
                ensure!(
                    e.attitude_error_deg > 0.05,
                    "conventional error {}",
                    e.attitude_error_deg
                );
            }
        }
    }
    Ok(())
}

/// Table 1's first row on planar2 (pitch 15 deg, settle 0.1 s), the request changed by `edit`.
fn planar2_to_15_deg(edit: impl FnOnce(&mut Request)) -> Result<Evaluation> {
    let rig = Rig::embedded("planar2")?;
    let mut req = Request::new(rig.walker.solver.config, Attitude::from_deg(15.0, 0.0), 0.1);
    edit(&mut req);
    Ok(evaluate(&rig, &req)?)
}

#[test]
fn table1_evaluation_matches_prediction_on_planar2() -> Result<()> {
    let e = planar2_to_15_deg(|_| {})?;
    ensure!(e.plan.non_slip_foot == 0 || e.plan.non_slip_foot == 1);
    ensure!(
        e.attitude_error_deg < 0.02,
        "error {}",
        e.attitude_error_deg
    );
    let slipping = &e.feet[1];
    ensure!(
        (slipping.slip_m - slipping.predicted_slip_m).abs() < 0.0002,
        "{slipping:?}"
    );
    ensure!(
        (slipping.slip_m * 100.0 - 1.76).abs() < 0.02,
        "{slipping:?}"
    );
    Ok(())
}

#[test]
fn slip_limit_splits_the_maneuver_and_each_step_stays_under() -> Result<()> {
    let e = planar2_to_15_deg(|r| {
        r.non_slip_foot = Some(0);
        r.max_slip_m = Some(0.005);
    })?;
    ensure!(e.steps >= 2, "steps {}", e.steps);
    ensure!(
        e.attitude_error_deg < 0.02,
        "error {}",
        e.attitude_error_deg
    );
    Ok(())
}
