//! `install`'s tests: the units and files it writes, checked line by line.
use super::*;

/// Checks the unit `u` has every one of `lines`.
fn has_lines(u: &str, lines: &[&str]) {
    for line in lines {
        assert!(u.lines().any(|l| l == *line), "missing {line:?} in\n{u}");
    }
}

#[test]
fn units_carry_the_rigs_placement_and_policy() {
    let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
    let u = service_unit(
        &rig,
        0,
        Path::new("/usr/bin/minslip"),
        Path::new("/etc/minslip/minslip.env"),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    has_lines(
        &u,
        &[
            "ExecStart=/usr/bin/minslip service actuator-emulator --snapshot ${MINSLIP_SNAPSHOT} --prefix ${MINSLIP_GROUP} --report-dir ${MINSLIP_STATE_DIR} --autostart",
            "CPUAffinity=1",
            "LimitRTPRIO=80",
            "LimitMEMLOCK=infinity",
            "Restart=on-failure",
            "RestartSec=100ms",
            "StartLimitBurst=4",
            "PartOf=minslip.target",
        ],
    );
    // The policy is the service's own, once its loop starts (not systemd's, at exec).
    assert!(!u.contains("CPUScheduling"), "{u}");
    let u = service_unit(&rig, 3, Path::new("/usr/bin/minslip"), Path::new("/e"))
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(u.lines().any(|l| l == "LimitRTPRIO=73"), "{u}");
    let t = target_unit(&rig, false);
    assert!(t.contains("Wants=minslip-actuator-emulator.service minslip-sensor-ingest.service minslip-foot-estimator.service minslip-msza-solver.service minslip-trajectory.service"), "{t}");
    // SCHED_OTHER, no locking, no restarts: none of those lines.
    let text = format!(
        "{}\n[processes]\nlock_memory = false\nsched = \"other\"\n[supervision]\nrestart = \"never\"\n",
        minslip_rig::EMBEDDED[0].2
    );
    let other = Rig::parse(&text, Path::new("o.toml")).unwrap_or_else(|e| panic!("{e}"));
    let u =
        service_unit(&other, 1, Path::new("/m"), Path::new("/e")).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        !u.contains("LimitRTPRIO") && !u.contains("LimitMEMLOCK"),
        "{u}"
    );
    assert!(u.lines().any(|l| l == "Restart=no"), "{u}");
}

#[test]
fn the_zenoh_unit_runs_the_bridge_off_the_loops_cpus() {
    let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
    let peers = ZenohConfig {
        listen: vec!["tcp/0.0.0.0:7447".into()],
        connect: vec!["tcp/10.0.0.2:7447".into()],
        multicast: true,
        file: None,
    };
    assert!(peers.wanted() && check_peers(&peers).is_ok());
    let u = zenoh_unit(
        &rig,
        Path::new("/usr/bin/minslip"),
        Path::new("/e"),
        Path::new("/etc/minslip/zenoh.json5"),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    has_lines(
        &u,
        &[
            "ExecStart=/usr/bin/minslip zenoh-bridge --group ${MINSLIP_GROUP} --transport iceoryx2 --walker dante --zenoh-config /etc/minslip/zenoh.json5 --cpus=0",
            "CPUAffinity=0",
            "Restart=on-failure",
            "PartOf=minslip.target",
            "After=network-online.target minslip-actuator-emulator.service minslip-sensor-ingest.service minslip-foot-estimator.service minslip-msza-solver.service minslip-trajectory.service minslip-terrain-mapper.service",
        ],
    );
    assert!(!u.contains("LimitRTPRIO"), "{u}");
    assert!(target_unit(&rig, true).contains(" minslip-zenoh-bridge.service\n"));
    assert!(!ZenohConfig::default().wanted());
    for (bad, want) in [
        (
            "0.0.0.0:7447",
            "--zenoh-listen '0.0.0.0:7447': expected a zenoh endpoint",
        ),
        ("tcp/", "--zenoh-listen 'tcp/': expected a zenoh endpoint"),
        (
            "tcp/a b",
            "--zenoh-listen 'tcp/a b': expected a zenoh endpoint",
        ),
        (
            "tcp/$(x)",
            "--zenoh-listen 'tcp/$(x)': '$' cannot go into a systemd unit",
        ),
        (
            "tcp/[fe80::1%eth0]:7447",
            "--zenoh-listen 'tcp/[fe80::1%eth0]:7447': '%' cannot",
        ),
        ("tcp/a`b`", "--zenoh-listen 'tcp/a`b`': '`' cannot"),
    ] {
        let p = ZenohConfig {
            listen: vec![bad.into()],
            ..Default::default()
        };
        let e = check_peers(&p)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.starts_with(want), "{bad}: {e}");
    }
    let p = ZenohConfig {
        connect: vec!["udp:1".into()],
        ..Default::default()
    };
    let e = check_peers(&p)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.starts_with("--zenoh-connect 'udp:1'"), "{e}");
}
