//! Running a scene: mesh, cell assignment, the explicit loop, and the run folder's outputs.
//!
//! Each step: prescribed velocities → displacement update → F per element → the stress
//! service relaxes every quadrature point (in parallel) → internal forces → velocity update
//! → nominal strain and stress → the loading program decides the next drive. Outputs are
//! written as the run goes (the CSV is flushed every row), so a failed run leaves everything
//! up to its last step, and `summary.json` says how it ended.

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::checkpoint::{Checkpoint, LoopState};
use super::loading::{Leg, Program};
use super::{Assignment, DampingReference, Ends, Grips, MeshSpec, Orientation, Scene};
use crate::diagnostics::report::write_report;
use crate::diagnostics::snapshots::Recorder;
use crate::fe::dynamics::{Dof, Kinematics, Model, equivalent_shear_strain, von_mises};
use crate::fe::{Mesh, box_mesh};
use crate::io::vtu::{PvdWriter, VtuField, write_vtu};
use crate::output::plots::{Series, field_map_xz, line_plot};
use crate::rs_cell::Library;
use crate::stress::{
    ExactService, PointState, Provenance, StressError, StressResult, StressService, random_rotation,
};

/// Why a run stopped early.
#[derive(Debug, Error)]
pub enum RunError {
    #[error("{0}")]
    Setup(String),
    #[error("step {step}: element {element}: {message}")]
    Element {
        step: usize,
        element: usize,
        message: String,
    },
    #[error("step {step}: {message}")]
    Step { step: usize, message: String },
    #[error("{path}: {message}")]
    Output { path: String, message: String },
    #[error("interrupted at step {step}; {checkpoint}")]
    Interrupted { step: usize, checkpoint: String },
}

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

/// Time spent per phase (s).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct Phases {
    pub setup: f64,
    pub relaxation: f64,
    pub finite_elements: f64,
    pub output: f64,
    /// Recording and analysing the `[diagnostics]` cells (0 without the table).
    pub diagnostics: f64,
}

/// Where the relaxation phase's time went, from each exact relaxation's own wall time on its
/// thread: how much of it is work, how much plastic events, and how short the phase could be
/// on this many threads with the same relaxations scheduled perfectly (each relaxation on
/// one thread, a step's relaxations all finished before the next step's start). The ratio
/// of a reference run's wall time to a variant's `schedule_bound_seconds` is the most that
/// variant could gain by scheduling alone (`mstz ablate` reports it as the ceiling).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct RelaxationTimes {
    /// All relaxations' wall times added up (core-seconds).
    pub core_seconds: f64,
    /// The part of `core_seconds` spent in relaxations that found a plastic event.
    pub plastic_event_seconds: f64,
    /// The longest relaxation of each step, added up over the steps.
    pub longest_per_step_seconds: f64,
    /// Over the steps, the larger of the step's longest relaxation and its relaxations'
    /// total divided by the thread count: no schedule finishes the relaxations sooner.
    pub schedule_bound_seconds: f64,
}

impl RelaxationTimes {
    /// Adds one step's results, relaxed on `threads` threads.
    pub fn add_step<E>(&mut self, results: &[Result<StressResult, E>], threads: usize) {
        let (mut total, mut longest) = (0.0f64, 0.0f64);
        for r in results.iter().flatten() {
            total += r.seconds;
            longest = longest.max(r.seconds);
            if r.plastic_event {
                self.plastic_event_seconds += r.seconds;
            }
        }
        self.core_seconds += total;
        self.longest_per_step_seconds += longest;
        self.schedule_bound_seconds += longest.max(total / threads.max(1) as f64);
    }
}

/// What `summary.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub title: String,
    pub status: String,
    pub elements: usize,
    pub nodes: usize,
    pub quadrature_points: usize,
    pub atoms_total: usize,
    pub steps: usize,
    pub dt_seconds: f64,
    /// Stable step 2/ω_max of the mesh with the cells' moduli (s).
    pub dt_stable_seconds: f64,
    pub simulated_seconds: f64,
    pub wall_seconds: f64,
    pub exact_relaxations: u64,
    /// Extra relaxations from splitting large F increments (`relaxation.max_increment`).
    pub substeps: u64,
    /// Stress answers served by the cache instead of a relaxation.
    pub cached_answers: u64,
    pub force_evaluations: u64,
    /// Hessian factorisations of the `newton` minimiser (tried; failed: indefinite).
    #[serde(default)]
    pub factorisations: u64,
    #[serde(default)]
    pub failed_factorisations: u64,
    pub plastic_events: u64,
    pub final_nominal_strain: f64,
    pub peak_nominal_stress_mpa: f64,
    pub min_nominal_stress_mpa: f64,
    pub nominal_strain_rate_per_second: f64,
    pub grip_speed_m_per_s: f64,
    pub gauge_length_m: f64,
    pub loaded_area_m2: f64,
    pub library_cells_used: usize,
    pub threads: usize,
    pub phases_seconds: Phases,
    /// The relaxation phase's time, relaxation by relaxation ([`RelaxationTimes`]).
    pub relaxation_times: RelaxationTimes,
    pub outputs: Vec<String>,
    /// The stress service's own counters (the cache's hits and fallbacks by reason).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cache: Option<serde_json::Value>,
    /// The step of the checkpoint this session resumed from.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resumed_from_step: Option<usize>,
    /// The step of the last checkpoint written (None: none written).
    pub last_checkpoint_step: Option<usize>,
}

/// Options that are not part of the scene.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub out_dir: PathBuf,
    /// Draw a progress bar (it also hides itself when stderr is not a terminal).
    pub progress: bool,
    /// Continue from this checkpoint of the run in `out_dir` (the service must already hold
    /// the checkpoint's service state, see [`StressService::restore`]).
    pub resume: Option<Arc<Checkpoint>>,
}

/// Builds the scene's mesh.
pub fn build_mesh(scene: &Scene, scene_path: &Path) -> Result<Mesh, RunError> {
    let mesh = match &scene.mesh {
        MeshSpec::Box { size, divisions } => box_mesh(*size, *divisions),
        MeshSpec::NotchedBar(bar) => bar.mesh(),
        MeshSpec::Gmsh { file, scale } => {
            let path = Scene::resolve(scene_path, file);
            return crate::io::gmsh::read_msh(&path, *scale)
                .map_err(|e| RunError::Setup(e.to_string()));
        }
    };
    mesh.map_err(|e| RunError::Setup(e.to_string()))
}

