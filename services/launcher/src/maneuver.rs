//! `minslip solve` and `minslip evaluate`: one maneuver, planned by the math core (and driven
//! through the emulator in-process for `evaluate`), shown as a table or one JSON object.

use crate::EXIT_INFEASIBLE;
use crate::cli::{EvaluateArgs, ManeuverArgs, SolveArgs};
use anyhow::{Result, bail};
use minslip_emulator::Emulator;
use minslip_emulator::evaluate::{self, Request, slope_context};
use minslip_math::altitude::StrokeError;
use minslip_math::methods::MethodError;
use minslip_math::plan::{Problem, SlipLimits, slip_limits, split};
use minslip_math::{Attitude, Geometry, Plan, PlanError, solve};
use minslip_rig::Rig;
use serde::Serialize;
use std::io::Write;

/// `minslip evaluate` settles this long after the last step, s.
const EVALUATE_SETTLE_S: f64 = 0.5;

/// A checked maneuver request: the rig and what `minslip evaluate` hands the emulator (its
/// settling time, 0.5 s, unused by `solve`).
#[derive(Debug, Clone)]
pub struct Maneuver {
    /// The rig.
    pub rig: Rig,
    /// Solver settings with the flags applied, target, non-slip foot override, slip limit
    /// (the flag, else the rig's).
    pub request: Request,
}

fn angle_flag(flag: &str, v: f64) -> Result<f64> {
    if !(v.is_finite() && v > -90.0 && v <= 90.0) {
        bail!("{flag} {v}: must be a finite angle in (-90, 90] degrees");
    }
    Ok(v)
}

/// Checks the flags against the rig.
pub fn parse(a: &ManeuverArgs) -> Result<Maneuver> {
    let rig = Rig::load(&a.rig)?;
    let mut config = rig.walker.solver.config;
    config.method = a.method.unwrap_or(config.method);
    config.strategy = a.strategy.unwrap_or(config.strategy);
    let target = Attitude::from_deg(
        angle_flag("--pitch-deg", a.pitch_deg)?,
        angle_flag("--roll-deg", a.roll_deg)?,
    );
    if let Some(j) = a.non_slip_foot
        && j >= rig.legs()
    {
        bail!(
            "--non-slip-foot {j}: the rig '{}' has {} legs (0 to {})",
            rig.name,
            rig.legs(),
            rig.legs() - 1
        );
    }
    if let Some(c) = a.max_slip_m
        && !(c.is_finite() && c > 0.0)
    {
        bail!("--max-slip-m {c}: must be a finite number of metres > 0");
    }
    let request = Request {
        non_slip_foot: a.non_slip_foot,
        max_slip_m: a.max_slip_m.or(rig.walker.solver.max_slip_m),
        ..Request::new(config, target, EVALUATE_SETTLE_S)
    };
    Ok(Maneuver { rig, request })
}

fn leg(g: &Geometry, i: usize) -> String {
    format!("leg {i} ({})", g.name(i))
}

/// A planning error in words that name the legs.
pub fn explain(e: &PlanError, g: &Geometry) -> String {
    match e {
        PlanError::Stroke(StrokeError::SpanExceedsStroke {
            low,
            low_m,
            high,
            high_m,
            span_m,
            stroke_m,
        }) => format!(
            "{} at {low_m:.4} m and {} at {high_m:.4} m span {span_m:.4} m, more than the stroke {stroke_m:.4} m: infeasible at any altitude",
            leg(g, *low),
            leg(g, *high)
        ),
        PlanError::Stroke(StrokeError::OutOfStroke {
            leg: i,
            length_m,
            l_min_m,
            l_max_m,
        }) => {
            format!(
                "{}: commanded length {length_m:.4} m is outside its stroke [{l_min_m}, {l_max_m}] m",
                leg(g, *i)
            )
        }
        PlanError::Method(MethodError::TiltTooSteep { leg: i, cos }) => {
            format!(
                "{}: the target is about 90 deg from the local slope (cos {cos:.2e})",
                leg(g, *i)
            )
        }
        PlanError::FootInAir { foot } => {
            format!("non-slip foot {} is not in ground contact", leg(g, *foot))
        }
        other => other.to_string(),
    }
}

