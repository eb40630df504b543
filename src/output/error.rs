//! Why an output of a run folder could not be written or continued.

use std::path::Path;

use thiserror::Error;

/// Why an output could not be written; each names the file.
#[derive(Debug, Error)]
pub enum OutputError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Plot { path: String, message: String },
    #[error(
        "{path}: another mstz run (pid {holder}) is writing into this folder; wait for it, or choose another --out"
    )]
    Locked { path: String, holder: String },
    #[error(
        "{path} holds an earlier run's outputs ({files}): continue that run with `mstz run --resume {path}`, choose another --out, or pass --overwrite to delete them first"
    )]
    Earlier { path: String, files: String },
    #[error(
        "{path}: {found} bytes, shorter than the {expected} the checkpoint recorded: the file was cut after the checkpoint; the run cannot be resumed"
    )]
    Shortened {
        path: String,
        found: u64,
        expected: u64,
    },
    #[error(
        "{path}: its first {bytes} bytes differ from those the checkpoint recorded (CRC-32 {found:08x}, expected {expected:08x}): the file was changed, or the checkpoint belongs to another run"
    )]
    Changed {
        path: String,
        bytes: u64,
        found: u32,
        expected: u32,
    },
    #[error(
        "{path}: the checkpoint belongs to run {checkpoint} (started {started}), the folder to run {folder}: refusing to continue another run's files"
    )]
    ForeignCheckpoint {
        path: String,
        checkpoint: String,
        started: String,
        folder: String,
    },
    #[error("{path}: listed in the checkpoint's ParaView series but missing")]
    Missing { path: String },
}

impl OutputError {
    pub(super) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Self::Io {
            path: path.display().to_string(),
            source,
        }
    }
}
