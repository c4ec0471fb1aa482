//! Stale shared memory: what dead processes of a run left behind, and the run's own files.

use iceoryx2::node::{Node, NodeState};
use iceoryx2::prelude::*;
use std::path::Path;

/// Removes the resources of every dead node under `prefix` (iceoryx2 detects death by file
/// locks, so SIGKILLed processes count), for the loop's service type and iceoryx2's default
/// one. Returns how many dead nodes were cleaned.
pub fn remove_dead_nodes(prefix: &str) -> Result<usize, crate::TransportError> {
    Ok(remove_dead_nodes_of::<crate::iox::LoopIpc>(prefix)?
        + remove_dead_nodes_of::<ipc::Service>(prefix)?)
}

/// [`remove_dead_nodes`] for one iceoryx2 service type.
pub fn remove_dead_nodes_of<S: iceoryx2::service::Service>(
    prefix: &str,
) -> Result<usize, crate::TransportError> {
    let cfg = crate::iox::config(prefix)?;
    let mut dead = Vec::new();
    Node::<S>::list(&cfg, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(|e| crate::TransportError::Node {
        node: prefix.into(),
        reason: e.to_string(),
    })?;
    let n = dead.len();
    for view in dead {
        let _ = view.try_remove_stale_resources();
    }
    Ok(n)
}

/// Files in `/dev/shm` whose names start with `prefix`.
pub fn shm_files(prefix: &str) -> Vec<String> {
    shm_files_in(Path::new("/dev/shm"), prefix)
}

fn shm_files_in(dir: &Path, prefix: &str) -> Vec<String> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut out: Vec<String> = rd
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(prefix))
        .collect();
    out.sort();
    out
}

/// Whether `prefix` is one minslip makes (`minslip..._`, one path component): the only kind
/// whose files the clean-up removes, so that no caller can widen it to others' files (an
/// empty prefix would match all of `/dev/shm`).
pub fn is_minslip_prefix(prefix: &str) -> bool {
    prefix.starts_with("minslip") && prefix.ends_with('_') && !prefix.contains(['/', '.'])
}

/// Removes every `/dev/shm` file of the run's prefix (after all its processes are gone: the
/// prefix's `global_mgmt` file outlives even a clean exit). Returns the names removed; a
/// prefix minslip does not make removes nothing.
pub fn remove_shm_files(prefix: &str) -> Vec<String> {
    if !is_minslip_prefix(prefix) {
        return Vec::new();
    }
    let files = shm_files(prefix);
    for f in &files {
        let _ = std::fs::remove_file(Path::new("/dev/shm").join(f));
    }
    files
}

/// Whether process `pid` exists.
pub fn pid_alive(pid: u32) -> bool {
    // SAFETY: signal 0 only checks for existence and permission.
    let rc = unsafe { libc::kill(pid as libc::pid_t, 0) };
    rc == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// The run prefix for a launcher: `<tag>_<pid>_<nonce>_`.
pub fn run_prefix(tag: &str, pid: u32, nonce: u64) -> String {
    format!("{tag}_{pid}_{nonce}_")
}

/// Removes the UDS socket directory of the run's prefix (a prefix minslip does not make
/// removes nothing).
pub fn remove_uds_root(prefix: &str) {
    if is_minslip_prefix(prefix) {
        let _ = std::fs::remove_dir_all(crate::uds::Uds::root_for(prefix));
    }
}

/// Removes what runs of dead launchers left (prefixes `<tag>_<pid>_<nonce>_` whose pid is
/// gone): their dead nodes' resources, their `/dev/shm` files and their UDS directories
/// under `/tmp/minslip-uds`. Returns the prefixes cleaned.
pub fn remove_stale_runs(tag: &str) -> Vec<String> {
    // Shared memory files and UDS directories both start with the run's prefix.
    let uds: Vec<String> = std::fs::read_dir(crate::uds::Uds::root_for(""))
        .map(|d| {
            d.filter_map(|e| e.ok()?.file_name().into_string().ok())
                .collect()
        })
        .unwrap_or_default();
    let mut prefixes: Vec<String> = Vec::new();
    for name in shm_files(&format!("{tag}_")).into_iter().chain(uds) {
        let Some(rest) = name.strip_prefix(tag).and_then(|r| r.strip_prefix('_')) else {
            continue;
        };
        let mut parts = rest.splitn(3, '_');
        let (Some(pid), Some(nonce)) = (parts.next(), parts.next()) else {
            continue;
        };
        let Ok(pid) = pid.parse::<u32>() else {
            continue;
        };
        if nonce.parse::<u64>().is_err() || pid_alive(pid) {
            continue;
        }
        let prefix = format!("{tag}_{pid}_{nonce}_");
        if !prefixes.contains(&prefix) {
            prefixes.push(prefix);
        }
    }
    for p in &prefixes {
        let _ = remove_dead_nodes(p);
        remove_shm_files(p);
        remove_uds_root(p);
    }
    prefixes
}

/// The prefix of an onboard group (the systemd units of `minslip install` use it; no pid in
/// it, so [`remove_stale_runs`] leaves it alone).
pub fn onboard_prefix(tag: &str) -> String {
    format!("{tag}_onboard_")
}

/// Whether a group with iceoryx2 prefix `prefix` exists: its shared memory (iceoryx2) or its
/// socket directory (UDS) is there. An attacher checks this before it connects, because
/// connecting would create the prefix's files itself.
pub fn group_exists(prefix: &str) -> bool {
    !prefix.is_empty()
        && (!shm_files(prefix).is_empty() || crate::uds::Uds::root_for(prefix).is_dir())
}

/// Prefixes of the groups running now: launchers that are alive, and the onboard group if
/// its files exist.
pub fn live_runs(tag: &str) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    let onboard = onboard_prefix(tag);
    for name in shm_files(&format!("{tag}_")) {
        if name.starts_with(&onboard) {
            if !out.contains(&onboard) {
                out.push(onboard.clone());
            }
            continue;
        }
        let mut parts = name[tag.len() + 1..].splitn(3, '_');
        let (Some(pid), Some(nonce)) = (parts.next(), parts.next()) else {
            continue;
        };
        let (Ok(pid), Ok(_)) = (pid.parse::<u32>(), nonce.parse::<u64>()) else {
            continue;
        };
        let prefix = format!("{tag}_{pid}_{nonce}_");
        if pid_alive(pid) && !out.contains(&prefix) {
            out.push(prefix);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The clean-up removes only what a minslip prefix names: an empty or foreign prefix
    /// leaves `/dev/shm` as it is.
    #[test]
    fn only_minslip_prefixes_are_cleaned() {
        let name = format!("cleanup_guard_{}_probe", std::process::id());
        let path = Path::new("/dev/shm").join(&name);
        if std::fs::write(&path, b"x").is_err() {
            return; // no /dev/shm here: nothing this test can check
        }
        for p in ["", "cleanup_guard_", "minslip/../", "minslip"] {
            assert!(remove_shm_files(p).is_empty(), "{p:?}");
        }
        assert!(path.exists());
        let _ = std::fs::remove_file(&path);
        assert!(is_minslip_prefix("minslip_1_2_") && is_minslip_prefix("minslip_onboard_"));
        assert!(!is_minslip_prefix("minslip_../") && !is_minslip_prefix(""));
    }
}
