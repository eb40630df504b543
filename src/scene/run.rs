//! The run loop: a scene's explicit FE² steps, from its first step (or a checkpoint) to the
//! end of its loading program.
//!
//! Each step: prescribed velocities → displacement update → F per element (fe/explicit.rs)
//! → the stress service relaxes every quadrature point (in parallel) → internal forces →
//! velocity update → nominal strain and stress from the grips (fe/grips.rs) → the loading
//! program decides the next drive. Outputs are written as the run goes (output/run_files.rs:
//! the CSV is flushed every row), so a failed run leaves everything up to its last step, and
//! `summary.json` (output/summary.rs) says how it ended. What changes from step to step is
//! one [`LoopState`] (scene/state.rs), which a checkpoint saves whole.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::build::{
    assign_cells, build_mesh, check_memory, diagnostics, grips, model_and_time_step,
};
use super::checkpoint::Checkpoint;
pub use super::error::{RunError, SetupError};
use super::loading::{Leg, Program};
use super::state::LoopState;
use super::{DampingReference, Scene};
use crate::atomistic::minimise::MinimiserKind;
use crate::diagnostics::report::write_report;
use crate::diagnostics::snapshots::Recorder;
use crate::fe::dynamics::Model;
use crate::fe::explicit::{Explicit, Inverted};
use crate::fe::grips::{Drive, Grips};
use crate::output::progress::Progress;
use crate::output::run_files::{
    FolderLock, OutputError, Row, RunFiles, RunIdentity, Snapshot, take_folder,
};
use crate::output::summary::{FactorCounts, Status, Summary};
use crate::rs_cell::Library;
use crate::stress::cache::CacheReport;
use crate::stress::{ExactService, PointState, RunService};

/// Set by a Ctrl-C handler: the run writes a checkpoint at the end of its step and stops.
static STOP_REQUESTED: AtomicBool = AtomicBool::new(false);

/// Asks a running scene to checkpoint and stop (safe to call from a signal handler thread).
pub fn request_stop() {
    STOP_REQUESTED.store(true, Ordering::SeqCst);
}

/// Whether a stop was requested.
pub fn stop_requested() -> bool {
    STOP_REQUESTED.load(Ordering::SeqCst)
}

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
    let out = &options.out_dir;
    std::fs::create_dir_all(out).map_err(|source| OutputError::Io {
        path: out.display().to_string(),
        source,
    })?;
    let lock = take_folder(out, options.resume.is_none(), options.overwrite)?;
    let mut runner = match Runner::new(scene, scene_path, library, options, lock) {
        Ok(r) => r,
        Err(e) => {
            // A new run that could not start says so in its folder; a resume that could not
            // leaves the interrupted run's summary as it was.
            if options.resume.is_none() {
                let summary =
                    Summary::setup_failed(&scene.title, e.stage(), e.to_string(), wall.elapsed());
                let _ = summary.write(out);
            }
            return Err(e);
        }
    };
    runner.s.phases.setup = wall.elapsed().as_secs_f64();
    let result = runner.run(service);
    let (status, message) = match &result {
        Ok(()) if runner.stopped_early => (
            Status::StoppedAtMaxSteps,
            Some(format!(
                "stopped at time.max_steps = {}",
                scene.time.max_steps
            )),
        ),
        Ok(()) => (Status::Completed, None),
        Err(e @ RunError::Interrupted { .. }) => (Status::Interrupted, Some(e.to_string())),
        Err(e) => (Status::Failed, Some(e.to_string())),
    };
    // An interrupted run leaves the final outputs to the session that resumes it.
    let summary = runner.finish(status, message, wall.elapsed(), service.report().cache);
    match (result, summary) {
        (Ok(()), Ok(s)) => {
            // A finished run needs no checkpoint; failed and interrupted runs keep theirs.
            let _ = std::fs::remove_file(Checkpoint::path_in(out));
            Ok(s)
        }
        (Err(e), _) => Err(e),
        (Ok(()), Err(e)) => Err(e),
    }
}