/// One point state per element, from the scene's assignment rule (seeded, so a scene always
/// gets the same cells and rotations).
pub fn assign_cells(
    scene: &Scene,
    library: &Library,
    elements: usize,
) -> Result<Vec<PointState>, RunError> {
    let spec = &scene.cells;
    if library.cells.is_empty() {
        return Err(RunError::Setup("the library has no cells".into()));
    }
    if spec.assignment == Assignment::Single && spec.cell >= library.cells.len() {
        return Err(RunError::Setup(format!(
            "cells.cell = {} but the library has {} cells (0..{})",
            spec.cell,
            library.cells.len(),
            library.cells.len() - 1
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let states = (0..elements)
        .map(|e| {
            let id = match spec.assignment {
                Assignment::Library => rng.gen_range(0..library.cells.len()),
                Assignment::Single => spec.cell,
            };
            let q = match spec.orientation {
                Orientation::Random => random_rotation(&mut rng),
                Orientation::Identity => Matrix3::identity(),
            };
            PointState::new(e, &library.cells[id], q)
        })
        .collect();
    Ok(states)
}

/// The prescribed degrees of freedom of the grips.
/// Prescribed degrees of freedom, and the minus and plus grip node sets.
type Grips3 = (Vec<[Dof; 3]>, Vec<u32>, Vec<u32>);

fn grip_dofs(scene: &Scene, mesh: &Mesh) -> Result<Grips3, RunError> {
    let l = &scene.loading;
    let get = |name: String| {
        mesh.set(&name)
            .map(|s| s.to_vec())
            .map_err(|e| RunError::Setup(format!("loading: {e}")))
    };
    let minus = get(l.minus_name())?;
    let plus = get(l.plus_name())?;
    if minus.is_empty() || plus.is_empty() {
        return Err(RunError::Setup(format!(
            "loading: the grip sets '{}' ({} nodes) and '{}' ({} nodes) must not be empty",
            l.minus_name(),
            minus.len(),
            l.plus_name(),
            plus.len()
        )));
    }
    if let Some(n) = minus.iter().find(|n| plus.binary_search(n).is_ok()) {
        return Err(RunError::Setup(format!(
            "loading: node {n} is in both grips '{}' and '{}'",
            l.minus_name(),
            l.plus_name()
        )));
    }
    let c = l.component.index();
    let mut dofs = vec![[Dof::Free; 3]; mesh.node_count()];
    let (w_minus, w_plus) = match l.ends {
        Ends::One => (Dof::Fixed, Dof::Driven(1.0)),
        Ends::Both => (Dof::Driven(-1.0), Dof::Driven(1.0)),
    };
    for (set, w) in [(&minus, w_minus), (&plus, w_plus)] {
        for &n in set {
            dofs[n as usize][c] = w;
            if l.grips == Grips::Clamped {
                for other in (0..3).filter(|&o| o != c) {
                    dofs[n as usize][other] = Dof::Fixed;
                }
            }
        }
    }
    Ok((dofs, minus, plus))
}

fn mean_of(set: &[u32], x: &[Vector3<f64>], c: usize) -> f64 {
    set.iter().map(|&n| x[n as usize][c]).sum::<f64>() / set.len() as f64
}

/// Runs a scene into `options.out_dir`. The summary is written also when the run fails.
pub fn run_scene(
    scene: &Scene,
    scene_path: &Path,
    library: &Library,
    service: &dyn StressService,
    options: &RunOptions,
) -> Result<Summary, RunError> {
    let wall = Instant::now();
    let out = &options.out_dir;
    std::fs::create_dir_all(out).map_err(|e| RunError::Output {
        path: out.display().to_string(),
        message: e.to_string(),
    })?;
    let mut runner = Runner::new(scene, scene_path, library, options)?;
    runner.phases.setup = wall.elapsed().as_secs_f64();
    let result = runner.run(service);
    let status = match &result {
        Ok(()) if runner.stopped_early => "stopped at time.max_steps".to_string(),
        Ok(()) => "completed".to_string(),
        Err(e @ RunError::Interrupted { .. }) => format!("{e}"),
        Err(e) => format!("failed: {e}"),
    };
    // An interrupted run leaves the final outputs to the session that resumes it.
    let interrupted = matches!(result, Err(RunError::Interrupted { .. }));
    let summary = runner.finish(status, wall.elapsed(), service.report(), interrupted);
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

struct Runner<'a> {
    scene: &'a Scene,
    out: PathBuf,
    model: Model,
    states: Vec<PointState>,
    kin: Kinematics,
    dofs: Vec<[Dof; 3]>,
    minus: Vec<u32>,
    plus: Vec<u32>,
    gauge: f64,
    area: f64,
    speed: f64,
    v_drive: f64,
    rate: f64,
    dt: f64,
    dt_stable: f64,
    stress_pa: f64,
    f: Vec<Matrix3<f64>>,
    sigma: Vec<Matrix3<f64>>,
    f_int: Vec<Vector3<f64>>,
    step: usize,
    time: f64,
    strain: f64,
    stress_mpa: f64,
    peak: f64,
    trough: f64,
    exact: u64,
    force_evals: u64,
    relaxation_times: RelaxationTimes,
    curve: Vec<(f64, f64)>,
    csv: std::io::BufWriter<std::fs::File>,
    pvd: Option<PvdWriter>,
    outputs: Vec<String>,
    phases: Phases,
    progress: ProgressBar,
    /// Print plain progress lines (the bar is hidden because stderr is not a terminal).
    log_progress: bool,
    last_log: Instant,
    cells_used: usize,
    stopped_early: bool,
    /// The loading program, taken by `run`.
    program: Option<Program>,
    /// The `[diagnostics]` recorder and the exact service that re-relaxes cached states.
    diagnostics: Option<(Recorder, ExactService)>,
    scene_path: PathBuf,
    library_crc: u32,
    /// Index of the current leg of the loading program.
    leg: usize,
    /// Bytes of the CSV written so far.
    csv_bytes: u64,
    last_checkpoint: Instant,
    last_checkpoint_step: Option<usize>,
    resumed_from: Option<usize>,
    /// Wall time of earlier sessions of a resumed run (s).
    wall_before: f64,
    session_start: Instant,
    factors_warned: bool,
}

impl<'a> Runner<'a> {
    fn new(
        scene: &'a Scene,
        scene_path: &Path,
        library: &Library,
        options: &RunOptions,
    ) -> Result<Self, RunError> {
        let units = scene.units;
        let mesh = build_mesh(scene, scene_path)?;
        let states = assign_cells(scene, library, mesh.element_count())?;
        let cells_used = {
            let mut ids: Vec<usize> = states.iter().map(|s| s.cell_id).collect();
            ids.sort_unstable();
            ids.dedup();
            ids.len()
        };
        // Density and moduli of each element's cell, in SI.
        let potential = library.potential();
        let mut moduli: HashMap<usize, (f64, f64)> = HashMap::new();
        for s in &states {
            if let std::collections::hash_map::Entry::Vacant(e) = moduli.entry(s.cell_id) {
                let cell = &library.cells[s.cell_id];
                let m = cell
                    .moduli
                    .or_else(|| cell.compute_moduli(&potential))
                    .ok_or_else(|| {
                        RunError::Setup(format!(
                            "library cell {}: cannot compute its elastic moduli",
                            s.cell_id
                        ))
                    })?;
                let lambda = (m.bulk - 2.0 * m.shear / 3.0) * units.stress_pa();
                e.insert((lambda, m.shear * units.stress_pa()));
            }
        }
        let density: Vec<f64> = states
            .iter()
            .map(|s| units.mass_density(s.types.len() as f64 / s.reference_volume()))
            .collect();
        let lame: Vec<(f64, f64)> = states.iter().map(|s| moduli[&s.cell_id]).collect();
        if scene.relaxation.minimiser == "newton" {
            // packed f32 lower triangle of the 3N×3N Hessian
            let bytes: f64 = states
                .iter()
                .map(|s| {
                    let n = 3 * s.types.len() as u64;
                    (2 * n * (n + 1)) as f64
                })
                .sum();
            let gib = bytes / (1u64 << 30) as f64;
            if gib > 4.0 {
                eprintln!(
                    "warning: relaxation.minimiser = \"newton\" keeps a Hessian factor of {:.1} MB per point: {} points need about {gib:.1} GiB (lbfgs needs almost none)",
                    bytes / states.len() as f64 / 1e6,
                    states.len()
                );
            }
        }
        let model = Model::new(mesh, density);
        let dt_stable = 2.0 / model.max_frequency(&lame);
        let dt = scene.time.dt.unwrap_or(scene.time.safety * dt_stable);
        if dt > dt_stable {
            return Err(RunError::Setup(format!(
                "time step {dt:e} s exceeds the stable step 2/ω_max = {dt_stable:e} s of this mesh and its cells (the explicit scheme would blow up); set time.dt <= {dt_stable:e} or time.safety <= 1"
            )));
        }
        let (dofs, minus, plus) = grip_dofs(scene, &model.mesh)?;
        let axis = scene.loading.axis.index();
        let gauge =
            mean_of(&plus, &model.mesh.nodes, axis) - mean_of(&minus, &model.mesh.nodes, axis);
        if !(gauge > 0.0) {
            return Err(RunError::Setup(format!(
                "loading: the plus grip '{}' must lie above the minus grip '{}' along {} (gauge length {gauge:e} m)",
                scene.loading.plus_name(),
                scene.loading.minus_name(),
                scene.loading.axis.name()
            )));
        }
        let area = model.mesh.set_area(&plus);
        if !(area > 0.0) {
            return Err(RunError::Setup(format!(
                "loading: the grip '{}' has no boundary faces, so no area for the nominal stress",
                scene.loading.plus_name()
            )));
        }
        let (speed, rate) = scene
            .loading
            .speed_and_rate(gauge)
            .map_err(|e| RunError::Setup(e.to_string()))?;
        let out = options.out_dir.clone();
        let csv_path = out.join("stress_strain.csv");
        let csv_error = |e: std::io::Error| RunError::Output {
            path: csv_path.display().to_string(),
            message: e.to_string(),
        };
        let (csv, csv_bytes) = match &options.resume {
            None => {
                let mut file = std::fs::File::create(&csv_path).map_err(csv_error)?;
                let header = "step,time_s,nominal_strain,nominal_stress_mpa,minus_grip_stress_mpa,kinetic_energy_j,plastic_events,force_evaluations,leg\n";
                file.write_all(header.as_bytes()).map_err(csv_error)?;
                (std::io::BufWriter::new(file), header.len() as u64)
            }
            Some(ck) => {
                // Rows after the checkpoint are dropped; the resumed run writes them again.
                let mut file = std::fs::OpenOptions::new()
                    .write(true)
                    .open(&csv_path)
                    .map_err(csv_error)?;
                file.set_len(ck.state.csv_bytes).map_err(csv_error)?;
                std::io::Seek::seek(&mut file, std::io::SeekFrom::End(0)).map_err(csv_error)?;
                (std::io::BufWriter::new(file), ck.state.csv_bytes)
            }
        };
        let program = match &options.resume {
            Some(ck) => ck.program.clone(),
            None => scene
                .loading
                .program()
                .map_err(|e| RunError::Setup(e.to_string()))?,
        };
        // each moving leg costs about one ramp time, the last one half (no slowing down)
        let ramps = scene.loading.ramp_seconds * (program.moving_legs() as f64 - 0.5).max(0.0);
        let estimate = ((program.strain_path_length() / rate + program.hold_time() + ramps) / dt)
            .ceil()
            .min(scene.time.max_steps as f64) as u64;
        let progress = if options.progress && scene.output.progress {
            let pb = ProgressBar::with_draw_target(Some(estimate), ProgressDrawTarget::stderr());
            pb.set_style(
                ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] {pos}/{len} steps (estimated), ETA {eta} | {msg}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            pb
        } else {
            ProgressBar::hidden()
        };
        let n_el = model.elements();
        let n_nodes = model.nodes();
        let diagnostics = match &scene.diagnostics {
            None => None,
            Some(spec) => {
                spec.validate(Some(n_el)).map_err(RunError::Setup)?;
                let recorder = match options.resume.as_ref().and_then(|c| c.recorder.clone()) {
                    Some(r) => r,
                    None => Recorder::new(spec, &states),
                };
                let per_record = recorder.bytes_per_record(&states) as f64;
                let records = 1.0 + 2.0 * spec.at.len() as f64;
                if per_record * records > 2e9 {
                    eprintln!(
                        "warning: diagnostics keep about {:.1} GB per recorded strain until the run ends (most_plastic follows every element); list elements instead to keep less",
                        per_record / 1e9
                    );
                }
                let settings = scene
                    .relaxation
                    .service_settings()
                    .map_err(|e| RunError::Setup(e.to_string()))?;
                Some((recorder, ExactService::new(library.potential(), settings)))
            }
        };
        Ok(Self {
            scene,
            out,
            states,
            kin: Kinematics::at_rest(n_nodes),
            dofs,
            minus,
            plus,
            gauge,
            area,
            speed,
            v_drive: 0.0,
            rate,
            dt,
            dt_stable,
            stress_pa: units.stress_pa(),
            f: vec![Matrix3::identity(); n_el],
            sigma: vec![Matrix3::zeros(); n_el],
            f_int: vec![Vector3::zeros(); n_nodes],
            model,
            step: 0,
            time: 0.0,
            strain: 0.0,
            stress_mpa: 0.0,
            peak: 0.0,
            trough: 0.0,
            exact: 0,
            force_evals: 0,
            relaxation_times: RelaxationTimes::default(),
            curve: vec![(0.0, 0.0)],
            csv,
            pvd: None,
            outputs: vec!["stress_strain.csv".into()],
            phases: Phases::default(),
            log_progress: options.progress
                && scene.output.progress
                && !std::io::IsTerminal::is_terminal(&std::io::stderr()),
            last_log: Instant::now(),
            progress,
            cells_used,
            stopped_early: false,
            program: Some(program),
            diagnostics,
            scene_path: scene_path.to_path_buf(),
            library_crc: library.to_bytes().map(|b| crc32fast::hash(&b)).unwrap_or(0),
            leg: 0,
            csv_bytes,
            last_checkpoint: Instant::now(),
            last_checkpoint_step: None,
            resumed_from: None,
            wall_before: 0.0,
            session_start: Instant::now(),
            factors_warned: false,
        })
        .and_then(|mut runner| {
            if let Some(ck) = &options.resume {
                runner.restore(ck)?;
            }
            Ok(runner)
        })
    }

    /// Puts a checkpoint's state in place (after `new` built the mesh and model).
    fn restore(&mut self, ck: &Checkpoint) -> Result<(), RunError> {
        if ck.library_crc != self.library_crc {
            return Err(RunError::Setup(
                "the checkpoint was written with a different RS-cell library; resume with the library the run started with".into(),
            ));
        }
        let s = &ck.state;
        if ck.points.len() != self.states.len() || s.u.len() != self.kin.u.len() {
            return Err(RunError::Setup(format!(
                "the checkpoint holds {} elements and {} nodes, the scene's mesh {} and {}",
                ck.points.len(),
                s.u.len(),
                self.states.len(),
                self.kin.u.len()
            )));
        }
        self.states = ck.points.clone();
        self.step = s.step;
        self.time = s.time;
        self.strain = s.strain;
        self.stress_mpa = s.stress_mpa;
        self.peak = s.peak;
        self.trough = s.trough;
        self.exact = s.exact;
        self.force_evals = s.force_evals;
        self.relaxation_times = s.relaxation_times;
        self.v_drive = s.v_drive;
        self.leg = s.leg;
        self.kin.u = s.u.clone();
        self.kin.v = s.v.clone();
        self.f = s.f.clone();
        self.sigma = s.sigma.clone();
        self.f_int = s.f_int.clone();
        self.curve = s.curve.clone();
        self.outputs = s.outputs.clone();
        self.pvd = s
            .pvd
            .clone()
            .map(|entries| PvdWriter::resume(&self.out.join("fields.pvd"), entries));
        self.phases = s.phases;
        self.wall_before = s.wall_seconds;
        self.resumed_from = Some(s.step);
        self.last_checkpoint_step = Some(s.step);
        self.progress.set_position(s.step as u64);
        if ck.factors_dropped {
            self.say(
                "note: the checkpoint holds no newton Hessian factors (over checkpoint.max_factor_mb): the resumed run refactorises and may differ from an uninterrupted one within the relaxation tolerance".into(),
            );
        }
        Ok(())
    }

    /// Writes `checkpoint.mstzckpt` for the state at the end of the current step.
    fn write_checkpoint(
        &mut self,
        program: &Program,
        service: &dyn StressService,
    ) -> Result<(), RunError> {
        let start = Instant::now();
        let factor_bytes: usize = self
            .states
            .iter()
            .filter_map(|s| s.preconditioner.as_ref().map(|f| f.bytes()))
            .sum();
        let drop_factors = factor_bytes as f64 > self.scene.checkpoint.max_factor_mb * 1e6;
        if drop_factors && !self.factors_warned {
            self.factors_warned = true;
            self.say(format!(
                "warning: the newton Hessian factors ({:.0} MB) exceed checkpoint.max_factor_mb and are left out of checkpoints: a resumed run would refactorise",
                factor_bytes as f64 / 1e6
            ));
        }
        let points = if drop_factors {
            self.states
                .iter()
                .map(|s| {
                    let mut p = s.clone();
                    p.preconditioner = None;
                    p
                })
                .collect()
        } else {
            self.states.clone()
        };
        let ck = Checkpoint {
            written_by: env!("CARGO_PKG_VERSION").into(),
            scene: self.scene.clone(),
            scene_path: self.scene_path.clone(),
            library_crc: self.library_crc,
            state: LoopState {
                step: self.step,
                time: self.time,
                strain: self.strain,
                stress_mpa: self.stress_mpa,
                peak: self.peak,
                trough: self.trough,
                exact: self.exact,
                force_evals: self.force_evals,
                relaxation_times: self.relaxation_times,
                v_drive: self.v_drive,
                leg: self.leg,
                u: self.kin.u.clone(),
                v: self.kin.v.clone(),
                f: self.f.clone(),
                sigma: self.sigma.clone(),
                f_int: self.f_int.clone(),
                curve: self.curve.clone(),
                outputs: self.outputs.clone(),
                pvd: self.pvd.as_ref().map(|p| p.entries().to_vec()),
                csv_bytes: self.csv_bytes,
                phases: self.phases,
                wall_seconds: self.wall_before + self.session_start.elapsed().as_secs_f64(),
            },
            points,
            program: program.clone(),
            service: service.checkpoint(),
            recorder: self.diagnostics.as_ref().map(|(r, _)| r.clone()),
            factors_dropped: drop_factors,
        };
        ck.save(&self.out).map_err(|e| RunError::Output {
            path: Checkpoint::path_in(&self.out).display().to_string(),
            message: format!(
                "cannot write the checkpoint (any earlier one is intact): {}",
                e.reason()
            ),
        })?;
        self.last_checkpoint = Instant::now();
        self.last_checkpoint_step = Some(self.step);
        self.phases.output += start.elapsed().as_secs_f64();
        Ok(())
    }

    /// Whether a checkpoint is due after this step.
    fn checkpoint_due(&self) -> bool {
        let c = &self.scene.checkpoint;
        (c.every_steps > 0 && self.step.is_multiple_of(c.every_steps))
            || (c.every_minutes > 0.0
                && self.last_checkpoint.elapsed().as_secs_f64() >= 60.0 * c.every_minutes)
    }

    fn run(&mut self, service: &dyn StressService) -> Result<(), RunError> {
        let mut program = self.program.take().expect("the program is built in new()");
        let c = self.scene.loading.component.index();
        if self.resumed_from.is_none() {
            self.write_row(self.leg)?;
        }
        while !program.finished() {
            if stop_requested() {
                self.write_checkpoint(&program, service)?;
                return Err(RunError::Interrupted {
                    step: self.step,
                    checkpoint: format!(
                        "checkpoint written; continue with `mstz run --resume {}`",
                        self.out.display()
                    ),
                });
            }
            if self.step >= self.scene.time.max_steps {
                self.say(format!(
                    "stopping at time.max_steps = {} before the loading program ended",
                    self.scene.time.max_steps
                ));
                self.stopped_early = true;
                break;
            }
            let direction = program.velocity_factor(self.strain, self.stress_mpa);
            if program.finished() {
                break;
            }
            // The grips slow onto a strain target only where another leg follows; the last
            // leg ends at full speed, as a constant-speed pull does (slowing onto it would
            // change the loading of the last ramp's worth of strain, and make a shorter
            // program a different experiment from a longer one up to half its target).
            let target = program.current().filter(|_| !program.on_last_leg());
            let v_drive = self.drive_velocity(direction, target);
            self.step += 1;
            let fe_start = Instant::now();
            self.model
                .apply_constraints(&mut self.kin.v, &self.dofs, v_drive);
            for (u, v) in self.kin.u.iter_mut().zip(&self.kin.v) {
                *u += self.dt * v;
            }
            self.time += self.dt;
            self.f = self.model.deformation_gradients(&self.kin.u);
            for (e, f) in self.f.iter().enumerate() {
                let det = f.determinant();
                if !f.iter().all(|x| x.is_finite()) || !(det > 0.0) {
                    return Err(RunError::Element {
                        step: self.step,
                        element: e,
                        message: format!(
                            "element inverted or degenerate (det F = {det:e}); reduce time.dt or time.safety, or the loading rate"
                        ),
                    });
                }
            }
            self.phases.finite_elements += fe_start.elapsed().as_secs_f64();

            let relax_start = Instant::now();
            let results = service.evaluate_batch(&mut self.states, &self.f);
            self.phases.relaxation += relax_start.elapsed().as_secs_f64();
            self.relaxation_times
                .add_step(&results, rayon::current_num_threads());

            let fe_start = Instant::now();
            let mut p = Vec::with_capacity(results.len());
            for (e, r) in results.into_iter().enumerate() {
                let r = r.map_err(|err| self.stress_error(e, err))?;
                if r.provenance == Provenance::Relaxed {
                    self.exact += 1;
                }
                self.force_evals += r.relax.evaluations as u64;
                p.push(r.p * self.stress_pa);
                self.sigma[e] = r.sigma * self.stress_pa;
            }
            self.model.internal_forces(&p, &mut self.f_int);
            let reaction: f64 = self.plus.iter().map(|&n| self.f_int[n as usize][c]).sum();
            let v_ref = self.reference_velocities(v_drive);
            self.model.update_velocities(
                &mut self.kin.v,
                &self.f_int,
                &self.dofs,
                self.dt,
                self.scene.time.damping,
                v_ref.as_deref(),
            );
            let previous = self.strain;
            self.strain = (mean_of(&self.plus, &self.kin.u, c)
                - mean_of(&self.minus, &self.kin.u, c))
                / self.gauge;
            self.stress_mpa = reaction / self.area / 1e6;
            self.peak = self.peak.max(self.stress_mpa);
            self.trough = self.trough.min(self.stress_mpa);
            self.curve.push((self.strain, self.stress_mpa));
            self.phases.finite_elements += fe_start.elapsed().as_secs_f64();

            let out_start = Instant::now();
            if program.advance(self.strain, self.stress_mpa, self.dt) {
                self.leg = program.position();
                if let Some(next) = program.current() {
                    self.say(format!(
                        "step {}: strain {:.5}, stress {:.1} MPa; next leg: {}",
                        self.step,
                        self.strain,
                        self.stress_mpa,
                        next.describe()
                    ));
                }
            }
            if self.step.is_multiple_of(self.scene.output.every) || program.finished() {
                self.write_row(self.leg)?;
            }
            let now = self.strain;
            let crossed = |v: &f64| (previous - v) * (now - v) <= 0.0 && previous != *v;
            let every = self.scene.output.fields_every;
            let regular = every > 0 && self.step.is_multiple_of(every);
            if regular || self.scene.output.fields_at.iter().any(crossed) {
                self.write_fields()?;
            }
            let maps: Vec<f64> = self
                .scene
                .output
                .maps_at
                .iter()
                .copied()
                .filter(|v| crossed(v))
                .collect();
            for m in maps {
                self.write_map(m)?;
            }
            self.phases.output += out_start.elapsed().as_secs_f64();
            if let Some((recorder, _)) = &mut self.diagnostics
                && recorder.crosses(previous, now)
            {
                let start = Instant::now();
                recorder.record(self.step, self.strain, &self.states, Some(&self.f));
                self.phases.diagnostics += start.elapsed().as_secs_f64();
            }
            if !program.finished() && self.checkpoint_due() {
                self.write_checkpoint(&program, service)?;
            }
            self.tick();
        }
        Ok(())
    }

    /// The grip speed for the next step: `direction × speed`, reached gradually when the
    /// scene has a ramp, and slowed ahead of the strain target `leg` (if given) so the grips
    /// stop on it.
    fn drive_velocity(&mut self, direction: f64, leg: Option<Leg>) -> f64 {
        let ramp = self.scene.loading.ramp_seconds;
        if ramp == 0.0 {
            self.v_drive = direction * self.speed;
            return self.v_drive;
        }
        let accel = self.speed / ramp;
        let mut target = direction * self.speed;
        if let Some(Leg::Strain { strain }) = leg {
            let per_grip = match self.scene.loading.ends {
                Ends::One => 1.0,
                Ends::Both => 0.5,
            };
            let distance = (strain - self.strain).abs() * self.gauge * per_grip;
            let cap = (2.0 * accel * distance).sqrt().max(0.02 * self.speed);
            target = target.clamp(-cap, cap);
        }
        let dv = (target - self.v_drive).clamp(-accel * self.dt, accel * self.dt);
        self.v_drive += dv;
        self.v_drive
    }

    /// A message above the progress bar, or on its own line when the bar is hidden.
    fn say(&self, message: String) {
        if self.log_progress {
            eprintln!("{message}");
        } else {
            self.progress.println(message);
        }
    }

    /// The velocity field the damping is measured from (None: at rest).
    fn reference_velocities(&self, v_drive: f64) -> Option<Vec<Vector3<f64>>> {
        if self.scene.time.damping == 0.0
            || self.scene.time.damping_reference == DampingReference::Rest
        {
            return None;
        }
        let axis = self.scene.loading.axis.index();
        let c = self.scene.loading.component.index();
        let (v_minus, v_plus) = match self.scene.loading.ends {
            Ends::One => (0.0, v_drive),
            Ends::Both => (-v_drive, v_drive),
        };
        let x_minus = mean_of(&self.minus, &self.model.mesh.nodes, axis);
        Some(
            self.model
                .mesh
                .nodes
                .iter()
                .map(|x| {
                    let t = (x[axis] - x_minus) / self.gauge;
                    let mut v = Vector3::zeros();
                    v[c] = v_minus + (v_plus - v_minus) * t;
                    v
                })
                .collect(),
        )
    }

    fn stress_error(&self, e: usize, err: StressError) -> RunError {
        RunError::Element {
            step: self.step,
            element: e,
            message: err.to_string(),
        }
    }

    fn tick(&mut self) {
        let elapsed = self.phases.relaxation + self.phases.finite_elements + self.phases.output;
        let share = if elapsed > 0.0 {
            100.0 * self.phases.relaxation / elapsed
        } else {
            0.0
        };
        self.progress.set_position(self.step as u64);
        if self.step >= self.progress.length().unwrap_or(0) as usize {
            self.progress.set_length(self.step as u64 + 1);
        }
        let message = format!(
            "{:.2} steps/s, relaxation {share:.0}% | strain {:.4}, stress {:.1} MPa",
            self.step as f64 / elapsed.max(1e-9),
            self.strain,
            self.stress_mpa
        );
        // Without a terminal (batch jobs, logs) the bar is hidden: a plain line once a minute.
        if self.log_progress && self.last_log.elapsed().as_secs_f64() >= 60.0 {
            self.last_log = Instant::now();
            eprintln!(
                "step {} of ~{}: {message}",
                self.step,
                self.progress.length().unwrap_or(0)
            );
        }
        self.progress.set_message(message);
    }

    fn write_row(&mut self, leg: usize) -> Result<(), RunError> {
        let c = self.scene.loading.component.index();
        let minus_reaction: f64 = -self
            .minus
            .iter()
            .map(|&n| self.f_int[n as usize][c])
            .sum::<f64>();
        let plastic: u64 = self.states.iter().map(|s| s.counters.plastic_events).sum();
        let ke = self.model.kinetic_energy(&self.kin.v);
        let line = format!(
            "{},{:e},{:e},{:e},{:e},{:e},{},{},{}",
            self.step,
            self.time,
            self.strain,
            self.stress_mpa,
            minus_reaction / self.area / 1e6,
            ke,
            plastic,
            self.force_evals,
            leg
        );
        self.csv_bytes += line.len() as u64 + 1;
        writeln!(self.csv, "{line}")
            .and_then(|_| self.csv.flush())
            .map_err(|e| RunError::Output {
                path: self.out.join("stress_strain.csv").display().to_string(),
                message: e.to_string(),
            })
    }

    /// The element Cauchy stresses of the final state (for comparisons between runs).
    fn write_final_stress(&mut self) -> Result<(), RunError> {
        let path = self.out.join("final_stress.csv");
        let mut text = String::from("element,sxx_mpa,syy_mpa,szz_mpa,syz_mpa,sxz_mpa,sxy_mpa\n");
        for (e, s) in self.sigma.iter().enumerate() {
            let v = crate::atomistic::system::voigt(&(s * 1e-6));
            text.push_str(&format!(
                "{e},{:e},{:e},{:e},{:e},{:e},{:e}\n",
                v[0], v[1], v[2], v[3], v[4], v[5]
            ));
        }
        crate::io::write_atomically(&path, text.as_bytes()).map_err(|e| RunError::Output {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        self.outputs.push("final_stress.csv".into());
        Ok(())
    }

    /// Chooses the followed cells, saves their snapshots and writes the cluster report.
    fn write_diagnostics(&mut self) -> Result<(), RunError> {
        let Some((recorder, exact)) = self.diagnostics.take() else {
            return Ok(());
        };
        let start = Instant::now();
        let scene = self.scene;
        let snapshots = recorder
            .finish(
                &self.states,
                &exact,
                &scene.title,
                scene.units.sigma_angstrom,
                scene.loading.axis != scene.loading.component,
            )
            .map_err(|m| RunError::Step {
                step: self.step,
                message: format!("diagnostics: {m}"),
            })?;
        let path = self.out.join("clusters").join("snapshots.mstzsnap");
        snapshots.save(&path).map_err(|e| RunError::Output {
            path: path.display().to_string(),
            message: e.reason(),
        })?;
        self.outputs.push("clusters/snapshots.mstzsnap".into());
        self.say(format!(
            "diagnostics: analysing {} cells, {} recorded states",
            snapshots.cells.len(),
            snapshots
                .cells
                .iter()
                .map(|c| c.frames.len())
                .sum::<usize>()
        ));
        let report = write_report(&snapshots, &self.out).map_err(|m| RunError::Output {
            path: self.out.join("clusters").display().to_string(),
            message: m,
        })?;
        self.outputs.push("clusters.csv".into());
        self.outputs.push("clusters/index.html".into());
        self.outputs.push(format!(
            "clusters/img/ and clusters/dumps/ ({} files)",
            report.files.len().saturating_sub(2)
        ));
        self.phases.diagnostics += start.elapsed().as_secs_f64();
        Ok(())
    }

    fn deformed_nodes(&self) -> Vec<Vector3<f64>> {
        self.model
            .mesh
            .nodes
            .iter()
            .zip(&self.kin.u)
            .map(|(x, u)| x + u)
            .collect()
    }

    fn equivalent_strains(&self) -> Vec<f64> {
        self.f.iter().map(equivalent_shear_strain).collect()
    }

    fn write_fields(&mut self) -> Result<(), RunError> {
        let dir = self.out.join("fields");
        let name = format!("step_{:07}.vtu", self.step);
        let listed = format!("fields/{name}");
        if let Some(pvd) = &self.pvd
            && pvd
                .entries()
                .last()
                .is_some_and(|(_, file)| *file == listed)
        {
            return Ok(()); // this step's snapshot is written (the final one after a regular one)
        }
        let path = dir.join(&name);
        let io_err = |e: std::io::Error, p: &Path| RunError::Output {
            path: p.display().to_string(),
            message: e.to_string(),
        };
        std::fs::create_dir_all(&dir).map_err(|e| io_err(e, &dir))?;
        let flat = |m: &[Matrix3<f64>], scale: f64| -> Vec<f64> {
            m.iter()
                .flat_map(|a| {
                    let t = a.transpose(); // column-major storage of Aᵀ = row-major A
                    t.iter().map(|v| v * scale).collect::<Vec<_>>()
                })
                .collect()
        };
        let f = flat(&self.f, 1.0);
        let s = flat(&self.sigma, 1e-6);
        let vm: Vec<f64> = self.sigma.iter().map(|s| von_mises(s) * 1e-6).collect();
        let eq = self.equivalent_strains();
        let plastic: Vec<i32> = self
            .states
            .iter()
            .map(|s| i32::try_from(s.counters.plastic_events).unwrap_or(i32::MAX))
            .collect();
        let cell_id: Vec<i32> = self
            .states
            .iter()
            .map(|s| i32::try_from(s.cell_id).unwrap_or(i32::MAX))
            .collect();
        let u: Vec<f64> = self.kin.u.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
        let v: Vec<f64> = self.kin.v.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
        let cells = [
            VtuField::float("F", 9, &f),
            VtuField::float("cauchy_stress_mpa", 9, &s),
            VtuField::float("von_mises_stress_mpa", 1, &vm),
            VtuField::float("equivalent_shear_strain", 1, &eq),
            VtuField::int("plastic_events", 1, &plastic),
            VtuField::int("rs_cell", 1, &cell_id),
        ];
        let points = [
            VtuField::float("displacement_m", 3, &u),
            VtuField::float("velocity_m_per_s", 3, &v),
        ];
        // Reference coordinates with a displacement field: ParaView's "Warp By Vector" shows
        // the deformed shape, and element fields stay on the mesh the user knows.
        write_vtu(
            &path,
            &self.model.mesh.nodes,
            &self.model.mesh.tets,
            &points,
            &cells,
            self.scene.output.vtu_encoding,
        )
        .map_err(|e| io_err(e, &path))?;
        let pvd_path = self.out.join("fields.pvd");
        if self.pvd.is_none() {
            self.pvd = Some(PvdWriter::new(&pvd_path));
            self.outputs.push("fields.pvd".into());
        }
        let pvd = self.pvd.as_mut().expect("just set");
        pvd.add(self.time, &listed)
            .map_err(|e| io_err(e, &pvd_path))?;
        Ok(())
    }

    fn write_map(&mut self, at: f64) -> Result<(), RunError> {
        let dir = self.out.join("maps");
        std::fs::create_dir_all(&dir).map_err(|e| RunError::Output {
            path: dir.display().to_string(),
            message: e.to_string(),
        })?;
        let name = format!("equivalent_shear_strain_{at:.3}_step{:07}.png", self.step);
        let path = dir.join(&name);
        let nodes = self.deformed_nodes();
        let eq = self.equivalent_strains();
        field_map_xz(
            &path,
            &format!(
                "{} — equivalent shear strain at nominal strain {:.4} (step {})",
                self.scene.title, self.strain, self.step
            ),
            "equivalent shear strain",
            &nodes,
            &self.model.mesh.tets,
            &eq,
            None,
        )
        .map_err(|e| RunError::Output {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        self.outputs.push(format!("maps/{name}"));
        // The map's data beside it (element centroids in the reference X–Z plane), for
        // `mstz analyse bands`.
        let csv_name = name.replace(".png", ".csv");
        let csv_path = dir.join(&csv_name);
        let mut text = String::from("element,x_m,z_m,equivalent_shear_strain,volume_m3\n");
        for (e, tet) in self.model.mesh.tets.iter().enumerate() {
            let c = tet.iter().fold(Vector3::zeros(), |a, &n| {
                a + self.model.mesh.nodes[n as usize]
            }) / 4.0;
            text.push_str(&format!(
                "{e},{:e},{:e},{:e},{:e}\n",
                c.x, c.z, eq[e], self.model.geometry[e].volume
            ));
        }
        crate::io::write_atomically(&csv_path, text.as_bytes()).map_err(|e| RunError::Output {
            path: csv_path.display().to_string(),
            message: e.to_string(),
        })?;
        self.outputs.push(format!("maps/{csv_name}"));
        Ok(())
    }

    fn finish(
        &mut self,
        status: String,
        wall: Duration,
        cache: Option<serde_json::Value>,
        interrupted: bool,
    ) -> Result<Summary, RunError> {
        let out_start = Instant::now();
        self.progress.finish_and_clear();
        let mut first_error = None;
        if !interrupted {
            if self.scene.output.final_fields
                && self.step > 0
                && let Err(e) = self.write_fields()
            {
                first_error.get_or_insert(e);
            }
            if let Err(e) = self.write_final_stress() {
                first_error.get_or_insert(e);
            }
            if let Err(e) = self.write_diagnostics() {
                first_error.get_or_insert(e);
            }
        }
        let png = self.out.join("stress_strain.png");
        let (x_label, y_label) = if self.scene.loading.axis == self.scene.loading.component {
            ("nominal strain", "nominal stress (MPa)")
        } else {
            ("nominal shear strain", "nominal shear stress (MPa)")
        };
        match line_plot(
            &png,
            &self.scene.title,
            x_label,
            y_label,
            &[Series {
                label: "mstz".into(),
                points: self.curve.clone(),
            }],
        ) {
            Ok(()) => self.outputs.push("stress_strain.png".into()),
            Err(e) => {
                first_error.get_or_insert(RunError::Output {
                    path: png.display().to_string(),
                    message: e.to_string(),
                });
            }
        }
        self.phases.output += out_start.elapsed().as_secs_f64();
        let summary = Summary {
            title: self.scene.title.clone(),
            status,
            elements: self.model.elements(),
            nodes: self.model.nodes(),
            quadrature_points: self.states.len(),
            atoms_total: self.states.iter().map(|s| s.types.len()).sum(),
            steps: self.step,
            dt_seconds: self.dt,
            dt_stable_seconds: self.dt_stable,
            simulated_seconds: self.time,
            wall_seconds: self.wall_before + wall.as_secs_f64() + out_start.elapsed().as_secs_f64(),
            exact_relaxations: self.exact,
            substeps: self.states.iter().map(|s| s.counters.substeps).sum(),
            cached_answers: (self.step * self.model.elements()) as u64 - self.exact,
            force_evaluations: self.force_evals,
            factorisations: self.states.iter().map(|s| s.counters.factorisations).sum(),
            failed_factorisations: self
                .states
                .iter()
                .map(|s| s.counters.failed_factorisations)
                .sum(),
            plastic_events: self.states.iter().map(|s| s.counters.plastic_events).sum(),
            final_nominal_strain: self.strain,
            peak_nominal_stress_mpa: self.peak,
            min_nominal_stress_mpa: self.trough,
            nominal_strain_rate_per_second: self.rate,
            grip_speed_m_per_s: self.speed,
            gauge_length_m: self.gauge,
            loaded_area_m2: self.area,
            library_cells_used: self.cells_used,
            threads: rayon::current_num_threads(),
            phases_seconds: self.phases,
            relaxation_times: self.relaxation_times,
            outputs: {
                let mut o = self.outputs.clone();
                o.push("summary.json".into());
                o
            },
            cache,
            resumed_from_step: self.resumed_from,
            last_checkpoint_step: self.last_checkpoint_step,
        };
        let path = self.out.join("summary.json");
        let json = serde_json::to_vec_pretty(&summary).expect("summary serialises");
        crate::io::write_atomically(&path, &json).map_err(|e| RunError::Output {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        match first_error {
            Some(e) => Err(e),
            None => Ok(summary),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atomistic::minimise::MinimiseReport;

    fn relaxed(seconds: f64, plastic_event: bool) -> Result<StressResult, StressError> {
        Ok(StressResult {
            p: Matrix3::zeros(),
            sigma: Matrix3::zeros(),
            energy_per_atom: 0.0,
            provenance: Provenance::Relaxed,
            relax: MinimiseReport::not_run(),
            plastic_event,
            max_nonaffine_displacement: 0.0,
            relaxation_energy_per_atom: 0.0,
            lowest_eigenvalue: None,
            seconds,
        })
    }

    #[test]
    fn the_schedule_bound_is_the_longest_relaxation_or_the_share_of_a_thread() {
        let mut t = RelaxationTimes::default();
        // one long plastic event among short relaxations: the step waits for the event
        t.add_step(
            &[relaxed(4.0, true), relaxed(1.0, false), relaxed(1.0, false)],
            2,
        );
        assert_eq!(t.schedule_bound_seconds, 4.0);
        // even work: the step takes its total over the threads
        let failed: Result<StressResult, StressError> = Err(StressError::NonFinite { point: 3 });
        t.add_step(
            &[
                relaxed(1.0, false),
                relaxed(1.0, false),
                relaxed(1.0, false),
                failed,
            ],
            2,
        );
        assert_eq!(t.schedule_bound_seconds, 4.0 + 1.5);
        assert_eq!(t.core_seconds, 9.0);
        assert_eq!(t.plastic_event_seconds, 4.0);
        assert_eq!(t.longest_per_step_seconds, 5.0);
        // on one thread the bound is the work itself
        let mut one = RelaxationTimes::default();
        one.add_step(&[relaxed(4.0, true), relaxed(1.0, false)], 1);
        assert_eq!(one.schedule_bound_seconds, one.core_seconds);
    }
}
