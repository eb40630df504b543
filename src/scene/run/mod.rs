//! The run loop: a scene's steps, from its first step (or a checkpoint) to the end of its
//! loading program.
//!
//! The loop owns the steps and never asks which solver takes them: a [`MacroSolver`]
//! (scene/run/solver.rs) takes each one — explicit dynamics (scene/run/explicit.rs: drive
//! the grips, F per element, the stress service's P, internal forces, velocities) or
//! quasi-static Newton (scene/run/quasi_static.rs: trials of F until the nodal forces
//! balance) — on the state it steps ([`Runner`], scene/run/runner.rs). After each step the
//! exact service keeps its factor budget and the ranks rebalance when due; then the step is
//! handed to the [`Observers`] (scene/run/observers.rs): the outputs (output/run_files.rs:
//! the CSV is flushed every row, so a failed run leaves everything up to its last step), the
//! checkpoints, the stop signal and the progress bar, and at the end `summary.json`
//! (output/summary.rs), which says how the run ended. What changes from step to step is one
//! [`LoopState`] (scene/state.rs), which a checkpoint saves whole.

mod explicit;
mod finish;
mod observers;
mod outputs;
mod quasi_static;
mod resume;
mod runner;
mod solver;

use explicit::ExplicitSolver;
use observers::{Checkpoints, Observers};
use quasi_static::QuasiStaticSolver;
use runner::{Runner, agreed};
use solver::{MacroSolver, Stepped};

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use super::Scene;
use super::build::{
    build_mesh, cell_choices, check_memory, diagnostics, grips, model_and_time_step,
};
use super::checkpoint::Checkpoint;
pub use super::error::{NoRecord, RunError, SetupError};
use super::loading::Program;
use super::points::Points;
use super::state::LoopState;
use crate::fe::explicit::Explicit;
use crate::fe::grips::Drive;
use crate::output::error::OutputError;
use crate::output::folder::{FolderLock, RunIdentity, take_folder};
use crate::output::memory::{MemoryKinds, MemoryRecord, resident_bytes};
use crate::output::progress::Progress;
use crate::output::run_files::RunFiles;
use crate::output::summary::{Status, Summary};
use crate::parallel::{Partition, Ranks};
use crate::rs_cell::Library;
use crate::stress::{PointState, RunService};

pub use crate::stop::{request_stop, stop_requested};

/// Options that are not part of the scene.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub out_dir: PathBuf,
    /// Draw a progress bar (it also hides itself when stderr is not a terminal).
    pub progress: bool,
    /// Continue from this checkpoint of the run in `out_dir` (the service must already hold
    /// the checkpoint's service state, see [`RunService::restore`]).
    pub resume: Option<Arc<Checkpoint>>,
    /// A new run deletes an earlier run's outputs in `out_dir` instead of refusing the folder.
    pub overwrite: bool,
    /// Run even when the memory estimate exceeds the memory available.
    pub allow_memory: bool,
}

/// Runs a scene into `options.out_dir`. The summary is written also when the run fails.
pub fn run_scene(
    scene: &Scene,
    scene_path: &Path,
    library: &Library,
    service: &dyn RunService,
    options: &RunOptions,
) -> Result<Summary, RunError> {
    let wall = Instant::now();
    let ranks = crate::parallel::world();
    let out = &options.out_dir;
    let (mut runner, mut observers) =
        start(scene, scene_path, library, service, options, ranks, wall)?;
    runner.points.gather_plastic_events(ranks);
    runner.s.phases.setup = wall.elapsed().as_secs_f64();
    let mut solver = solver_for(&runner);
    let result = (runner.run(&mut *solver, &mut observers, service)).map_err(|e| match e {
        RunError::Abandoned { step, .. } => RunError::Abandoned {
            step,
            checkpoint: observers.checkpoints.last_step,
            dir: out.display().to_string(),
        },
        e => e,
    });
    let (status, message) = end_status(&result, &runner, scene);
    // An interrupted run leaves the final outputs to the run that resumes it.
    let summary = observers.finish(&mut runner, status, message, wall.elapsed(), service);
    match (result, summary) {
        (Ok(()), Ok(s)) => {
            // A finished run needs no checkpoint; failed and interrupted runs keep theirs.
            observers.remove_checkpoint(&runner);
            Ok(s)
        }
        (Err(e), Err(RunError::Summary(w))) => Err(e.recorded_by(Err(w))),
        (Err(e), _) => Err(e),
        (Ok(()), Err(e)) => Err(e),
    }
}

