//! One quadrature point's RS-cell and its history.
//!
//! A [`PointState`] holds the physics of a point: which library cell it samples, how that
//! cell is oriented, its reference cell, the scaled positions of its last relaxed
//! configuration (its basin), the last F and P, the energy and the path history. What a
//! service keeps for a point besides lives in that service's own typed slot in
//! [`Slots`]: the exact service's in [`RelaxSlot`], the cache's in [`CacheTrack`]. No
//! service reads or writes another's slot.

use std::sync::Arc;

use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::cache::track::CacheTrack;
use super::exact::slot::RelaxSlot;
use super::result::EventSignals;
use crate::atomistic::voigt::from_voigt;
use crate::atomistic::{Cell, System};
use crate::rs_cell::GlassCell;

/// One quadrature point's RS-cell and its history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointState {
    /// Index used in messages (element / quadrature point).
    pub point: usize,
    /// Library cell this point samples.
    pub cell_id: usize,
    /// Rotation applied to the library cell (identity for none).
    pub orientation: Matrix3<f64>,
    /// Reference cell matrix `h0 = Q·h_library`.
    pub h0: Matrix3<f64>,
    pub types: Arc<Vec<u8>>,
    /// Scaled positions of the last relaxed configuration, continuous along the path (not
    /// wrapped into [0, 1): the kept neighbour list stays valid when an atom crosses a face).
    pub scaled: Vec<[f64; 3]>,
    /// Deformation gradient of the last evaluation.
    pub last_f: Matrix3<f64>,
    /// First Piola–Kirchhoff stress of the last evaluation.
    pub last_p: Matrix3<f64>,
    /// Energy per atom of the last relaxed configuration.
    pub energy_per_atom: f64,
    pub counters: PointCounters,
    /// Scaled positions and F of the relaxation before the last one, kept for the
    /// extrapolated guess (absent after a plastic event).
    #[serde(default)]
    pub previous: Option<(Matrix3<f64>, Vec<[f64; 3]>)>,
    /// What the services keep for this point, each in its own slot.
    #[serde(default)]
    pub slots: Slots,
}

/// The services' per-point slots.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Slots {
    /// The exact service's: the minimiser's kept Hessian factor, the lowest mode and the
    /// neighbour list.
    #[serde(default)]
    pub relax: RelaxSlot,
    /// The caching service's record: branch, trust radius, last exact state.
    #[serde(default)]
    pub cache: CacheTrack,
}

/// Running totals of one point.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PointCounters {
    pub evaluations: u64,
    pub force_evaluations: u64,
    pub plastic_events: u64,
    /// Plastic events by criterion ([`EventSignals`]); an event may count under several.
    #[serde(default)]
    pub displacement_events: u64,
    #[serde(default)]
    pub dissipation_events: u64,
    #[serde(default)]
    pub stress_drop_events: u64,
    pub unconverged: u64,
    pub retries: u64,
    /// Extra relaxations from splitting large increments (`max_increment`).
    #[serde(default)]
    pub substeps: u64,
    /// Hessian factorisations tried by the `newton` minimiser, and those that failed (an
    /// indefinite Hessian, at an instability).
    #[serde(default)]
    pub factorisations: u64,
    #[serde(default)]
    pub failed_factorisations: u64,
}

impl PointCounters {
    /// Counts a relaxation's event signals: one plastic event if any fired, and each
    /// criterion that did.
    pub fn count_events(&mut self, events: EventSignals) {
        self.plastic_events += u64::from(events.any());
        self.displacement_events += u64::from(events.displacement);
        self.dissipation_events += u64::from(events.dissipation);
        self.stress_drop_events += u64::from(events.stress_drop);
    }
}

impl PointState {
    /// The bytes the point holds itself, outside its kept factor and neighbour list: its
    /// record, positions now and one relaxation back, lowest mode and last exact tangent (the
    /// atom types are shared by the points of a cell and not counted).
    pub fn own_bytes(&self) -> usize {
        let previous = self.previous.as_ref().map_or(0, |(_, p)| 24 * p.capacity());
        let mode = self
            .slots
            .relax
            .mode
            .as_ref()
            .map_or(0, |m| 8 * m.capacity());
        let tangent = self
            .slots
            .cache
            .last
            .as_ref()
            .map_or(0, |l| 8 * l.c.capacity());
        std::mem::size_of::<Self>() + 24 * self.scaled.capacity() + previous + mode + tangent
    }

    /// A copy for a checkpoint: without the kept neighbour list, and without the `newton`
    /// factor unless `factor` (no list is copied only to be left out of the file).
    pub fn for_checkpoint(&self, factor: bool) -> Self {
        Self {
            previous: self.previous.clone(),
            slots: Slots {
                relax: self.slots.relax.copy_without_list(factor),
                cache: self.slots.cache.clone(),
            },
            ..self.detached()
        }
    }

    /// A point sampling `cell` rotated by `orientation`, at F = I.
    pub fn new(point: usize, cell: &GlassCell, orientation: Matrix3<f64>) -> Self {
        let system = cell.system();
        let h0 = orientation * system.cell.matrix();
        // the library cell's residual stress, rotated: P = σ at F = I
        let sigma = from_voigt(&cell.residual_stress);
        Self {
            orientation,
            h0,
            last_p: orientation * sigma * orientation.transpose(),
            energy_per_atom: cell.energy_per_atom,
            ..Self::from_system(point, cell.id, &system)
        }
    }

    /// A point holding an arbitrary system as its reference (F = I).
    pub fn from_system(point: usize, cell_id: usize, system: &System) -> Self {
        Self {
            point,
            cell_id,
            orientation: Matrix3::identity(),
            h0: *system.cell.matrix(),
            types: Arc::new(system.types.clone()),
            scaled: system.scaled_positions(),
            last_f: Matrix3::identity(),
            last_p: Matrix3::zeros(),
            energy_per_atom: f64::NAN,
            counters: PointCounters::default(),
            previous: None,
            slots: Slots::default(),
        }
    }

    /// A copy for side computations (diagnostics): no service slots and no extrapolation
    /// history, so evaluating it neither costs memory nor touches the run.
    pub fn detached(&self) -> Self {
        Self {
            point: self.point,
            cell_id: self.cell_id,
            orientation: self.orientation,
            h0: self.h0,
            types: Arc::clone(&self.types),
            scaled: self.scaled.clone(),
            last_f: self.last_f,
            last_p: self.last_p,
            energy_per_atom: self.energy_per_atom,
            counters: self.counters,
            previous: None,
            slots: Slots::default(),
        }
    }

    /// Reference volume Ω0 = det h0.
    pub fn reference_volume(&self) -> f64 {
        self.h0.determinant()
    }

    /// The current configuration at `f` from the stored scaled positions (Cauchy–Born).
    pub fn system_at(&self, f: &Matrix3<f64>) -> Option<System> {
        let h = f * self.h0;
        let cell = Cell::new(h).ok()?;
        let positions = self
            .scaled
            .iter()
            .map(|s| {
                let r = h * Vector3::from(*s);
                [r.x, r.y, r.z]
            })
            .collect();
        System::new(cell, (*self.types).clone(), positions).ok()
    }
}

/// A uniformly distributed random rotation (unit quaternion from four normals).
pub fn random_rotation<R: Rng>(rng: &mut R) -> Matrix3<f64> {
    loop {
        let q: [f64; 4] = std::array::from_fn(|_| rng.sample(StandardNormal));
        let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm > 1e-6 {
            let uq = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q[0], q[1], q[2], q[3],
            ));
            return *uq.to_rotation_matrix().matrix();
        }
    }
}
