//! Who may reach the walker over zenoh, and who may command it: zenoh's own authentication
//! (user and password, TLS and mTLS) and access control, configured in zenoh's own file format
//! (`--zenoh-config FILE`, json5), and the configuration `minslip install` writes by default.
//!
//! The default (see [`walker_config`]): every peer must authenticate with a user and password
//! of the dictionary file; any of them may read the walker's state (status, loop, foot
//! estimates, replies, its liveliness token); only the users named `ground` in it may put or
//! query on the walker's command key. A peer that is not allowed has its command dropped by
//! zenoh itself: it never reaches the bridge, nor the loop.

use crate::{BridgeError, ROOT, ZenohConfig, z};
use std::path::Path;

/// The user the default configuration lets command the walker.
pub const GROUND_USER: &str = "ground";

/// A read-only user of the default configuration (a viewer, a logger).
pub const VIEWER_USER: &str = "viewer";

/// The user the walker itself authenticates as, when it connects to a peer.
pub const WALKER_USER: &str = "walker";

/// The zenoh configuration of session settings `c`: the file it names (zenoh's own schema),
/// else a peer with no endpoints; the flags' endpoints then replace the file's (`--listen`,
/// `--connect`), and multicast scouting is on only with `--multicast` (or as the file says).
pub fn session_config(c: &ZenohConfig) -> Result<zenoh::Config, BridgeError> {
    let mut cfg = match &c.file {
        Some(path) => zenoh::Config::from_file(path).map_err(|e| {
            // zenoh appends where in its own source it failed: not the user's concern.
            let mut reason = e.to_string();
            if let Some(at) = reason.rfind(" at /") {
                reason.truncate(at);
            }
            BridgeError::Config {
                path: path.clone(),
                reason,
            }
        })?,
        None => {
            let mut cfg = zenoh::Config::default();
            cfg.insert_json5("mode", "\"peer\"").map_err(z)?;
            cfg.insert_json5("scouting/multicast/enabled", "false")
                .map_err(z)?;
            cfg
        }
    };
    let list = |v: &[String]| serde_json::to_string(v);
    if !c.listen.is_empty() || c.file.is_none() {
        cfg.insert_json5("listen/endpoints", &list(&c.listen)?)
            .map_err(z)?;
    }
    if !c.connect.is_empty() || c.file.is_none() {
        cfg.insert_json5("connect/endpoints", &list(&c.connect)?)
            .map_err(z)?;
    }
    if c.multicast {
        cfg.insert_json5("scouting/multicast/enabled", "true")
            .map_err(z)?;
    }
    Ok(cfg)
}

