//! `minslip install`: the group as an onboard systemd process group. Writes one unit per loop
//! service and a `minslip.target` that groups them, with CPU affinity, SCHED_FIFO priority,
//! memory locking and the restart policy taken from the rig, an environment file, and a copy
//! of the rig; README.md ("Onboard") says how to enable them.
//!
//! Layout under `--prefix DIR`: `DIR/etc/minslip/{rig.toml,minslip.env}` and
//! `DIR/lib/systemd/system/{minslip.target,minslip-<service>.service}`. The units name these
//! files by absolute path, so `--prefix /` installs for real and any other prefix stages a
//! tree to copy (or to check with `systemd-analyze verify`).

use crate::child::ChildArgs;
use crate::cli::{GroupArgs, InstallArgs, ServiceArgs, ZenohArgs, ZenohBridgeArgs};
use anyhow::{Context, Result, bail};
use minslip_messages::ServiceId;
use minslip_outfile::Rules;
use minslip_rig::{Restart, Rig};
use minslip_transport::cleanup;
use minslip_zenoh_bridge::ZenohConfig;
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
    /// The rig's text as installed (for people and tools; the units run the snapshot).
    pub rig_file: String,
    /// The checked rig the units run (`--snapshot`).
    pub rig_snapshot: String,
    /// iceoryx2's configuration for the group (`cd <dir> && iox2 service list`, with `<dir>`
    /// the directory above its `config/`).
    pub iceoryx2_config: String,
    /// The zenoh bridge's configuration (zenoh's schema), with a zenoh option.
    pub zenoh_config: Option<String>,
    /// The users file it authenticates peers against (root-only; the default configuration's).
    pub zenoh_users_file: Option<String>,
    /// The users and passwords made now (empty when the users file was there already: it is
    /// written once and kept).
    pub zenoh_users: Vec<ZenohUser>,
    /// What the configuration leaves open (listening beyond loopback without TLS or
    /// authentication), said as a warning too.
    pub zenoh_warning: Option<String>,
}

/// A zenoh user of the walker.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ZenohUser {
    /// Its name (`ground` may command the walker, `viewer` only read).
    pub user: String,
    /// Its password.
    pub password: String,
}

/// The unit's name for `service`.
pub fn unit_name(service: ServiceId) -> String {
    format!("minslip-{}.service", service.name())
}

/// What differs between the units `install` writes; [`Unit::render`] writes the rest.
struct Unit {
    description: String,
    /// Extra `[Unit]` lines (ordering, dependencies).
    deps: Vec<String>,
    start_limit_burst: u32,
    exec: String,
    restart: &'static str,
    restart_sec: String,
    cpus: Vec<usize>,
    /// Extra `[Service]` lines (limits, state).
    limits: Vec<String>,
}

impl Unit {
    fn render(&self, rig: &Rig, env_file: &Path) -> String {
        let mut u = String::new();
        let _ = writeln!(
            u,
            "# Written by `minslip install` for rig {}; re-run it after changing the rig.",
            rig.name
        );
        let _ = writeln!(u, "[Unit]");
        let _ = writeln!(u, "Description={}", self.description);
        let _ = writeln!(u, "PartOf=minslip.target");
        for d in &self.deps {
            let _ = writeln!(u, "{d}");
        }
        let _ = writeln!(u, "StartLimitIntervalSec=60");
        let _ = writeln!(u, "StartLimitBurst={}", self.start_limit_burst);
        let _ = writeln!(u);
        let _ = writeln!(u, "[Service]");
        let _ = writeln!(u, "Type=simple");
        let _ = writeln!(u, "EnvironmentFile={}", env_file.display());
        let _ = writeln!(u, "ExecStart={}", self.exec);
        let _ = writeln!(u, "Restart={}", self.restart);
        let _ = writeln!(u, "RestartSec={}", self.restart_sec);
        let _ = writeln!(u, "KillSignal=SIGTERM");
        let _ = writeln!(u, "TimeoutStopSec=5");
        if !self.cpus.is_empty() {
            let cpus: Vec<String> = self.cpus.iter().map(|c| c.to_string()).collect();
            let _ = writeln!(u, "CPUAffinity={}", cpus.join(" "));
        }
        for l in &self.limits {
            let _ = writeln!(u, "{l}");
        }
        let _ = writeln!(u);
        let _ = writeln!(u, "[Install]");
        let _ = writeln!(u, "WantedBy=minslip.target");
        u
    }
}

