//! Building a run from its scene: the mesh, the point states (cells and orientations), the
//! grips' prescribed degrees of freedom, and the stress service.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::Matrix3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::checkpoint::Checkpoint;
use super::error::{RunError, SetupError};
use super::{Assignment, Ends, Grips, MeshSpec, Orientation, Scene};
use crate::diagnostics::snapshots::Recorder;
use crate::error::base::ConfigError;
use crate::fe::dynamics::Model;
use crate::fe::grips::{self, GripError, GripSpec};
use crate::fe::{Mesh, box_mesh};
use crate::parallel::Ranks;
use crate::rs_cell::Library;
use crate::stress::{
    CachedService, ExactService, PointState, RunService, Service, random_rotation,
};

/// The stress service the scene asks for: exact relaxation, with the cache in front when
/// `cache.enabled` (the minimiser parsed and the settings checked once, here).
pub fn service(scene: &Scene, library: &Library) -> Result<Service, ConfigError> {
    let exact = ExactService::new(library.potential(), scene.relaxation.service_settings()?);
    if !scene.cache.enabled {
        return Ok(Service::Exact(exact));
    }
    scene.cache.validate()?;
    Ok(Service::Cached(CachedService::new(
        exact,
        library,
        scene.cache.clone(),
    )))
}

/// Builds the scene's mesh.
pub fn build_mesh(scene: &Scene, scene_path: &Path) -> Result<Mesh, RunError> {
    let mesh = match &scene.mesh {
        MeshSpec::Box { size, divisions } => box_mesh(*size, *divisions),
        MeshSpec::NotchedBar(bar) => bar.mesh(),
        MeshSpec::Gmsh { file, scale } => {
            let path = Scene::resolve(scene_path, file);
            return Ok(crate::io::gmsh::read_msh(&path, *scale)?);
        }
    };
    Ok(mesh?)
}

/// One point state per element, from the scene's assignment rule (seeded, so a scene always
/// gets the same cells and rotations).
pub fn cell_choices(
    scene: &Scene,
    library: &Library,
    elements: usize,
) -> Result<Vec<(usize, Matrix3<f64>)>, RunError> {
    let spec = &scene.cells;
    if library.cells.is_empty() {
        return Err(SetupError::EmptyLibrary.into());
    }
    if spec.assignment == Assignment::Single && spec.cell >= library.cells.len() {
        return Err(SetupError::NoSuchCell {
            cell: spec.cell,
            cells: library.cells.len(),
        }
        .into());
    }
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let choices = (0..elements)
        .map(|_| {
            let id = match spec.assignment {
                Assignment::Library => rng.gen_range(0..library.cells.len()),
                Assignment::Single => spec.cell,
            };
            let q = match spec.orientation {
                Orientation::Random => random_rotation(&mut rng),
                Orientation::Identity => Matrix3::identity(),
            };
            (id, q)
        })
        .collect();
    Ok(choices)
}

/// The grips the scene's `[loading]` names, on `mesh`.
pub fn grips(scene: &Scene, mesh: &Mesh) -> Result<grips::Grips, GripError> {
    let l = &scene.loading;
    let (minus, plus) = (l.minus_name(), l.plus_name());
    grips::Grips::new(
        mesh,
        &GripSpec {
            minus: &minus,
            plus: &plus,
            axis: l.axis.index(),
            component: l.component.index(),
            both_ends: l.ends == Ends::Both,
            clamped: l.grips == Grips::Clamped,
        },
    )
}

/// The mesh's model, its time step and stable step, from the cells' densities and moduli.
pub fn model_and_time_step(
    scene: &Scene,
    library: &Library,
    mesh: Mesh,
    choices: &[(usize, Matrix3<f64>)],
) -> Result<(Model, f64, f64), SetupError> {
    let units = scene.units;
    let potential = library.potential();
    let mut moduli: HashMap<usize, (f64, f64)> = HashMap::new();
    let mut boxes: HashMap<usize, Matrix3<f64>> = HashMap::new();
    for &(id, _) in choices {
        boxes
            .entry(id)
            .or_insert_with(|| *library.cells[id].system().cell.matrix());
        if let std::collections::hash_map::Entry::Vacant(e) = moduli.entry(id) {
            let cell = &library.cells[id];
            let m = cell
                .moduli
                .or_else(|| cell.compute_moduli(&potential))
                .ok_or(SetupError::Moduli(id))?;
            let lambda = (m.bulk - 2.0 * m.shear / 3.0) * units.stress_pa();
            e.insert((lambda, m.shear * units.stress_pa()));
        }
    }
    // a point's reference cell h0 = Q·h as its state holds it (stress/point.rs)
    let density: Vec<f64> = choices
        .iter()
        .map(|(id, q)| {
            let h0 = q * boxes[id];
            units.mass_density(library.cells[*id].types.len() as f64 / h0.determinant())
        })
        .collect();
    let lame: Vec<(f64, f64)> = choices.iter().map(|(id, _)| moduli[id]).collect();
    let model = Model::new(mesh, density);
    let stable = 2.0 / model.max_frequency(&lame);
    let dt = scene.time.dt.unwrap_or(scene.time.safety * stable);
    if dt > stable {
        return Err(SetupError::Unstable { dt, stable });
    }
    Ok((model, dt, stable))
}

/// What a run will hold in memory, by part (bytes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryEstimate {
    /// The points' states: positions now and one step back, and their records.
    pub points: f64,
    /// What the points keep between relaxations (the exact service's factor pool: with
    /// `newton`, the Hessian factors and neighbour lists, at most
    /// `relaxation.factor_memory_mb`; otherwise the neighbour lists of every point).
    pub factors: f64,
    /// The cache store at its capacity.
    pub cache: f64,
}

