//! The one way minslip writes a file, used by every command that writes one (a run's report,
//! plots, histograms, logs and MCAP; CSV exports; bench and compare reports; installed units).
//!
//! The rules, held for one command by a [`Rules`]:
//!
//! - the target must not exist, or be a regular file, which is replaced only when the user
//!   asked ([`Existing::Replace`]: the commands' `--force`). A directory, a device, a FIFO, a
//!   socket or a symbolic link is never written over, with or without `--force`;
//! - a target that is the same file (same device and inode) as one of the command's inputs is
//!   refused, whatever `--force` says;
//! - `-` is standard output ([`STDOUT`]). The bytes go to an unnamed temporary file first and
//!   to standard output once the output is complete, so a failed export prints nothing half made;
//! - [`Rules::create`] writes a temporary file beside the target (`.<name>.<random>.tmp`, same
//!   directory, so the rename cannot cross file systems) and [`OutFile::commit`] syncs it and
//!   renames it into place. Dropped without a commit (any error), the temporary file is removed
//!   and the target is untouched;
//! - [`Rules::stream`] is for a file that is read while it is written and must survive a crash
//!   (a run's log, its interval log, a service's log): it is created in place, exclusively; an
//!   existing one, when replacing it was asked for, is replaced at once by an empty new file
//!   (one atomic rename).
//!
//! Nothing here removes a path it did not create.
//!
//! ```
//! # fn main() -> Result<(), minslip_outfile::OutFileError> {
//! use minslip_outfile::{Existing, Rules};
//! use std::io::Write;
//! let dir = std::env::temp_dir().join(format!("outfile-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).map_err(|cause| minslip_outfile::OutFileError::Io {
//!     path: dir.clone(),
//!     cause,
//! })?;
//! let target = dir.join("report.json");
//! let rules = Rules::new(Existing::Refuse);
//! let mut f = rules.create(&target)?;
//! writeln!(f, "{{}}").map_err(|cause| f.io_error(cause))?;
//! f.commit()?;
//! // A second write without --force is refused; the first file stays.
//! assert!(rules.create(&target).is_err());
//! assert_eq!(std::fs::read_to_string(&target).ok().as_deref(), Some("{}\n"));
//! # let _ = std::fs::remove_dir_all(&dir);
//! # Ok(())
//! # }
//! ```

use std::fs::{File, FileType, Permissions};
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::os::unix::fs::{FileTypeExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// The path that means standard output.
pub const STDOUT: &str = "-";

/// Free space kept on a report's file system for the run's statistics and report: the
/// recorder and the interval log stop before they would take it.
pub const RESERVE_BYTES: u64 = 4 << 20;

/// What may happen to a target that exists.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Existing {
    /// Refuse it (the default).
    #[default]
    Refuse,
    /// Replace it, if it is a regular file (`--force`).
    Replace,
}

impl Existing {
    /// From a command's `--force`.
    pub fn force(force: bool) -> Self {
        if force { Self::Replace } else { Self::Refuse }
    }
}

/// Why an output could not be written. Each names the target.
#[derive(Debug, thiserror::Error)]
pub enum OutFileError {
    /// The target exists and replacing it was not asked for.
    #[error("{}: already exists (pass --force to replace it)", path.display())]
    Exists {
        /// The target.
        path: PathBuf,
    },
    /// The target is not a regular file: never written over.
    #[error(
        "{}: is {kind}, not a regular file: minslip writes only regular files (`-` for standard output)",
        path.display()
    )]
    NotRegular {
        /// The target.
        path: PathBuf,
        /// What it is ("a directory", "a character device", ...).
        kind: &'static str,
    },
    /// The target is one of the command's inputs.
    #[error("{}: is the same file as the input {}", path.display(), input.display())]
    SameAsInput {
        /// The target.
        path: PathBuf,
        /// The input it is.
        input: PathBuf,
    },
    /// A file system call failed.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The target (or its directory).
        path: PathBuf,
        /// The OS error.
        cause: io::Error,
    },
}

/// Where an output goes, once checked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// Standard output.
    Stdout,
    /// A path that does not exist yet.
    New(PathBuf),
    /// An existing regular file, to be replaced.
    Replace(PathBuf),
}

impl Target {
    /// The path (`-` for standard output).
    pub fn path(&self) -> &Path {
        match self {
            Target::Stdout => Path::new(STDOUT),
            Target::New(p) | Target::Replace(p) => p,
        }
    }
}

/// The rules of one command's outputs: whether existing files may be replaced, the inputs no
/// output may be, and the new files' permission bits (before the umask).
#[derive(Debug, Clone)]
pub struct Rules {
    existing: Existing,
    inputs: Vec<(PathBuf, u64, u64)>,
    mode: u32,
}

impl Default for Rules {
    fn default() -> Self {
        Self::new(Existing::Refuse)
    }
}