#[derive(Debug, Serialize)]
struct AngleOut {
    pitch_deg: f64,
    roll_deg: f64,
}

impl From<Attitude> for AngleOut {
    fn from(a: Attitude) -> Self {
        Self {
            pitch_deg: a.pitch_rad.to_degrees(),
            roll_deg: a.roll_rad.to_degrees(),
        }
    }
}

#[derive(Debug, Serialize)]
struct LegOut {
    index: usize,
    name: String,
    length_m: f64,
    new_length_m: Option<f64>,
    delta_m: Option<f64>,
    predicted_slip_m: Option<f64>,
    off_terrain_m: Option<f64>,
    slope_pitch_deg: Option<f64>,
    slope_roll_deg: Option<f64>,
    slope_origin: Option<&'static str>,
}

#[derive(Debug, Serialize)]
struct AltitudeOut {
    nominal_m: f64,
    shift_m: f64,
    limited: bool,
}

#[derive(Debug, Serialize)]
struct SlipLimitOut {
    max_slip_m: Option<f64>,
    small_angle: Option<f64>,
    exact: Option<f64>,
}

#[derive(Debug, Serialize)]
struct StepOut {
    index: usize,
    pitch_deg: f64,
    roll_deg: f64,
    max_predicted_slip_m: f64,
}

#[derive(Debug, Serialize)]
struct SolveOut {
    rig: String,
    method: &'static str,
    strategy: &'static str,
    slopes: &'static str,
    non_slip_foot: Option<usize>,
    non_slip_foot_name: Option<String>,
    non_slip_fallback: bool,
    feasible: bool,
    reason: Option<String>,
    start: AngleOut,
    target: AngleOut,
    legs: Vec<LegOut>,
    altitude: Option<AltitudeOut>,
    slip_limit_deg: SlipLimitOut,
    steps: Option<Vec<StepOut>>,
    duration_s: Option<f64>,
}

fn solve_out(m: &Maneuver) -> SolveOut {
    let rig = &m.rig;
    let g = &rig.walker.geometry;
    let stance = match Emulator::new(rig) {
        Ok(e) => e.true_stance(),
        Err(_) => minslip_math::Stance::uniform(
            &rig.walker.initial.lengths_m,
            rig.walker.initial.attitude,
        ),
    };
    let ctx = slope_context(rig, &m.request.config);
    let problem = Problem::new(g, &stance, m.request.target, &m.request.config, &ctx);
    let result = solve(&problem, m.request.non_slip_foot);
    let plan: Option<&Plan> = result.as_ref().ok();
    let legs = (0..rig.legs())
        .map(|i| LegOut {
            index: i,
            name: g.name(i).to_string(),
            length_m: stance.length_m[i],
            new_length_m: plan.map(|p| p.target_m[i]),
            delta_m: plan.map(|p| p.delta_m(i)),
            predicted_slip_m: plan.map(|p| p.predicted_slip_m[i]),
            off_terrain_m: plan.map(|p| p.off_terrain_m[i]),
            slope_pitch_deg: plan.map(|p| p.slopes[i].pitch.angle().to_degrees()),
            slope_roll_deg: plan.map(|p| p.slopes[i].roll.angle().to_degrees()),
            slope_origin: plan.map(|p| p.slopes[i].pitch_origin.as_str()),
        })
        .collect();
    let j = plan.map(|p| p.non_slip_foot);
    let limits = match (m.request.max_slip_m, j) {
        (Some(c), Some(j)) => slip_limits(&problem, j, c).ok(),
        _ => None,
    };
    let limits = limits.unwrap_or(SlipLimits {
        small_angle_rad: None,
        exact_rad: None,
    });
    // With a slip limit the maneuver is feasible only if it splits into steps within it:
    // the same rule `evaluate` and `run` apply.
    let split_steps = match (m.request.max_slip_m, j) {
        (Some(c), Some(j)) => Some(split(&problem, Some(j), c)),
        _ => None,
    };
    let split_error = split_steps
        .as_ref()
        .and_then(|s| s.as_ref().err())
        .map(|e| explain(e, g));
    let steps = split_steps.and_then(Result::ok).map(|s| {
        (0..s.count)
            .map(|k| StepOut {
                index: k,
                pitch_deg: s.end[k].pitch_rad.to_degrees(),
                roll_deg: s.end[k].roll_rad.to_degrees(),
                max_predicted_slip_m: s.max_slip_m[k],
            })
            .collect()
    });
    let duration_s = plan.and_then(|p| {
        minslip_math::Trajectory::new(
            p.n,
            &p.start_m,
            &p.target_m,
            rig.walker.actuators.v_sync_mps(),
            rig.walker.actuators.profile(),
        )
        .ok()
        .map(|t| t.duration_s())
    });
    SolveOut {
        rig: rig.name.clone(),
        method: m.request.config.method.as_str(),
        strategy: m.request.config.strategy.as_str(),
        slopes: m.request.config.slope_source.as_str(),
        non_slip_foot: j,
        non_slip_foot_name: j.map(|j| g.name(j).to_string()),
        non_slip_fallback: plan.is_some_and(|p| p.nonslip_fallback),
        feasible: plan.is_some() && split_error.is_none(),
        reason: result.as_ref().err().map(|e| explain(e, g)).or(split_error),
        start: stance.attitude.into(),
        target: m.request.target.into(),
        legs,
        altitude: plan.and_then(|p| p.altitude).map(|a| AltitudeOut {
            nominal_m: a.nominal_m,
            shift_m: a.shift_m,
            limited: a.limited,
        }),
        slip_limit_deg: SlipLimitOut {
            max_slip_m: m.request.max_slip_m,
            small_angle: limits.small_angle_rad.map(f64::to_degrees),
            exact: limits.exact_rad.map(f64::to_degrees),
        },
        steps,
        duration_s,
    }
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".to_string(), |v| format!("{v:.digits$}"))
}

