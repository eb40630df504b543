//! Crate errors: one enum per module, gathered in [`Error`].
//!
//! Messages are lowercase, name the file and the line, key, step, element or point where
//! there is one, and say what was expected and what was found. Each module's enum lives
//! beside its code (the shared ones in error/base.rs); [`Error`] gathers them for callers
//! that handle any of them, as the CLI does.

pub mod base;

use thiserror::Error;

pub use base::{AtomisticError, ConfigError, LibraryError};

/// Any mstz error.
#[derive(Debug, Error)]
pub enum Error {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Atomistic(#[from] AtomisticError),
    #[error(transparent)]
    Library(#[from] LibraryError),
    #[error(transparent)]
    Mesh(#[from] crate::fe::MeshError),
    #[error(transparent)]
    Grips(#[from] crate::fe::grips::GripError),
    #[error(transparent)]
    Gmsh(#[from] crate::io::gmsh::GmshError),
    #[error(transparent)]
    File(#[from] crate::io::framed::FileError),
    #[error(transparent)]
    Stress(#[from] crate::stress::StressError),
    #[error(transparent)]
    CacheFile(#[from] crate::stress::cache::CacheFileError),
    #[error(transparent)]
    Restore(#[from] crate::stress::cache::RestoreError),
    #[error(transparent)]
    Diagnostics(#[from] crate::diagnostics::DiagnosticsError),
    #[error(transparent)]
    Plot(#[from] crate::output::plots::PlotError),
    #[error(transparent)]
    Output(#[from] crate::output::run_files::OutputError),
    #[error(transparent)]
    Summary(#[from] crate::output::summary::SummaryError),
    #[error(transparent)]
    Read(#[from] crate::scene::analysis::ReadError),
    #[error(transparent)]
    Run(#[from] crate::scene::error::RunError),
    #[error(transparent)]
    Reproduce(#[from] crate::reproduce::ReproduceError),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
