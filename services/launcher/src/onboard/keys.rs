//! `minslip zenoh-keys`: a CA and certificates for zenoh's mutual TLS between the walker and
//! its ground stations, and the zenoh configurations that use them: the walker's
//! (`walker.json5`, for `zenoh-bridge` or `install --zenoh-config`) lets every station of the
//! CA read its state and only the `--ground` ones command it; each station's (`<name>.json5`,
//! for `ground --zenoh-config`) connects to the walker's first `--host`.

use crate::cli::ZenohKeysArgs;
use anyhow::{Context, Result, bail};
use minslip_outfile::Rules;
use minslip_zenoh_bridge::security;
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;

/// What `zenoh-keys` wrote (`--json`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Keys {
    /// Where.
    pub dir: String,
    /// The walker's zenoh configuration.
    pub walker_config: String,
    /// Each station: its name, its configuration, whether it may command.
    pub stations: Vec<Station>,
    /// Every file written.
    pub files: Vec<String>,
}

/// One station's files.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Station {
    /// Its name (its certificate's common name).
    pub name: String,
    /// Its zenoh configuration.
    pub config: String,
    /// Whether the walker takes its commands.
    pub may_command: bool,
}

/// Checks `name` can be a certificate's common name and a file's stem.
fn check_name(flag: &str, name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.'))
        && !name.starts_with('.')
        && !matches!(name, "ca" | "walker");
    if !ok {
        bail!(
            "{flag} {name:?}: a station's name is 1 to 64 ASCII letters, digits, '-', '_' or '.' (not 'ca' or 'walker')"
        );
    }
    Ok(())
}

/// `minslip zenoh-keys`.
pub fn main(a: &ZenohKeysArgs) -> Result<u8> {
    let listen = minslip_zenoh_bridge::ZenohConfig {
        listen: vec![a.listen.clone()],
        ..Default::default()
    };
    listen
        .check()
        .map_err(|e| anyhow::anyhow!("--listen {e}"))?;
    let Some(port) = a
        .listen
        .strip_prefix("tls/")
        .and_then(|rest| rest.rsplit_once(':'))
        .map(|(_, p)| p)
    else {
        bail!(
            "--listen '{}': expected a TLS endpoint, tls/HOST:PORT",
            a.listen
        );
    };
    let grounds = if a.ground.is_empty() {
        vec![security::GROUND_USER.to_string()]
    } else {
        a.ground.clone()
    };
    for g in &grounds {
        check_name("--ground", g)?;
    }
    for v in &a.viewer {
        check_name("--viewer", v)?;
        if grounds.contains(v) {
            bail!("--viewer {v:?}: also a --ground");
        }
    }
    let mut hosts = a.host.clone();
    for local in ["localhost", "127.0.0.1"] {
        if !hosts.iter().any(|h| h == local) {
            hosts.push(local.to_string());
        }
    }
    let dir = super::install::absolute(&a.out)?;
    let connect = vec![format!("tls/{}:{port}", hosts[0])];
    let stations: Vec<String> = grounds.iter().chain(&a.viewer).cloned().collect();
    let pems = security::make_keys(&hosts, &stations).context("making the certificates")?;
    let mut files: Vec<(PathBuf, String, u32)> = Vec::new();
    for p in &pems {
        files.push((dir.join(format!("{}.crt", p.name)), p.cert.clone(), 0o644));
        files.push((dir.join(format!("{}.key", p.name)), p.key.clone(), 0o600));
    }
    let walker_config = dir.join("walker.json5");
    files.push((
        walker_config.clone(),
        security::tls_walker_config(std::slice::from_ref(&a.listen), &dir, &grounds),
        0o644,
    ));
    let mut out = Vec::new();
    for s in &stations {
        let config = dir.join(format!("{s}.json5"));
        files.push((
            config.clone(),
            security::tls_ground_config(&connect, &dir, s),
            0o644,
        ));
        out.push(Station {
            name: s.clone(),
            config: config.display().to_string(),
            may_command: grounds.contains(s),
        });
    }
    // All checked before any is written: a refused run writes nothing.
    let rules = Rules::force(a.force);
    for (p, _, _) in &files {
        rules.check(p)?;
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    for (p, text, mode) in &files {
        rules.clone().mode(*mode).write(p, text.as_bytes())?;
    }
    let r = Keys {
        dir: dir.display().to_string(),
        walker_config: walker_config.display().to_string(),
        stations: out,
        files: files
            .iter()
            .map(|(p, _, _)| p.display().to_string())
            .collect(),
    };
    crate::output::emit(a.json, &r, |w, r| {
        writeln!(w, "minslip zenoh-keys: CA and certificates in {}", r.dir)?;
        writeln!(
            w,
            "  walker: zenoh-bridge --zenoh-config {} (or install --zenoh-config)",
            r.walker_config
        )?;
        for s in &r.stations {
            writeln!(
                w,
                "  station {} ({}): ground --zenoh-config {} with {}.crt, {}.key and ca.crt",
                s.name,
                if s.may_command {
                    "commands"
                } else {
                    "reads only"
                },
                s.config,
                s.name,
                s.name
            )?;
        }
        writeln!(
            w,
            "copy each station's configuration, certificate, key and ca.crt to it, with the paths in its configuration"
        )?;
        Ok(())
    })?;
    Ok(0)
}
