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

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::Scene;
use super::loading::Program;
use super::state::LoopState;
use crate::diagnostics::snapshots::Recorder;
use crate::io::framed::{self, FileError};
use crate::output::run_files::FilesState;
use crate::stress::{PointState, ServiceState};

const MAGIC: &[u8; 8] = b"MSTZCKPT";
/// Version 4: the run's identity and the CSV's checksum in `files` (version 3: the points' service
/// slots and the service state typed).
const VERSION: u32 = 4;

/// The checkpoint's file name in a run folder.
pub const FILE_NAME: &str = "checkpoint.mstzckpt";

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
}

/// Errors reading a checkpoint; each names the file.
pub type CheckpointError = FileError;

impl Checkpoint {
    /// The checkpoint path of run folder `dir`.
    pub fn path_in(dir: &Path) -> PathBuf {
        dir.join(FILE_NAME)
    }

    /// Writes the checkpoint into run folder `dir` atomically (temporary file, fsync, rename).
    pub fn save(&self, dir: &Path) -> Result<(), CheckpointError> {
        framed::save(&Self::path_in(dir), MAGIC, VERSION, self)
    }

    /// Reads the checkpoint of run folder `dir`, checking frame and contents.
    pub fn load(dir: &Path) -> Result<Self, CheckpointError> {
        let path = Self::path_in(dir);
        let c: Checkpoint = framed::load(&path, MAGIC, VERSION, "mstz checkpoint")?;
        if !c.state.fits(c.points.len()) {
            return Err(CheckpointError::Decode {
                path: path.display().to_string(),
                message: "inconsistent array lengths".into(),
            });
        }
        Ok(c)
    }
}