/// The run made ready on every rank: rank 0 takes the folder, every rank builds its runner
/// and the ranks agree. A new run that could not start says so in its folder; a resume
/// that could not leaves the interrupted run's summary as it was.
fn start<'a>(
    scene: &'a Scene,
    scene_path: &Path,
    library: &Library,
    service: &dyn RunService,
    options: &RunOptions,
    ranks: &'static dyn Ranks,
    wall: Instant,
) -> Result<(Runner<'a>, Observers), RunError> {
    let out = &options.out_dir;
    // rank 0 alone takes the folder and writes in it
    let lock = ranks.is_root().then(|| {
        std::fs::create_dir_all(out).map_err(|source| OutputError::Io {
            path: out.display().to_string(),
            source,
        })?;
        take_folder(out, options.resume.is_none(), options.overwrite)
    });
    let took_folder = matches!(lock, Some(Ok(_)));
    let runner = match lock.transpose() {
        Ok(lock) => super::build::stop_grace()
            .map(crate::stop::set_grace)
            .map_err(RunError::from)
            .and_then(|()| Runner::new(scene, scene_path, library, service, options, lock, ranks)),
        Err(e) => Err(e.into()),
    };
    agreed(ranks, runner).map_err(|e| {
        if !ranks.is_root() {
            e
        } else if !took_folder {
            e.unrecorded(NoRecord::FolderNotTaken)
        } else if options.resume.is_some() {
            e.unrecorded(NoRecord::EarlierKept)
        } else {
            let summary =
                Summary::setup_failed(&scene.title, e.stage(), e.to_string(), wall.elapsed());
            e.recorded_by(summary.write(out))
        }
    })
}

/// The status and message the summary gives a run that ended with `result`.
fn end_status(
    result: &Result<(), RunError>,
    runner: &Runner,
    scene: &Scene,
) -> (Status, Option<String>) {
    match result {
        Ok(()) if runner.stopped_early => (
            Status::StoppedAtMaxSteps,
            Some(format!(
                "stopped at time.max_steps = {}",
                scene.time.max_steps
            )),
        ),
        Ok(()) => (Status::Completed, None),
        Err(e) if e.is_interruption() => (Status::Interrupted, Some(e.to_string())),
        Err(e) => (Status::Failed, Some(e.to_string())),
    }
}