/// Whether `host` (of an endpoint's address) is this machine only.
fn loopback(host: &str) -> bool {
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// The endpoints of `cfg` at `key` (`listen/endpoints`, ...), as strings.
fn endpoints(cfg: &zenoh::Config, key: &str) -> Vec<String> {
    cfg.get_json(key)
        .ok()
        .and_then(|j| serde_json::from_str::<serde_json::Value>(&j).ok())
        .map(|v| {
            // A list, or a map of lists by mode (zenoh accepts both).
            let mut out = Vec::new();
            let mut take = |v: &serde_json::Value| {
                if let Some(a) = v.as_array() {
                    out.extend(a.iter().filter_map(|e| e.as_str().map(String::from)));
                }
            };
            take(&v);
            if let Some(m) = v.as_object() {
                m.values().for_each(take);
            }
            out
        })
        .unwrap_or_default()
}

/// Why `cfg` exposes the walker: the endpoints it listens on beyond this machine while
/// neither every one is TLS (or QUIC) nor user/password authentication is on. `None` when it
/// listens on loopback only, or is secured.
pub fn exposure(cfg: &zenoh::Config) -> Option<String> {
    let open: Vec<String> = endpoints(cfg, "listen/endpoints")
        .into_iter()
        .filter(|e| {
            let (proto, addr) = e.split_once('/').unwrap_or(("", e));
            let addr = addr.split('#').next().unwrap_or(addr);
            let host = addr.rsplit_once(':').map_or(addr, |(h, _)| h);
            !loopback(host) && !matches!(proto, "tls" | "quic")
        })
        .collect();
    let authenticated = cfg
        .get_json("transport/auth/usrpwd/dictionary_file")
        .is_ok_and(|v| v != "null" && v != "\"\"");
    (!open.is_empty() && !authenticated).then(|| {
        format!(
            "listening on {} without TLS or authentication: anyone who reaches it may command the walker (give --zenoh-config with user/password or TLS; `minslip install` writes one)",
            open.join(", ")
        )
    })
}

/// A password of 24 letters and digits from the kernel's random source.
pub fn random_password() -> std::io::Result<String> {
    const ALPHABET: &[u8] = b"ABCDEFGHJKLMNPQRSTUVWXYZabcdefghijkmnopqrstuvwxyz23456789";
    let mut out = String::with_capacity(24);
    let mut b = [0u8; 64];
    while out.len() < 24 {
        // SAFETY: getrandom fills the buffer we own, at most its length.
        let n = unsafe { libc::getrandom(b.as_mut_ptr().cast(), b.len(), 0) };
        if n < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // Only the bytes that map evenly onto the alphabet: no bias.
        let even = 256 - 256 % ALPHABET.len();
        for &x in b.iter().take(n as usize) {
            if (x as usize) < even && out.len() < 24 {
                out.push(ALPHABET[x as usize % ALPHABET.len()] as char);
            }
        }
    }
    Ok(out)
}

/// The users of the default configuration, one `user:password` per line (zenoh's dictionary
/// file format): [`GROUND_USER`], [`VIEWER_USER`], [`WALKER_USER`], each with a random
/// password.
pub fn users_file() -> std::io::Result<(String, Vec<(String, String)>)> {
    let users = [GROUND_USER, VIEWER_USER, WALKER_USER]
        .into_iter()
        .map(|u| Ok((u.to_string(), random_password()?)))
        .collect::<std::io::Result<Vec<_>>>()?;
    let text = users
        .iter()
        .map(|(u, p)| format!("{u}:{p}\n"))
        .collect::<String>();
    Ok((text, users))
}

/// The access control both of the walker's configurations share: every peer may read
/// `minslip/**`; only the peers whose `subject` (`usernames` or `cert_common_names`) is one of
/// `stations` may put or query a walker's command key; zenoh drops anything else.
fn access_control(subject: &str, stations: &[String]) -> String {
    let names = serde_json::to_string(stations).unwrap_or_else(|_| "[]".into());
    format!(
        r#"  access_control: {{
    enabled: true,
    default_permission: "deny",
    rules: [
      {{
        id: "state-out",
        permission: "allow",
        flows: ["egress"],
        messages: ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                   "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"],
        key_exprs: ["{ROOT}/**"],
      }},
      {{
        id: "look",
        permission: "allow",
        flows: ["ingress"],
        messages: ["declare_subscriber", "query", "liveliness_query",
                   "declare_liveliness_subscriber"],
        key_exprs: ["{ROOT}/**"],
      }},
      {{
        id: "no-command",
        permission: "deny",
        flows: ["ingress"],
        messages: ["put", "delete", "query"],
        key_exprs: ["{ROOT}/*/command/**"],
      }},
      {{
        id: "command",
        permission: "allow",
        flows: ["ingress"],
        messages: ["put", "query"],
        key_exprs: ["{ROOT}/*/command/attitude"],
      }},
    ],
    subjects: [
      {{ id: "anyone" }},
      {{ id: "stations", {subject}: {names} }},
    ],
    policies: [
      {{ rules: ["state-out", "look", "no-command"], subjects: ["anyone"] }},
      {{ rules: ["state-out", "look", "command"], subjects: ["stations"] }},
    ],
  }},
"#
    )
}

fn json(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| "\"\"".into())
}

fn list(v: &[String]) -> String {
    serde_json::to_string(v).unwrap_or_else(|_| "[]".into())
}

/// The walker's default zenoh configuration (json5, zenoh's schema): a peer on `c`'s
/// endpoints, authenticating every peer against `dictionary` (itself as [`WALKER_USER`] with
/// `walker_password`), letting every authenticated peer read `minslip/**` and only
/// [`GROUND_USER`] put or query the command key.
pub fn walker_config(c: &ZenohConfig, dictionary: &Path, walker_password: &str) -> String {
    format!(
        r#"// The walker's zenoh configuration (zenoh's own schema), written by `minslip install`.
// Every peer authenticates with a user and password of the dictionary file (root-only); any of
// them may read the walker's state, only the user "{GROUND_USER}" may command it. A command of
// anyone else is dropped by zenoh before it reaches the bridge.
{{
  mode: "peer",
  listen: {{ endpoints: {listen} }},
  connect: {{ endpoints: {connect} }},
  scouting: {{ multicast: {{ enabled: {multicast} }} }},
  transport: {{
    auth: {{
      usrpwd: {{ user: {walker_user}, password: {password}, dictionary_file: {dictionary} }},
    }},
  }},
{acl}}}
"#,
        listen = list(&c.listen),
        connect = list(&c.connect),
        multicast = c.multicast,
        walker_user = json(WALKER_USER),
        password = json(walker_password),
        dictionary = json(&dictionary.display().to_string()),
        acl = access_control("usernames", &[GROUND_USER.to_string()]),
    )
}

