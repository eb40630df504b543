//! The macro solvers a run steps with, behind one interface: explicit dynamics
//! (scene/run/explicit.rs, fe/explicit.rs's central differences) and quasi-static Newton
//! (scene/run/quasi_static.rs, fe/implicit.rs). A solver takes the run's state one step of the
//! loading program's current leg; the loop (scene/run/mod.rs) owns the steps and hands each
//! one to the outputs, the checkpoints and the progress bar, and never asks which solver runs.
//!
//! The solvers live here rather than in fe/ because a step orchestrates what stands above
//! the finite elements — the points, the ranks and the stress service; fe/ holds each
//! scheme's numerics and the [`crate::fe::implicit::Material`] contract they evaluate through.

use super::runner::Runner;
use crate::scene::error::RunError;
use crate::scene::loading::Program;
use crate::stress::RunService;

/// What a step did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Stepped {
    /// The mesh moved to a new equilibrium (or state): the step is counted and reported.
    Advanced,
    /// The leg ended without a step (a hold, to a solver without time).
    LegEnded,
}

/// A scheme that takes the mesh from one step of a loading program to the next.
pub(super) trait MacroSolver {
    /// Before the first step of a new run (not of a resumed one): the state the steps start
    /// from (by default the state at rest as built).
    fn start(&mut self, _run: &mut Runner, _service: &dyn RunService) -> Result<(), RunError> {
        Ok(())
    }

    /// One step of `program`'s current leg, the grips moving in `direction` (±1).
    fn step(
        &mut self,
        run: &mut Runner,
        service: &dyn RunService,
        program: &mut Program,
        direction: f64,
    ) -> Result<Stepped, RunError>;
}