/// What a unit's process may reach beyond shared memory and Unix sockets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reach {
    /// A loop service on iceoryx2 or UDS: no network at all.
    Local,
    /// The hardware bridge (UDP to the controllers) or the zenoh bridge (TCP/UDP to the
    /// ground): IPv4 and IPv6, and netlink to list interfaces.
    Network,
}

/// The sandboxing a real-time service can keep: the whole file system read-only but for
/// `/tmp` (iceoryx2's `/tmp/iceoryx2`, the UDS transport's `/tmp/minslip-uds`; shared between
/// the units, so no `PrivateTmp`) and the state directory; `/dev/shm` stays (an API file
/// system). Capabilities bounded to what SCHED_FIFO (`CAP_SYS_NICE`) and locked memory
/// (`CAP_IPC_LOCK`) need; no `RestrictRealtime` (the loop is real-time), no `PrivateDevices`
/// (it would give each unit its own `/dev/shm`).
pub fn sandbox(reach: Reach) -> Vec<String> {
    let mut v: Vec<String> = [
        "NoNewPrivileges=yes",
        "ProtectSystem=strict",
        "ReadWritePaths=/tmp",
        "ProtectHome=yes",
        "ProtectKernelTunables=yes",
        "ProtectKernelModules=yes",
        "ProtectKernelLogs=yes",
        "ProtectControlGroups=yes",
        "ProtectClock=yes",
        "ProtectHostname=yes",
        "RestrictNamespaces=yes",
        "RestrictSUIDSGID=yes",
        "LockPersonality=yes",
        "MemoryDenyWriteExecute=yes",
        "KeyringMode=private",
        "SystemCallArchitectures=native",
        "SystemCallFilter=@system-service",
        "SystemCallFilter=~@privileged @debug @mount @reboot @swap @obsolete @cpu-emulation @clock @module @raw-io",
        "CapabilityBoundingSet=CAP_SYS_NICE CAP_IPC_LOCK",
        "UMask=0027",
    ]
    .map(String::from)
    .to_vec();
    match reach {
        Reach::Local => {
            v.push("PrivateNetwork=yes".into());
            v.push("IPAddressDeny=any".into());
            v.push("RestrictAddressFamilies=AF_UNIX".into());
        }
        Reach::Network => {
            v.push("RestrictAddressFamilies=AF_UNIX AF_INET AF_INET6 AF_NETLINK".into());
        }
    }
    v
}

/// Checks that `p` can go into a unit file as it is: UTF-8, no whitespace, control characters
/// (a newline would add a line to the unit), quotes or the characters systemd expands.
pub fn unit_safe_path(flag: &str, p: &Path) -> Result<()> {
    let s = p
        .to_str()
        .with_context(|| format!("{flag} {}: not UTF-8", p.display()))?;
    if let Some(c) = unit_unsafe(s) {
        bail!("{flag} {s:?}: {c:?} {UNIT_UNSAFE}");
    }
    Ok(())
}

/// Why a character cannot go into a unit.
const UNIT_UNSAFE: &str = "cannot go into a systemd unit (no whitespace, control characters, quotes, '\\', '$', '%', ';' or '`')";

/// Checks one word of a unit's `ExecStart=`: safe as it is, or exactly one of the environment
/// file's variables (`${MINSLIP_GROUP}`), which systemd substitutes as one word.
pub fn unit_safe_word(w: &str) -> Result<()> {
    let variable = w
        .strip_prefix("${")
        .and_then(|v| v.strip_suffix('}'))
        .is_some_and(|v| !v.is_empty() && v.chars().all(|c| c.is_ascii_uppercase() || c == '_'));
    match unit_unsafe(w) {
        Some(c) if !variable => bail!("{w:?}: {c:?} {UNIT_UNSAFE}"),
        _ => Ok(()),
    }
}