/// What a file type is, in words.
fn kind_of(t: FileType) -> &'static str {
    if t.is_dir() {
        "a directory"
    } else if t.is_symlink() {
        "a symbolic link"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else {
        "something else"
    }
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> OutFileError + '_ {
    move |cause| OutFileError::Io {
        path: path.to_path_buf(),
        cause: without_temp_path(cause),
    }
}

/// `e` without the ` at path "<temporary file>"` tempfile appends: the error names the target,
/// never the hidden temporary beside it (its kind and OS error text kept).
fn without_temp_path(e: io::Error) -> io::Error {
    let text = e.to_string();
    match text.rfind(" at path \"") {
        Some(at) if e.raw_os_error().is_none() => io::Error::new(e.kind(), &text[..at]),
        _ => e,
    }
}

impl Rules {
    /// Rules that treat an existing target as `existing` says (new files: mode 0666 before the
    /// umask, as `File::create` makes them).
    pub fn new(existing: Existing) -> Self {
        Self {
            existing,
            inputs: Vec::new(),
            mode: 0o666,
        }
    }

    /// [`Rules::new`] from a command's `--force`.
    pub fn force(force: bool) -> Self {
        Self::new(Existing::force(force))
    }

    /// What an existing target gets.
    pub fn existing(&self) -> Existing {
        self.existing
    }

    /// No output may be `path` (an input of the command). A path that cannot be looked at
    /// now is not an input anyone could overwrite.
    pub fn input(mut self, path: &Path) -> Self {
        if let Ok(m) = std::fs::metadata(path) {
            self.inputs.push((path.to_path_buf(), m.dev(), m.ino()));
        }
        self
    }

    /// New files get `mode` (before the umask); `0o600` for a secret.
    pub fn mode(mut self, mode: u32) -> Self {
        self.mode = mode;
        self
    }

    /// Checks `path` against the rules without writing anything.
    pub fn check(&self, path: &Path) -> Result<Target, OutFileError> {
        if path.as_os_str() == STDOUT {
            return Ok(Target::Stdout);
        }
        // Same file as an input: through any link, whatever else holds.
        if let Ok(m) = std::fs::metadata(path)
            && let Some((input, ..)) = self
                .inputs
                .iter()
                .find(|(_, dev, ino)| *dev == m.dev() && *ino == m.ino())
        {
            return Err(OutFileError::SameAsInput {
                path: path.to_path_buf(),
                input: input.clone(),
            });
        }
        match std::fs::symlink_metadata(path) {
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(Target::New(path.to_path_buf())),
            Err(e) => Err(io_err(path)(e)),
            Ok(m) if !m.file_type().is_file() => Err(OutFileError::NotRegular {
                path: path.to_path_buf(),
                kind: kind_of(m.file_type()),
            }),
            Ok(_) if self.existing == Existing::Replace => Ok(Target::Replace(path.to_path_buf())),
            Ok(_) => Err(OutFileError::Exists {
                path: path.to_path_buf(),
            }),
        }
    }

    /// A temporary file in `path`'s directory, with the rules' mode.
    fn temp_beside(&self, path: &Path) -> Result<tempfile::NamedTempFile, OutFileError> {
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        let name = path
            .file_name()
            .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
        tempfile::Builder::new()
            .prefix(&format!(".{name}."))
            .suffix(".tmp")
            .permissions(Permissions::from_mode(self.mode))
            .tempfile_in(dir)
            .map_err(io_err(path))
    }

    /// Starts writing `path` (or standard output, for `-`): the bytes go to a temporary file
    /// until [`OutFile::commit`].
    pub fn create(&self, path: &Path) -> Result<OutFile, OutFileError> {
        let target = self.check(path)?;
        let sink = match &target {
            Target::Stdout => Sink::Stdout(tempfile::tempfile().map_err(io_err(path))?),
            Target::New(p) | Target::Replace(p) => Sink::Temp(self.temp_beside(p)?),
        };
        Ok(OutFile {
            w: BufWriter::with_capacity(1 << 16, sink),
            target,
        })
    }

    /// Writes `bytes` to `path` whole (or not at all); the target written.
    pub fn write(&self, path: &Path, bytes: &[u8]) -> Result<PathBuf, OutFileError> {
        let mut f = self.create(path)?;
        f.write_all(bytes).map_err(|e| f.io_error(e))?;
        f.commit()
    }

