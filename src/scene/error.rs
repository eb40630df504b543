//! The errors of a run: why it could not start ([`SetupError`]) and why it stopped
//! ([`RunError`]); each names the step, element, file or key.

use thiserror::Error;

use crate::diagnostics::DiagnosticsError;
use crate::error::base::ConfigError;
use crate::fe::MeshError;
use crate::fe::grips::GripError;
use crate::io::framed::FileError;
use crate::io::gmsh::GmshError;
use crate::output::run_files::OutputError;
use crate::output::summary::SummaryError;
use crate::stress::StressError;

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
    /// Another rank failed (its own error, as it said it, is the message).
    #[error("rank {rank}: {message}")]
    OnRank {
        rank: usize,
        stage: &'static str,
        message: String,
    },
}

/// The stages [`RunError::stage`] names, for an error another rank reported.
const STAGES: [&str; 12] = [
    "scene",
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
            Self::Setup(_) => "cells",
            Self::Output(_) | Self::Summary(_) => "outputs",
            Self::Checkpoint(_) => "checkpoint",
            Self::Diagnostics { .. } => "diagnostics",
            Self::Inverted { .. }
            | Self::Stress { .. }
            | Self::NoEquilibrium { .. }
            | Self::Interrupted { .. } => "step",
        }
    }
}
