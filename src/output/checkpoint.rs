//! `DIR/checkpoint.json`: what `sediment run --resume` continues from. It
//! is written after every frame (and when a run is stopped) by writing a
//! new file, syncing it and renaming it over the old, so a run killed at
//! any instant leaves either the old checkpoint or the new one, never half
//! of one. Numbers go through serde_json's exact float round trip, so the
//! resumed state has the same bits as the saved one, and a digest over the
//! payload refuses a checkpoint that was edited.

use crate::dynamics::simulation::Progress;
use crate::error::Error;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Bumped when the layout changes; an older checkpoint is refused.
const VERSION: u32 = 4;

/// The state of a run after one frame, with the lengths of its frame files
/// then.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Saved {
    /// The time loop's state.
    pub progress: Progress,
    /// Length of `trajectory.csv`, bytes.
    pub trajectory_bytes: u64,
    /// Length of `diagnostics.csv`, bytes.
    pub diagnostics_bytes: u64,
    /// Length of `trajectory.xyz`, bytes (absent without XYZ output).
    pub xyz_bytes: Option<u64>,
}

/// Everything the digest covers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Payload {
    version: u32,
    fingerprint: String,
    saved: Saved,
    on_grid: Option<Saved>,
    wall_seconds: f64,
}

/// What `DIR/checkpoint.json` holds: everything a resumed run needs.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// Digest of the scene text and of every setting that changes the
    /// trajectory: a resume with other ones is refused.
    pub fingerprint: String,
    /// The state after the last frame written (or where the run was
    /// stopped).
    pub saved: Saved,
    /// When the last frame was `t_end` off the output grid (`t_end` not a
    /// multiple of the interval): the state after the last frame on the
    /// grid, from which a run to a later `t_end` continues exactly as an
    /// uninterrupted one would.
    pub on_grid: Option<Saved>,
    /// Wall time spent so far, summed over resumes.
    pub wall_seconds: f64,
}

/// The file as written: the payload and its digest.
#[derive(Serialize, Deserialize)]
struct File {
    payload: Payload,
    digest: String,
}

impl Checkpoint {
    /// The checkpoint file of the run directory `dir`.
    pub fn path(dir: &Path) -> PathBuf {
        dir.join("checkpoint.json")
    }

    /// Writes the checkpoint atomically: a temporary file of this process,
    /// synced to disk, then renamed over the old one.
    pub fn save(&self, dir: &Path) -> Result<(), Error> {
        let path = Self::path(dir);
        let temporary = dir.join(format!("checkpoint.json.{}.tmp", std::process::id()));
        let payload = Payload {
            version: VERSION,
            fingerprint: self.fingerprint.clone(),
            saved: self.saved.clone(),
            on_grid: self.on_grid.clone(),
            wall_seconds: self.wall_seconds,
        };
        let digest = digest(&payload);
        let json = serde_json::to_vec(&File { payload, digest }).expect("a checkpoint serialises");
        std::fs::File::create(&temporary)
            .and_then(|mut f| {
                f.write_all(&json)?;
                f.sync_all()
            })
            .and_then(|()| std::fs::rename(&temporary, &path))
            .map_err(|source| {
                let _ = std::fs::remove_file(&temporary);
                Error::Io { path, source }
            })
    }

    /// Reads the checkpoint of `dir`, refusing one of another version,
    /// another scene or settings, or one whose digest does not match its
    /// contents.
    pub fn load(dir: &Path, fingerprint: &str) -> Result<Self, Error> {
        let path = Self::path(dir);
        let refuse = |why: String| Error::Resume {
            path: path.clone(),
            why,
        };
        let text = match std::fs::read(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(refuse(
                    "there is no checkpoint: the run in this directory stopped before its first \
                     frame was saved (or never ran), so there is nothing to resume; start it \
                     again with --force"
                        .into(),
                ));
            }
            Err(source) => return Err(Error::Io { path, source }),
        };
        let file: File = serde_json::from_slice(&text).map_err(|e| {
            refuse(format!(
                "not a checkpoint of this version of sediment ({e}); start again with --force"
            ))
        })?;
        if file.payload.version != VERSION {
            return Err(refuse(format!(
                "checkpoint version {} cannot be resumed by this sediment (version {VERSION}); \
                 start again with --force",
                file.payload.version
            )));
        }
        if digest(&file.payload) != file.digest {
            return Err(refuse(
                "the checkpoint's contents do not match its digest: it was changed after it was \
                 written, and resuming from it could give a silently different run; start again \
                 with --force"
                    .into(),
            ));
        }
        if file.payload.fingerprint != fingerprint {
            return Err(refuse(
                "the scene file or the run's settings (integrator, tolerances, method, model) \
                 differ from those of the saved run; resume with the same ones, or start again \
                 with --force"
                    .into(),
            ));
        }
        let p = file.payload;
        Ok(Self {
            fingerprint: p.fingerprint,
            saved: p.saved,
            on_grid: p.on_grid,
            wall_seconds: p.wall_seconds,
        })
    }
}

fn digest(payload: &Payload) -> String {
    fingerprint(&[&serde_json::to_vec(payload).expect("a payload serialises")])
}

/// A 64-bit FNV-1a digest, as 16 hex digits: enough to tell one scene and
/// settings from another and to notice an edit (not a security check).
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
