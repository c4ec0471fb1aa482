//! `minslip foxglove`: a running group, live in Foxglove. A side process like the zenoh
//! bridge: it attaches to the group with listener-less subscribers (nothing in the loop waits
//! for it or wakes it), runs on CPUs the loop does not use, and serves Foxglove's WebSocket
//! protocol with the channels of `minslip log --mcap` ([`minslip_foxglove_bridge::live`]).
//! `minslip run --foxglove ADDR` starts it with the run ([`spawn`]).

use super::ground::{cpu_list, say, stop_after, wait_for_group};
use crate::child::ChildArgs;
use crate::cli::{FoxgloveArgs, FoxgloveLimitArgs, GroupArgs};
use crate::on_transport;
use anyhow::{Context, Result, anyhow, bail};
use minslip_foxglove_bridge::live::{self, ClientLimits, LiveStats};
use minslip_outfile::Rules;
use minslip_rig::{Rig, TransportKind};
use minslip_transport::Connect;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// What the view did (`minslip foxglove` prints it as JSON; `run --foxglove` reports it as
/// `foxglove`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct ViewReport {
    /// The WebSocket URL it served on.
    pub url: String,
    /// Most clients connected at once.
    pub clients_max: usize,
    /// Messages sent per channel.
    pub messages: BTreeMap<String, u64>,
    /// Connections refused for the client cap (`--foxglove-max-clients`).
    pub clients_refused: u64,
    /// `accept` calls that failed (file descriptors exhausted, ...); the view went on.
    pub accept_errors: u64,
    /// Connections closed for an unfinished handshake.
    pub handshake_timeouts: u64,
    /// Handshakes refused for their `Origin` (a web page not allowed by
    /// `--foxglove-allow-origin`).
    pub origins_refused: u64,
    /// Clients closed for silence.
    pub idle_timeouts: u64,
    /// Messages dropped for clients that read slower than the view sent.
    pub dropped_messages: u64,
    /// Their bytes.
    pub dropped_bytes: u64,
    /// Clients' attitude commands sent to the walker (`--foxglove-commands`).
    pub commands_in: u64,
    /// Clients' attitude commands refused, each answered with the reason.
    pub commands_refused: u64,
    /// Connections between the view and a publisher of the group that could not be made:
    /// what they carried was not shown.
    #[serde(default)]
    pub failed_connections: u64,
    /// Each client connected at the end: `{addr, queued_bytes, dropped_messages,
    /// dropped_bytes}`.
    pub clients: Vec<ClientReport>,
}

/// One client of the view at its end.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct ClientReport {
    /// Its address.
    pub addr: String,
    /// Bytes queued for it.
    pub queued_bytes: usize,
    /// Messages dropped for it.
    pub dropped_messages: u64,
    /// Their bytes.
    pub dropped_bytes: u64,
}

impl ViewReport {
    fn of(url: String, st: LiveStats) -> Self {
        let s = &st.server;
        Self {
            url,
            clients_max: st.clients_max,
            clients_refused: s.clients_refused,
            accept_errors: s.accept_errors,
            handshake_timeouts: s.handshake_timeouts,
            origins_refused: s.origins_refused,
            idle_timeouts: s.idle_timeouts,
            dropped_messages: s.dropped_messages,
            dropped_bytes: s.dropped_bytes,
            commands_in: st.commands_in,
            commands_refused: st.commands_refused,
            failed_connections: st.failed_connections,
            clients: s
                .per_client
                .iter()
                .map(|c| ClientReport {
                    addr: c.addr.to_string(),
                    queued_bytes: c.queued_bytes,
                    dropped_messages: c.dropped_messages,
                    dropped_bytes: c.dropped_bytes,
                })
                .collect(),
            messages: st.messages,
        }
    }
}

