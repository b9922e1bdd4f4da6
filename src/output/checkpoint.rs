//! `DIR/checkpoint.json`: what `sediment run --resume` continues from. It
//! is written after every frame (and on Ctrl-C) by writing a new file and
//! renaming it over the old, so a run killed at any instant leaves either
//! the old checkpoint or the new one, never half of one. Numbers go through
//! serde_json's exact float round trip, so the resumed state has the same
//! bits as the saved one.

use crate::dynamics::simulation::Progress;
use crate::error::Error;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Bumped when the layout changes; an older checkpoint is refused.
const VERSION: u32 = 1;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
/// What `DIR/checkpoint.json` holds: everything a resumed run needs.
pub struct Checkpoint {
    /// The checkpoint format's version.
    pub version: u32,
    /// Digest of the scene text and of every setting that changes the
    /// trajectory: a resume with other ones is refused.
    pub fingerprint: String,
    /// The time loop's state after the last frame written.
    pub progress: Progress,
    /// Length of trajectory.csv (and trajectory.xyz) after the last frame.
    pub trajectory_bytes: u64,
    /// Length of `trajectory.xyz` after that frame, bytes (absent without XYZ output).
    pub xyz_bytes: Option<u64>,
    /// Wall time spent so far, summed over resumes.
    pub wall_seconds: f64,
}

impl Checkpoint {
    /// A checkpoint of `progress` for the run with digest `fingerprint`.
    pub fn new(
        fingerprint: String,
        progress: Progress,
        trajectory_bytes: u64,
        xyz_bytes: Option<u64>,
        wall_seconds: f64,
    ) -> Self {
        Self {
            version: VERSION,
            fingerprint,
            progress,
            trajectory_bytes,
            xyz_bytes,
            wall_seconds,
        }
    }

    /// The checkpoint file of the run directory `dir`.
    pub fn path(dir: &Path) -> PathBuf {
        dir.join("checkpoint.json")
    }

    /// Writes the checkpoint atomically (temporary file, then rename).
    pub fn save(&self, dir: &Path) -> Result<(), Error> {
        let path = Self::path(dir);
        let temporary = dir.join("checkpoint.json.tmp");
        let json = serde_json::to_vec(self).expect("a checkpoint always serialises");
        std::fs::write(&temporary, json)
            .and_then(|()| std::fs::rename(&temporary, &path))
            .map_err(|source| Error::Io { path, source })
    }

    /// Reads the checkpoint of `dir`, refusing one of another version or
    /// another scene.
    pub fn load(dir: &Path, fingerprint: &str) -> Result<Self, Error> {
        let path = Self::path(dir);
        let text = std::fs::read(&path).map_err(|source| Error::Io {
            path: path.clone(),
            source,
        })?;
        let checkpoint: Self = serde_json::from_slice(&text).map_err(|e| Error::Resume {
            path: path.clone(),
            why: format!("not a checkpoint of this version of sediment ({e})"),
        })?;
        if checkpoint.version != VERSION {
            return Err(Error::Resume {
                path,
                why: format!(
                    "checkpoint version {} cannot be resumed by this sediment (version {VERSION})",
                    checkpoint.version
                ),
            });
        }
        if checkpoint.fingerprint != fingerprint {
            return Err(Error::Resume {
                path,
                why: "the scene file or the run's settings (integrator, tolerances, method, \
                      model) differ from those of the saved run; resume with the same ones, or \
                      start again without --resume"
                    .into(),
            });
        }
        Ok(checkpoint)
    }
}

/// A 64-bit FNV-1a digest, as 16 hex digits: enough to tell one scene and
/// settings from another (not a security check).
pub fn fingerprint(parts: &[&[u8]]) -> String {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for part in parts {
        for byte in part.iter().chain(b"\x1f") {
            hash ^= u64::from(*byte);
            hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    format!("{hash:016x}")
}
