//! One way to start a child: each kind of child the launcher starts (`service`, `foxglove`,
//! `zenoh-bridge`, `wake-probe`, `payload-peer`) has one typed argument struct, the one its
//! subcommand parses, and [`ChildArgs::to_args`] turns it back into the command line that
//! parses to the same struct (tested for every kind). Spawning, the onboard units, the live
//! view, the wake-up probe and the payload peers all go through it; no command line is spelled
//! by hand.

use crate::cli::{
    FoxgloveArgs, FoxgloveLimitArgs, GroupArgs, PayloadPeerArgs, ServiceArgs, WakeProbeArgs,
    ZenohArgs, ZenohBridgeArgs,
};
use minslip_names::Named;
use std::ffi::{OsStr, OsString};
use std::path::Path;
use std::process::Command;

/// A command line being built, flag by flag.
#[derive(Debug, Default)]
pub struct Argv(Vec<OsString>);

impl Argv {
    /// `--name value`.
    pub fn flag(&mut self, name: &str, value: impl AsRef<OsStr>) -> &mut Self {
        self.0.push(name.into());
        self.0.push(value.as_ref().to_os_string());
        self
    }

    /// `--name value` when there is a value.
    pub fn opt<T: ToString>(&mut self, name: &str, value: Option<T>) -> &mut Self {
        if let Some(v) = value {
            self.flag(name, v.to_string());
        }
        self
    }

    /// `--name v` for each value.
    pub fn each<T: AsRef<OsStr>>(&mut self, name: &str, values: &[T]) -> &mut Self {
        for v in values {
            self.flag(name, v);
        }
        self
    }

    /// `--name` when `on`.
    pub fn switch(&mut self, name: &str, on: bool) -> &mut Self {
        if on {
            self.0.push(name.into());
        }
        self
    }

    /// A positional argument.
    pub fn arg(&mut self, value: impl AsRef<OsStr>) -> &mut Self {
        self.0.push(value.as_ref().to_os_string());
        self
    }
}

/// The arguments of one kind of child.
pub trait ChildArgs {
    /// Its subcommand.
    const SUBCOMMAND: &'static str;

    /// Its flags, in the form its subcommand parses.
    fn push(&self, a: &mut Argv);

    /// The subcommand and its flags.
    fn to_args(&self) -> Vec<OsString> {
        let mut a = Argv::default();
        a.arg(Self::SUBCOMMAND);
        self.push(&mut a);
        a.0
    }

    /// The command that runs it from `exe`, stopped when the launcher dies.
    fn command(&self, exe: &Path) -> Command {
        let mut cmd = Command::new(exe);
        cmd.args(self.to_args());
        crate::group::spawn::stop_with_launcher(&mut cmd);
        cmd
    }

    /// Its line in a systemd unit's `ExecStart=`: `exe` and the arguments, each checked to be
    /// safe there unquoted (the unit's `${VAR}`s are passed through to systemd).
    fn unit_line(&self, exe: &Path) -> anyhow::Result<String> {
        let mut words = vec![exe.display().to_string()];
        for a in self.to_args() {
            let a = a
                .into_string()
                .map_err(|a| anyhow::anyhow!("{a:?} is not UTF-8 and cannot go into a unit"))?;
            crate::onboard::install::unit_safe_word(&a)?;
            words.push(a);
        }
        Ok(words.join(" "))
    }
}

impl GroupArgs {
    fn push(&self, a: &mut Argv) {
        a.opt("--group", self.group.as_deref())
            .opt("--transport", self.transport);
    }
}

impl ZenohArgs {
    fn push(&self, a: &mut Argv) {
        a.each("--listen", &self.listen)
            .each("--connect", &self.connect)
            .switch("--multicast", self.multicast)
            .opt(
                "--zenoh-config",
                self.zenoh_config.as_ref().map(|p| p.display()),
            );
    }
}

impl FoxgloveLimitArgs {
    /// The flags that carry these limits to the view.
    pub fn push(&self, a: &mut Argv) {
        a.opt("--foxglove-max-clients", self.foxglove_max_clients)
            .opt(
                "--foxglove-client-buffer-mb",
                self.foxglove_client_buffer_mb,
            )
            .opt(
                "--foxglove-handshake-timeout-s",
                self.foxglove_handshake_timeout_s,
            )
            .opt("--foxglove-idle-timeout-s", self.foxglove_idle_timeout_s)
            .each("--foxglove-allow-origin", &self.foxglove_allow_origin)
            .switch("--foxglove-commands", self.foxglove_commands);
    }
}

impl ChildArgs for ServiceArgs {
    const SUBCOMMAND: &'static str = "service";
    fn push(&self, a: &mut Argv) {
        a.arg(self.name.name());
        if let Some(r) = &self.rig {
            a.flag("--rig", r);
        }
        if let Some(s) = &self.snapshot {
            a.flag("--snapshot", s);
        }
        a.flag("--prefix", &self.prefix)
            .flag("--report-dir", &self.report_dir)
            .opt("--transport", self.transport)
            .switch("--autostart", self.autostart)
            .opt("--probe-window-ticks", self.probe_window_ticks)
            .opt("--probe-run-ticks", self.probe_run_ticks);
    }
}

impl ChildArgs for FoxgloveArgs {
    const SUBCOMMAND: &'static str = "foxglove";
    fn push(&self, a: &mut Argv) {
        self.target.push(a);
        if let Some(r) = &self.rig {
            a.flag("--rig", r);
        }
        if let Some(s) = &self.snapshot {
            a.flag("--snapshot", s);
        }
        a.flag("--listen", &self.listen)
            .flag("--cpus", &self.cpus)
            .opt("--duration-s", self.duration_s);
        self.limits.push(a);
    }
}

