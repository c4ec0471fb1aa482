//! The `minslip` command line: `solve` and `evaluate` output contracts, and clear errors for
//! every bad input (naming the flag or file, key and value).

use anyhow::{Context, Result, ensure};
use std::process::Command;

fn minslip(args: &[&str]) -> Result<(i32, String, String)> {
    let out = Command::new(env!("CARGO_BIN_EXE_minslip"))
        .args(args)
        .output()?;
    Ok((
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    ))
}

fn json(args: &[&str]) -> Result<(i32, serde_json::Value)> {
    let (code, out, err) = minslip(args)?;
    let v = serde_json::from_str(&out).with_context(|| format!("not JSON ({err}): {out}"))?;
    Ok((code, v))
}

/// [`json`] with the words of `line` (split at spaces) as its arguments.
fn json_line(line: &str) -> Result<(i32, serde_json::Value)> {
    json(&line.split(' ').collect::<Vec<_>>())
}

fn f(v: &serde_json::Value, ptr: &str) -> Result<f64> {
    v.pointer(ptr)
        .and_then(serde_json::Value::as_f64)
        .with_context(|| format!("{ptr} missing in {v}"))
}

#[test]
fn solve_json_has_the_documented_keys_and_table1_values() -> Result<()> {
    let (code, v) = json_line(
        "solve --rig planar2 --method sza --pitch-deg 15 --roll-deg 0 --non-slip-foot 0 --json",
    )?;
    ensure!(code == 0);
    ensure!(v["method"] == "sza" && v["non_slip_foot"] == 0 && v["feasible"] == true);
    ensure!(v["reason"].is_null());
    let legs = v["legs"].as_array().context("legs")?;
    ensure!(legs.len() == 2);
    for key in [
        "index",
        "name",
        "length_m",
        "new_length_m",
        "delta_m",
        "predicted_slip_m",
    ] {
        ensure!(legs.iter().all(|l| !l[key].is_null()), "legs[].{key}");
    }
    // SZA: dl = y sin(15 deg) at y = -0.25 / +0.25; foot 2 slips 1.65 cm (Table 1).
    ensure!((f(&v, "/legs/1/delta_m")? - 0.25 * 15f64.to_radians().sin()).abs() < 1e-9);
    ensure!((f(&v, "/legs/1/predicted_slip_m")? * 100.0 - 1.65).abs() < 0.01);
    ensure!(
        v["slip_limit_deg"].get("small_angle").is_some()
            && v["slip_limit_deg"].get("exact").is_some()
    );
    Ok(())
}

#[test]
fn solve_with_a_slip_limit_reports_bounds_and_steps() -> Result<()> {
    let (code, v) =
        json_line("solve --rig dante --pitch-deg 0 --roll-deg 0 --max-slip-m 0.005 --json")?;
    ensure!(code == 0);
    let small = f(&v, "/slip_limit_deg/small_angle")?;
    let exact = f(&v, "/slip_limit_deg/exact")?;
    ensure!(
        small > 0.1 && small < 10.0 && exact > 0.1 && exact < 10.0,
        "{small} {exact}"
    );
    let steps = v["steps"].as_array().context("steps")?;
    ensure!(steps.len() >= 2, "{steps:?}");
    for s in steps {
        ensure!(f(s, "/max_predicted_slip_m")? <= 0.005 + 1e-9);
    }
    ensure!(f(steps.last().context("last")?, "/pitch_deg")?.abs() < 1e-9);
    Ok(())
}

#[test]
fn infeasible_maneuver_names_the_legs_and_exits_3() -> Result<()> {
    let (code, v) = json_line("solve --rig dante --pitch-deg 45 --roll-deg 0 --json")?;
    ensure!(code == 3, "exit {code}");
    ensure!(v["feasible"] == false);
    let reason = v["reason"].as_str().context("reason")?;
    ensure!(
        reason.contains("infeasible at any altitude")
            && reason.contains("leg ")
            && reason.contains("("),
        "{reason}"
    );
    Ok(())
}

