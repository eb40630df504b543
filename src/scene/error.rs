//! The errors of a run: why it could not start ([`SetupError`]) and why it stopped
//! ([`RunError`]); each names the step, element, file or key.

use thiserror::Error;

use crate::diagnostics::DiagnosticsError;
use crate::error::base::{ConfigError, LibraryError};
use crate::fe::MeshError;
use crate::fe::grips::GripError;
use crate::io::framed::FileError;
use crate::io::gmsh::GmshError;
use crate::output::error::OutputError;
use crate::output::summary::SummaryError;
use crate::stress::StressError;
use crate::stress::cache::{CacheFileError, RestoreError};

/// Why a run could not start.
#[derive(Debug, Error)]
pub enum SetupError {
    #[error("the library has no cells")]
    EmptyLibrary,
    #[error("cells.cell = {cell} but the library has {cells} cells (0..{last})", last = cells - 1)]
    NoSuchCell { cell: usize, cells: usize },
    #[error("library cell {0}: cannot compute its elastic moduli")]
    Moduli(usize),
    #[error(
        "time step {dt:e} s exceeds the stable step 2/ω_max = {stable:e} s of this mesh and its cells (the explicit scheme would blow up); set time.dt <= {stable:e} or time.safety <= 1"
    )]
    Unstable { dt: f64, stable: f64 },
    #[error(
        "the run would hold about {estimate_gib:.1} GiB, over 90 % of the {available_gib:.1} GiB available (MSTZ_MEMORY_GB, or the machine's memory); use relaxation.minimiser = \"lbfgs\" (no Hessian factors), a smaller cache.capacity or a coarser mesh, or pass --allow-memory to run anyway"
    )]
    Memory {
        estimate_gib: f64,
        available_gib: f64,
    },
    #[error("{name} = '{value}' is not {expected}")]
    Setting {
        name: &'static str,
        value: String,
        expected: &'static str,
    },
    #[error(
        "the checkpoint was written with a different RS-cell library; resume with the library the run started with"
    )]
    ForeignLibrary,
    #[error(
        "the checkpoint holds {points} elements and {nodes} nodes, the scene's mesh {elements} and {mesh_nodes}"
    )]
    CheckpointMismatch {
        points: usize,
        nodes: usize,
        elements: usize,
        mesh_nodes: usize,
    },
    #[error(transparent)]
    Ranks(#[from] crate::parallel::PartitionError),
    #[error("{what} is not available on more than one rank yet: run it on one rank{hint}")]
    NotOnRanks {
        what: &'static str,
        hint: &'static str,
    },
    #[error(
        "the checkpoint was written by {written} ranks and this run has {ranks}: resume it with `mpirun -np {written}` (a checkpoint's points and cache branches are split between its ranks' files)"
    )]
    RankCount { written: usize, ranks: usize },
    #[error(
        "cannot load the scene's library '{path}' (build it with `mstz library build --out {path}`): {source}"
    )]
    Library {
        path: String,
        #[source]
        source: LibraryError,
    },
    #[error("cannot build the default library: {0}")]
    DefaultLibrary(#[source] LibraryError),
    #[error("rank {rank}: {message}")]
    LibraryOnRank { rank: usize, message: String },
    #[error("refusing a bad cache file (delete it, or set cache.load = false): {0}")]
    CacheFile(#[source] CacheFileError),
    #[error("cannot restore the stress service from the checkpoint: {0}")]
    Restore(#[source] RestoreError),
    #[error(
        "cannot resume {dir}: the scene's {what} {path} is not there{}",
        if *relative { " (the path is relative to the working directory the run was started in: resume from there)" } else { "" }
    )]
    InputMoved {
        dir: String,
        what: &'static str,
        path: String,
        relative: bool,
    },
}

/// Why a run stopped early.
#[derive(Debug, Error)]
pub enum RunError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error(transparent)]
    Gmsh(#[from] GmshError),
    #[error(transparent)]
    Grips(#[from] GripError),
    #[error(transparent)]
    Setup(#[from] SetupError),
    #[error(
        "step {step}: element {element}: element inverted or degenerate (det F = {det:e}); reduce time.dt or time.safety, or the loading rate"
    )]
    Inverted {
        step: usize,
        element: usize,
        det: f64,
    },
    #[error("step {step}: element {element}: {source}")]
    Stress {
        step: usize,
        element: usize,
        #[source]
        source: StressError,
    },
    #[error(
        "step {step}: no equilibrium on the way from strain {from:.6} to {to:.6} (reached {reached:.6}; the increment was cut {cuts} times, to {smallest:.3e} strain): {reason}. Try a smaller solver.strain_step or solver.min_strain_step, a larger solver.max_iterations or solver.max_pseudo_steps, or the explicit solver"
    )]
    NoEquilibrium {
        step: usize,
        from: f64,
        to: f64,
        reached: f64,
        smallest: f64,
        cuts: usize,
        reason: String,
    },
    #[error("step {step}: diagnostics: {source}")]
    Diagnostics {
        step: usize,
        #[source]
        source: DiagnosticsError,
    },
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error(transparent)]
    Summary(#[from] SummaryError),
    #[error("cannot write the checkpoint (any earlier one is intact): {0}")]
    Checkpoint(FileError),
    #[error(
        "interrupted at step {step}; checkpoint written; continue with `mstz run --resume {dir}`"
    )]
    Interrupted { step: usize, dir: String },
    /// A stop came while a step was under way and the step had not ended within the grace
    /// of src/stop.rs: the step was given up, the last checkpoint (if any) is the run's state.
    #[error("{}", abandoned_message(*step, *checkpoint, dir))]
    Abandoned {
        step: usize,
        /// The step of the last checkpoint written (or resumed from).
        checkpoint: Option<usize>,
        dir: String,
    },
    /// A failure that left no summary.json of its own: `record` says what the folder holds.
    #[error("{error}")]
    NotRecorded {
        error: Box<RunError>,
        record: NoRecord,
    },
    /// Another rank failed (its own error, as it said it, is the message).
    #[error("rank {rank}: {message}")]
    OnRank {
        rank: usize,
        stage: &'static str,
        message: String,
    },
}