/// The first character of `s` that cannot go into a unit file as it is: whitespace, control
/// characters (a newline would add a line to the unit), quotes or what systemd expands.
fn unit_unsafe(s: &str) -> Option<char> {
    s.chars()
        .find(|c| c.is_control() || c.is_whitespace() || "\"'\\$%;`".contains(*c))
}

/// Text of one service unit.
pub fn service_unit(rig: &Rig, index: usize, exe: &Path, env_file: &Path) -> Result<String> {
    let p = &rig.deploy.processes.list[index];
    let sv = &rig.deploy.supervision;
    let mut deps = Vec::new();
    if p.service == ServiceId::HardwareBridge {
        deps.push("Wants=network-online.target".into());
        deps.push("After=network-online.target".into());
    }
    let mut limits = Vec::new();
    if let Some(prio) = rig.deploy.processes.fifo_priority(p.service) {
        // Not CPUSchedulingPolicy: that would run the start-up (loading, opening ports,
        // faulting in locked memory) at the loop's priority, starving the running services
        // on a shared core after a restart. The service takes it when its loop starts.
        limits.push(format!(
            "# SCHED_FIFO {}: taken by the service itself when its loop starts (rig processes.sched)",
            prio
        ));
        limits.push(format!("LimitRTPRIO={}", prio));
    }
    if rig.deploy.processes.lock_memory {
        limits.push("LimitMEMLOCK=infinity".into());
    }
    limits.push("StateDirectory=minslip".into());
    limits.extend(sandbox(if p.service == ServiceId::HardwareBridge {
        Reach::Network
    } else {
        Reach::Local
    }));
    Ok(Unit {
        description: format!("minslip {} (rig {})", p.service, rig.name),
        deps,
        // systemd's own start-rate limit stands in for max_restarts.
        start_limit_burst: sv.max_restarts + 1,
        // The checked rig install wrote (its transport included): the unit parses no TOML.
        exec: ServiceArgs {
            name: p.service,
            rig: None,
            snapshot: Some("${MINSLIP_SNAPSHOT}".into()),
            prefix: "${MINSLIP_GROUP}".into(),
            report_dir: "${MINSLIP_STATE_DIR}".into(),
            transport: None,
            autostart: true,
            probe_window_ticks: None,
            probe_run_ticks: None,
        }
        .unit_line(exe)?,
        restart: match sv.restart {
            Restart::OnFailure => "on-failure",
            Restart::Never => "no",
        },
        restart_sec: format!("{}ms", sv.backoff_ms.round() as u64),
        cpus: p.cpus.clone(),
        limits,
    }
    .render(rig, env_file))
}

/// The zenoh bridge's unit file name.
pub const ZENOH_UNIT: &str = "minslip-zenoh-bridge.service";

/// Checks the zenoh bridge's endpoints (`--zenoh-listen`, `--zenoh-connect`) are endpoints
/// and can go into its unit as they are.
pub fn check_peers(peers: &ZenohConfig) -> Result<()> {
    peers
        .check()
        .map_err(|e| anyhow::anyhow!("--zenoh-{} {e}", e.kind))?;
    for (kind, e) in peers.endpoints() {
        if let Some(c) = unit_unsafe(e) {
            bail!("--zenoh-{kind} '{e}': {c:?} {UNIT_UNSAFE}");
        }
    }
    Ok(())
}