/// The limits `a` sets, each checked (the defaults of [`ClientLimits`] for those not given).
pub fn limits(a: &FoxgloveLimitArgs) -> Result<ClientLimits> {
    let d = ClientLimits::default();
    let secs = |flag: &str, v: Option<f64>, default: Duration| -> Result<Duration> {
        match v {
            None => Ok(default),
            Some(s) if s.is_finite() && s > 0.0 && s <= 86_400.0 => Ok(Duration::from_secs_f64(s)),
            Some(s) => bail!("{flag} {s}: must be a number of seconds in (0, 86400]"),
        }
    };
    let budget_bytes = match a.foxglove_client_buffer_mb {
        None => d.budget_bytes,
        Some(mb) if mb.is_finite() && (0.1..=4096.0).contains(&mb) => (mb * 1e6) as usize,
        Some(mb) => {
            bail!("--foxglove-client-buffer-mb {mb}: must be a number of megabytes in [0.1, 4096]")
        }
    };
    let max_clients = match a.foxglove_max_clients {
        None => d.max_clients,
        Some(n) if (1..=1024).contains(&n) => n,
        Some(n) => bail!("--foxglove-max-clients {n}: must be in 1..=1024"),
    };
    Ok(ClientLimits {
        budget_bytes,
        max_clients,
        handshake_timeout: secs(
            "--foxglove-handshake-timeout-s",
            a.foxglove_handshake_timeout_s,
            d.handshake_timeout,
        )?,
        idle_timeout: secs(
            "--foxglove-idle-timeout-s",
            a.foxglove_idle_timeout_s,
            d.idle_timeout,
        )?,
        allowed_origins: a
            .foxglove_allow_origin
            .iter()
            .map(|o| check_origin(o).map(|()| o.clone()))
            .collect::<Result<_>>()?,
        commands: a.foxglove_commands,
    })
}

/// Refuses clients' commands on a view that serves more than this machine (`flag listen`,
/// host `host`): the view has no TLS or authentication, so anyone who reached it could
/// move the walker.
pub fn check_commands(flag: &str, listen: &str, host: &str, commands: bool) -> Result<()> {
    if commands && listen_warning(flag, listen, host).is_some() {
        bail!(
            "--foxglove-commands with {flag} {listen}: commands are taken on a loopback address only (the view has no TLS or authentication); serve 127.0.0.1 and reach it through an SSH tunnel"
        );
    }
    Ok(())
}

/// Checks `o` is an origin as a browser sends it: `scheme://host[:port]`, nothing after.
fn check_origin(o: &str) -> Result<()> {
    let rest = o
        .strip_prefix("https://")
        .or_else(|| o.strip_prefix("http://"))
        .ok_or_else(|| {
            anyhow!(
                "--foxglove-allow-origin '{o}': expected http://HOST[:PORT] or https://HOST[:PORT]"
            )
        })?;
    if rest.is_empty() || rest.contains(['/', '?', '#', ' ']) {
        bail!("--foxglove-allow-origin '{o}': an origin is scheme://host[:port], with no path");
    }
    Ok(())
}

/// `HOST:PORT` of flag `name`, checked.
pub fn parse_listen(name: &str, flag: &str) -> Result<(String, u16)> {
    let (host, port) = flag
        .rsplit_once(':')
        .ok_or_else(|| anyhow!("{name} '{flag}': expected HOST:PORT, e.g. 127.0.0.1:8765"))?;
    let port: u16 = port
        .parse()
        .map_err(|_| anyhow!("{name} '{flag}': port '{port}' is not a number in 0..=65535"))?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host.is_empty() {
        bail!("{name} '{flag}': no host (use 127.0.0.1, or 0.0.0.0 to serve the network)");
    }
    Ok((host.to_string(), port))
}

/// What serving on `host` exposes, when it is not this machine only: the view has no TLS or
/// authentication, so anyone who reaches it sees the walker's every sample.
pub fn listen_warning(flag: &str, listen: &str, host: &str) -> Option<String> {
    let local = host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback());
    (!local).then(|| {
        format!(
            "{flag} {listen}: the live view has no TLS or authentication: anyone who reaches {host} sees the walker's data (an SSH tunnel to 127.0.0.1 keeps it private)"
        )
    })
}