#[test]
fn evaluate_json_has_the_documented_keys() -> Result<()> {
    let (code, v) = json_line("evaluate --rig planar2 --pitch-deg 15 --roll-deg 0 --json")?;
    ensure!(code == 0);
    for key in [
        "final_pitch_deg",
        "final_roll_deg",
        "attitude_error_deg",
        "internal_force_n_max",
        "duration_s",
    ] {
        ensure!(v[key].is_number(), "{key}");
    }
    ensure!((f(&v, "/final_pitch_deg")? - 15.0).abs() < 0.02);
    let feet = v["feet"].as_array().context("feet")?;
    for key in ["index", "name", "slip_m", "predicted_slip_m"] {
        ensure!(feet.iter().all(|x| !x[key].is_null()), "feet[].{key}");
    }
    ensure!((f(&v, "/feet/1/slip_m")? * 100.0 - 1.76).abs() < 0.02);
    Ok(())
}

/// Command lines (BAD_RIG, BAD_SCENARIO: files the test writes), their exit code and a
/// fragment of the error they must print.
const BAD_COMMANDS: &[(&str, i32, &str)] = &[
    (
        "solve --rig dante --roll-deg 0 --pitch-deg nan",
        1,
        "--pitch-deg NaN: must be a finite angle",
    ),
    (
        "solve --rig dante --roll-deg 0 --pitch-deg 95",
        1,
        "--pitch-deg 95: must be a finite angle in (-90, 90]",
    ),
    (
        "solve --rig dante --roll-deg 0 --pitch-deg 1 --method magic",
        2,
        "invalid value 'magic' for '--method <METHOD>'\n  [possible values: sza, iaza, msza, msza-exact]",
    ),
    (
        "solve --rig dante --roll-deg 0 --pitch-deg 1 --strategy coin",
        2,
        "invalid value 'coin' for '--strategy <STRATEGY>'\n  [possible values: closest-to-mean, max-force-trimmed, max-traction, tilt-axis]",
    ),
    (
        "run --transport carrier-pigeon",
        2,
        "invalid value 'carrier-pigeon' for '--transport <TRANSPORT>'\n  [possible values: iceoryx2, iceoryx2-socket, uds]",
    ),
    (
        "top --transport zmq --once",
        2,
        "invalid value 'zmq' for '--transport <TRANSPORT>'",
    ),
    (
        "solve --rig dante --roll-deg 0 --pitch-deg 1 --non-slip-foot 8",
        1,
        "--non-slip-foot 8: the rig 'dante' has 8 legs (0 to 7)",
    ),
    (
        "solve --rig dante --roll-deg 0 --pitch-deg 1 --max-slip-m -1",
        1,
        "--max-slip-m -1: must be",
    ),
    (
        "solve --rig /no/such/rig.toml --pitch-deg 0 --roll-deg 0",
        1,
        "/no/such/rig.toml: cannot read",
    ),
    (
        "solve --rig BAD_RIG --pitch-deg 0 --roll-deg 0",
        1,
        "bad.toml: body.mass_kg = -3: must be a finite number > 0",
    ),
    (
        "solve --rig dante --pitch-deg x --roll-deg 0",
        2,
        "invalid value 'x' for '--pitch-deg",
    ),
    ("run --duration-s -4", 1, "--duration-s -4: must be"),
    (
        "run --scenario BAD_SCENARIO",
        1,
        "bad.scenario.toml: commands[0].pitch_deg = 70",
    ),
    (
        "evaluate --rig planar2 --pitch-deg 0 --roll-deg inf",
        1,
        "--roll-deg inf",
    ),
    ("frobnicate", 2, "unrecognized subcommand 'frobnicate'"),
    (
        "run --mcap --no-record",
        1,
        "--mcap with --no-record: the MCAP file is written from the run's log",
    ),
    (
        "run --foxglove 8765",
        1,
        "--foxglove '8765': expected HOST:PORT",
    ),
    (
        "foxglove --listen 127.0.0.1:99999 --duration-s 1",
        1,
        "port '99999' is not a number in 0..=65535",
    ),
    (
        "foxglove --duration-s 0",
        1,
        "--duration-s 0: must be a positive number of seconds",
    ),
    (
        "foxglove --cpus a,b --duration-s 1",
        1,
        "--cpus 'a,b': expected CPU numbers",
    ),
    (
        "log /nonexistent.mslog --mcap /tmp/x.mcap",
        1,
        "/nonexistent.mslog",
    ),
    (
        "zenoh-keys --out /tmp/minslip-cli-keys --ground ca",
        1,
        "--ground \"ca\": a station's name is",
    ),
    (
        "zenoh-keys --out /tmp/minslip-cli-keys --listen tcp/0.0.0.0:7447",
        1,
        "--listen 'tcp/0.0.0.0:7447': expected a TLS endpoint",
    ),
    (
        "zenoh-keys --out /tmp/minslip-cli-keys --ground a/b",
        1,
        "--ground \"a/b\"",
    ),
    (
        "foxglove --foxglove-allow-origin app.foxglove.dev --duration-s 1",
        1,
        "--foxglove-allow-origin 'app.foxglove.dev': expected http://HOST[:PORT]",
    ),
    (
        "zenoh-bridge --zenoh-config /nonexistent.json5 --duration-s 1",
        1,
        "--zenoh-config /nonexistent.json5: No such file",
    ),
];