/// Text of the zenoh bridge's unit: after the loop's units, on the CPUs the loop does not use,
/// at the default policy, restarted on failure (it also retries while the group is not up);
/// its peers, authentication and access control in `config` (zenoh's own file).
pub fn zenoh_unit(rig: &Rig, exe: &Path, env_file: &Path, config: &Path) -> Result<String> {
    let loop_units: Vec<String> = rig.group().into_iter().map(unit_name).collect();
    let spare = rig
        .deploy
        .processes
        .spare_cpus(minslip_transport::rt::cpus_online());
    let cpus: Vec<String> = spare.iter().map(|c| c.to_string()).collect();
    let exec = ZenohBridgeArgs {
        target: GroupArgs {
            group: Some("${MINSLIP_GROUP}".into()),
            transport: Some(rig.deploy.control_loop.transport),
        },
        walker: rig.name.clone(),
        zenoh: ZenohArgs {
            zenoh_config: Some(config.to_path_buf()),
            ..ZenohArgs::default()
        },
        cpus: cpus.join(","),
        duration_s: None,
    }
    .unit_line(exe)?;
    Ok(Unit {
        description: format!(
            "minslip zenoh bridge (rig {}): status out, attitude commands in",
            rig.name
        ),
        deps: vec![
            "Wants=network-online.target".into(),
            format!("After=network-online.target {}", loop_units.join(" ")),
        ],
        start_limit_burst: 10,
        exec,
        restart: "on-failure",
        restart_sec: "1s".into(),
        cpus: spare,
        limits: sandbox(Reach::Network),
    }
    .render(rig, env_file))
}

/// Text of `minslip.target` (with the zenoh bridge's unit when `zenoh`).
pub fn target_unit(rig: &Rig, zenoh: bool) -> String {
    let mut units: Vec<String> = rig.group().into_iter().map(unit_name).collect();
    if zenoh {
        units.push(ZENOH_UNIT.into());
    }
    format!(
        "# Written by `minslip install` for rig {}.\n[Unit]\nDescription=minslip onboard process group (rig {})\nWants={}\nAfter={}\n\n[Install]\nWantedBy=multi-user.target\n",
        rig.name,
        rig.name,
        units.join(" "),
        units.join(" ")
    )
}

/// Text of the environment file: the units run `MINSLIP_SNAPSHOT`, the rig checked at install
/// (`MINSLIP_RIG` is its text, for people and tools; editing it changes nothing until
/// `install` runs again).
pub fn env_file(rig: &Rig, rig_file: &Path, snapshot: &Path, group: &str) -> String {
    format!(
        "# minslip onboard group (rig {}); read by every minslip-*.service unit.\n# The units run MINSLIP_SNAPSHOT, the rig as install checked it: after editing\n# MINSLIP_RIG, run `minslip install --force` again.\nMINSLIP_RIG={}\nMINSLIP_SNAPSHOT={}\nMINSLIP_GROUP={group}\nMINSLIP_STATE_DIR=/var/lib/minslip\n",
        rig.name,
        rig_file.display(),
        snapshot.display(),
    )
}

/// `p`, made absolute against the working directory.
pub(crate) fn absolute(p: &Path) -> Result<PathBuf> {
    Ok(if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir()?.join(p)
    })
}

