//! The report directory's lock: `flock` on `<dir>/.lock`, held for one run, so a second run
//! on the same directory is refused. A lock this run created is removed when it ends (while
//! still held: a run that opened it meanwhile finds it gone and takes a new one); one that was
//! there before is left, as nothing of the user's is removed.

use anyhow::{Context, Result, bail};
use std::io::Write;
use std::os::fd::AsRawFd;
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

/// The report directory, held for one run.
pub(super) struct DirLock {
    /// Held open for the run: the lock.
    _file: std::fs::File,
    /// The lock file, when this run created it (and so removes it).
    created: Option<PathBuf>,
}

impl DirLock {
    /// Takes `dir`'s lock, or says which run holds it.
    pub(super) fn take(dir: &Path) -> Result<Self> {
        let path = dir.join(".lock");
        loop {
            // Not through a link: the lock is truncated (and, if made here, removed).
            let open = |create_new: bool| {
                std::fs::OpenOptions::new()
                    .create_new(create_new)
                    .read(true)
                    .write(true)
                    .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK)
                    .open(&path)
            };
            let (f, created) = match open(true) {
                Ok(f) => (Ok(f), true),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => match open(false) {
                    // Removed by the run that held it, in between: make it.
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                    other => (other, false),
                },
                Err(e) => (Err(e), true),
            };
            let f = f.with_context(|| {
                format!(
                    "opening the run's lock {} (it must be a regular file, not a link)",
                    path.display()
                )
            })?;
            if !f.metadata().is_ok_and(|m| m.is_file()) {
                bail!(
                    "the run's lock {} is not a regular file: remove it or choose another --report-dir",
                    path.display()
                );
            }
            // SAFETY: flock on a descriptor we own; released when it closes.
            if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
                let other = std::fs::read_to_string(&path).unwrap_or_default();
                bail!(
                    "report directory {} is in use by another run ({}): choose another --report-dir",
                    dir.display(),
                    other.trim()
                );
            }
            // The run that held it may have removed it between our open and our lock: then
            // the lock is on a file no one else will find, and the one to take is the new one.
            let held = f.metadata().map(|m| m.ino()).ok();
            if std::fs::metadata(&path).map(|m| m.ino()).ok() != held {
                continue;
            }
            let mut f = f;
            let _ = f.set_len(0);
            let _ = writeln!(f, "minslip run, pid {}", std::process::id());
            return Ok(Self {
                _file: f,
                created: created.then_some(path),
            });
        }
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        // Removed while held, only if this run made it; `_file`, dropped after this, then
        // releases the lock.
        if let Some(p) = &self.created {
            let _ = std::fs::remove_file(p);
        }
    }
}
