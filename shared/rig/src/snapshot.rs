//! The checked rig as the launcher hands it to its children: a versioned binary snapshot with
//! a checksum, so that every process of a run (restarts included, and the onboard units) runs
//! exactly the rig the launcher checked, with the launcher's edits (`--no-mapper`, a bench
//! variant), and never parses TOML again. A rig file edited on disk during a run changes
//! nothing the run does.
//!
//! Layout: [`MAGIC`] (8 bytes), the payload's length (u32 LE), its CRC-32 (u32 LE), then the
//! payload: bincode (standard configuration) of the minslip version that wrote it and the
//! [`Rig`]. A snapshot is read only by the version that wrote it (bincode is not
//! self-describing): another version's is refused, naming both, and the rig file is what
//! carries a rig across versions.

use crate::Rig;
use std::path::{Path, PathBuf};

/// The snapshot's file name in a run's report directory.
pub const FILE_NAME: &str = "rig.snapshot";

/// First bytes of a snapshot (format 1).
pub const MAGIC: [u8; 8] = *b"MSRIGSN1";

/// The minslip version that writes and reads snapshots.
pub const MINSLIP_VERSION: &str = env!("CARGO_PKG_VERSION");

/// Largest snapshot read (a rig with a large height map is a few MB).
pub const MAX_BYTES: u64 = 512 << 20;

/// Why a snapshot could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// The rig could not be encoded.
    #[error("cannot encode the rig snapshot: {0}")]
    Encode(bincode::error::EncodeError),
    /// The file could not be read.
    #[error("{file}: cannot read the rig snapshot: {cause}")]
    Read {
        /// File.
        file: PathBuf,
        /// Cause.
        cause: std::io::Error,
    },
    /// Not a snapshot, or cut short.
    #[error("{file}: not a minslip rig snapshot ({what})")]
    NotSnapshot {
        /// File.
        file: PathBuf,
        /// What was wrong.
        what: &'static str,
    },
    /// The payload does not match its checksum.
    #[error(
        "{file}: rig snapshot checksum mismatch (stored {stored:08x}, computed {computed:08x})"
    )]
    Checksum {
        /// File.
        file: PathBuf,
        /// What the file says.
        stored: u32,
        /// What its payload gives.
        computed: u32,
    },
    /// Written by another minslip version.
    #[error(
        "{file}: rig snapshot written by minslip {found}, this is {MINSLIP_VERSION}: make it again from its rig file (a run: start it again; onboard: minslip install --force)"
    )]
    Version {
        /// File.
        file: PathBuf,
        /// The writer's version.
        found: String,
    },
    /// The payload did not decode, or decoded to a rig that fails its checks.
    #[error("{file}: bad rig snapshot: {cause}")]
    Decode {
        /// File.
        file: PathBuf,
        /// Cause.
        cause: bincode::error::DecodeError,
    },
}

impl Rig {
    /// The snapshot of this rig.
    pub fn to_snapshot(&self) -> Result<Vec<u8>, SnapshotError> {
        let payload =
            bincode::serde::encode_to_vec((MINSLIP_VERSION, self), bincode::config::standard())
                .map_err(SnapshotError::Encode)?;
        let mut out = Vec::with_capacity(16 + payload.len());
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        out.extend_from_slice(&payload);
        Ok(out)
    }

