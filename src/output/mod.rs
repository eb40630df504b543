//! Run outputs: the growing files of a run folder, the summary, progress, and plots. Reading
//! a run folder back is the [`crate::analysis`] layer's.

pub mod error;
pub mod folder;
pub mod memory;
pub mod plots;
pub mod progress;
pub mod run_files;
pub mod summary;
