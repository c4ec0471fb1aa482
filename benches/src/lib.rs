//! Shared set-up for minslip's benchmarks and allocation tests: walkers of any leg count and
//! the whole per-tick leveling computation.

use minslip_math::geometry::Leg;
use minslip_math::slopes::SlopeContext;
use minslip_math::terrain::Plane;
use minslip_math::{
    Attitude, Geometry, LegBuf, MAX_LEGS, Method, Problem, SlopeSource, SolverConfig, Stance,
    Terrain, Trajectory, solve,
};
use nalgebra::Vector3;

/// A walker of `n` legs on a circle of radius 1.5 m, standing on a sloped plane, tilted.
pub fn walker(n: usize) -> (Geometry, Stance, Terrain) {
    let legs = (0..n)
        .map(|i| {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            Leg {
                name: format!("leg{i}"),
                x_m: 1.5 * a.cos(),
                y_m: 1.5 * a.sin(),
                l_min_m: 0.3,
                l_max_m: 2.5,
            }
        })
        .collect();
    let g = Geometry::new(legs).unwrap_or_else(|e| panic!("{e}"));
    let att = Attitude::from_deg(4.0, -3.0);
    let mut lengths = Vec::with_capacity(n);
    for i in 0..n {
        // Irregular ground under each foot.
        lengths.push(1.2 + 0.05 * ((i * 7919) % 13) as f64 / 13.0 + 0.05 * g.hip(i).y);
    }
    let mut st = Stance::uniform(&lengths, att);
    for i in 0..n {
        st.normal_force_n[i] = 300.0 + 10.0 * ((i * 31) % 7) as f64;
    }
    let plane =
        Plane::from_slopes(Vector3::zeros(), 0.08, -0.05).unwrap_or(minslip_math::terrain::LEVEL);
    (g, st, Terrain::Plane(plane))
}

/// One control tick's leveling work: slopes, non-slip foot, the method, altitude and stroke,
/// predicted slip, the trajectory and this tick's setpoints. Returns the first setpoint.
pub fn per_tick(
    g: &Geometry,
    st: &Stance,
    terrain: &Terrain,
    method: Method,
    out: &mut LegBuf,
) -> f64 {
    let cfg = SolverConfig {
        method,
        ..SolverConfig::default()
    };
    let ctx = SlopeContext {
        source: SlopeSource::FootPositions,
        terrain: Some(terrain),
        body_position_m: Vector3::zeros(),
        degenerate_tol_m: 0.01,
    };
    match solve(&Problem::new(g, st, Attitude::default(), &cfg, &ctx), None) {
        Ok(plan) => match Trajectory::new(
            plan.n,
            &plan.start_m,
            &plan.target_m,
            0.05,
            minslip_math::Profile::ConstantSpeed,
        ) {
            Ok(t) => {
                t.setpoints_at(0.25, out);
                out[0]
            }
            Err(_) => f64::NAN,
        },
        Err(_) => f64::NAN,
    }
}

/// Leg counts the per-tick benchmark covers.
pub const LEG_COUNTS: [usize; 4] = [2, 6, 8, MAX_LEGS];
