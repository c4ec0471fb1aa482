//! `minslip install`: the group as an onboard systemd process group. Writes one unit per loop
//! service and a `minslip.target` that groups them, with CPU affinity, SCHED_FIFO priority,
//! memory locking and the restart policy taken from the rig, an environment file, and a copy
//! of the rig; README.md ("Onboard") says how to enable them.
//!
//! Layout under `--prefix DIR`: `DIR/etc/minslip/{rig.toml,minslip.env}` and
//! `DIR/lib/systemd/system/{minslip.target,minslip-<service>.service}`. The units name these
//! files by absolute path, so `--prefix /` installs for real and any other prefix stages a
//! tree to copy (or to check with `systemd-analyze verify`).

use crate::cli::InstallArgs;
use anyhow::{Context, Result, bail};
use minslip_rig::{Restart, Rig, Sched};
use minslip_transport::cleanup;
use serde::Serialize;
use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

/// What `install` wrote (`--json`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Installed {
    /// Rig name.
    pub rig: String,
    /// The group's iceoryx2 prefix.
    pub group: String,
    /// Unit files written.
    pub units: Vec<String>,
    /// The environment file.
    pub env_file: String,
    /// The rig copy the units use.
    pub rig_file: String,
}

/// The unit's name for `service`.
pub fn unit_name(service: &str) -> String {
    format!("minslip-{service}.service")
}

/// Text of one service unit.
pub fn service_unit(rig: &Rig, index: usize, exe: &Path, env_file: &Path) -> String {
    let p = &rig.processes.list[index];
    let sv = &rig.supervision;
    let mut u = String::new();
    let _ = writeln!(
        u,
        "# Written by `minslip install` for rig {}; re-run it after changing the rig.",
        rig.name
    );
    let _ = writeln!(u, "[Unit]");
    let _ = writeln!(u, "Description=minslip {} (rig {})", p.name, rig.name);
    let _ = writeln!(u, "PartOf=minslip.target");
    if p.name == minslip_rig::HARDWARE_BRIDGE {
        let _ = writeln!(u, "Wants=network-online.target");
        let _ = writeln!(u, "After=network-online.target");
    }
    // systemd's own start-rate limit stands in for max_restarts.
    let _ = writeln!(u, "StartLimitIntervalSec=60");
    let _ = writeln!(u, "StartLimitBurst={}", sv.max_restarts + 1);
    let _ = writeln!(u);
    let _ = writeln!(u, "[Service]");
    let _ = writeln!(u, "Type=simple");
    let _ = writeln!(u, "EnvironmentFile={}", env_file.display());
    let _ = writeln!(
        u,
        "ExecStart={} service {} --rig ${{MINSLIP_RIG}} --prefix ${{MINSLIP_GROUP}} --transport ${{MINSLIP_TRANSPORT}} --report-dir ${{MINSLIP_STATE_DIR}} --autostart",
        exe.display(),
        p.name
    );
    let _ = writeln!(
        u,
        "Restart={}",
        match sv.restart {
            Restart::OnFailure => "on-failure",
            Restart::Never => "no",
        }
    );
    let _ = writeln!(u, "RestartSec={}ms", sv.backoff_ms.round() as u64);
    let _ = writeln!(u, "KillSignal=SIGTERM");
    let _ = writeln!(u, "TimeoutStopSec=5");
    if !p.cpus.is_empty() {
        let cpus: Vec<String> = p.cpus.iter().map(|c| c.to_string()).collect();
        let _ = writeln!(u, "CPUAffinity={}", cpus.join(" "));
    }
    if rig.processes.sched == Sched::Fifo {
        // Not CPUSchedulingPolicy: that would run the start-up (loading, opening ports,
        // faulting in locked memory) at the loop's priority, starving the running services
        // on a shared core after a restart. The service takes it when its loop starts.
        let _ = writeln!(
            u,
            "# SCHED_FIFO {}: taken by the service itself when its loop starts (rig processes.sched)",
            p.priority
        );
        let _ = writeln!(u, "LimitRTPRIO={}", p.priority);
    }
    if rig.processes.lock_memory {
        let _ = writeln!(u, "LimitMEMLOCK=infinity");
    }
    let _ = writeln!(u, "StateDirectory=minslip");
    let _ = writeln!(u);
    let _ = writeln!(u, "[Install]");
    let _ = writeln!(u, "WantedBy=minslip.target");
    u
}

/// Text of `minslip.target`.
pub fn target_unit(rig: &Rig) -> String {
    let units: Vec<String> = rig.service_names().iter().map(|s| unit_name(s)).collect();
    format!(
        "# Written by `minslip install` for rig {}.\n[Unit]\nDescription=minslip onboard process group (rig {})\nWants={}\nAfter={}\n\n[Install]\nWantedBy=multi-user.target\n",
        rig.name,
        rig.name,
        units.join(" "),
        units.join(" ")
    )
}