#[test]
fn bad_input_gives_clear_errors() -> Result<()> {
    let dir = std::env::temp_dir().join(format!("minslip-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let write = |name: &str, text: &str| -> Result<String> {
        let p = dir.join(name);
        std::fs::write(&p, text)?;
        Ok(p.to_string_lossy().into_owned())
    };
    let bad_rig = write(
        "bad.toml",
        "name = \"x\"\n[body]\nmass_kg = -3.0\n[[legs]]\nname = \"a\"\nhip_m = [0.0, 0.0]\nstroke_m = [0.1, 1.0]\n[terrain]\nkind = \"plane\"\n",
    )?;
    let bad_scn = write(
        "bad.scenario.toml",
        "name = \"s\"\n[[commands]]\nat_s = 1.0\npitch_deg = 70.0\nroll_deg = 0.0\n",
    )?;
    for (line, want_code, want) in BAD_COMMANDS {
        let args: Vec<&str> = line
            .split_whitespace()
            .map(|a| match a {
                "BAD_RIG" => bad_rig.as_str(),
                "BAD_SCENARIO" => bad_scn.as_str(),
                a => a,
            })
            .collect();
        let (code, _, err) = minslip(&args)?;
        ensure!(code == *want_code, "{args:?}: exit {code}, stderr {err}");
        ensure!(
            err.contains(want),
            "{args:?}: stderr '{err}' lacks '{want}'"
        );
    }
    Ok(())
}

#[test]
fn compare_reproduces_the_reports_orderings() -> Result<()> {
    let dir = std::env::temp_dir().join(format!("minslip-compare-{}", std::process::id()));
    let (code, v) = json(&["compare", "--json", "--report-dir", &dir.to_string_lossy()])?;
    ensure!(code == 0);
    let cases = v["cases"].as_array().context("cases")?;
    // 5 terrains x 3 maneuvers x (4 methods + MSZA and msza-exact with the other slope
    // estimate and with the terrain mapper's live map), plus the two planar cases x 4 methods.
    ensure!(cases.len() == 128, "{} cases", cases.len());
    // The live map served every foot on every terrain of the set, and levelled within 0.1 deg.
    let live: Vec<_> = cases
        .iter()
        .filter(|c| c["slopes"] == "terrain-map")
        .collect();
    ensure!(live.len() == 30, "{} live-map cases", live.len());
    for c in live {
        ensure!(
            c["error"].is_null() && f(c, "/attitude_error_deg")? < 0.1,
            "{c}"
        );
    }
    let case = |rig: &str, method: &str| {
        cases
            .iter()
            .find(|c| c["rig"] == rig && c["method"] == method)
            .context("case")
    };
    // Table 1's ordering on the two-leg walker: SZA under-tilts and slips less; IAZA = MSZA.
    let (sza, iaza, msza) = (
        case("planar2", "sza")?,
        case("planar2", "iaza")?,
        case("planar2", "msza")?,
    );
    ensure!(f(sza, "/attitude_error_deg")? > 0.4 && f(msza, "/attitude_error_deg")? < 0.02);
    ensure!(f(sza, "/slip_max_m")? < f(iaza, "/slip_max_m")?);
    ensure!((f(iaza, "/slip_max_m")? - f(msza, "/slip_max_m")?).abs() < 1e-5);
    ensure!((f(msza, "/slip_max_m")? * 100.0 - 1.76).abs() < 0.02);
    // On the constant slope IAZA and MSZA differ: MSZA lands on the command, IAZA misses.
    let (iaza_s, msza_s) = (
        case("planar3-slope", "iaza")?,
        case("planar3-slope", "msza")?,
    );
    ensure!(f(iaza_s, "/attitude_error_deg")? > 10.0 * f(msza_s, "/attitude_error_deg")?);
    // Leveling the 3-D walker on a constant slope: Eq 9 / 31 pairwise slopes mix the slope's
    // two components at diagonal feet and miss; the line-between-the-feet reading lands.
    let level = |method: &str, slopes: &str| {
        cases
            .iter()
            .find(|c| {
                c["terrain"] == "slope"
                    && c["maneuver"] == "level"
                    && c["method"] == method
                    && c["slopes"] == slopes
            })
            .with_context(|| format!("slope/level/{method}/{slopes}"))
    };
    for m in ["msza", "msza-exact"] {
        let (eq, line) = (level(m, "foot-positions")?, level(m, "foot-line")?);
        ensure!(
            f(line, "/attitude_error_deg")? < 0.05
                && f(eq, "/attitude_error_deg")? > 10.0 * f(line, "/attitude_error_deg")?,
            "{m}: foot-positions {eq}, foot-line {line}"
        );
    }
    // Figure 15: for the same commanded 15 deg, SZA slips less than IAZA at every width, and
    // IAZA equals MSZA on flat ground.
    let curve = |m: &str| {
        v["figure15"]
            .as_array()
            .and_then(|a| a.iter().find(|c| c["method"] == m))
            .and_then(|c| c["points"].as_array())
            .cloned()
            .context("curve")
    };
    let (s, i, m) = (curve("sza")?, curve("iaza")?, curve("msza")?);
    ensure!(s.len() == 50 && i.len() == 50 && m.len() == 50);
    for k in 0..50 {
        let y = |c: &Vec<serde_json::Value>| c[k][1].as_f64().unwrap_or(f64::NAN);
        ensure!(y(&s) < y(&i), "width {k}: sza {} iaza {}", y(&s), y(&i));
        ensure!((y(&i) - y(&m)).abs() < 1e-9);
    }
    for file in v["files"].as_array().context("files")? {
        ensure!(std::path::Path::new(file.as_str().context("file")?).exists());
    }
    Ok(())
}

/// `solve` and `evaluate` agree on what is feasible: a slip limit that needs more steps than
/// allowed is infeasible for both, with exit 3 and the same reason; a body that cannot stand
/// is refused by both at the rig, naming it.
#[test]
fn solve_and_evaluate_agree_on_feasibility() -> Result<()> {
    let args = "--rig dante --pitch-deg 5 --roll-deg 0 --max-slip-m 1e-6";
    let (code, v) = json_line(&format!("solve --json {args}"))?;
    ensure!(
        code == 3 && v["feasible"] == false,
        "solve: exit {code}, {v}"
    );
    let reason = v["reason"].as_str().context("reason")?;
    ensure!(reason.contains("more than 64 steps"), "{reason}");
    let (code, _, err) = minslip(&format!("evaluate {args}").split(' ').collect::<Vec<_>>())?;
    ensure!(
        code == 3 && err.contains(reason),
        "evaluate: exit {code}, {err}"
    );
    // A loose limit: feasible for both, in the steps solve lists.
    let ok = "--rig dante --pitch-deg 5 --roll-deg 0 --max-slip-m 0.01";
    let (code, v) = json_line(&format!("solve --json {ok}"))?;
    let steps = v["steps"].as_array().map_or(0, Vec::len);
    ensure!(
        code == 0 && v["feasible"] == true && steps >= 1,
        "solve: exit {code}, {v}"
    );
    let (code, e) = json_line(&format!("evaluate --json {ok}"))?;
    ensure!(
        code == 0 && e["steps"].as_u64() == Some(steps as u64),
        "evaluate: {e}"
    );
    Ok(())
}

/// Cases that cannot be run are failed cases, the comparison goes on, and the exit status
/// says it did not do what was asked (5).
#[test]
fn compare_with_failed_cases_exits_5() -> Result<()> {
    let dir = std::env::temp_dir().join(format!("minslip-compare-tight-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../rigs/dante.toml"
    ))?;
    let tight = text.replace("stroke_m = [0.5, 1.7]", "stroke_m = [0.95, 1.25]");
    ensure!(tight != text);
    let rig = dir.join("tight.toml");
    std::fs::write(&rig, tight)?;
    let (code, _, err) = minslip(&[
        "compare",
        "--rig",
        &rig.to_string_lossy(),
        "--report-dir",
        &dir.join("out").to_string_lossy(),
    ])?;
    ensure!(code == 5, "exit {code}: {err}");
    let n: Vec<u64> = err
        .split_whitespace()
        .filter_map(|w| w.parse().ok())
        .collect();
    ensure!(
        err.contains("cases failed") && n.len() == 2 && n[0] > 0 && n[1] == 128,
        "{err}"
    );
    Ok(())
}