impl ChildArgs for ZenohBridgeArgs {
    const SUBCOMMAND: &'static str = "zenoh-bridge";
    fn push(&self, a: &mut Argv) {
        self.target.push(a);
        a.flag("--walker", &self.walker);
        self.zenoh.push(a);
        // `--cpus=` so that an empty list stays one word.
        a.arg(format!("--cpus={}", self.cpus))
            .opt("--duration-s", self.duration_s);
    }
}

impl ChildArgs for WakeProbeArgs {
    const SUBCOMMAND: &'static str = "wake-probe";
    fn push(&self, a: &mut Argv) {
        a.flag("--ping-fd", self.ping_fd.to_string())
            .flag("--pong-fd", self.pong_fd.to_string())
            .opt("--cpu", self.cpu)
            .opt("--priority", self.priority);
    }
}

impl ChildArgs for PayloadPeerArgs {
    const SUBCOMMAND: &'static str = "payload-peer";
    fn push(&self, a: &mut Argv) {
        a.flag("--role", self.role.name())
            .flag("--transport", self.transport.name())
            .flag("--bytes", self.bytes.to_string())
            .flag("--name", &self.name)
            .flag("--port", self.port.to_string())
            .flag("--cpu", self.cpu.to_string())
            .flag("--priority", self.priority.to_string())
            .flag("--rate-hz", self.rate_hz.to_string())
            .flag("--samples", self.samples.to_string());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::{Cli, Command as Sub, PeerRole, PeerTransport};
    use clap::Parser;
    use minslip_messages::ServiceId;
    use minslip_rig::TransportKind;
    use std::path::PathBuf;

    fn parsed<A: ChildArgs>(a: &A) -> Option<Sub> {
        let mut argv = vec![OsString::from("minslip")];
        argv.extend(a.to_args());
        match Cli::try_parse_from(argv) {
            Ok(c) => c.command,
            Err(e) => panic!("{e}"),
        }
    }

    #[test]
    fn every_child_parses_back_to_what_it_was_started_with() {
        for (rig, snapshot, transport, autostart) in [
            (
                Some(PathBuf::from("/etc/minslip/rig.toml")),
                None,
                None,
                true,
            ),
            (
                None,
                Some(PathBuf::from("/tmp/run 1/rig.snapshot")),
                Some(TransportKind::Uds),
                false,
            ),
        ] {
            for &name in ServiceId::ALL.iter() {
                let a = ServiceArgs {
                    name,
                    rig: rig.clone(),
                    snapshot: snapshot.clone(),
                    prefix: "minslip_r_1_2_".into(),
                    report_dir: PathBuf::from("/tmp/run 1"),
                    transport,
                    autostart,
                    probe_window_ticks: (!autostart).then_some(1000),
                    probe_run_ticks: (!autostart).then_some(60_000),
                };
                match parsed(&a) {
                    Some(Sub::Service(b)) => assert_eq!(b, a),
                    other => panic!("{other:?}"),
                }
            }
        }
        let f = FoxgloveArgs {
            target: GroupArgs {
                group: Some("minslip_r_1_2_".into()),
                transport: Some(TransportKind::Iceoryx2Socket),
            },
            rig: None,
            snapshot: Some(PathBuf::from("/tmp/r/rig.snapshot")),
            listen: "127.0.0.1:0".into(),
            cpus: "0,2".into(),
            duration_s: Some(2.5),
            limits: FoxgloveLimitArgs {
                foxglove_max_clients: Some(3),
                foxglove_client_buffer_mb: Some(0.5),
                foxglove_handshake_timeout_s: None,
                foxglove_idle_timeout_s: Some(4.0),
                foxglove_allow_origin: vec!["https://app.foxglove.dev".into()],
                foxglove_commands: true,
            },
        };
        match parsed(&f) {
            Some(Sub::Foxglove(b)) => assert_eq!(b, f),
            other => panic!("{other:?}"),
        }
        let z = ZenohBridgeArgs {
            target: GroupArgs::default(),
            walker: "dante".into(),
            zenoh: ZenohArgs {
                listen: vec!["tls/0.0.0.0:7447".into()],
                connect: vec![],
                multicast: true,
                zenoh_config: Some(PathBuf::from("/etc/minslip/zenoh.json5")),
            },
            cpus: String::new(),
            duration_s: None,
        };
        match parsed(&z) {
            Some(Sub::ZenohBridge(b)) => assert_eq!(b, z),
            other => panic!("{other:?}"),
        }
        let w = WakeProbeArgs {
            ping_fd: 7,
            pong_fd: 8,
            cpu: Some(1),
            priority: None,
        };
        match parsed(&w) {
            Some(Sub::WakeProbe(b)) => assert_eq!(b, w),
            other => panic!("{other:?}"),
        }
        let p = PayloadPeerArgs {
            role: PeerRole::Sub,
            transport: PeerTransport::ZenohShm,
            bytes: 4096,
            name: "minslip_pl_1".into(),
            port: 17447,
            cpu: 1,
            priority: 80,
            rate_hz: 250.0,
            samples: 500,
        };
        match parsed(&p) {
            Some(Sub::PayloadPeer(b)) => assert_eq!(b, p),
            other => panic!("{other:?}"),
        }
    }
}