/// `minslip solve`.
pub fn solve_main(a: &SolveArgs) -> Result<u8> {
    let m = parse(&a.maneuver)?;
    let out = solve_out(&m);
    crate::output::emit(a.maneuver.json, &out, print_solve)?;
    Ok(if out.feasible { 0 } else { EXIT_INFEASIBLE })
}

#[derive(Debug, Serialize)]
struct FootOut {
    index: usize,
    name: String,
    slip_m: f64,
    slip_path_m: f64,
    predicted_slip_m: f64,
}

#[derive(Debug, Serialize)]
struct EvaluateOut {
    rig: String,
    method: &'static str,
    non_slip_foot: usize,
    steps: usize,
    target: AngleOut,
    final_pitch_deg: f64,
    final_roll_deg: f64,
    attitude_error_deg: f64,
    feet: Vec<FootOut>,
    internal_force_n_max: f64,
    duration_s: f64,
    ticks: u64,
}

/// `minslip evaluate`.
pub fn evaluate_main(a: &EvaluateArgs) -> Result<u8> {
    let m = parse(&a.maneuver)?;
    let req = &m.request;
    let e = match evaluate::evaluate(&m.rig, req) {
        Ok(e) => e,
        Err(evaluate::EvaluateError::Plan(p)) => {
            let mut w = std::io::stderr().lock();
            writeln!(
                w,
                "minslip evaluate: infeasible: {}",
                explain(&p, &m.rig.walker.geometry)
            )?;
            return Ok(EXIT_INFEASIBLE);
        }
        Err(e) => return Err(e.into()),
    };
    let out = EvaluateOut {
        rig: m.rig.name.clone(),
        method: m.request.config.method.as_str(),
        non_slip_foot: e.plan.non_slip_foot,
        steps: e.steps,
        target: m.request.target.into(),
        final_pitch_deg: e.final_attitude.pitch_rad.to_degrees(),
        final_roll_deg: e.final_attitude.roll_rad.to_degrees(),
        attitude_error_deg: e.attitude_error_deg,
        feet: e
            .feet
            .iter()
            .map(|f| FootOut {
                index: f.index,
                name: f.name.clone(),
                slip_m: f.slip_m,
                slip_path_m: f.slip_path_m,
                predicted_slip_m: f.predicted_slip_m,
            })
            .collect(),
        internal_force_n_max: e.internal_force_n_max,
        duration_s: e.duration_s,
        ticks: e.ticks,
    };
    crate::output::emit(a.maneuver.json, &out, print_evaluate)?;
    Ok(0)
}

