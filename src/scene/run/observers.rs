//! What each step of a run is handed to ([`Observers`]): the run folder's files, the
//! diagnostics' recorder and the checkpoints' bookkeeping. Their work is in
//! scene/run/outputs.rs, scene/run/resume.rs and scene/run/finish.rs.

use std::time::Instant;

use super::runner::Runner;
use crate::diagnostics::snapshots::Recorder;
use crate::output::run_files::RunFiles;
use crate::stress::ExactService;

/// What each step is handed to: the run folder's files and the diagnostics' records
/// (scene/run/outputs.rs), the checkpoints (scene/run/resume.rs), the summary at the end
/// (scene/run/finish.rs).
pub(super) struct Observers {
    /// The run's files (rank 0 only).
    pub(super) files: Option<RunFiles>,
    /// The `[diagnostics]` recorder and the exact service that re-relaxes cached states.
    pub(super) diagnostics: Option<(Recorder, ExactService)>,
    pub(super) checkpoints: Checkpoints,
}

/// The warnings about a run's checkpoints, said once each.
#[derive(Debug, Default)]
pub(super) struct Warned {
    /// The `newton` factors are left out of checkpoints (`checkpoint.max_factor_mb`).
    pub(super) factors: bool,
    /// Checkpoints are replaced in place (no room on the disk for two).
    pub(super) in_place: bool,
}

/// When the run's checkpoints were written, and where it resumed.
pub(super) struct Checkpoints {
    /// When the last one was written (or this process started the run).
    pub last: Instant,
    /// The step of the last one written (or resumed from).
    pub last_step: Option<usize>,
    /// The step this process resumed the run from.
    pub resumed_from: Option<usize>,
    pub process_start: Instant,
    pub(super) warned: Warned,
}

impl Checkpoints {
    /// This process's, before its first checkpoint.
    pub fn new() -> Self {
        Self {
            last: Instant::now(),
            last_step: None,
            resumed_from: None,
            process_start: Instant::now(),
            warned: Warned::default(),
        }
    }

    /// Whether a checkpoint of `run` is due after its step.
    pub(super) fn due(&self, run: &Runner<'_>) -> bool {
        let c = &run.scene.checkpoint;
        (c.every_steps > 0 && run.s.step.is_multiple_of(c.every_steps))
            || (c.every_minutes > 0.0
                && self.last.elapsed().as_secs_f64() >= 60.0 * c.every_minutes)
    }
}