/// The walker's zenoh configuration with mutual TLS (json5): listening on `listen` (TLS
/// endpoints) with its certificate and key in `dir` (`walker.crt`, `walker.key`), every peer's
/// certificate checked against `ca.crt` there, and only the certificates whose common name is
/// one of `stations` may command.
pub fn tls_walker_config(listen: &[String], dir: &Path, stations: &[String]) -> String {
    let f = |n: &str| json(&dir.join(n).display().to_string());
    format!(
        r#"// The walker's zenoh configuration with mutual TLS (zenoh's own schema), written by
// `minslip zenoh-keys`: every peer shows a certificate of this CA; any may read the walker's
// state, only the common names {stations:?} may command it.
{{
  mode: "peer",
  listen: {{ endpoints: {listen} }},
  connect: {{ endpoints: [] }},
  scouting: {{ multicast: {{ enabled: false }} }},
  transport: {{
    link: {{
      tls: {{
        listen_private_key: {key},
        listen_certificate: {cert},
        root_ca_certificate: {ca},
        enable_mtls: true,
      }},
    }},
  }},
{acl}}}
"#,
        listen = list(listen),
        key = f("walker.key"),
        cert = f("walker.crt"),
        ca = f("ca.crt"),
        acl = access_control("cert_common_names", stations),
    )
}

/// A ground station's zenoh configuration with mutual TLS: connecting to `connect`, showing
/// the certificate and key of `name` in `dir`, checking the walker's against `ca.crt` there.
pub fn tls_ground_config(connect: &[String], dir: &Path, name: &str) -> String {
    let f = |n: String| json(&dir.join(n).display().to_string());
    format!(
        "// Station {name} of the walker, mutual TLS (zenoh's own schema).\n{{\n  mode: \"peer\",\n  listen: {{ endpoints: [] }},\n  connect: {{ endpoints: {} }},\n  scouting: {{ multicast: {{ enabled: false }} }},\n  transport: {{ link: {{ tls: {{ root_ca_certificate: {}, connect_private_key: {}, connect_certificate: {}, enable_mtls: true }} }} }},\n}}\n",
        list(connect),
        f("ca.crt".into()),
        f(format!("{name}.key")),
        f(format!("{name}.crt")),
    )
}

/// A certificate and its private key, PEM.
#[derive(Debug, Clone)]
pub struct Pem {
    /// Its name (the certificate's common name; the files' stem).
    pub name: String,
    /// The certificate.
    pub cert: String,
    /// Its private key.
    pub key: String,
}

/// A CA, the walker's certificate (common name `walker`, valid for `hosts`: names or
/// addresses the stations connect to) and one certificate per station of `stations` (their
/// names the common names the access control grants), each with a fresh P-256 key.
pub fn make_keys(hosts: &[String], stations: &[String]) -> Result<Vec<Pem>, rcgen::Error> {
    use rcgen::{
        BasicConstraints, CertificateParams, CertifiedIssuer, DnType, ExtendedKeyUsagePurpose,
        IsCa, KeyPair, KeyUsagePurpose,
    };
    let mut ca = CertificateParams::new(Vec::<String>::new())?;
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca.distinguished_name
        .push(DnType::CommonName, "minslip walker CA");
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    let ca_key = KeyPair::generate()?;
    let ca_key_pem = ca_key.serialize_pem();
    let issuer = CertifiedIssuer::self_signed(ca, ca_key)?;
    let mut out = vec![Pem {
        name: "ca".into(),
        cert: issuer.pem(),
        key: ca_key_pem,
    }];
    let leaf = |name: &str, sans: Vec<String>, usage: ExtendedKeyUsagePurpose| {
        let mut p = CertificateParams::new(sans)?;
        p.distinguished_name.push(DnType::CommonName, name);
        p.extended_key_usages = vec![usage];
        let key = KeyPair::generate()?;
        let cert = p.signed_by(&key, &issuer)?;
        Ok::<_, rcgen::Error>(Pem {
            name: name.to_string(),
            cert: cert.pem(),
            key: key.serialize_pem(),
        })
    };
    out.push(leaf(
        WALKER_USER,
        hosts.to_vec(),
        ExtendedKeyUsagePurpose::ServerAuth,
    )?);
    for s in stations {
        out.push(leaf(
            s,
            vec![s.clone()],
            ExtendedKeyUsagePurpose::ClientAuth,
        )?);
    }
    Ok(out)
}