impl<'a> Runner<'a> {
    fn new(
        scene: &'a Scene,
        scene_path: &Path,
        library: &Library,
        service: &dyn RunService,
        options: &RunOptions,
        lock: Option<FolderLock>,
        ranks: &'a dyn Ranks,
    ) -> Result<(Self, Observers), RunError> {
        let mesh = build_mesh(scene, scene_path)?;
        let choices = cell_choices(scene, library, mesh.element_count())?;
        let cells: Vec<usize> = choices.iter().map(|c| c.0).collect();
        let cells_used = cells
            .iter()
            .collect::<std::collections::BTreeSet<_>>()
            .len();
        let resume = options.resume.as_deref();
        let partition = partition(scene, &cells, ranks, resume)?;
        let local: Vec<PointState> = partition.owned[ranks.rank()]
            .iter()
            .map(|&e| PointState::new(e, &library.cells[cells[e]], choices[e].1))
            .collect();
        let (model, dt, dt_stable) = model_and_time_step(scene, library, mesh, &choices)?;
        check_memory(service, &local, options.allow_memory, ranks)?;
        let grips = grips(scene, &model.mesh)?;
        let (speed, rate) = scene.loading.speed_and_rate(grips.gauge)?;
        let out = &options.out_dir;
        let files = run_files(scene, library, out, lock, resume)?;
        let program = match resume {
            Some(ck) => ck.program.clone(),
            None => scene.loading.program()?,
        };
        let estimate = step_estimate(scene, &program, rate, dt);
        if ranks.size() > 1 && scene.diagnostics.is_some() {
            return Err(SetupError::NotOnRanks {
                what: "[diagnostics] (the cluster report)",
                hint: ", or leave [diagnostics] out",
            }
            .into());
        }
        let diagnostics = diagnostics(scene, library, &local, resume)?;
        let mut runner = Self {
            scene,
            // (absolute, so that the checkpoint resumes from any working directory)
            scene_path: std::path::absolute(scene_path).unwrap_or_else(|_| scene_path.into()),
            s: LoopState::at_rest(model.nodes(), model.elements()),
            model,
            grips,
            dt,
            dt_stable,
            speed,
            points: Points::new(local, partition, cells, ranks),
            ranks,
            out: out.clone(),
            progress: Progress::new(
                options.progress && scene.output.progress && ranks.is_root(),
                ranks.is_root(),
                estimate,
            ),
            program: Some(program),
            rate,
            stress_pa: scene.units.stress_pa(),
            cells_used,
            library: library.fingerprints(),
            stopped_early: false,
            memory: MemoryRecord::default(),
        };
        let mut observers = Observers {
            files,
            diagnostics,
            checkpoints: Checkpoints::new(),
        };
        if let Some(ck) = resume {
            runner.restore(ck, &mut observers.checkpoints)?;
        }
        Ok((runner, observers))
    }

    /// The loop: `solver` takes the steps of the loading program; each step's state goes to
    /// the `observers`: the outputs, then the checkpoints, the stop signal and the progress
    /// bar.
    fn run(
        &mut self,
        solver: &mut dyn MacroSolver,
        observers: &mut Observers,
        service: &dyn RunService,
    ) -> Result<(), RunError> {
        let mut program = self.program.take().expect("the program is built in new()");
        if observers.checkpoints.resumed_from.is_none() {
            solver.start(self, service)?;
            let first = observers.write_row(self);
            agreed(self.ranks, first)?;
        }
        while !program.finished() {
            if self.s.step >= self.scene.time.max_steps {
                self.progress.warn(format!(
                    "stopping at time.max_steps = {} before the loading program ended",
                    self.scene.time.max_steps
                ));
                self.stopped_early = true;
                break;
            }
            let direction = program.velocity_factor(self.s.strain, self.s.stress_mpa);
            if program.finished() {
                break;
            }
            let previous = self.s.strain;
            if solver.step(self, service, &mut program, direction)? == Stepped::LegEnded {
                continue;
            }
            self.after_equilibrium(service);
            let outputs = observers.after_step(self, &mut program, previous);
            agreed(self.ranks, outputs)?;
            observers.between_steps(self, &program, service)?;
        }
        Ok(())
    }

    /// After a step's stresses are in: the exact service's factor budget, and the balance of
    /// the ranks when due.
    fn after_equilibrium(&mut self, service: &dyn RunService) {
        // sampled before the budget drops the oldest factors: the step's high point
        self.sample_memory(service);
        if let Some(exact) = service.exact() {
            exact.pool().keep_budget(&mut self.points.local);
        }
        let b = &self.scene.balance;
        if self.ranks.size() > 1 && b.every_steps > 0 && self.s.step.is_multiple_of(b.every_steps) {
            let by_cell = self.scene.cache.enabled;
            let moved = (self.points).rebalance(service, self.ranks, by_cell, b.min_gain);
            if moved > 0 {
                self.s.ranks.migrations += moved as u64;
                self.progress.say(format!(
                    "step {}: {moved} points moved between ranks to balance their load",
                    self.s.step
                ));
            }
        }
    }