/// `minslip foxglove`.
pub fn main(a: &FoxgloveArgs) -> Result<u8> {
    let (host, port) = parse_listen("--listen", &a.listen)?;
    check_commands("--listen", &a.listen, &host, a.limits.foxglove_commands)?;
    if let Some(w) = listen_warning("--listen", &a.listen, &host) {
        say("foxglove", format_args!("warning: {w}"));
    }
    let cpus = cpu_list(&a.cpus)?;
    let limits = limits(&a.limits)?;
    let rig = match (&a.snapshot, &a.rig) {
        (Some(s), _) => Rig::load_snapshot(s)?,
        (None, Some(p)) => Rig::load(p)?,
        (None, None) => Rig::default_rig()?,
    };
    let kind = a.target.transport();
    let stop = stop_after(a.duration_s)?;
    if !cpus.is_empty() {
        for w in minslip_node::apply_placement(&cpus, None, None).warnings {
            say("foxglove", format_args!("warning: {w}"));
        }
    }
    let group = wait_for_group("foxglove", a.target.group.as_deref(), &stop)?;
    let g = minslip_foxglove_bridge::scene::Body::of(&rig);
    let st = on_transport!(kind, view_on(&group, g, &host, port, limits, &stop))?;
    let r = ViewReport::of(url(&host, st.port), st);
    crate::output::write_json(&mut std::io::stdout().lock(), &r)?;
    Ok(0)
}

fn url(host: &str, port: u16) -> String {
    if host.contains(':') {
        format!("ws://[{host}]:{port}")
    } else {
        format!("ws://{host}:{port}")
    }
}

fn view_on<T: Connect>(
    group: &str,
    g: minslip_foxglove_bridge::scene::Body,
    host: &str,
    port: u16,
    limits: ClientLimits,
    stop: &AtomicBool,
) -> Result<LiveStats> {
    let t = T::connect("minslip-foxglove", group)
        .with_context(|| format!("attaching to group {group}"))?;
    let on_start = |p: u16| {
        say(
            "foxglove",
            format_args!(
                "group {group} on {} (Foxglove: Open connection > Foxglove WebSocket)",
                url(host, p)
            ),
        );
    };
    live::serve(&t, g, host, port, limits, stop, on_start)
        .with_context(|| format!("serving Foxglove on {host}:{port}"))
}

/// The view a run started (`run --foxglove`).
#[derive(Debug)]
pub struct Spawned {
    child: std::process::Child,
    out: std::path::PathBuf,
}

/// The files a run's view writes into its report directory `dir`: its JSON report, its log.
pub fn view_files(dir: &Path) -> [std::path::PathBuf; 2] {
    [
        dir.join("logs").join("foxglove.json"),
        dir.join("logs").join("foxglove.log"),
    ]
}

/// Starts `minslip foxglove` for group `prefix` on `cpus`, showing the rig of `snapshot`,
/// its output in `dir/logs` (created under `rules`).
pub fn spawn(
    listen: &str,
    prefix: &str,
    transport: TransportKind,
    snapshot: &Path,
    cpus: &[usize],
    dir: &Path,
    rules: &Rules,
    limits: &FoxgloveLimitArgs,
) -> Result<Spawned> {
    let exe = std::env::current_exe().context("finding the minslip executable")?;
    let [out, err] = view_files(dir);
    let cpus: Vec<String> = cpus.iter().map(|c| c.to_string()).collect();
    let child = FoxgloveArgs {
        target: GroupArgs {
            group: Some(prefix.to_string()),
            transport: Some(transport),
        },
        rig: None,
        snapshot: Some(snapshot.to_path_buf()),
        listen: listen.to_string(),
        cpus: cpus.join(","),
        duration_s: None,
        limits: limits.clone(),
    }
    .command(&exe)
    .stdout(rules.stream(&out)?)
    .stderr(rules.stream(&err)?)
    .spawn()
    .context("starting `minslip foxglove`")?;
    Ok(Spawned { child, out })
}

impl Spawned {
    /// Stops the view (SIGTERM) and reads what it did.
    pub fn stop(mut self) -> Result<ViewReport> {
        // SAFETY: a signal to our own child, by its pid.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let st = self
            .child
            .wait()
            .context("waiting for `minslip foxglove`")?;
        let log = self.out.with_file_name("foxglove.log");
        if !st.success() {
            bail!(
                "`minslip foxglove` failed ({st}): {}",
                crate::group::spawn::log_tail(&log)
            );
        }
        let text = std::fs::read_to_string(&self.out)
            .with_context(|| format!("reading {}", self.out.display()))?;
        serde_json::from_str(&text).with_context(|| {
            format!(
                "`minslip foxglove` left no report in {}; its log: {}",
                self.out.display(),
                crate::group::spawn::log_tail(&log)
            )
        })
    }
}

