//! Building a run from its scene: the mesh, the point states (cells and orientations), the
//! grips' prescribed degrees of freedom, and the stress service.

use std::path::Path;

use nalgebra::Matrix3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::run::{RunError, SetupError};
use super::{Assignment, Ends, Grips, MeshSpec, Orientation, Scene};
use crate::error::ConfigError;
use crate::fe::grips::{self, GripError, GripSpec};
use crate::fe::{Mesh, box_mesh};
use crate::rs_cell::Library;
use crate::stress::{CachedService, ExactService, PointState, Service, random_rotation};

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
pub fn assign_cells(
    scene: &Scene,
    library: &Library,
    elements: usize,
) -> Result<Vec<PointState>, RunError> {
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
