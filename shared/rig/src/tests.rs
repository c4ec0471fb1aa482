//! Unit tests of rig parsing: the shipped rigs load, and malformed rigs give errors naming
//! file, key and value.

use super::*;
use crate::frames::FrameName;
use minslip_math::{Method, Terrain, rotation};
use nalgebra::Vector3;

const GOOD: &str = r#"
name = "t"
[body]
mass_kg = 10.0
[[legs]]
name = "a"
hip_m = [0.5, 0.5]
stroke_m = [0.2, 1.0]
[[legs]]
name = "b"
hip_m = [-0.5, 0.5]
stroke_m = [0.2, 1.0]
[[legs]]
name = "c"
hip_m = [0.0, -0.5]
stroke_m = [0.2, 1.0]
[terrain]
kind = "plane"
"#;

#[test]
fn shipped_rigs_load() {
    for (name, _, _) in EMBEDDED {
        let rig = Rig::embedded(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(rig.name, name);
        assert_eq!(rig.walker.initial.lengths_m.len(), rig.legs());
    }
    let d = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(d.legs(), 8);
    assert!(matches!(d.walker.terrain, Terrain::PerFoot(_)));
    // Uneven ground: the mapper runs, last in the group, off the loop's CPU.
    assert!(d.walker.mapper.enabled);
    let last = d
        .deploy
        .processes
        .list
        .last()
        .map(|p| (p.service, p.cpus.clone()));
    assert_eq!(last, Some((ServiceId::TerrainMapper, vec![0])));
    assert_eq!(d.deploy.processes.spare_cpus(2), vec![0]);
    // The loop at SCHED_FIFO, the mapper never.
    let procs = &d.deploy.processes;
    assert_eq!(procs.fifo_priority(ServiceId::Trajectory), Some(74));
    assert_eq!(procs.fifo_priority(ServiceId::TerrainMapper), None);
    assert_eq!(procs.sched_of(ServiceId::TerrainMapper), Sched::Other);
    assert_eq!(d.walker.mapper.max_age_ticks(1000.0), 500);
    let p = Rig::embedded("planar2").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(p.walker.initial.lengths_m, vec![0.5, 0.5]);
    assert_eq!(p.walker.emulator.planar, Some(PlanarMode::Yz));
    assert!((p.walker.geometry.hip(1).y - p.walker.geometry.hip(0).y - 0.5).abs() < 1e-15);
}

#[test]
fn computed_initial_lengths_touch_the_terrain() {
    let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
    let r = rotation(rig.walker.initial.attitude);
    for i in 0..rig.legs() {
        let foot = rig.walker.initial.body_position_m
            + r * (rig.walker.geometry.hip(i) - Vector3::z() * rig.walker.initial.lengths_m[i]);
        let h = rig.walker.terrain.height_at(i, foot.x, foot.y);
        assert!((foot.z - h).abs() < 1e-9, "leg {i}: {} vs {h}", foot.z);
    }
}

#[test]
fn defaults_apply() {
    let rig = Rig::parse(GOOD, Path::new("t.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(rig.deploy.control_loop.rate_hz, 1000.0);
    assert_eq!(rig.deploy.control_loop.deadline_us, 1000.0);
    assert_eq!(rig.deploy.control_loop.tick_spin_ns(), 100_000);
    assert_eq!(rig.walker.solver.config.method, Method::Msza);
    assert_eq!(rig.walker.contact.mu, vec![0.6; 3]);
    // A level plane: no terrain mapper unless asked for.
    assert!(!rig.walker.mapper.enabled);
    assert_eq!(rig.deploy.processes.list.len(), 5);
    // Memory is locked as it is touched unless the rig asks for every page.
    assert!(rig.deploy.processes.lock_memory);
    assert_eq!(
        rig.deploy.processes.lock_pages,
        crate::deploy::LockPages::Touched
    );
    let all = format!("{GOOD}\n[processes]\nlock_pages = \"all\"\n");
    let all = Rig::parse(&all, Path::new("t.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        all.deploy.processes.lock_pages,
        crate::deploy::LockPages::All
    );
    // Body height defaults to ground + mid-stroke: every leg at 0.6.
    assert!(
        rig.walker
            .initial
            .lengths_m
            .iter()
            .all(|l| (l - 0.6).abs() < 1e-12)
    );
}

/// Applies `edit` (a (from, to) text substitution, or an appended snippet) to GOOD and
/// checks the error message contains every `want` fragment.
fn check(name: &str, from: &str, to: &str, want: &[&str]) {
    let text = if from.is_empty() {
        format!("{GOOD}{to}")
    } else {
        GOOD.replacen(from, to, 1)
    };
    assert_ne!(text, GOOD, "{name}: edit did nothing");
    let msg = match Rig::parse(&text, Path::new("rigs/bad.toml")) {
        Ok(_) => panic!("{name}: accepted"),
        Err(e) => e.to_string(),
    };
    assert!(msg.starts_with("rigs/bad.toml: "), "{name}: {msg}");
    for w in want {
        assert!(msg.contains(w), "{name}: '{msg}' lacks '{w}'");
    }
}

const BAD_RIGS: &[(&str, &str, &str, &[&str])] = &[
    (
        "newline in the name",
        "name = \"t\"",
        "name = \"dan\\nExecStartPre=/bin/false\\nte\"",
        &["name = \"dan\\nExecStartPre=/bin/false\\nte\"", "one line"],
    ),
    (
        "negative length",
        "stroke_m = [0.2, 1.0]\n[[legs]]\nname = \"b\"",
        "stroke_m = [-0.2, 1.0]\n[[legs]]\nname = \"b\"",
        &["legs[0].stroke_m[0] = -0.2", "> 0"],
    ),
    (
        "stroke min >= max",
        "stroke_m = [0.2, 1.0]\n[[legs]]\nname = \"b\"",
        "stroke_m = [1.0, 1.0]\n[[legs]]\nname = \"b\"",
        &["legs[0].stroke_m = [1, 1]", "less than"],
    ),
    (
        "duplicate leg names",
        "name = \"b\"",
        "name = \"a\"",
        &["legs[1].name = \"a\"", "duplicate", "legs[0].name"],
    ),
    (
        "unknown key",
        "mass_kg = 10.0",
        "mass_kg = 10.0\ncolour = \"red\"",
        &["unknown field `colour`"],
    ),
    (
        "unknown top table",
        "",
        "\n[wheels]\ncount = 4\n",
        &["unknown field `wheels`"],
    ),
    (
        "NaN mass",
        "mass_kg = 10.0",
        "mass_kg = nan",
        &["body.mass_kg = NaN", "finite"],
    ),
    (
        "NaN hip",
        "hip_m = [0.5, 0.5]",
        "hip_m = [0.5, nan]",
        &["legs[0].hip_m[1] = NaN"],
    ),
    (
        "infinite stroke",
        "stroke_m = [0.2, 1.0]\n[[legs]]\nname = \"b\"",
        "stroke_m = [0.2, inf]\n[[legs]]\nname = \"b\"",
        &["legs[0].stroke_m[1] = inf"],
    ),
    (
        "zero mass",
        "mass_kg = 10.0",
        "mass_kg = 0.0",
        &["body.mass_kg = 0"],
    ),
    (
        "empty leg name",
        "name = \"c\"",
        "name = \"\"",
        &["legs[2].name = \"\""],
    ),
    (
        "bad method",
        "",
        "[solver]\nmethod = \"magic\"\n",
        &[
            "solver.method: ",
            "method = \"magic\"",
            "unknown leveling method 'magic': expected sza, iaza, msza or msza-exact",
        ],
    ),
    (
        "bad strategy",
        "",
        "[solver]\nstrategy = \"coin\"\n",
        &[
            "solver.strategy: ",
            "unknown non-slip strategy 'coin': expected closest-to-mean, max-force-trimmed, max-traction or tilt-axis",
        ],
    ),
    (
        "bad slopes",
        "",
        "[solver]\nslopes = \"guess\"\n",
        &["solver.slopes: ", "unknown slope source 'guess'"],
    ),
    (
        "bad planar",
        "",
        "[emulator]\nplanar = \"xy\"\n",
        &[
            "emulator.planar: ",
            "unknown planar mode 'xy': expected yz or xz",
        ],
    ),
    (
        "zero rate",
        "",
        "[loop]\nrate_hz = 0.0\n",
        &["loop.rate_hz = 0"],
    ),
    (
        "huge rate",
        "",
        "[loop]\nrate_hz = 1e6\n",
        &["loop.rate_hz = 1000000"],
    ),
    (
        "a tick spin longer than half a period",
        "",
        "[loop]\ntick_spin_us = 600.0\n",
        &["loop.tick_spin_us = 600", "[0, 500]"],
    ),
    (
        "a negative tick spin",
        "",
        "[loop]\ntick_spin_us = -1.0\n",
        &["loop.tick_spin_us = -1"],
    ),
    (
        "bad transport",
        "",
        "[loop]\ntransport = \"carrier-pigeon\"\n",
        &[
            "loop.transport: ",
            "line ",
            "unknown transport 'carrier-pigeon': expected iceoryx2, iceoryx2-socket or uds",
        ],
    ),
    (
        "bad priority",
        "",
        "[processes.msza-solver]\npriority = 150\n",
        &["processes.msza-solver.priority = 150"],
    ),
    (
        "bad sched",
        "",
        "[processes]\nsched = \"deadline\"\n",
        &[
            "processes.sched: ",
            "unknown scheduling class 'deadline': expected fifo or other",
        ],
    ),
    (
        "bad page locking",
        "",
        "[processes]\nlock_pages = \"some\"\n",
        &[
            "processes.lock_pages: ",
            "unknown page locking 'some': expected touched or all",
        ],
    ),
    (
        "negative mu",
        "",
        "[contact]\nmu = -0.1\n",
        &["contact.mu = -0.1"],
    ),
    (
        "wrong type",
        "mass_kg = 10.0",
        "mass_kg = \"heavy\"",
        &["mass_kg", "invalid type"],
    ),
    (
        "bad terrain kind",
        "kind = \"plane\"",
        "kind = \"lava\"",
        &["lava"],
    ),
    (
        "steep plane",
        "kind = \"plane\"",
        "kind = \"plane\"\npitch_slope_deg = 85.0",
        &["terrain.pitch_slope_deg = 85"],
    ),
    (
        "per-foot count",
        "kind = \"plane\"",
        "kind = \"per-foot\"\n[[terrain.feet]]\npitch_slope_deg = 1.0",
        &["terrain.feet = 1 planes", "one plane per leg (3)"],
    ),
    (
        "height map shape",
        "kind = \"plane\"",
        "kind = \"height-map\"\norigin_m = [0.0, 0.0]\nspacing_m = [1.0, 1.0]\nnx = 2\nny = 2\nheights_m = [0.0, 0.0, 0.0]",
        &["terrain.nx * terrain.ny = 2 * 2 (3 heights)"],
    ),
    (
        "height map both sources",
        "kind = \"plane\"",
        "kind = \"height-map\"\norigin_m = [0.0, 0.0]\nspacing_m = [1.0, 1.0]\nnx = 2\nny = 2\nheights_m = [0.0, 0.0, 0.0, 0.0]\ncsv = \"x.csv\"",
        &["exactly one of heights_m and csv"],
    ),
    (
        "height map missing csv",
        "kind = \"plane\"",
        "kind = \"height-map\"\norigin_m = [0.0, 0.0]\nspacing_m = [1.0, 1.0]\nnx = 2\nny = 2\ncsv = \"no-such.csv\"",
        &["terrain.csv = \"no-such.csv\"", "cannot read"],
    ),
    (
        "initial outside stroke",
        "stroke_m = [0.2, 1.0]\n[[legs]]\nname = \"b\"",
        "stroke_m = [0.2, 1.0]\ninitial_length_m = 1.5\n[[legs]]\nname = \"b\"",
        &["legs[0].initial_length_m = 1.5", "outside"],
    ),
    (
        "initial lengths partial",
        "stroke_m = [0.2, 1.0]\n[[legs]]\nname = \"b\"",
        "stroke_m = [0.2, 1.0]\ninitial_length_m = 0.5\n[[legs]]\nname = \"b\"",
        &["legs[1].initial_length_m = (missing)"],
    ),
    (
        "body too high",
        "",
        "[initial]\nbody_height_m = 3.0\n",
        &["initial.body_height_m = 3", "outside its stroke"],
    ),
    (
        "initial tilt",
        "",
        "[initial]\npitch_deg = 75.0\n",
        &["initial.pitch_deg = 75"],
    ),
    (
        "missing body",
        "[body]\nmass_kg = 10.0\n",
        "",
        &["missing field `body`"],
    ),
    (
        "zero speed",
        "",
        "[actuators]\nv_max_mps = 0.0\n",
        &["actuators.v_max_mps = 0"],
    ),
    (
        "negative lag",
        "",
        "[actuators]\nlag_s = -1.0\n",
        &["actuators.lag_s = -1"],
    ),
    (
        "negative noise",
        "",
        "[sensors]\nforce_noise_n = -2.0\n",
        &["sensors.force_noise_n = -2"],
    ),
    (
        "zero iterations",
        "",
        "[emulator]\nmax_iterations = 0\n",
        &["emulator.max_iterations = 0"],
    ),
    (
        "zero slip limit",
        "",
        "[solver]\nmax_slip_m = 0.0\n",
        &["solver.max_slip_m = 0"],
    ),
    (
        "absurd stroke",
        "stroke_m = [0.2, 1.0]\n[[legs]]\nname = \"b\"",
        "stroke_m = [0.2, 1e300]\n[[legs]]\nname = \"b\"",
        &["legs[0].stroke_m[1] = 1e300", "at most 1000 m"],
    ),
    (
        "three stroke values",
        "stroke_m = [0.2, 1.0]\n[[legs]]\nname = \"b\"",
        "stroke_m = [0.2, 1.0, 3.0]\n[[legs]]\nname = \"b\"",
        &["legs[0].stroke_m = [0.2, 1.0, 3.0]", "exactly 2 values"],
    ),
    (
        "three hip values",
        "hip_m = [0.5, 0.5]",
        "hip_m = [0.5, 0.5, 9.0]",
        &["legs[0].hip_m = [0.5, 0.5, 9.0]", "exactly 2 values"],
    ),
    (
        "no cpus",
        "",
        "[processes.trajectory]\ncpus = []\n",
        &["processes.trajectory.cpus = []", "names no CPU"],
    ),
    (
        "unknown service table",
        "",
        "[processes.toaster]\ncpus = [0]\n",
        &["processes.toaster", "unknown key", "msza-solver"],
    ),
    (
        "planar off the plane",
        "",
        "[emulator]\nplanar = \"yz\"\n",
        &["emulator.planar = \"yz\"", "legs[0] (a)", "x = 0.5"],
    ),
    (
        "centre of gravity far away",
        "mass_kg = 10.0",
        "mass_kg = 10.0\ncog_m = [50.0, 0.0, 0.0]",
        &["body.cog_m = [50, 0, 0]", "outside the support polygon"],
    ),
    (
        "two legs cannot stand",
        "[[legs]]\nname = \"c\"\nhip_m = [0.0, -0.5]\nstroke_m = [0.2, 1.0]\n",
        "",
        &["body.cog_m", "2 leg(s) cannot hold a 3-D body"],
    ),
    (
        "legs on one side",
        "hip_m = [0.0, -0.5]",
        "hip_m = [0.0, 0.9]",
        &["body.cog_m", "outside the support polygon"],
    ),
    (
        "absurd mass",
        "mass_kg = 10.0",
        "mass_kg = 1e30",
        &["body.mass_kg = 1e30", "[0, 10000000]"],
    ),
    (
        "mapper: unknown key",
        "",
        "\n[mapper]\nrange = 5.0\n",
        &["unknown field `range`"],
    ),
    (
        "mapper: cells not a pair",
        "",
        "\n[mapper]\ncells = [256]\n",
        &["mapper.cells = [256]", "two cell counts"],
    ),
    (
        "mapper: cells beyond the message",
        "",
        "\n[mapper]\ncells = [512, 256]\n",
        &["mapper.cells = [512, 256]", "2 to 256"],
    ),
    (
        "mapper: NaN range",
        "",
        "\n[mapper]\nrange_m = nan\n",
        &["mapper.range_m = NaN"],
    ),
    (
        "mapper: field of view too wide",
        "",
        "\n[mapper]\nfov_deg = 180.0\n",
        &["mapper.fov_deg = 180", "[1, 170]"],
    ),
    (
        "mapper: too many rays",
        "",
        "\n[mapper]\nresolution_deg = 0.05\n",
        &["mapper.resolution_deg = 0.05", "at most 2000"],
    ),
    (
        "mapper: a window that cannot hold min_cells",
        "",
        "\n[mapper]\nfit_radius_m = 0.02\nmin_cells = 50\n",
        &[
            "mapper.min_cells = 50",
            "at most the 3 cells a window of mapper.fit_radius_m 0.02 m holds",
        ],
    ),
    (
        "mapper: negative noise",
        "",
        "\n[mapper]\nnoise_m = -0.01\n",
        &["mapper.noise_m = -0.01"],
    ),
    (
        "mapper placed but off",
        "",
        "\n[mapper]\nenabled = false\n[processes.terrain-mapper]\ncpus = [0]\n",
        &["processes.terrain-mapper", "mapper.enabled = true"],
    ),
];

#[test]
fn malformed_rigs_name_file_key_and_value() {
    let cases = BAD_RIGS;
    assert!(cases.len() >= 40);
    for (name, from, to, want) in cases {
        check(name, from, to, want);
    }
}

#[test]
fn too_many_legs() {
    let mut text =
        String::from("name = \"t\"\n[body]\nmass_kg = 1.0\n[terrain]\nkind = \"plane\"\n");
    for i in 0..17 {
        text.push_str(&format!(
            "[[legs]]\nname = \"l{i}\"\nhip_m = [{i}.0, 0.0]\nstroke_m = [0.1, 1.0]\n"
        ));
    }
    let msg = Rig::parse(&text, Path::new("big.toml"))
        .map(|_| String::new())
        .unwrap_or_else(|e| e.to_string());
    assert!(
        msg.contains("big.toml: legs = 17 legs: a rig needs 1 to 16 legs"),
        "{msg}"
    );
}

#[test]
fn missing_file_names_the_file() {
    let msg = Rig::load(Path::new("/nonexistent/rig.toml"))
        .map(|_| String::new())
        .unwrap_or_else(|e| e.to_string());
    assert!(
        msg.starts_with("/nonexistent/rig.toml: cannot read"),
        "{msg}"
    );
}

mod fuzz {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]
        /// Arbitrary text never panics the parser.
        #[test]
        fn arbitrary_text_never_panics(s in "\\PC{0,400}") {
            let _ = Rig::parse(&s, Path::new("fuzz.toml"));
        }

        /// Mutating a valid rig (replace a byte range) never panics and errors name the file.
        #[test]
        fn mutated_rigs_never_panic(at in 0usize..400, len in 0usize..20, with in "[-0-9a-z.=\\[\\]\"\n ]{0,12}") {
            let base = EMBEDDED[0].2;
            let at = at.min(base.len());
            let end = (at + len).min(base.len());
            if base.is_char_boundary(at) && base.is_char_boundary(end) {
                let text = format!("{}{}{}", &base[..at], with, &base[end..]);
                if let Err(e) = Rig::parse(&text, Path::new("m.toml")) {
                    prop_assert!(e.to_string().starts_with("m.toml: "));
                }
            }
        }
    }
}

#[test]
fn height_map_from_csv_next_to_the_rig() {
    let dir = std::env::temp_dir().join(format!("minslip-rig-csv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    // z = 0.1 x on a 3 x 3 grid from (-2, -2), 2 m spacing.
    std::fs::write(
        dir.join("hm.csv"),
        "# heights, rows along y\n-0.2, 0.0, 0.2\n-0.2, 0.0, 0.2\n-0.2, 0.0, 0.2\n",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let text = GOOD.replace(
        "kind = \"plane\"",
        "kind = \"height-map\"\norigin_m = [-2.0, -2.0]\nspacing_m = [2.0, 2.0]\nnx = 3\nny = 3\ncsv = \"hm.csv\"",
    );
    let path = dir.join("hm.toml");
    std::fs::write(&path, &text).unwrap_or_else(|e| panic!("{e}"));
    let rig = Rig::load(&path).unwrap_or_else(|e| panic!("{e}"));
    assert!((rig.walker.terrain.height_at(0, 1.0, 0.3) - 0.1).abs() < 1e-12);
    // Feet touch the map: leg a at x = 0.5 stands 0.05 higher than the mid-stroke default.
    assert!(
        (rig.walker.initial.lengths_m[0] - (0.6 - 0.05)).abs() < 1e-9,
        "{:?}",
        rig.walker.initial.lengths_m
    );
    // A bad cell names the file, line and column.
    std::fs::write(dir.join("hm.csv"), "0, 0, 0\n0, x, 0\n0, 0, 0\n")
        .unwrap_or_else(|e| panic!("{e}"));
    let msg = Rig::load(&path)
        .map(|_| String::new())
        .unwrap_or_else(|e| e.to_string());
    assert!(
        msg.contains("terrain.csv = \"hm.csv\"") && msg.contains("hm.csv:2:2: 'x' is not a number"),
        "{msg}"
    );
}

const BAD_SCENARIOS: &[(&str, &str)] = &[
    (
        "[[commands]]\nat_s = -1.0\npitch_deg = 0.0\nroll_deg = 0.0\n",
        "commands[0].at_s = -1: must be a finite number >= 0",
    ),
    (
        "[[commands]]\nat_s = 2.0\npitch_deg = 0.0\nroll_deg = 0.0\n[[commands]]\nat_s = 1.0\npitch_deg = 0.0\nroll_deg = 0.0\n",
        "commands[1].at_s = 1: commands must be in time order",
    ),
    (
        "[[commands]]\nat_s = 1.0\npitch_deg = nan\nroll_deg = 0.0\n",
        "commands[0].pitch_deg = NaN",
    ),
    (
        "[[commands]]\nat_s = 1.0\npitch_deg = 0.0\nroll_deg = 75.0\n",
        "commands[0].roll_deg = 75: must be a finite angle with |angle| < 60 deg",
    ),
    (
        "[[commands]]\nat_s = 1.0\npitch_deg = 0.0\n",
        "missing field `roll_deg`",
    ),
    (
        "duration_s = 0.0\n",
        "duration_s = 0: must be a finite number > 0",
    ),
    ("speed = 3\n", "unknown field `speed`"),
    (
        "[[faults]]\nat_s = 1.0\nkind = \"meteor\"\n",
        "faults[0].kind = \"meteor\": expected kill, stop",
    ),
    (
        "[[faults]]\nat_s = 1.0\nkind = \"kill\"\n",
        "faults[0].service = (missing): this kind needs a service",
    ),
    (
        "[[faults]]\nat_s = 1.0\nkind = \"kill\"\nservice = \"toaster\"\n",
        "faults[0].service = \"toaster\": expected one of",
    ),
    (
        "[[faults]]\nat_s = 1.0\nkind = \"drop-frames\"\ncount = 0\n",
        "faults[0].count = 0: must be at least 1",
    ),
    (
        "[[faults]]\nat_s = 1.0\nkind = \"nan\"\ncount = 2\nfield = \"colour\"\n",
        "faults[0].field = \"colour\": expected length, force or pitch",
    ),
    (
        "[[faults]]\nat_s = 1.0\nkind = \"delay\"\nservice = \"trajectory\"\ncount = 2\ndelay_us = -5.0\n",
        "faults[0].delay_us = -5: must be in (0, 1e6] us",
    ),
    (
        "[[faults]]\nat_s = 1.0\nkind = \"stall-actuator\"\n",
        "faults[0].leg = (missing)",
    ),
    (
        "[[faults]]\nat_s = 2.0\nkind = \"stall-actuator\"\nleg = 1\n[[faults]]\nat_s = 1.0\nkind = \"drop-frames\"\ncount = 1\n",
        "faults[1].at_s = 1: faults must be in time order",
    ),
    (
        "[[faults]]\nat_s = 1.0\nkind = \"kill\"\nservice = \"msza-solver\"\nwhen = 3\n",
        "unknown field `when`",
    ),
    (
        "[[commands]]\nat_s = 0.5\npitch_deg = 0.0\nroll_deg = 0.0\nsteps = 10001\n",
        "commands[0].steps = 10001: at most 10000 steps",
    ),
    (
        "[[commands]]\nat_s = 0.5\npitch_deg = 0.0\nroll_deg = 0.0\nsteps = -1\n",
        "commands[0].steps",
    ),
];

#[test]
fn a_walking_command_needs_a_frame_walker() {
    use crate::scenario::Scenario;
    let s = Scenario::load(Path::new("traverse")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.commands.iter().map(|c| c.steps).sum::<u32>(), 6);
    let walker = Rig::load(Path::new("dante-walk")).unwrap_or_else(|e| panic!("{e}"));
    s.check_against(&walker).unwrap_or_else(|e| panic!("{e}"));
    let dante = Rig::load(Path::new("dante")).unwrap_or_else(|e| panic!("{e}"));
    let msg = s
        .check_against(&dante)
        .map(|()| String::new())
        .unwrap_or_else(|e| e.to_string());
    assert!(
        msg.contains("traverse")
            && msg.contains("commands[0].steps = 6")
            && msg.contains("no frame walker"),
        "{msg}"
    );
    // A standing command is fine on both.
    let stand = Scenario::load(Path::new("level-then-tilt")).unwrap_or_else(|e| panic!("{e}"));
    assert!(stand.commands.iter().all(|c| c.steps == 0));
    stand
        .check_against(&dante)
        .unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn malformed_scenarios_name_file_key_and_value() {
    use crate::scenario::{FaultKind, Scenario};
    let head = "name = \"s\"\n";
    let cases = BAD_SCENARIOS;
    for (text, want) in cases {
        let msg = Scenario::parse(
            &format!("{head}{text}"),
            Path::new("rigs/bad.scenario.toml"),
        )
        .map(|_| String::new())
        .unwrap_or_else(|e| e.to_string());
        assert!(
            msg.starts_with("rigs/bad.scenario.toml: ") && msg.contains(want),
            "'{msg}' lacks '{want}'"
        );
    }
    let ok = Scenario::parse(&format!("{head}[[faults]]\nat_s = 1.0\nkind = \"delay\"\nservice = \"trajectory\"\ncount = 2\ndelay_us = 500.0\n"), Path::new("ok.toml"))
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        ok.faults[0].kind,
        FaultKind::Delay {
            service: ServiceId::Trajectory,
            count: 2,
            delay_us: 500.0
        }
    );
    // Supervision keys are checked too.
    for (edit, want) in [
        (
            "[supervision]\nrestart = \"sometimes\"\n",
            "supervision.restart: TOML parse error at line",
        ),
        (
            "[supervision]\nheartbeat_timeout_ticks = 5\n",
            "supervision.heartbeat_timeout_ticks = 5: must be at least 20",
        ),
        (
            "[supervision]\nbackoff_ms = -1.0\n",
            "supervision.backoff_ms = -1",
        ),
    ] {
        check("supervision", "", edit, &[want]);
    }
}

#[test]
fn spare_cpus_are_those_no_loop_service_is_pinned_to() {
    let rig = Rig::parse(GOOD, Path::new("t.toml")).unwrap_or_else(|e| panic!("{e}"));
    // Every service on CPU 1 by default.
    assert_eq!(rig.deploy.processes.spare_cpus(2), vec![0]);
    // A machine with fewer CPUs than the rig names still counts the named ones.
    assert_eq!(rig.deploy.processes.spare_cpus(1), vec![0]);
    assert_eq!(rig.deploy.processes.spare_cpus(4), vec![0, 2, 3]);
    let text = format!("{GOOD}[processes.sensor-ingest]\ncpus = [0]\n");
    let rig = Rig::parse(&text, Path::new("t.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(rig.deploy.processes.spare_cpus(2), Vec::<usize>::new());
    assert_eq!(rig.deploy.processes.spare_cpus(3), vec![2]);
}

#[test]
fn settings_are_checked_by_what_they_cost() {
    let dante = crate::EMBEDDED
        .iter()
        .find(|e| e.0 == "dante")
        .map(|e| e.2)
        .unwrap_or_default();
    let with = |from: &str, to: &str| dante.replacen(from, to, 1);
    let refused = |text: &str| match Rig::parse(text, Path::new("cost.toml")) {
        Ok(_) => panic!("taken: {}", &text[text.len().saturating_sub(200)..]),
        Err(e) => e.to_string(),
    };
    // The shipped rig fits.
    assert!(Rig::parse(dante, Path::new("dante.toml")).is_ok());
    // 1400 x 1400 rays: about 2 s a scan, over its 100 ms (period 100 ms, heartbeat 200 ms).
    let e = refused(&with("[mapper]\n", "[mapper]\nresolution_deg = 0.1\n"));
    assert!(
        e.contains("mapper.resolution_deg = 0.1")
            && e.contains("1960000 rays")
            && e.contains("at most 100000 rays")
            && e.contains("0.44 deg"),
        "{e}"
    );
    // A 5 m window: the whole map around each of eight feet, every tick.
    let e = refused(&with("fit_radius_m = 0.12", "fit_radius_m = 5.0"));
    assert!(
        e.contains("mapper.fit_radius_m = 5")
            && e.contains("65536 cells around each of 8 feet")
            && e.contains("at most 3125 cells a foot"),
        "{e}"
    );
    // At a tenth of the rate, ten times the time: that window fits.
    let slow = with("fit_radius_m = 0.12", "fit_radius_m = 0.7").replacen(
        "[loop]\nrate_hz = 1000.0",
        "[loop]\nrate_hz = 100.0",
        1,
    );
    assert!(Rig::parse(&slow, Path::new("slow.toml")).is_ok());
    // Without the mapper nothing of it costs.
    let off = with(
        "[mapper]\n",
        "[mapper]\nenabled = false\nresolution_deg = 0.1\n",
    );
    assert!(Rig::parse(&off, Path::new("off.toml")).is_ok());
    // The scan's budget is the mapper's own period, not the loop's: at 2 kHz (a loop
    // heartbeat timeout of 100 ms) the shipped mapper still fits, and the supervisor gives it
    // two of its periods between beats while the loop's services keep 100 ms.
    let fast = with("[loop]\nrate_hz = 1000.0", "[loop]\nrate_hz = 2000.0");
    let rig = Rig::parse(&fast, Path::new("fast.toml")).map_err(|e| e.to_string());
    let rig = rig.unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        rig.heartbeat_timeout_ns_of(ServiceId::MszaSolver),
        100_000_000
    );
    assert_eq!(
        rig.heartbeat_timeout_ns_of(ServiceId::TerrainMapper),
        200_000_000
    );
    // A mapper scanning slower than its rate is refused by its period.
    let e = refused(&with("rate_hz = 10.0", "rate_hz = 50.0"));
    assert!(
        e.contains("over the 20 ms") && e.contains("mapper.rate_hz 50"),
        "{e}"
    );
}

#[test]
fn a_generated_terrain_round_trips_through_rig_text_and_the_snapshot() {
    use minslip_math::generate::{Generated, Generator, GeneratorKind};
    let base = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
    let mut g = Generator::defaults(GeneratorKind::CraterRim);
    g.set("climb_deg", 28.0).unwrap_or_else(|e| panic!("{e}"));
    let b = crate::builder::RigBuilder::from_rig(&base)
        .unwrap_or_else(|e| panic!("{e}"))
        .terrain_generated(&g, 5)
        .initial(0.0, 0.0, None)
        .initial_lengths_from_terrain();
    let text = b.text().unwrap_or_else(|e| panic!("{e}"));
    assert!(text.contains("kind = \"generated\"") && text.contains("generator = \"crater-rim\""));
    let rig = Rig::parse(&text, Path::new("crater.toml")).unwrap_or_else(|e| panic!("{e}"));
    let want = Generated::new(g, 5).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(rig.walker.terrain, Terrain::Generated(want));
    let bytes = rig.to_snapshot().unwrap_or_else(|e| panic!("{e}"));
    let back =
        Rig::from_snapshot(&bytes, Path::new("rig.snapshot")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back.walker.terrain, rig.walker.terrain);
    assert_eq!(back.walker.initial, rig.walker.initial);
}

#[test]
fn the_frame_walker_is_read_and_its_keys_checked() {
    let text = crate::EMBEDDED
        .iter()
        .find(|e| e.0 == "dante-walk")
        .map(|e| e.2)
        .unwrap_or_else(|| panic!("dante-walk is not shipped"));
    let r = Rig::parse(text, Path::new("rigs/dante-walk.toml")).unwrap_or_else(|e| panic!("{e}"));
    let f = r
        .walker
        .frames
        .as_ref()
        .unwrap_or_else(|| panic!("no frames"));
    assert_eq!(
        f.legs_of(FrameName::Outer).collect::<Vec<_>>(),
        [0, 1, 2, 3]
    );
    assert_eq!(
        f.legs_of(FrameName::Inner).collect::<Vec<_>>(),
        [4, 5, 6, 7]
    );
    assert!(f.moves_with_drive(4) && !f.moves_with_drive(0));
    assert_eq!(f.drive.stroke_m, [-0.3, 0.3]);
    assert_eq!((f.gait.stride_m, f.gait.clearance_m), (0.5, 0.06));
    assert_eq!(f.gait.first, FrameName::Inner);
    assert!((f.gait.max_foothold_slope_rad.to_degrees() - 30.0).abs() < 1e-12);
    // A standing rig has none.
    assert!(
        Rig::default_rig()
            .map(|d| d.walker.frames.is_none())
            .unwrap_or(false)
    );
    let bad = |name: &str, from: &str, to: &str, want: &[&str]| {
        let edited = text.replacen(from, to, 1);
        assert_ne!(edited, text, "{name}: edit did nothing");
        let msg = match Rig::parse(&edited, Path::new("rigs/bad.toml")) {
            Ok(_) => panic!("{name}: accepted"),
            Err(e) => e.to_string(),
        };
        assert!(msg.starts_with("rigs/bad.toml: "), "{name}: {msg}");
        for w in want {
            assert!(msg.contains(w), "{name}: '{msg}' lacks '{w}'");
        }
    };
    bad(
        "a leg without a frame",
        "stroke_m = [0.5, 1.7]\nframe = \"outer\"\n\n[[legs]]\nname = \"fr-outer\"",
        "stroke_m = [0.5, 1.7]\n\n[[legs]]\nname = \"fr-outer\"",
        &["legs[0].frame", "give every leg a frame or none"],
    );
    bad(
        "a frame name that is none",
        "frame = \"outer\"",
        "frame = \"middle\"",
        &["middle", "inner", "outer"],
    );
    bad(
        "a stride beyond the drive's stroke",
        "stride_m = 0.5",
        "stride_m = 0.8",
        &[
            "gait.stride_m = 0.8",
            "beyond the drive's stroke",
            "[-0.3, 0.3]",
        ],
    );
    bad(
        "a drive stroke without 0",
        "stroke_m = [-0.3, 0.3]",
        "stroke_m = [0.1, 0.3]",
        &["frame_drive.stroke_m", "0 (the hips as written) inside"],
    );
    bad(
        "a mass fraction over 1",
        "moving_mass_fraction = 0.3",
        "moving_mass_fraction = 1.5",
        &["frame_drive.moving_mass_fraction = 1.5"],
    );
    bad(
        "an unknown gait key",
        "clearance_m = 0.06",
        "clearance_m = 0.06\nstep_height_m = 0.1",
        &["step_height_m"],
    );
    bad(
        "a clearance past the stroke",
        "clearance_m = 0.06",
        "clearance_m = 1.5",
        &["gait.clearance_m = 1.5", "shortest leg stroke"],
    );
    bad(
        "a shortest stride over the stride",
        "min_stride_m = 0.1",
        "min_stride_m = 0.6",
        &["gait.min_stride_m = 0.6", "must not exceed gait.stride_m"],
    );
    // Two inner legs moved to the outer frame leave it two: it cannot stand alone.
    let two = text.replacen("frame = \"inner\"", "frame = \"outer\"", 2);
    match Rig::parse(&two, Path::new("rigs/bad.toml")) {
        Err(e) => assert!(
            e.to_string()
                .contains("the inner frame's 2 hip(s) lie on one line or fewer than three"),
            "{e}"
        ),
        Ok(_) => panic!("a two-legged frame accepted"),
    }
    bad(
        "no drive",
        "[frame_drive]",
        "[unused_drive]",
        &["unused_drive"],
    );
    // Frames with no drive, and a drive or a gait with no frames.
    let no_drive = text.replacen("[frame_drive]\nstroke_m = [-0.3, 0.3]\nv_max_mps = 0.2\nmoves = \"inner\"\nmoving_mass_fraction = 0.3\n", "", 1);
    assert_ne!(no_drive, text);
    match Rig::parse(&no_drive, Path::new("rigs/bad.toml")) {
        Err(e) => assert!(e.to_string().contains("frame_drive"), "{e}"),
        Ok(_) => panic!("frames without a drive accepted"),
    }
    let no_frames = text
        .replace("frame = \"outer\"\n", "")
        .replace("frame = \"inner\"\n", "");
    match Rig::parse(&no_frames, Path::new("rigs/bad.toml")) {
        Err(e) => assert!(
            e.to_string().contains("needs legs[].frame on every leg"),
            "{e}"
        ),
        Ok(_) => panic!("a drive without frames accepted"),
    }
}