/// Whether the view could listen on `listen` (checked before a run starts, so a busy port
/// is said at once, not after the run).
pub fn check_listen(flag: &str, listen: &str) -> Result<()> {
    let (host, port) = parse_listen(flag, listen)?;
    std::net::TcpListener::bind((host.as_str(), port))
        .map(drop)
        .with_context(|| format!("{flag} {listen}: cannot listen there"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_limits_are_checked_and_passed_on_whole() {
        let a = FoxgloveLimitArgs {
            foxglove_max_clients: Some(3),
            foxglove_client_buffer_mb: Some(2.5),
            foxglove_handshake_timeout_s: None,
            foxglove_idle_timeout_s: Some(4.0),
            foxglove_allow_origin: vec!["https://app.foxglove.dev".into()],
            foxglove_commands: true,
        };
        let l = limits(&a).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(l.allowed_origins, a.foxglove_allow_origin);
        assert!(l.commands);
        // Commands on a view others reach are refused, naming the flag and the address.
        let e = check_commands("--listen", "0.0.0.0:8765", "0.0.0.0", true)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            e.contains("--foxglove-commands with --listen 0.0.0.0:8765"),
            "{e}"
        );
        assert!(check_commands("--listen", "127.0.0.1:8765", "127.0.0.1", true).is_ok());
        assert!(check_commands("--listen", "0.0.0.0:8765", "0.0.0.0", false).is_ok());
        assert_eq!(
            (
                l.max_clients,
                l.budget_bytes,
                l.handshake_timeout,
                l.idle_timeout
            ),
            (
                3,
                2_500_000,
                ClientLimits::default().handshake_timeout,
                Duration::from_secs(4)
            )
        );
        for (bad, flag) in [
            (
                FoxgloveLimitArgs {
                    foxglove_max_clients: Some(0),
                    ..Default::default()
                },
                "--foxglove-max-clients 0",
            ),
            (
                FoxgloveLimitArgs {
                    foxglove_client_buffer_mb: Some(-1.0),
                    ..Default::default()
                },
                "--foxglove-client-buffer-mb -1",
            ),
            (
                FoxgloveLimitArgs {
                    foxglove_idle_timeout_s: Some(f64::NAN),
                    ..Default::default()
                },
                "--foxglove-idle-timeout-s NaN",
            ),
            (
                FoxgloveLimitArgs {
                    foxglove_allow_origin: vec!["https://app.foxglove.dev/studio".into()],
                    ..Default::default()
                },
                "--foxglove-allow-origin 'https://app.foxglove.dev/studio'",
            ),
            (
                FoxgloveLimitArgs {
                    foxglove_allow_origin: vec!["app.foxglove.dev".into()],
                    ..Default::default()
                },
                "--foxglove-allow-origin 'app.foxglove.dev'",
            ),
        ] {
            let e = limits(&bad)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(e.starts_with(flag), "{e}");
        }
    }

    #[test]
    fn listen_addresses_are_checked() {
        let ok = |f: &str, h: &str, p: u16| {
            let (host, port) = parse_listen("--listen", f).map_err(|e| e.to_string())?;
            if (host.as_str(), port) == (h, p) {
                Ok(())
            } else {
                Err(format!("{f}: got {host}:{port}"))
            }
        };
        assert_eq!(ok("127.0.0.1:8765", "127.0.0.1", 8765), Ok(()));
        assert_eq!(ok("0.0.0.0:0", "0.0.0.0", 0), Ok(()));
        assert_eq!(ok("[::1]:9000", "::1", 9000), Ok(()));
        for bad in ["8765", "host:", ":8765", "127.0.0.1:70000", "127.0.0.1:x"] {
            let e = parse_listen("--listen", bad).err().map(|e| e.to_string());
            assert!(
                e.as_deref().is_some_and(|e| e.contains(bad)),
                "{bad}: {e:?}"
            );
        }
        assert_eq!(url("::1", 1), "ws://[::1]:1");
        // Serving beyond this machine is said; on it, not.
        assert!(listen_warning("--listen", "0.0.0.0:8765", "0.0.0.0").is_some());
        assert!(listen_warning("--listen", "10.1.2.3:1", "10.1.2.3").is_some());
        for local in ["127.0.0.1", "::1", "localhost"] {
            assert!(listen_warning("--listen", "x", local).is_none(), "{local}");
        }
    }
}