    /// The rig of snapshot `bytes`; `file` names it in errors.
    pub fn from_snapshot(bytes: &[u8], file: &Path) -> Result<Self, SnapshotError> {
        let not = |what| SnapshotError::NotSnapshot {
            file: file.to_path_buf(),
            what,
        };
        if bytes.len() < 16 {
            return Err(not("shorter than its header"));
        }
        if bytes[..8] != MAGIC {
            return Err(not("bad magic"));
        }
        let word = |at: usize| {
            u32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]])
        };
        let (len, stored) = (word(8) as usize, word(12));
        let payload = &bytes[16..];
        if payload.len() != len {
            return Err(not("its length disagrees with its header"));
        }
        let computed = crc32fast::hash(payload);
        if computed != stored {
            return Err(SnapshotError::Checksum {
                file: file.to_path_buf(),
                stored,
                computed,
            });
        }
        let decode = |cause| SnapshotError::Decode {
            file: file.to_path_buf(),
            cause,
        };
        // The version first, alone: another version's rig may not decode at all.
        let (found, _): (String, usize) =
            bincode::serde::decode_from_slice(payload, bincode::config::standard())
                .map_err(decode)?;
        if found != MINSLIP_VERSION {
            return Err(SnapshotError::Version {
                file: file.to_path_buf(),
                found,
            });
        }
        let ((_, rig), used): ((String, Rig), usize) =
            bincode::serde::decode_from_slice(payload, bincode::config::standard())
                .map_err(decode)?;
        if used != payload.len() {
            return Err(not("bytes after the rig"));
        }
        Ok(rig)
    }

    /// Reads the snapshot file `path`.
    pub fn load_snapshot(path: &Path) -> Result<Self, SnapshotError> {
        use std::io::Read;
        let read = |cause| SnapshotError::Read {
            file: path.to_path_buf(),
            cause,
        };
        let mut bytes = Vec::new();
        std::fs::File::open(path)
            .map_err(read)?
            .take(MAX_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(read)?;
        if bytes.len() as u64 > MAX_BYTES {
            return Err(SnapshotError::NotSnapshot {
                file: path.to_path_buf(),
                what: "larger than any rig snapshot",
            });
        }
        Self::from_snapshot(&bytes, path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn every_shipped_rig() -> Vec<Rig> {
        crate::EMBEDDED
            .iter()
            .map(|(name, _, _)| Rig::embedded(name).unwrap_or_else(|e| panic!("{name}: {e}")))
            .collect()
    }

    #[test]
    fn a_snapshot_gives_back_the_rig_it_was_made_of() {
        let f = Path::new("rig.snapshot");
        for rig in every_shipped_rig() {
            let bytes = rig.to_snapshot().unwrap_or_else(|e| panic!("{e}"));
            let back =
                Rig::from_snapshot(&bytes, f).unwrap_or_else(|e| panic!("{}: {e}", rig.name));
            assert_eq!(back, rig, "{}", rig.name);
        }
        // An edit made after the check travels with it.
        let mut rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
        rig.walker.mapper.enabled = false;
        let back = Rig::from_snapshot(&rig.to_snapshot().unwrap_or_default(), f)
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(!back.walker.mapper.enabled);
    }

    #[test]
    fn a_damaged_or_foreign_snapshot_is_refused_by_name() {
        let f = Path::new("run/rig.snapshot");
        let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
        let good = rig.to_snapshot().unwrap_or_default();
        let err = |b: &[u8]| match Rig::from_snapshot(b, f) {
            Ok(_) => panic!("taken"),
            Err(e) => e.to_string(),
        };
        assert!(err(&good[..10]).contains("shorter than its header"));
        let mut flipped = good.clone();
        let last = flipped.len() - 1;
        flipped[last] ^= 0x40;
        let e = err(&flipped);
        assert!(
            e.starts_with("run/rig.snapshot: rig snapshot checksum mismatch"),
            "{e}"
        );
        let mut magic = good.clone();
        magic[0] = b'X';
        assert!(err(&magic).contains("bad magic"));
        assert!(err(&good[..good.len() - 1]).contains("length disagrees"));
        // Another version's snapshot: refused by its version, before its rig is decoded.
        let payload =
            bincode::serde::encode_to_vec(("0.0.0-other", 1u8), bincode::config::standard())
                .unwrap_or_default();
        let mut other = MAGIC.to_vec();
        other.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        other.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        other.extend_from_slice(&payload);
        let e = err(&other);
        assert!(
            e.contains("written by minslip 0.0.0-other") && e.contains(MINSLIP_VERSION),
            "{e}"
        );
        // A geometry is checked as it is read back: a snapshot cannot smuggle in a walker the
        // rig's checks refuse.
        let mut bad = rig.clone();
        let legs: Vec<minslip_math::geometry::Leg> = Vec::new();
        let payload = bincode::serde::encode_to_vec(
            (
                MINSLIP_VERSION,
                &bad.name,
                &bad.description,
                &bad.source,
                legs,
            ),
            bincode::config::standard(),
        )
        .unwrap_or_default();
        bad.name.clear();
        let mut forged = MAGIC.to_vec();
        forged.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        forged.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        forged.extend_from_slice(&payload);
        let e = err(&forged);
        assert!(e.contains("bad rig snapshot") && e.contains("leg"), "{e}");
    }
}