/// The fields of the state at the end of a step, for a snapshot or a map.
fn snapshot<'b>(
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

struct Runner<'a> {
    scene: &'a Scene,
    scene_path: PathBuf,
    model: Model,
    grips: Grips,
    drive: Drive,
    explicit: Explicit,
    states: Vec<PointState>,
    /// What changes from step to step.
    s: LoopState,
    files: RunFiles,
    progress: Progress,
    /// The loading program, taken by `run`.
    program: Option<Program>,
    /// The `[diagnostics]` recorder and the exact service that re-relaxes cached states.
    diagnostics: Option<(Recorder, ExactService)>,
    rate: f64,
    dt_stable: f64,
    stress_pa: f64,
    cells_used: usize,
    library_crc: u32,
    stopped_early: bool,
    last_checkpoint: Instant,
    last_checkpoint_step: Option<usize>,
    resumed_from: Option<usize>,
    session_start: Instant,
    factors_warned: bool,
}

impl<'a> Runner<'a> {
    fn new(
        scene: &'a Scene,
        scene_path: &Path,
        library: &Library,
        options: &RunOptions,
        lock: FolderLock,
    ) -> Result<Self, RunError> {
        let mesh = build_mesh(scene, scene_path)?;
        let states = assign_cells(scene, library, mesh.element_count())?;
        let cells_used = {
            let mut ids: Vec<usize> = states.iter().map(|s| s.cell_id).collect();
            ids.sort_unstable();
            ids.dedup();
            ids.len()
        };
        let (model, dt, dt_stable) = model_and_time_step(scene, library, mesh, &states)?;
        check_memory(scene, &states, options.allow_memory)?;
        let grips = grips(scene, &model.mesh)?;
        let (speed, rate) = scene.loading.speed_and_rate(grips.gauge)?;
        let resume = options.resume.as_deref();
        let out = &options.out_dir;
        let files = match resume {
            None => {
                let scene_json = serde_json::to_vec(scene).expect("a scene serialises");
                let identity =
                    RunIdentity::new(crc32fast::hash(&scene_json), library.fingerprint());
                RunFiles::create(out, lock, identity)?
            }
            Some(ck) => RunFiles::resume(out, lock, &ck.files)?,
        };
        let program = match resume {
            Some(ck) => ck.program.clone(),
            None => scene.loading.program()?,
        };
        // each moving leg costs about one ramp time, the last one half (no slowing down)
        let ramps = scene.loading.ramp_seconds * (program.moving_legs() as f64 - 0.5).max(0.0);
        let estimate = ((program.strain_path_length() / rate + program.hold_time() + ramps) / dt)
            .ceil()
            .min(scene.time.max_steps as f64) as u64;
        let diagnostics = diagnostics(scene, library, &states, resume)?;
        let mut runner = Self {
            scene,
            scene_path: scene_path.to_path_buf(),
            s: LoopState::at_rest(model.nodes(), model.elements()),
            model,
            grips,
            drive: Drive {
                speed,
                ramp: scene.loading.ramp_seconds,
            },
            explicit: Explicit {
                dt,
                damping: scene.time.damping,
            },
            states,
            files,
            progress: Progress::new(options.progress && scene.output.progress, estimate),
            program: Some(program),
            diagnostics,
            rate,
            dt_stable,
            stress_pa: scene.units.stress_pa(),
            cells_used,
            library_crc: library.fingerprint(),
            stopped_early: false,
            last_checkpoint: Instant::now(),
            last_checkpoint_step: None,
            resumed_from: None,
            session_start: Instant::now(),
            factors_warned: false,
        };
        if let Some(ck) = resume {
            runner.restore(ck)?;
        }
        Ok(runner)
    }

