//! Run outputs: the growing files of a run folder, the summary, progress, and plots.

pub mod markdown;
pub mod plots;
pub mod progress;
pub mod run_files;
pub mod run_folder;
pub mod summary;
