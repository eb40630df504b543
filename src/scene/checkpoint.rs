//! Run checkpoints: everything a run needs to continue exactly where it was, in one framed
//! file `checkpoint.mstzckpt` in the run folder (MessagePack with magic, version and CRC-32,
//! written to a temporary file, fsynced and renamed, so a crash mid-write leaves the previous
//! checkpoint intact).
//!
//! The state saved: the scene as run (overrides applied), the mesh motion (u, v), every
//! quadrature point's history (relaxed scaled positions, counters, cache record and the
//! `newton` Hessian factor), the stress service's own state (the cache store), the loading
//! program, the diagnostics recorder, and the outputs written so far (the CSV's length, the
//! ParaView collection). `mstz run --resume DIR` truncates the CSV to that length and goes on;
//! every step after is computed from the same state, so the run ends bitwise as it would have.
//!
//! A run of several ranks keeps one file per rank: rank 0's is `checkpoint.mstzckpt`, with
//! the partition of the points in [`CheckpointRanks`], and each other rank writes its points
//! and its cache to `checkpoint.ranks/rank-R.step-S.mstzckpt`. The other ranks write theirs
//! first and rank 0 its own last, so the step rank 0's file names always has every part (a
//! crash while writing leaves the previous checkpoint whole); a rank deletes its part of the
//! previous checkpoint once rank 0's file names the new step.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::Scene;
use super::loading::Program;
use super::state::LoopState;
use crate::diagnostics::snapshots::Recorder;
use crate::io::framed::{self, FileError};
use crate::output::run_files::FilesState;
use crate::parallel::Partition;
use crate::stress::{PointState, ServiceState};

const MAGIC: &[u8; 8] = b"MSTZCKPT";
/// Version 5: the factor budget's record in the points' slots and its totals in the service
/// state (version 4: the run's identity and the CSV's checksum in `files`; version 3: the
/// points' service slots and the service state typed).
const VERSION: u32 = 5;

/// The checkpoint's file name in a run folder.
pub const FILE_NAME: &str = "checkpoint.mstzckpt";

/// The folder of the other ranks' parts in a run folder.
pub const PARTS_FOLDER: &str = "checkpoint.ranks";

/// How a checkpoint of several ranks split the points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointRanks {
    pub partition: Partition,
}

/// A whole run's state.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    pub written_by: String,
    pub scene: Scene,
    /// The scene file the run was started from (relative mesh paths resolve against it).
    pub scene_path: PathBuf,
    /// CRC-32 of the library file's bytes: a resume with another library is refused.
    pub library_crc: u32,
    pub state: LoopState,
    /// What the run folder's growing files hold at this step.
    pub files: FilesState,
    pub points: Vec<PointState>,
    pub program: Program,
    /// The stress service's own state ([`crate::stress::RunService::checkpoint`]).
    pub service: ServiceState,
    pub recorder: Option<Recorder>,
    /// The `newton` factors were left out (over `checkpoint.max_factor_mb`).
    pub factors_dropped: bool,
    /// The ranks' partition (none: a run of one process). The points and the service state
    /// are the writing rank's.
    #[serde(default)]
    pub ranks: Option<CheckpointRanks>,
}

/// Errors reading a checkpoint; each names the file.
pub type CheckpointError = FileError;

/// How [`Checkpoint::save`] wrote the checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Saved {
    /// Beside the last one, renamed over it once complete.
    Beside,
    /// In place of the last one, removed first: the disk had no room for two.
    InPlace,
}

impl Checkpoint {
    /// The checkpoint path of run folder `dir`.
    pub fn path_in(dir: &Path) -> PathBuf {
        dir.join(FILE_NAME)
    }

    /// Writes the checkpoint into run folder `dir` atomically (temporary file, fsync, rename),
    /// or, where the disk holds no second copy, in place of the last one.
    pub fn save(&self, dir: &Path) -> Result<Saved, CheckpointError> {
        let path = Self::path_in(dir);
        match framed::save(&path, MAGIC, VERSION, self) {
            Err(FileError::Io { source, .. })
                if source.kind() == std::io::ErrorKind::StorageFull && path.exists() =>
            {
                // No room for the new checkpoint beside the last one: replace it in place,
                // in the space of one (a kill during this write would lose both).
                std::fs::remove_file(&path).map_err(|source| FileError::Io {
                    path: path.display().to_string(),
                    source,
                })?;
                framed::save(&path, MAGIC, VERSION, self).map(|()| Saved::InPlace)
            }
            r => r.map(|()| Saved::Beside),
        }
    }

    /// Reads the checkpoint of run folder `dir`, checking frame and contents.
    pub fn load(dir: &Path) -> Result<Self, CheckpointError> {
        Self::load_file(&Self::path_in(dir))
    }

    fn load_file(path: &Path) -> Result<Self, CheckpointError> {
        let c: Checkpoint = framed::load(path, MAGIC, VERSION, "mstz checkpoint")?;
        let (points, owned) = match &c.ranks {
            Some(r) => (
                r.partition.points(),
                r.partition.owned.iter().map(Vec::len).collect(),
            ),
            None => (c.points.len(), vec![c.points.len()]),
        };
        if !c.state.fits(points) || !owned.contains(&c.points.len()) {
            return Err(CheckpointError::Decode {
                path: path.display().to_string(),
                message: "inconsistent array lengths".into(),
            });
        }
        Ok(c)
    }

    /// The path of rank `rank`'s part of the checkpoint at step `step` (ranks above 0).
    pub fn part_path(dir: &Path, rank: usize, step: usize) -> PathBuf {
        dir.join(PARTS_FOLDER)
            .join(format!("rank-{rank}.step-{step}.mstzckpt"))
    }

    /// Writes this rank's part (ranks above 0; rank 0 writes [`Checkpoint::save`]).
    pub fn save_part(&self, dir: &Path, rank: usize) -> Result<(), CheckpointError> {
        let path = Self::part_path(dir, rank, self.state.step);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|e| CheckpointError::Io {
                path: parent.display().to_string(),
                source: e,
            })?;
        }
        framed::save(&path, MAGIC, VERSION, self)
    }

    /// The checkpoint as rank `rank` of `ranks` resumes it: rank 0's file, or the rank's own
    /// part of the step rank 0's file names. A checkpoint of another number of ranks is
    /// returned as rank 0 wrote it, for the run to refuse with the counts.
    pub fn load_for_rank(dir: &Path, rank: usize, ranks: usize) -> Result<Self, CheckpointError> {
        let first = Self::load(dir)?;
        let written = first.ranks.as_ref().map_or(1, |r| r.partition.ranks());
        if rank == 0 || written != ranks {
            return Ok(first);
        }
        let path = Self::part_path(dir, rank, first.state.step);
        let mut part = Self::load_file(&path)?;
        if part.ranks != first.ranks || part.state.step != first.state.step {
            return Err(CheckpointError::Decode {
                path: path.display().to_string(),
                message: format!(
                    "this part does not belong to the checkpoint of step {} in {}",
                    first.state.step,
                    Self::path_in(dir).display()
                ),
            });
        }
        part.files = first.files;
        Ok(part)
    }
}
