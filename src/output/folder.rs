//! A run folder as a whole: who made it (its identity file), what a run writes there, the
//! lock a run holds while it writes, and taking a folder for a new run or a resumed one.

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::error::OutputError;

/// Who made a run folder's files: written to `.mstz-run` when the run starts and kept in its
/// checkpoints, so a resume continues only the run that wrote the folder.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunIdentity {
    /// Unique per run: the start time (ns since 1970) and process id, in hex.
    pub run_id: String,
    /// The start time (UTC, RFC 3339).
    pub started_utc: String,
    /// CRC-32 of the scene as run (overrides applied).
    pub scene_crc: u32,
    /// The library's fingerprint.
    pub library_crc: u32,
}

/// The identity file of a run folder.
pub const IDENTITY_FILE: &str = ".mstz-run";

impl RunIdentity {
    /// A new run's identity.
    pub fn new(scene_crc: u32, library_crc: u32) -> Self {
        let now = std::time::SystemTime::now();
        let nanos = now
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        Self {
            run_id: format!("{nanos:x}-{:x}", std::process::id()),
            started_utc: humantime::format_rfc3339_seconds(now).to_string(),
            scene_crc,
            library_crc,
        }
    }

    /// The identity recorded in run folder `dir` (None when it has none or it is unreadable).
    pub fn read(dir: &Path) -> Option<Self> {
        let bytes = std::fs::read(dir.join(IDENTITY_FILE)).ok()?;
        serde_json::from_slice(&bytes).ok()
    }

    pub(super) fn write(&self, dir: &Path) -> Result<(), OutputError> {
        let path = dir.join(IDENTITY_FILE);
        let json = serde_json::to_vec_pretty(self).expect("an identity serialises");
        crate::io::write_atomically(&path, &json).map_err(OutputError::io(&path))
    }
}

/// The quasi-static solver's record in a run folder, a line per load step.
pub const SOLVER_LOG: &str = "solver.csv";

/// The names a run writes in its folder (besides the lock): what `--overwrite` deletes and
/// what makes a folder hold an earlier run.
pub const RUN_OUTPUTS: &[&str] = &[
    "stress_strain.csv",
    "stress_strain.png",
    "summary.json",
    "checkpoint.mstzckpt",
    "checkpoint.ranks",
    "final_stress.csv",
    "fields.pvd",
    "fields",
    "maps",
    "clusters.csv",
    "clusters",
    SOLVER_LOG,
    IDENTITY_FILE,
];

/// The outputs of an earlier run in `dir`, by name.
pub fn earlier_outputs(dir: &Path) -> Vec<&'static str> {
    RUN_OUTPUTS
        .iter()
        .copied()
        .filter(|n| dir.join(n).symlink_metadata().is_ok())
        .collect()
}

/// Takes run folder `dir` for a new run: refuses one with an earlier run's outputs unless
/// `overwrite`, which deletes them (and only them) first; the summary of a run that failed
/// before its first step is deleted without asking. Returns what was deleted.
pub fn prepare_new(dir: &Path, overwrite: bool) -> Result<Vec<&'static str>, OutputError> {
    let earlier = earlier_outputs(dir);
    if earlier.is_empty() {
        return Ok(earlier);
    }
    // (the summary of a run that failed before its first step protects nothing)
    let never_started = earlier == [super::summary::SUMMARY_FILE]
        && super::summary::Summary::read(dir).is_ok_and(|s| s.stage.is_some());
    if !overwrite && !never_started {
        return Err(OutputError::Earlier {
            path: dir.display().to_string(),
            files: earlier.join(", "),
        });
    }
    for name in &earlier {
        let path = dir.join(name);
        let removed = if path.is_dir() && !path.is_symlink() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        removed.map_err(OutputError::io(&path))?;
    }
    Ok(earlier)
}

/// Takes run folder `dir` for a run: locked, and for a `new` run cleared of (with
/// `overwrite`) or refused for an earlier run's outputs; what a killed writer left
/// half-written there goes.
pub fn take_folder(dir: &Path, new: bool, overwrite: bool) -> Result<FolderLock, OutputError> {
    let lock = FolderLock::acquire(dir)?;
    if new {
        let deleted = prepare_new(dir, overwrite)?;
        if !deleted.is_empty() {
            eprintln!(
                "deleted the earlier run's {} in {}",
                deleted.join(", "),
                dir.display()
            );
        }
    }
    for stale in crate::io::remove_stale_temporaries(dir).unwrap_or_default() {
        eprintln!("removed {}, left by an interrupted write", stale.display());
    }
    Ok(lock)
}

/// The lock file a run holds in its folder while it writes.
pub const LOCK_FILE: &str = ".mstz.lock";

/// An exclusive advisory lock on a run folder, held while a run writes into it (the
/// operating system releases it when the process ends, however it ends). The lock file holds
/// the owner's process id, for the message of a run that finds the folder taken.
#[derive(Debug)]
pub struct FolderLock {
    _file: std::fs::File,
}

impl FolderLock {
    pub fn acquire(dir: &Path) -> Result<Self, OutputError> {
        let path = dir.join(LOCK_FILE);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(OutputError::io(&path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let holder = std::fs::read_to_string(&path)
                    .ok()
                    .map(|s| s.trim().to_string())
                    .filter(|s| !s.is_empty())
                    .unwrap_or_else(|| "unknown".into());
                return Err(OutputError::Locked {
                    path: dir.display().to_string(),
                    holder,
                });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(OutputError::io(&path)(e)),
        }
        file.set_len(0)
            .and_then(|()| write!(file, "{}", std::process::id()))
            .map_err(OutputError::io(&path))?;
        Ok(Self { _file: file })
    }
}