impl MemoryEstimate {
    pub fn total(&self) -> f64 {
        self.points + self.factors + self.cache
    }
}

/// The memory a run of `service` on `states` will hold: the points' own, and what each layer
/// of the service says it keeps.
pub fn memory_estimate(service: &dyn RunService, states: &[PointState]) -> MemoryEstimate {
    // a point's record, positions now and one relaxation back, its lowest mode
    // (`PointState::own_bytes`)
    let points = states
        .iter()
        .map(|s| 2048.0 + 72.0 * s.types.len() as f64)
        .sum();
    let threads = rayon::current_num_threads();
    MemoryEstimate {
        points,
        factors: service
            .exact()
            .map_or(0.0, |e| e.pool().memory_estimate(states, threads)),
        cache: service.cache().map_or(0.0, |c| c.memory_estimate()),
    }
}

/// The memory this process may use: `MSTZ_MEMORY_GB` when set (a batch job's allocation, in
/// GiB; `inf`: no limit), else the machine's physical memory (bytes; None when unknown). A
/// value that is not a number > 0 is refused with the variable's name and value.
pub fn memory_available() -> Result<Option<f64>, SetupError> {
    if let Some(raw) = std::env::var_os("MSTZ_MEMORY_GB") {
        let text = raw.to_string_lossy();
        return match text.trim().parse::<f64>() {
            Ok(gb) if gb > 0.0 && !gb.is_nan() => Ok(Some(gb * (1u64 << 30) as f64)),
            _ => Err(SetupError::Setting {
                name: "MSTZ_MEMORY_GB",
                value: text.into_owned(),
                expected: "a number of GiB > 0 (inf: no limit), e.g. MSTZ_MEMORY_GB=64",
            }),
        };
    }
    // SAFETY: sysconf reads a system constant and has no preconditions.
    let (pages, size) = unsafe {
        (
            libc::sysconf(libc::_SC_PHYS_PAGES),
            libc::sysconf(libc::_SC_PAGESIZE),
        )
    };
    Ok((pages > 0 && size > 0).then_some(pages as f64 * size as f64))
}

/// How long a step may go on after a stop before it is abandoned: `MSTZ_STOP_GRACE_S` when
/// set (seconds ≥ 0; a batch job's time between SIGTERM and SIGKILL, less the checkpoint's
/// write), else src/stop.rs's default.
pub fn stop_grace() -> Result<std::time::Duration, SetupError> {
    let Some(raw) = std::env::var_os("MSTZ_STOP_GRACE_S") else {
        return Ok(crate::stop::GRACE);
    };
    let text = raw.to_string_lossy();
    match text.trim().parse::<f64>() {
        Ok(s) if (0.0..=86_400.0).contains(&s) => Ok(std::time::Duration::from_secs_f64(s)),
        _ => Err(SetupError::Setting {
            name: "MSTZ_STOP_GRACE_S",
            value: text.into_owned(),
            expected: "seconds from 0 to 86400, e.g. MSTZ_STOP_GRACE_S=5",
        }),
    }
}

/// Says what the run will hold and refuses one that would not fit in the memory available
/// (unless `allow`).
///
/// Under several ranks `states` are this rank's points and the estimate is per rank; the
/// memory available is shared by the ranks on a node ([`crate::parallel::ranks_on_node`]),
/// and rank 0 says its estimate.
pub fn check_memory(
    service: &dyn RunService,
    states: &[PointState],
    allow: bool,
    ranks: &dyn Ranks,
) -> Result<(), SetupError> {
    let m = memory_estimate(service, states);
    let gib = |b: f64| b / (1u64 << 30) as f64;
    let per_rank = if ranks.size() > 1 { " per rank" } else { "" };
    if ranks.is_root() {
        eprintln!(
            "memory estimate{per_rank}: {:.2} GiB ({} points {:.2} GiB, factors and neighbour lists {:.2} GiB, cache at capacity {:.2} GiB)",
            gib(m.total()),
            states.len(),
            gib(m.points),
            gib(m.factors),
            gib(m.cache)
        );
    }
    let on_node = crate::parallel::ranks_on_node() as f64;
    match memory_available()?.map(|m| m / on_node) {
        Some(limit) if m.total() > 0.9 * limit && !allow => Err(SetupError::Memory {
            estimate_gib: gib(m.total()),
            available_gib: gib(limit),
        }),
        _ => Ok(()),
    }
}

/// The diagnostics recorder (from the checkpoint when resuming) and the exact service that
/// re-relaxes the recorded states.
pub fn diagnostics(
    scene: &Scene,
    library: &Library,
    states: &[PointState],
    resume: Option<&Checkpoint>,
) -> Result<Option<(Recorder, ExactService)>, RunError> {
    let Some(spec) = &scene.diagnostics else {
        return Ok(None);
    };
    spec.validate(Some(states.len()))?;
    let recorder = match resume.and_then(|c| c.recorder.clone()) {
        Some(r) => r,
        None => Recorder::new(spec, states),
    };
    let per_record = recorder.bytes_per_record(states) as f64;
    let records = 1.0 + 2.0 * spec.at.len() as f64;
    if per_record * records > 2e9 {
        eprintln!(
            "warning: diagnostics keep about {:.1} GB per recorded strain until the run ends (most_plastic follows every element); list elements instead to keep less",
            per_record / 1e9
        );
    }
    let settings = scene.relaxation.service_settings()?;
    Ok(Some((
        recorder,
        ExactService::new(library.potential(), settings),
    )))
}