/// `minslip solve`'s human view.
fn print_solve(w: &mut impl Write, out: &SolveOut) -> std::io::Result<()> {
    writeln!(
        w,
        "rig {} ({} legs), method {}, strategy {}, slopes {}",
        out.rig,
        out.legs.len(),
        out.method,
        out.strategy,
        out.slopes
    )?;
    writeln!(
        w,
        "attitude: pitch {:.3} -> {:.3} deg, roll {:.3} -> {:.3} deg",
        out.start.pitch_deg, out.target.pitch_deg, out.start.roll_deg, out.target.roll_deg
    )?;
    match (&out.non_slip_foot, &out.non_slip_foot_name) {
        (Some(j), Some(n)) => writeln!(
            w,
            "non-slip foot: {j} ({n}){}",
            if out.non_slip_fallback {
                " [strategy fall-back]"
            } else {
                ""
            }
        )?,
        _ => writeln!(w, "non-slip foot: -")?,
    }
    writeln!(
        w,
        "{:>3}  {:<10} {:>10} {:>13} {:>10} {:>17} {:>10}",
        "#", "leg", "length_m", "new_length_m", "delta_m", "predicted_slip_m", "slope_deg"
    )?;
    for l in &out.legs {
        writeln!(
            w,
            "{:>3}  {:<10} {:>10.4} {:>13} {:>10} {:>17} {:>10}",
            l.index,
            l.name,
            l.length_m,
            opt(l.new_length_m, 4),
            opt(l.delta_m, 4),
            opt(l.predicted_slip_m, 5),
            opt(l.slope_pitch_deg, 2)
        )?;
    }
    if let Some(a) = &out.altitude {
        writeln!(
            w,
            "altitude: nominal {:.4} m, shift {:+.4} m{}",
            a.nominal_m,
            a.shift_m,
            if a.limited {
                " (moved inside the strokes)"
            } else {
                ""
            }
        )?;
    }
    if let Some(d) = out.duration_s {
        writeln!(w, "duration at the speed limit: {d:.3} s")?;
    }
    let sl = &out.slip_limit_deg;
    match sl.max_slip_m {
        Some(c) => writeln!(
            w,
            "slip limit {c} m: small-angle bound {} deg, exact bound {} deg",
            opt(sl.small_angle, 3),
            opt(sl.exact, 3)
        )?,
        None => writeln!(w, "slip limit: none (give --max-slip-m)")?,
    }
    if let Some(steps) = &out.steps
        && steps.len() > 1
    {
        writeln!(w, "split into {} steps:", steps.len())?;
        for s in steps {
            writeln!(
                w,
                "  step {}: to pitch {:.3}, roll {:.3} deg, max predicted slip {:.5} m",
                s.index + 1,
                s.pitch_deg,
                s.roll_deg,
                s.max_predicted_slip_m
            )?;
        }
    }
    if let Some(r) = &out.reason {
        writeln!(w, "INFEASIBLE: {r}")?;
    }
    Ok(())
}

/// `minslip evaluate`'s human view.
fn print_evaluate(w: &mut impl Write, out: &EvaluateOut) -> std::io::Result<()> {
    writeln!(
        w,
        "rig {}, method {}, non-slip foot {}, {} step(s), {:.3} s emulated ({} ticks)",
        out.rig, out.method, out.non_slip_foot, out.steps, out.duration_s, out.ticks
    )?;
    writeln!(
        w,
        "final attitude: pitch {:.4} deg (target {:.4}), roll {:.4} deg (target {:.4}); error {:.4} deg",
        out.final_pitch_deg,
        out.target.pitch_deg,
        out.final_roll_deg,
        out.target.roll_deg,
        out.attitude_error_deg
    )?;
    writeln!(w, "peak internal force {:.1} N", out.internal_force_n_max)?;
    let feet = out.feet.iter().map(|f| {
        let (slip, path, predicted) = (f.slip_m, f.slip_path_m, f.predicted_slip_m);
        (
            f.index,
            f.name.as_str(),
            Some(slip),
            Some(path),
            Some(predicted),
        )
    });
    crate::output::write_feet(w, "", feet)?;
    Ok(())
}
