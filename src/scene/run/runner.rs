//! The run's state as the macro solver steps it ([`Runner`]), and the helpers every part
//! of the loop uses on it: the evaluation of the points, the ranks' agreement, the fields
//! of a snapshot.

use std::path::PathBuf;
use std::time::Instant;

use nalgebra::Matrix3;

use crate::fe::dynamics::Model;
use crate::fe::grips::Grips;
use crate::output::memory::MemoryRecord;
use crate::output::progress::Progress;
use crate::output::run_files::Snapshot;
use crate::parallel::Ranks;
use crate::rs_cell::Fingerprints;
use crate::scene::Scene;
use crate::scene::error::RunError;
use crate::scene::loading::Program;
use crate::scene::points::{Points, StepAnswers};
use crate::scene::state::LoopState;
use crate::stress::RunService;

/// The run's state, as the macro solver steps it.
pub(super) struct Runner<'a> {
    pub(super) scene: &'a Scene,
    pub(super) scene_path: PathBuf,
    pub(super) model: Model,
    pub(super) grips: Grips,
    /// The explicit time step (s; the clock of the loading program's holds) and the stable
    /// one, and the grips' full speed (m/s).
    pub(super) dt: f64,
    pub(super) dt_stable: f64,
    pub(super) speed: f64,
    /// This rank's quadrature points, and what it knows of the others'.
    pub(super) points: Points,
    pub(super) ranks: &'a dyn Ranks,
    /// What changes from step to step.
    pub(super) s: LoopState,
    pub(super) out: PathBuf,
    pub(super) progress: Progress,
    /// The loading program, taken by `run`.
    pub(super) program: Option<Program>,
    pub(super) rate: f64,
    pub(super) stress_pa: f64,
    pub(super) cells_used: usize,
    pub(super) library: Fingerprints,
    pub(super) stopped_early: bool,
    /// This process's memory by kind, sampled after each step.
    pub(super) memory: MemoryRecord,
}

/// Evaluates this rank's `points` at `f` with `service` (the factor pool granting its room
/// first) and gathers every point's answer; the state counts the relaxations, force
/// evaluations, costs and relaxation time.
pub(super) fn evaluate_points(
    points: &mut Points,
    s: &mut LoopState,
    service: &dyn RunService,
    ranks: &dyn Ranks,
    f: &[Matrix3<f64>],
) -> Result<StepAnswers, RunError> {
    if let Some(exact) = service.exact() {
        exact.pool().before_batch(&points.local);
    }
    let start = Instant::now();
    let answers = points.evaluate(service, f, s.step, ranks, &mut s.ranks)?;
    s.phases.relaxation += start.elapsed().as_secs_f64();
    let cores = rayon::current_num_threads() * ranks.size();
    s.relaxation_times.add_times(&answers.times, cores);
    s.exact += answers.relaxed.iter().filter(|&&r| r).count() as u64;
    s.force_evals += answers.force_evals;
    s.costs.merge(&answers.costs);
    Ok(answers)
}

/// Every rank's `result`, agreed on: Ok on every rank when all succeeded, else an error on
/// every rank (a rank's own, or the message of the lowest rank that failed).
pub(super) fn agreed<T>(ranks: &dyn Ranks, result: Result<T, RunError>) -> Result<T, RunError> {
    let failure = result.as_ref().err().map(|e| format!("{}\n{e}", e.stage()));
    match ranks.agree(failure) {
        None => result,
        Some((rank, said)) => Err(match result {
            Err(e) => e,
            Ok(_) => RunError::on_rank(rank, &said),
        }),
    }
}

/// The fields of the state at the end of a step, for a snapshot or a map.
pub(super) fn snapshot<'b>(
    s: &'b LoopState,
    model: &'b Model,
    plastic: &'b [i32],
    cells: &'b [i32],
) -> Snapshot<'b> {
    Snapshot {
        step: s.step,
        time: s.time,
        model,
        kin: &s.kin,
        f: &s.f,
        sigma: &s.sigma,
        plastic_events: plastic,
        rs_cell: cells,
    }
}