    /// Creates `path` for writing while it is read (and kept if the writer crashes): in place,
    /// exclusively; an existing regular file, when the rules replace, is replaced at once by
    /// the new empty file. Standard output is not a file one can stream a log into.
    pub fn stream(&self, path: &Path) -> Result<File, OutFileError> {
        match self.check(path)? {
            Target::Stdout => Err(OutFileError::NotRegular {
                path: path.to_path_buf(),
                kind: "standard output",
            }),
            Target::New(p) => {
                use std::os::unix::fs::OpenOptionsExt;
                std::fs::OpenOptions::new()
                    .write(true)
                    .create_new(true)
                    .mode(self.mode)
                    .open(&p)
                    .map_err(|e| {
                        if e.kind() == io::ErrorKind::AlreadyExists {
                            OutFileError::Exists { path: p.clone() }
                        } else {
                            io_err(&p)(e)
                        }
                    })
            }
            Target::Replace(p) => {
                let t = self.temp_beside(&p)?;
                t.persist(&p).map_err(|e| io_err(&p)(e.error))
            }
        }
    }
}

/// Where an [`OutFile`]'s bytes go until it is committed.
#[derive(Debug)]
enum Sink {
    /// A named temporary file beside the target.
    Temp(tempfile::NamedTempFile),
    /// An unnamed temporary file, copied to standard output at the commit.
    Stdout(File),
}

impl Write for Sink {
    fn write(&mut self, b: &[u8]) -> io::Result<usize> {
        match self {
            Sink::Temp(t) => t.write(b),
            Sink::Stdout(f) => f.write(b),
        }
    }

    fn flush(&mut self) -> io::Result<()> {
        match self {
            Sink::Temp(t) => t.flush(),
            Sink::Stdout(f) => f.flush(),
        }
    }
}

impl Seek for Sink {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        match self {
            Sink::Temp(t) => t.seek(pos),
            Sink::Stdout(f) => f.seek(pos),
        }
    }
}

/// An output being written (buffered): nothing reaches the target until [`OutFile::commit`];
/// dropped uncommitted, it leaves no trace.
#[derive(Debug)]
pub struct OutFile {
    w: BufWriter<Sink>,
    target: Target,
}

impl OutFile {
    /// The target (`-` for standard output).
    pub fn path(&self) -> &Path {
        self.target.path()
    }

    /// `cause` as this output's error (naming its target).
    pub fn io_error(&self, cause: io::Error) -> OutFileError {
        io_err(self.path())(cause)
    }

    /// Puts the complete output in place: synced and renamed onto the target (refused if a
    /// file appeared there meanwhile and replacing was not asked for), or copied to standard
    /// output. Returns the target.
    pub fn commit(self) -> Result<PathBuf, OutFileError> {
        let target = self.target;
        let path = target.path().to_path_buf();
        let sink = self
            .w
            .into_inner()
            .map_err(|e| io_err(&path)(e.into_error()))?;
        match (sink, &target) {
            (Sink::Temp(t), Target::New(p)) => {
                t.as_file().sync_all().map_err(io_err(p))?;
                t.persist_noclobber(p).map_err(|e| {
                    if e.error.kind() == io::ErrorKind::AlreadyExists {
                        OutFileError::Exists { path: p.clone() }
                    } else {
                        io_err(p)(e.error)
                    }
                })?;
            }
            (Sink::Temp(t), Target::Replace(p)) => {
                t.as_file().sync_all().map_err(io_err(p))?;
                t.persist(p).map_err(|e| io_err(p)(e.error))?;
            }
            (Sink::Stdout(mut f), _) => {
                f.seek(SeekFrom::Start(0)).map_err(io_err(&path))?;
                let mut out = io::stdout().lock();
                io::copy(&mut f, &mut out).map_err(io_err(&path))?;
                out.flush().map_err(io_err(&path))?;
            }
            (Sink::Temp(_), Target::Stdout) => {
                return Err(io_err(&path)(io::Error::other(
                    "standard output written to a named file",
                )));
            }
        }
        Ok(path)
    }
}

impl Write for OutFile {
    fn write(&mut self, b: &[u8]) -> io::Result<usize> {
        self.w.write(b)
    }

    fn write_all(&mut self, b: &[u8]) -> io::Result<()> {
        self.w.write_all(b)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.w.flush()
    }
}

impl Seek for OutFile {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.w.seek(pos)
    }
}

/// Bytes an unprivileged writer may still put on the file system holding `path` (`statvfs`);
/// `None` when it cannot be asked.
pub fn free_bytes(path: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes()).ok()?;
    // SAFETY: statvfs fills the zeroed struct for a NUL-terminated path we own.
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c.as_ptr(), &mut s) } != 0 {
        return None;
    }
    Some(s.f_bavail as u64 * s.f_frsize as u64)
}

/// Whether `bytes` more fit on `path`'s file system with [`RESERVE_BYTES`] still free after
/// them; `Err(free)` when not (a file system that cannot be asked is taken to have room).
pub fn room_for(path: &Path, bytes: u64) -> Result<(), u64> {
    match free_bytes(path) {
        Some(free) if free < bytes.saturating_add(RESERVE_BYTES) => Err(free),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests;