/// A ground station's zenoh configuration for `user` with `password`, connecting to
/// `connect` (json5): what to give `minslip ground --zenoh-config`.
pub fn ground_config(connect: &[String], user: &str, password: &str) -> String {
    format!(
        "// A ground station of the walker (zenoh's own schema).\n{{\n  mode: \"peer\",\n  listen: {{ endpoints: [] }},\n  connect: {{ endpoints: {} }},\n  scouting: {{ multicast: {{ enabled: false }} }},\n  transport: {{ auth: {{ usrpwd: {{ user: {}, password: {} }} }} }},\n}}\n",
        list(connect),
        json(user),
        json(password)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(text: &str) -> zenoh::Config {
        zenoh::Config::from_json5(text).unwrap_or_else(|e| panic!("{e}: {text}"))
    }

    #[test]
    fn an_open_listener_is_said_unless_secured() {
        let open = cfg(r#"{ mode: "peer", listen: { endpoints: ["tcp/0.0.0.0:7447"] } }"#);
        let w = exposure(&open).unwrap_or_default();
        assert!(
            w.contains("tcp/0.0.0.0:7447") && w.contains("--zenoh-config"),
            "{w}"
        );
        for quiet in [
            r#"{ mode: "peer", listen: { endpoints: ["tcp/127.0.0.1:7447", "tcp/[::1]:7448"] } }"#,
            r#"{ mode: "peer", listen: { endpoints: ["tls/0.0.0.0:7447"] } }"#,
            r#"{ mode: "peer", listen: { endpoints: ["tcp/0.0.0.0:7447"] },
                 transport: { auth: { usrpwd: { dictionary_file: "/etc/u.txt" } } } }"#,
            r#"{ mode: "peer", listen: { endpoints: [] } }"#,
        ] {
            assert_eq!(exposure(&cfg(quiet)), None, "{quiet}");
        }
        // A file that names no listener gets zenoh's own: every interface.
        let w = exposure(&cfg(r#"{ mode: "peer" }"#)).unwrap_or_default();
        assert!(w.contains("tcp/[::]"), "{w}");
    }

    #[test]
    fn the_default_configuration_is_zenohs_own_and_secure() {
        let c = ZenohConfig {
            listen: vec!["tcp/0.0.0.0:7447".into()],
            ..ZenohConfig::default()
        };
        let text = walker_config(&c, Path::new("/etc/minslip/zenoh-users.txt"), "pw");
        // zenoh itself reads it, and then says nothing of it exposing the walker.
        let z = cfg(&text);
        assert_eq!(exposure(&z), None);
        assert_eq!(
            z.get_json("access_control/enabled").ok().as_deref(),
            Some("true")
        );
        assert!(
            z.get_json("transport/auth/usrpwd/dictionary_file")
                .is_ok_and(|d| d.contains("zenoh-users.txt"))
        );
        let g = cfg(&ground_config(
            &["tcp/10.0.0.2:7447".into()],
            GROUND_USER,
            "x",
        ));
        assert_eq!(
            g.get_json("transport/auth/usrpwd/user").ok().as_deref(),
            Some("\"ground\"")
        );
    }

    #[test]
    fn passwords_are_random_letters_and_digits() {
        let a = random_password().unwrap_or_default();
        let b = random_password().unwrap_or_default();
        assert!(
            a.len() == 24 && a.chars().all(|c| c.is_ascii_alphanumeric()),
            "{a}"
        );
        assert_ne!(a, b);
        let (text, users) = users_file().unwrap_or_default();
        assert_eq!(users.len(), 3);
        assert_eq!(text.lines().count(), 3);
        assert!(text.starts_with("ground:"));
    }
}