/// `minslip install`.
pub fn main(a: &InstallArgs) -> Result<u8> {
    let rig = Rig::load(&a.rig)?;
    // The name goes into every unit and is the walker's zenoh key.
    minslip_zenoh_bridge::check_walker(&rig.name).map_err(|e| {
        anyhow::anyhow!(
            "{}: name: {e}: it names the units and the walker's zenoh key",
            rig.source.display()
        )
    })?;
    let peers = ZenohConfig {
        listen: a.zenoh_listen.clone(),
        connect: a.zenoh_connect.clone(),
        multicast: a.zenoh_multicast,
        file: a.zenoh_config.clone(),
    };
    check_peers(&peers)?;
    if let Some(f) = &peers.file {
        unit_safe_path("--zenoh-config", f)?;
    }
    let text = rig.text()?;
    let root = absolute(&a.prefix)?;
    let exe = match &a.exe {
        Some(e) => absolute(e)?,
        None => std::env::current_exe().context("locating the minslip executable")?,
    };
    if !exe.is_file() {
        bail!("--exe {}: no such file", exe.display());
    }
    unit_safe_path("--exe", &exe)?;
    unit_safe_path("--prefix", &root)?;
    let etc = root.join("etc/minslip");
    let units_dir = root.join("lib/systemd/system");
    let group = cleanup::onboard_prefix(crate::run::PREFIX_TAG);
    let rig_file = etc.join("rig.toml");
    let snapshot = etc.join(minslip_rig::snapshot::FILE_NAME);
    let env = etc.join("minslip.env");
    // Every file with its bytes first: all are checked before any is written, so a refused
    // install (a file of a previous one, without --force) writes nothing.
    let mut files: Vec<(PathBuf, Vec<u8>)> = vec![
        (rig_file.clone(), text.into_bytes()),
        (snapshot.clone(), rig.to_snapshot()?),
        (
            env.clone(),
            env_file(&rig, &rig_file, &snapshot, &group).into_bytes(),
        ),
    ];
    let mut units = Vec::new();
    for (i, id) in rig.group().into_iter().enumerate() {
        let p = units_dir.join(unit_name(id));
        files.push((p.clone(), service_unit(&rig, i, &exe, &env)?.into_bytes()));
        units.push(p.display().to_string());
    }
    let zenoh = (peers.wanted() || peers.file.is_some())
        .then(|| zenoh_files(&peers, &etc))
        .transpose()?;
    if let Some(z) = &zenoh {
        let p = units_dir.join(ZENOH_UNIT);
        files.push((
            p.clone(),
            zenoh_unit(&rig, &exe, &env, &z.config)?.into_bytes(),
        ));
        units.push(p.display().to_string());
    }
    let target = units_dir.join("minslip.target");
    files.push((
        target.clone(),
        target_unit(&rig, zenoh.is_some()).into_bytes(),
    ));
    units.push(target.display().to_string());
    let mut rules = Rules::force(a.force).input(&a.rig).input(&exe);
    if let Some(f) = &peers.file {
        rules = rules.input(f);
    }
    let iox2 = crate::run::files::iceoryx2_config_path(&etc);
    let zenoh_config = zenoh.as_ref().map(|z| &z.config);
    for p in files
        .iter()
        .map(|(p, _)| p)
        .chain([&iox2])
        .chain(zenoh_config)
    {
        rules.check(p)?;
    }
    for d in [&etc, &units_dir] {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    for (p, t) in &files {
        rules.write(p, t)?;
    }
    let iox2 = crate::run::files::write_iceoryx2_config(&etc, &group, &rules)?;
    let mut r = Installed {
        rig: rig.name.clone(),
        group,
        units,
        env_file: env.display().to_string(),
        rig_file: rig_file.display().to_string(),
        rig_snapshot: snapshot.display().to_string(),
        iceoryx2_config: iox2.display().to_string(),
        zenoh_config: None,
        zenoh_users_file: None,
        zenoh_users: Vec::new(),
        zenoh_warning: None,
    };
    if let Some(z) = zenoh {
        z.write(&rules, &mut r)?;
    }
    crate::output::emit(a.json, &r, |out, r| {
        writeln!(out, "minslip install: rig {} as group {}", r.rig, r.group)?;
        for u in &r.units {
            writeln!(out, "  {u}")?;
        }
        writeln!(
            out,
            "  {}\n  {}\n  {}\n  {}",
            r.env_file, r.rig_file, r.rig_snapshot, r.iceoryx2_config
        )?;
        if let Some(c) = &r.zenoh_config {
            writeln!(out, "  {c}")?;
        }
        if let Some(u) = &r.zenoh_users_file {
            if r.zenoh_users.is_empty() {
                writeln!(
                    out,
                    "  {u} (kept: its users and passwords are as they were)"
                )?;
            } else {
                writeln!(
                    out,
                    "  {u} (root-only; written once: note the passwords now)"
                )?;
                for z in &r.zenoh_users {
                    writeln!(out, "    zenoh user {:<7} password {}", z.user, z.password)?;
                }
            }
        }
        if let Some(w) = &r.zenoh_warning {
            writeln!(out, "warning: zenoh {w}")?;
        }
        writeln!(
            out,
            "enable: systemctl daemon-reload && systemctl enable --now minslip.target (units in {})",
            units_dir.display()
        )?;
        Ok(())
    })?;
    Ok(0)
}

mod bridge_files;
#[cfg(test)]
mod tests;
use bridge_files::zenoh_files;