/// Text of the environment file.
pub fn env_file(rig: &Rig, rig_file: &Path, group: &str) -> String {
    format!(
        "# minslip onboard group (rig {}); read by every minslip-*.service unit.\nMINSLIP_RIG={}\nMINSLIP_GROUP={group}\nMINSLIP_TRANSPORT={}\nMINSLIP_STATE_DIR=/var/lib/minslip\n",
        rig.name,
        rig_file.display(),
        rig.control_loop.transport.as_str()
    )
}

fn absolute(p: &Path) -> Result<PathBuf> {
    Ok(if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir()?.join(p)
    })
}

/// `minslip install`.
pub fn main(a: &InstallArgs) -> Result<u8> {
    let rig = Rig::load(&a.rig)?;
    let text = crate::run::rig_text(&rig)?;
    let root = absolute(&a.prefix)?;
    let exe = match &a.exe {
        Some(e) => absolute(e)?,
        None => std::env::current_exe().context("locating the minslip executable")?,
    };
    if !exe.is_file() {
        bail!("--exe {}: no such file", exe.display());
    }
    let etc = root.join("etc/minslip");
    let units_dir = root.join("lib/systemd/system");
    for d in [&etc, &units_dir] {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    let write = |p: &Path, t: &str| {
        std::fs::write(p, t).with_context(|| format!("writing {}", p.display()))
    };
    let rig_file = etc.join("rig.toml");
    write(&rig_file, &text)?;
    let group = cleanup::onboard_prefix(crate::run::PREFIX_TAG);
    let env = etc.join("minslip.env");
    write(&env, &env_file(&rig, &rig_file, &group))?;
    let mut units = Vec::new();
    for (i, name) in rig.service_names().iter().enumerate() {
        let p = units_dir.join(unit_name(name));
        write(&p, &service_unit(&rig, i, &exe, &env))?;
        units.push(p.display().to_string());
    }
    let target = units_dir.join("minslip.target");
    write(&target, &target_unit(&rig))?;
    units.push(target.display().to_string());
    let r = Installed {
        rig: rig.name.clone(),
        group,
        units,
        env_file: env.display().to_string(),
        rig_file: rig_file.display().to_string(),
    };
    let mut out = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer_pretty(&mut out, &r)?;
        writeln!(out)?;
    } else {
        writeln!(out, "minslip install: rig {} as group {}", r.rig, r.group)?;
        for u in &r.units {
            writeln!(out, "  {u}")?;
        }
        writeln!(out, "  {}\n  {}", r.env_file, r.rig_file)?;
        writeln!(
            out,
            "enable: systemctl daemon-reload && systemctl enable --now minslip.target (units in {})",
            units_dir.display()
        )?;
    }
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_carry_the_rigs_placement_and_policy() {
        let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
        let u = service_unit(
            &rig,
            0,
            Path::new("/usr/bin/minslip"),
            Path::new("/etc/minslip/minslip.env"),
        );
        for line in [
            "ExecStart=/usr/bin/minslip service actuator-emulator --rig ${MINSLIP_RIG} --prefix ${MINSLIP_GROUP} --transport ${MINSLIP_TRANSPORT} --report-dir ${MINSLIP_STATE_DIR} --autostart",
            "CPUAffinity=1",
            "LimitRTPRIO=80",
            "LimitMEMLOCK=infinity",
            "Restart=on-failure",
            "RestartSec=100ms",
            "StartLimitBurst=4",
            "PartOf=minslip.target",
        ] {
            assert!(u.lines().any(|l| l == line), "missing {line:?} in\n{u}");
        }
        // The policy is the service's own, once its loop starts (not systemd's, at exec).
        assert!(!u.contains("CPUScheduling"), "{u}");
        let u = service_unit(&rig, 3, Path::new("/usr/bin/minslip"), Path::new("/e"));
        assert!(u.lines().any(|l| l == "LimitRTPRIO=70"), "{u}");
        let t = target_unit(&rig);
        assert!(t.contains("Wants=minslip-actuator-emulator.service minslip-sensor-ingest.service minslip-foot-estimator.service minslip-msza-solver.service minslip-trajectory.service"), "{t}");
        // SCHED_OTHER, no locking, no restarts: none of those lines.
        let text = format!(
            "{}\n[processes]\nlock_memory = false\nsched = \"other\"\n[supervision]\nrestart = \"never\"\n",
            minslip_rig::EMBEDDED[0].2
        );
        let other = Rig::parse(&text, Path::new("o.toml")).unwrap_or_else(|e| panic!("{e}"));
        let u = service_unit(&other, 1, Path::new("/m"), Path::new("/e"));
        assert!(
            !u.contains("LimitRTPRIO") && !u.contains("LimitMEMLOCK"),
            "{u}"
        );
        assert!(u.lines().any(|l| l == "Restart=no"), "{u}");
    }
}