    /// Samples this process's memory by kind after a step (summary.json's `memory`).
    fn sample_memory(&mut self, service: &dyn RunService) {
        let local = &self.points.local;
        let sum = |f: fn(&PointState) -> usize| local.iter().map(f).sum::<usize>();
        let kinds = MemoryKinds::from_bytes(
            resident_bytes(),
            sum(|p| p.slots.relax.factor_bytes()),
            sum(|p| p.slots.relax.list_bytes()),
            service.cache().map_or(0, |c| c.bytes()),
            sum(PointState::own_bytes),
        );
        self.memory.add(self.s.step, kinds);
    }

    /// The points' plastic events and library cells, as the field files hold them.
    fn point_fields(&self) -> (Vec<i32>, Vec<i32>) {
        let int = |v: u64| i32::try_from(v).unwrap_or(i32::MAX);
        let p = &self.points;
        p.plastic_events
            .iter()
            .zip(&p.cells)
            .map(|(&e, &c)| (int(e), int(c as u64)))
            .unzip()
    }
}

/// The solver the scene asks for, for the run `run` was built into.
fn solver_for(run: &Runner) -> Box<dyn MacroSolver> {
    let scene = run.scene;
    if scene.solver.is_quasi_static() {
        return Box::new(QuasiStaticSolver::new(run));
    }
    Box::new(ExplicitSolver {
        explicit: Explicit {
            dt: run.dt,
            damping: scene.time.damping,
        },
        drive: Drive {
            speed: run.speed,
            ramp: scene.loading.ramp_seconds,
        },
    })
}

/// The run folder's files (rank 0, which holds the folder's `lock`): made afresh, or
/// continued where the checkpoint left them.
fn run_files(
    scene: &Scene,
    library: &Library,
    out: &Path,
    lock: Option<FolderLock>,
    resume: Option<&Checkpoint>,
) -> Result<Option<RunFiles>, OutputError> {
    Ok(match (resume, lock) {
        (_, None) => None,
        (None, Some(lock)) => {
            let scene_json = serde_json::to_vec(scene).expect("a scene serialises");
            let identity = RunIdentity::new(crc32fast::hash(&scene_json), library.fingerprint());
            Some(RunFiles::create(out, lock, identity)?)
        }
        (Some(ck), Some(lock)) => Some(RunFiles::resume(out, lock, &ck.files)?),
    })
}

/// About how many steps `program` takes (for the progress bar), at most `time.max_steps`.
fn step_estimate(scene: &Scene, program: &Program, rate: f64, dt: f64) -> u64 {
    // each moving leg costs about one ramp time, the last one half (no slowing down)
    let ramps = scene.loading.ramp_seconds * (program.moving_legs() as f64 - 0.5).max(0.0);
    let estimate = if scene.solver.is_quasi_static() {
        program.strain_path_length() / scene.solver.strain_step
    } else {
        (program.strain_path_length() / rate + program.hold_time() + ramps) / dt
    };
    estimate.ceil().min(scene.time.max_steps as f64) as u64
}

/// The partition of the points over the ranks: a resumed run's as its checkpoint keeps it;
/// else by library cell with the cache (a cell's branches stay on one rank), by point
/// without.
fn partition(
    scene: &Scene,
    cells: &[usize],
    ranks: &dyn Ranks,
    resume: Option<&Checkpoint>,
) -> Result<Partition, SetupError> {
    if let Some(ck) = resume {
        let written = ck.ranks.as_ref().map_or(1, |r| r.partition.ranks());
        if written != ranks.size() {
            return Err(SetupError::RankCount {
                written,
                ranks: ranks.size(),
            });
        }
        if let Some(r) = &ck.ranks {
            return Ok(r.partition.clone());
        }
    }
    let by_cell = scene.cache.enabled;
    let group: Vec<usize> = if by_cell {
        cells.to_vec()
    } else {
        (0..cells.len()).collect()
    };
    Ok(Partition::new(
        &group,
        &vec![1.0; cells.len()],
        ranks.size(),
        by_cell,
    )?)
}
