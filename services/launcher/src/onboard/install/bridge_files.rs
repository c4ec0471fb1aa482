//! The zenoh bridge's files of an install: its configuration (the one `--zenoh-config`
//! gave, copied, or the default, secure one) and the users file it names, written once.

use super::*;

/// The zenoh bridge's files of an install: its configuration (the file `--zenoh-config`
/// gave, copied, or the default, secure one with the users file it names).
pub(super) struct ZenohFiles {
    /// Where the unit finds the configuration.
    pub(super) config: PathBuf,
    /// Its text.
    text: String,
    /// The users file of the default configuration.
    users: Option<Users>,
}

/// The users file of the default configuration: made now, or kept as it was.
struct Users {
    path: PathBuf,
    text: String,
    users: Vec<(String, String)>,
    fresh: bool,
}

/// The zenoh files for `peers` in `etc`.
pub(super) fn zenoh_files(peers: &ZenohConfig, etc: &Path) -> Result<ZenohFiles> {
    use minslip_zenoh_bridge::security;
    let config = etc.join("zenoh.json5");
    if let Some(f) = &peers.file {
        // zenoh must take it; the flags' endpoints then go into the unit's copy.
        let text = std::fs::read_to_string(f)
            .with_context(|| format!("--zenoh-config {}", f.display()))?;
        let c = security::session_config(peers)?;
        let text = if peers.listen.is_empty() && peers.connect.is_empty() && !peers.multicast {
            text
        } else {
            format!(
                "// {} with the endpoints of `minslip install`'s flags.\n{c}\n",
                f.display()
            )
        };
        return Ok(ZenohFiles {
            config,
            text,
            users: None,
        });
    }
    let path = etc.join("zenoh-users.txt");
    // Written once: a users file there already keeps its users and passwords.
    let (text, users, fresh) = match std::fs::read_to_string(&path) {
        Ok(text) => {
            let users = text
                .lines()
                .filter_map(|l| l.split_once(':'))
                .map(|(u, p)| (u.to_string(), p.to_string()))
                .collect();
            (text, users, false)
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let (text, users) = security::users_file().context("making the zenoh passwords")?;
            (text, users, true)
        }
        Err(e) => return Err(e).with_context(|| format!("{}", path.display())),
    };
    let walker_pw = users
        .iter()
        .find(|(u, _)| u == security::WALKER_USER)
        .map(|(_, p)| p.as_str())
        .with_context(|| format!("{}: no user {}", path.display(), security::WALKER_USER))?;
    Ok(ZenohFiles {
        text: security::walker_config(peers, &path, walker_pw),
        config,
        users: Some(Users {
            path,
            text,
            users,
            fresh,
        }),
    })
}

impl ZenohFiles {
    /// Writes them, root-only (they hold passwords); says what the configuration leaves open.
    pub(super) fn write(self, rules: &Rules, r: &mut Installed) -> Result<()> {
        let parsed = zenoh::Config::from_json5(&self.text).map_err(|e| {
            anyhow::anyhow!("{}: zenoh does not take it: {e}", self.config.display())
        })?;
        r.zenoh_warning = minslip_zenoh_bridge::security::exposure(&parsed);
        if let Some(w) = &r.zenoh_warning {
            let _ = writeln!(std::io::stderr(), "minslip install: warning: zenoh {w}");
        }
        if let Some(u) = self.users {
            if u.fresh {
                Rules::default()
                    .mode(0o600)
                    .write(&u.path, u.text.as_bytes())?;
                r.zenoh_users = u
                    .users
                    .into_iter()
                    .filter(|(user, _)| user != minslip_zenoh_bridge::security::WALKER_USER)
                    .map(|(user, password)| ZenohUser { user, password })
                    .collect();
            }
            r.zenoh_users_file = Some(u.path.display().to_string());
        }
        rules
            .clone()
            .mode(0o600)
            .write(&self.config, self.text.as_bytes())?;
        r.zenoh_config = Some(self.config.display().to_string());
        Ok(())
    }
}