    /// Puts a checkpoint's state in place (after `new` built the mesh and model).
    fn restore(&mut self, ck: &Checkpoint) -> Result<(), SetupError> {
        if ck.library_crc != self.library_crc {
            return Err(SetupError::ForeignLibrary);
        }
        if ck.points.len() != self.states.len() || ck.state.kin.u.len() != self.model.nodes() {
            return Err(SetupError::CheckpointMismatch {
                points: ck.points.len(),
                nodes: ck.state.kin.u.len(),
                elements: self.states.len(),
                mesh_nodes: self.model.nodes(),
            });
        }
        self.states = ck.points.clone();
        self.s = ck.state.clone();
        // (a checkpoint written before the factor budget kept no record of it)
        let n = self.states.len();
        let f = &mut self.s.factors;
        if f.last_relaxed.len() != n || f.dropped.len() != n {
            f.last_relaxed = vec![0; n];
            f.dropped = vec![false; n];
        }
        self.resumed_from = Some(self.s.step);
        self.last_checkpoint_step = Some(self.s.step);
        self.progress.set_position(self.s.step);
        if ck.factors_dropped {
            self.progress.say(
                "note: the checkpoint holds no newton Hessian factors (over checkpoint.max_factor_mb): the resumed run refactorises and may differ from an uninterrupted one within the relaxation tolerance".into(),
            );
        }
        Ok(())
    }

    /// The points as a checkpoint keeps them: without their `newton` factors when these
    /// exceed `checkpoint.max_factor_mb` (warned once). Also says whether they were dropped.
    fn checkpoint_points(&mut self) -> (Vec<PointState>, bool) {
        let factor_bytes: usize = self
            .states
            .iter()
            .map(|s| s.slots.relax.factor_bytes())
            .sum();
        let drop_factors = factor_bytes as f64 > self.scene.checkpoint.max_factor_mb * 1e6;
        if drop_factors && !self.factors_warned {
            self.factors_warned = true;
            self.progress.say(format!(
                "warning: the newton Hessian factors ({:.0} MB) exceed checkpoint.max_factor_mb and are left out of checkpoints: a resumed run would refactorise",
                factor_bytes as f64 / 1e6
            ));
        }
        let mut points = self.states.clone();
        if drop_factors {
            points.iter_mut().for_each(|p| p.slots.relax.factor = None);
        }
        (points, drop_factors)
    }

    /// Writes `checkpoint.mstzckpt` for the state at the end of the current step.
    fn write_checkpoint(
        &mut self,
        program: &Program,
        service: &dyn RunService,
    ) -> Result<(), RunError> {
        let start = Instant::now();
        let (points, factors_dropped) = self.checkpoint_points();
        let mut state = self.s.clone();
        state.wall_seconds += self.session_start.elapsed().as_secs_f64();
        let ck = Checkpoint {
            written_by: env!("CARGO_PKG_VERSION").into(),
            scene: self.scene.clone(),
            scene_path: self.scene_path.clone(),
            library_crc: self.library_crc,
            state,
            files: self.files.state(),
            points,
            program: program.clone(),
            service: service.checkpoint(),
            recorder: self.diagnostics.as_ref().map(|(r, _)| r.clone()),
            factors_dropped,
        };
        ck.save(self.files.dir()).map_err(RunError::Checkpoint)?;
        self.last_checkpoint = Instant::now();
        self.last_checkpoint_step = Some(self.s.step);
        self.s.phases.output += start.elapsed().as_secs_f64();
        Ok(())
    }

    /// Whether a checkpoint is due after this step.
    fn checkpoint_due(&self) -> bool {
        let c = &self.scene.checkpoint;
        (c.every_steps > 0 && self.s.step.is_multiple_of(c.every_steps))
            || (c.every_minutes > 0.0
                && self.last_checkpoint.elapsed().as_secs_f64() >= 60.0 * c.every_minutes)
    }