/// Why a failed run's folder holds no summary.json of the attempt that failed.
#[derive(Debug, Clone, PartialEq)]
pub enum NoRecord {
    /// The folder was not taken (another run holds it, or it holds an earlier run's
    /// outputs): nothing in it was written by this attempt.
    FolderNotTaken,
    /// A resume that could not start leaves the interrupted run's summary and checkpoint
    /// as they were.
    EarlierKept,
    /// Writing summary.json failed, for this reason (no space, no permission, ...).
    WriteFailed(String),
}

/// The stages [`RunError::stage`] names, for an error another rank reported.
const STAGES: [&str; 13] = [
    "scene",
    "settings",
    "mesh",
    "grips",
    "time step",
    "memory",
    "checkpoint",
    "ranks",
    "cells",
    "outputs",
    "diagnostics",
    "step",
    "run",
];

impl RunError {
    /// The error another rank reported as `stage`, a newline and its message.
    pub fn on_rank(rank: usize, said: &str) -> Self {
        let (stage, message) = said.split_once('\n').unwrap_or(("run", said));
        let stage = STAGES.iter().find(|s| **s == stage).unwrap_or(&"run");
        Self::OnRank {
            rank,
            stage,
            message: message.to_string(),
        }
    }

    /// The part of a run an error stopped: `scene`, `mesh`, `grips`, `cells`, `time step`,
    /// `memory`, `checkpoint`, `outputs`, `diagnostics` or `step` (a failure while stepping).
    pub fn stage(&self) -> &'static str {
        match self {
            Self::Config(_) => "scene",
            Self::Mesh(_) | Self::Gmsh(_) => "mesh",
            Self::Grips(_) => "grips",
            Self::Setup(SetupError::Unstable { .. }) => "time step",
            Self::Setup(SetupError::Memory { .. }) => "memory",
            Self::Setup(SetupError::Setting { .. }) => "settings",
            Self::Setup(
                SetupError::ForeignLibrary
                | SetupError::CheckpointMismatch { .. }
                | SetupError::RankCount { .. },
            ) => "checkpoint",
            Self::Setup(SetupError::Ranks(_) | SetupError::NotOnRanks { .. }) => "ranks",
            Self::OnRank { stage, .. } => stage,
            Self::NotRecorded { error, .. } => error.stage(),
            Self::Setup(_) => "cells",
            Self::Output(_) | Self::Summary(_) => "outputs",
            Self::Checkpoint(_) => "checkpoint",
            Self::Diagnostics { .. } => "diagnostics",
            Self::Inverted { .. }
            | Self::Stress { .. }
            | Self::NoEquilibrium { .. }
            | Self::Interrupted { .. }
            | Self::Abandoned { .. } => "step",
        }
    }

    /// Whether the run stopped because a stop was asked for (its state kept in a checkpoint
    /// where one was written).
    pub fn is_interruption(&self) -> bool {
        match self {
            Self::NotRecorded { error, .. } => error.is_interruption(),
            e => matches!(e, Self::Interrupted { .. } | Self::Abandoned { .. }),
        }
    }

    /// The failure itself, without what became of its record.
    pub fn cause(&self) -> &RunError {
        match self {
            Self::NotRecorded { error, .. } => error.cause(),
            e => e,
        }
    }

    /// Where the failure is written down: `None` when its summary.json is in the run
    /// folder, else why not.
    pub fn missing_record(&self) -> Option<&NoRecord> {
        match self {
            Self::NotRecorded { record, .. } => Some(record),
            _ => None,
        }
    }

    /// `self`, and whether `written` (the summary's write) failed.
    pub(crate) fn recorded_by(self, written: Result<(), SummaryError>) -> Self {
        match written {
            Ok(()) => self,
            Err(e) => self.unrecorded(NoRecord::WriteFailed(e.to_string())),
        }
    }

    pub(crate) fn unrecorded(self, record: NoRecord) -> Self {
        Self::NotRecorded {
            error: Box::new(self),
            record,
        }
    }
}

fn abandoned_message(step: usize, checkpoint: Option<usize>, dir: &str) -> String {
    let grace = crate::stop::grace().as_secs_f64();
    let head = format!(
        "interrupted during step {step}, which had not ended {grace} s after the stop and was abandoned"
    );
    match checkpoint {
        Some(c) => format!(
            "{head}; the checkpoint of step {c} is kept: continue with `mstz run --resume {dir}`"
        ),
        None => format!(
            "{head}; no checkpoint had been written (see checkpoint.every_minutes), so the run cannot be resumed"
        ),
    }
}