    fn run(&mut self, service: &dyn RunService) -> Result<(), RunError> {
        let mut program = self.program.take().expect("the program is built in new()");
        if self.resumed_from.is_none() {
            self.write_row()?;
        }
        while !program.finished() {
            if stop_requested() {
                self.write_checkpoint(&program, service)?;
                return Err(RunError::Interrupted {
                    step: self.s.step,
                    dir: self.files.dir().display().to_string(),
                });
            }
            if self.s.step >= self.scene.time.max_steps {
                self.progress.say(format!(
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
            // The grips slow onto a strain target only where another leg follows; the last
            // leg ends at full speed, as a constant-speed pull does (slowing onto it would
            // change the loading of the last ramp's worth of strain, and make a shorter
            // program a different experiment from a longer one up to half its target).
            let to_target = match program.current().filter(|_| !program.on_last_leg()) {
                Some(Leg::Strain { strain }) => Some(strain - self.s.strain),
                _ => None,
            };
            self.grips.drive(
                &self.drive,
                &mut self.s.v_drive,
                direction,
                to_target,
                self.explicit.dt,
            );
            let previous = self.s.strain;
            self.step(service)?;
            self.after_step(&mut program, previous)?;
            if !program.finished() && self.checkpoint_due() {
                self.write_checkpoint(&program, service)?;
            }
            let s = &self.s;
            self.progress
                .tick(s.step, &s.phases, s.strain, s.stress_mpa);
        }
        Ok(())
    }

    /// One explicit step: advance, evaluate every point, correct, measure.
    fn step(&mut self, service: &dyn RunService) -> Result<(), RunError> {
        let s = &mut self.s;
        s.step += 1;
        let fe_start = Instant::now();
        let v_drive = s.v_drive;
        s.f = self
            .explicit
            .advance(&self.model, &mut s.kin, &self.grips.dofs, v_drive);
        s.time += self.explicit.dt;
        if let Some(Inverted { element, det }) = Explicit::first_inverted(&s.f) {
            return Err(RunError::Inverted {
                step: s.step,
                element,
                det,
            });
        }
        s.phases.finite_elements += fe_start.elapsed().as_secs_f64();

        let relax_start = Instant::now();
        let results = service.evaluate_batch(&mut self.states, &s.f);
        s.phases.relaxation += relax_start.elapsed().as_secs_f64();
        s.relaxation_times
            .add_step(&results, rayon::current_num_threads());

        let fe_start = Instant::now();
        let mut p = Vec::with_capacity(results.len());
        for (element, r) in results.into_iter().enumerate() {
            let r = r.map_err(|source| RunError::Stress {
                step: s.step,
                element,
                source,
            })?;
            if r.provenance.is_relaxed() {
                s.exact += 1;
                s.factors.last_relaxed[element] = s.step;
            }
            s.force_evals += r.relax.evaluations as u64;
            p.push(r.p * self.stress_pa);
            s.sigma[element] = r.sigma * self.stress_pa;
        }
        let damped = self.scene.time.damping != 0.0
            && self.scene.time.damping_reference != DampingReference::Rest;
        let v_ref = damped.then(|| {
            self.grips
                .reference_velocities(&self.model.mesh.nodes, v_drive)
        });
        self.explicit.correct(
            &self.model,
            &mut s.kin,
            &p,
            &mut s.f_int,
            &self.grips.dofs,
            v_ref.as_deref(),
        );
        let reaction = self.grips.plus_reaction(&s.f_int);
        s.strain = self.grips.nominal_strain(&s.kin.u);
        s.stress_mpa = reaction / self.grips.area / 1e6;
        s.peak = s.peak.max(s.stress_mpa);
        s.trough = s.trough.min(s.stress_mpa);
        s.curve.push((s.strain, s.stress_mpa));
        s.phases.finite_elements += fe_start.elapsed().as_secs_f64();
        if self.scene.relaxation.minimiser == MinimiserKind::Newton {
            let budget = self.scene.relaxation.factor_memory_mb * 1e6;
            self.s.factors.keep_budget(&mut self.states, budget);
        }
        Ok(())
    }

    /// After a step: the loading program, the outputs due, the diagnostics' records.
    fn after_step(&mut self, program: &mut Program, previous: f64) -> Result<(), RunError> {
        let out_start = Instant::now();
        if program.advance(self.s.strain, self.s.stress_mpa, self.explicit.dt) {
            self.s.leg = program.position();
            if let Some(next) = program.current() {
                self.progress.say(format!(
                    "step {}: strain {:.5}, stress {:.1} MPa; next leg: {}",
                    self.s.step,
                    self.s.strain,
                    self.s.stress_mpa,
                    next.describe()
                ));
            }
        }
        let output = &self.scene.output;
        if self.s.step.is_multiple_of(output.every) || program.finished() {
            self.write_row()?;
        }
        let now = self.s.strain;
        let crossed = |v: &f64| (previous - v) * (now - v) <= 0.0 && previous != *v;
        let regular = output.fields_every > 0 && self.s.step.is_multiple_of(output.fields_every);
        if regular || output.fields_at.iter().any(crossed) {
            self.write_fields()?;
        }
        let maps: Vec<f64> = output
            .maps_at
            .iter()
            .copied()
            .filter(|v| crossed(v))
            .collect();
        if !maps.is_empty() {
            let (plastic, cells) = self.point_fields();
            let snapshot = snapshot(&self.s, &self.model, &plastic, &cells);
            for at in maps {
                self.files
                    .write_map(&self.scene.title, at, self.s.strain, &snapshot)?;
            }
        }
        self.s.phases.output += out_start.elapsed().as_secs_f64();
        if let Some((recorder, _)) = &mut self.diagnostics
            && recorder.crosses(previous, now)
        {
            let start = Instant::now();
            recorder.record(self.s.step, self.s.strain, &self.states, Some(&self.s.f));
            self.s.phases.diagnostics += start.elapsed().as_secs_f64();
        }
        Ok(())
    }

    fn write_row(&mut self) -> Result<(), RunError> {
        let s = &self.s;
        let row = Row {
            step: s.step,
            time: s.time,
            strain: s.strain,
            stress_mpa: s.stress_mpa,
            minus_stress_mpa: self.grips.minus_reaction(&s.f_int) / self.grips.area / 1e6,
            kinetic_energy: self.model.kinetic_energy(&s.kin.v),
            plastic_events: self.states.iter().map(|p| p.counters.plastic_events).sum(),
            force_evaluations: s.force_evals,
            leg: s.leg,
        };
        Ok(self.files.write_row(&row)?)
    }

    /// The points' plastic events and library cells, as the field files hold them.
    fn point_fields(&self) -> (Vec<i32>, Vec<i32>) {
        let int = |v: u64| i32::try_from(v).unwrap_or(i32::MAX);
        self.states
            .iter()
            .map(|p| (int(p.counters.plastic_events), int(p.cell_id as u64)))
            .unzip()
    }

    fn write_fields(&mut self) -> Result<(), RunError> {
        let (plastic, cells) = self.point_fields();
        let snapshot = snapshot(&self.s, &self.model, &plastic, &cells);
        Ok(self
            .files
            .write_fields(&snapshot, self.scene.output.vtu_encoding)?)
    }

    /// Chooses the followed cells, saves their snapshots and writes the cluster report.
    fn write_diagnostics(&mut self) -> Result<(), RunError> {
        let Some((recorder, exact)) = self.diagnostics.take() else {
            return Ok(());
        };
        let start = Instant::now();
        let scene = self.scene;
        let step = self.s.step;
        let snapshots = recorder
            .finish(
                &self.states,
                &exact,
                &scene.title,
                scene.units.sigma_angstrom,
                scene.loading.axis != scene.loading.component,
            )
            .map_err(|source| RunError::Diagnostics { step, source })?;
        let dir = self.files.dir().to_path_buf();
        let path = dir.join("clusters").join("snapshots.mstzsnap");
        snapshots.save(&path).map_err(|e| RunError::Diagnostics {
            step,
            source: e.into(),
        })?;
        self.files.listed("clusters/snapshots.mstzsnap".into());
        self.progress.say(format!(
            "diagnostics: analysing {} cells, {} recorded states",
            snapshots.cells.len(),
            snapshots
                .cells
                .iter()
                .map(|c| c.frames.len())
                .sum::<usize>()
        ));
        let report = write_report(&snapshots, &dir)
            .map_err(|source| RunError::Diagnostics { step, source })?;
        self.files.listed("clusters.csv".into());
        self.files.listed("clusters/index.html".into());
        self.files.listed(format!(
            "clusters/img/ and clusters/dumps/ ({} files)",
            report.files.len().saturating_sub(2)
        ));
        self.s.phases.diagnostics += start.elapsed().as_secs_f64();
        Ok(())
    }

    /// The final outputs of a run that ended (not one interrupted: the session that resumes
    /// it writes them): the last fields, the final stresses, the diagnostics. Returns the
    /// first error, having tried them all.
    fn write_final_outputs(&mut self) -> Option<RunError> {
        let mut first_error = None;
        if self.scene.output.final_fields
            && self.s.step > 0
            && let Err(e) = self.write_fields()
        {
            first_error.get_or_insert(e);
        }
        if let Err(e) = self.files.write_final_stress(&self.s.sigma) {
            first_error.get_or_insert(e.into());
        }
        if let Err(e) = self.write_diagnostics() {
            first_error.get_or_insert(e);
        }
        first_error
    }

    fn finish(
        &mut self,
        status: Status,
        message: Option<String>,
        wall: Duration,
        cache: Option<CacheReport>,
    ) -> Result<Summary, RunError> {
        let out_start = Instant::now();
        self.progress.finish();
        let mut first_error = None;
        if status != Status::Interrupted {
            first_error = self.write_final_outputs();
        }
        let scene = self.scene;
        let shear = scene.loading.axis != scene.loading.component;
        if let Err(e) = self.files.write_plot(&scene.title, shear, &self.s.curve) {
            first_error.get_or_insert(e.into());
        }
        self.s.phases.output += out_start.elapsed().as_secs_f64();
        let summary = self.summary(status, message, wall + out_start.elapsed(), cache);
        summary.write(self.files.dir())?;
        match first_error {
            Some(e) => Err(e),
            None => Ok(summary),
        }
    }

    fn summary(
        &self,
        status: Status,
        message: Option<String>,
        wall: Duration,
        cache: Option<CacheReport>,
    ) -> Summary {
        let s = &self.s;
        let total = |f: fn(&PointState) -> u64| self.states.iter().map(f).sum::<u64>();
        let mut outputs = self.files.outputs().to_vec();
        outputs.push("summary.json".into());
        Summary {
            title: self.scene.title.clone(),
            status,
            message,
            stage: None,
            elements: self.model.elements(),
            nodes: self.model.nodes(),
            quadrature_points: self.states.len(),
            atoms_total: self.states.iter().map(|p| p.types.len()).sum(),
            steps: s.step,
            dt_seconds: self.explicit.dt,
            dt_stable_seconds: self.dt_stable,
            simulated_seconds: s.time,
            wall_seconds: s.wall_seconds + wall.as_secs_f64(),
            exact_relaxations: s.exact,
            substeps: total(|p| p.counters.substeps),
            cached_answers: (s.step * self.model.elements()) as u64 - s.exact,
            force_evaluations: s.force_evals,
            factorisations: total(|p| p.counters.factorisations),
            failed_factorisations: total(|p| p.counters.failed_factorisations),
            plastic_events: total(|p| p.counters.plastic_events),
            final_nominal_strain: s.strain,
            peak_nominal_stress_mpa: s.peak,
            min_nominal_stress_mpa: s.trough,
            nominal_strain_rate_per_second: self.rate,
            grip_speed_m_per_s: self.drive.speed,
            gauge_length_m: self.grips.gauge,
            loaded_area_m2: self.grips.area,
            library_cells_used: self.cells_used,
            threads: rayon::current_num_threads(),
            phases_seconds: s.phases,
            relaxation_times: s.relaxation_times,
            outputs,
            cache,
            resumed_from_step: self.resumed_from,
            last_checkpoint_step: self.last_checkpoint_step,
            peak_rss_mb: crate::output::summary::peak_rss_mb(),
            factors: FactorCounts {
                kept: self
                    .states
                    .iter()
                    .filter(|p| p.slots.relax.factor.is_some())
                    .count() as u64,
                dropped: s.factors.dropped_total,
                rebuilt: s.factors.rebuilt_total,
            },
        }
    }
}
