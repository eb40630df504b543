//! The stress service: a quadrature point's RS-cell mapped by F, relaxed, returning P.
//!
//! A [`PointState`] is one quadrature point's history: which library cell it samples, how
//! that cell is oriented, and the scaled atom positions of its last relaxed configuration
//! (its basin). [`StressService::evaluate`] takes a deformation gradient, guesses positions
//! by the Cauchy–Born rule from that history (paper eq. 7), relaxes at fixed cell (eq. 8–9),
//! and returns the first Piola–Kirchhoff stress (eq. 11) with the relaxation's report.
//! [`ExactService`] is the exact CG-PR implementation; caches wrap it later.
//!
//! Batches run with rayon over points; each point is computed on one thread with no shared
//! mutable state, so the results are bitwise identical for any thread count.

pub mod cache;
mod exact;

pub use cache::{CacheSettings, CacheStats, CachedService};
pub use exact::{ExactService, Guess, MIN_DET_F, NonConvergencePolicy, ServiceSettings};

use std::sync::Arc;

use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::atomistic::minimise::{HessianFactor, MinimiseReport, StopReason};
use crate::atomistic::{Cell, System};
use crate::rs_cell::GlassCell;

/// Most points one rayon job of a batch takes. Left to itself rayon splits a batch into a few
/// pieces per thread and cannot split a piece once it runs, so at the end of a step one
/// thread sat idle while the other finished a quarter of the points (9 % of the relaxation
/// time on two threads, fine notched bar); pieces of 8 points leave a tail of at most a few
/// relaxations, for a rayon job per 8 points (4 and 16 measured the same: docs/cache.md).
pub(crate) const BATCH_GRAIN: usize = 8;

/// Errors of the stress service; each names the quadrature point.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum StressError {
    #[error("point {point}: det F = {det:e} <= 0 (element inverted or degenerate)")]
    Inverted { point: usize, det: f64 },
    #[error("point {point}: non-finite deformation gradient")]
    NonFiniteInput { point: usize },
    #[error(
        "point {point}: det F = {det:e} is below {min} (the cell would be crushed); reduce the time step or the loading rate",
        min = exact::MIN_DET_F
    )]
    Degenerate { point: usize, det: f64 },
    #[error("point {point}: its stored state holds non-finite positions or F (corrupt history)")]
    CorruptState { point: usize },
    #[error(
        "point {point}: relaxation did not converge ({stop:?} after {evaluations} force evaluations, max force {max_force:e} > ftol {ftol:e})"
    )]
    NotConverged {
        point: usize,
        stop: StopReason,
        evaluations: usize,
        max_force: f64,
        ftol: f64,
    },
    #[error("point {point}: relaxation produced non-finite positions or stress")]
    NonFinite { point: usize },
}

/// The checks every service makes of a requested deformation gradient: finite, and not
/// inverted. Returns det F.
pub(crate) fn checked_determinant(point: usize, f: &Matrix3<f64>) -> Result<f64, StressError> {
    if f.iter().any(|v| !v.is_finite()) {
        return Err(StressError::NonFiniteInput { point });
    }
    let det = f.determinant();
    if !(det > 0.0) {
        return Err(StressError::Inverted { point, det });
    }
    Ok(det)
}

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
    /// The cache's record of this point (branch, trust radius, last exact state).
    #[serde(default)]
    pub cache: cache::CacheTrack,
    /// Queries answered for this point by a caching service (hits and exact).
    #[serde(default)]
    pub cache_queries: u64,
    /// Hessian factor kept between relaxations by the `newton` minimiser (saved in
    /// checkpoints so a resumed run relaxes exactly as the uninterrupted one).
    #[serde(default)]
    pub preconditioner: Option<HessianFactor>,
    /// The lowest vibrational mode of the last relaxed configuration, when the service
    /// estimates it (warm start of the next estimate).
    #[serde(default)]
    pub lowest_mode: Option<Vec<f64>>,
    /// The neighbour list of the last relaxation, reused while it stays valid (not saved:
    /// a list only decides which pairs are looked at, never the forces, so a rebuilt one
    /// gives bitwise the same relaxation).
    #[serde(skip)]
    pub kept_list: KeptList,
    /// Set by a caller for the next evaluation: the lowest-mode estimate may be left out
    /// (it is still made if the relaxation finds a plastic event). A caching service sets
    /// it where the point's last estimate is recent ([`cache::CacheSettings::lookahead_spacing`]).
    #[serde(skip)]
    pub skip_lowest_mode: bool,
}

/// A neighbour list kept between a point's relaxations. It is a cache: two states are equal
/// whatever their kept lists are.
#[derive(Clone, Default)]
pub struct KeptList(pub Option<Box<crate::atomistic::Workspace>>);

impl PartialEq for KeptList {
    fn eq(&self, _other: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for KeptList {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "KeptList(kept)"
        } else {
            "KeptList(none)"
        })
    }
}

/// Running totals of one point.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PointCounters {
    pub evaluations: u64,
    pub force_evaluations: u64,
    pub plastic_events: u64,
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

impl PointState {
    /// A point sampling `cell` rotated by `orientation`, at F = I.
    pub fn new(point: usize, cell: &GlassCell, orientation: Matrix3<f64>) -> Self {
        let system = cell.system();
        let h0 = orientation * system.cell.matrix();
        Self {
            point,
            cell_id: cell.id,
            orientation,
            h0,
            types: Arc::new(system.types.clone()),
            scaled: system.scaled_positions(),
            last_f: Matrix3::identity(),
            last_p: Matrix3::zeros(),
            energy_per_atom: cell.energy_per_atom,
            counters: PointCounters::default(),
            previous: None,
            cache: cache::CacheTrack::default(),
            cache_queries: 0,
            preconditioner: None,
            lowest_mode: None,
            kept_list: KeptList::default(),
            skip_lowest_mode: false,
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
            cache: cache::CacheTrack::default(),
            cache_queries: 0,
            preconditioner: None,
            lowest_mode: None,
            kept_list: KeptList::default(),
            skip_lowest_mode: false,
        }
    }

    /// A copy for side computations (diagnostics): no Hessian factor, no cache record, no
    /// extrapolation history, so evaluating it neither costs memory nor touches the run.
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
            cache: cache::CacheTrack::default(),
            cache_queries: 0,
            preconditioner: None,
            lowest_mode: None,
            kept_list: KeptList::default(),
            skip_lowest_mode: false,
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

/// How a stress was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Provenance {
    /// Exact relaxation.
    Relaxed,
    /// Predicted by the cache from stored exact results.
    Cached,
}

/// What one evaluation returns. Two results are equal when their answers are: the time a
/// relaxation took is left out of the comparison.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct StressResult {
    /// First Piola–Kirchhoff stress (reduced units).
    pub p: Matrix3<f64>,
    /// Cauchy stress, tension positive (reduced units).
    pub sigma: Matrix3<f64>,
    pub energy_per_atom: f64,
    pub provenance: Provenance,
    /// The relaxation's report; its `evaluations` also count those of the look-ahead's
    /// eigenvalue estimate ([`ServiceSettings::lowest_mode`]), so that run summaries hold all
    /// the work.
    pub relax: MinimiseReport,
    /// The relaxation left the basin predicted by linear response (see
    /// [`ServiceSettings::plastic_displacement`]).
    pub plastic_event: bool,
    /// Largest displacement of any atom during the relaxation (reduced length).
    pub max_nonaffine_displacement: f64,
    /// Energy released by the relaxation, per atom.
    pub relaxation_energy_per_atom: f64,
    /// Lowest vibrational eigenvalue of the relaxed cell (reduced units), when asked for
    /// ([`ServiceSettings::lowest_mode`]).
    pub lowest_eigenvalue: Option<f64>,
    /// Wall time of the relaxation on its thread (s); 0 for an answer that needed none.
    #[serde(default)]
    pub seconds: f64,
}

impl PartialEq for StressResult {
    fn eq(&self, other: &Self) -> bool {
        let Self {
            p,
            sigma,
            energy_per_atom,
            provenance,
            relax,
            plastic_event,
            max_nonaffine_displacement,
            relaxation_energy_per_atom,
            lowest_eigenvalue,
            seconds: _,
        } = self;
        *p == other.p
            && *sigma == other.sigma
            && *energy_per_atom == other.energy_per_atom
            && *provenance == other.provenance
            && *relax == other.relax
            && *plastic_event == other.plastic_event
            && *max_nonaffine_displacement == other.max_nonaffine_displacement
            && *relaxation_energy_per_atom == other.relaxation_energy_per_atom
            && *lowest_eigenvalue == other.lowest_eigenvalue
    }
}

/// A provider of quadrature-point stresses.
pub trait StressService: Send + Sync {
    /// Evaluate one point at deformation gradient `f`, updating its history.
    fn evaluate(
        &self,
        state: &mut PointState,
        f: &Matrix3<f64>,
    ) -> Result<StressResult, StressError>;

    /// Counters worth reporting (a cache's hit rate and fallbacks), as JSON.
    fn report(&self) -> Option<serde_json::Value> {
        None
    }

    /// The service's own state for a checkpoint (a cache's entries), if it has any.
    fn checkpoint(&self) -> Option<Vec<u8>> {
        None
    }

    /// Restores the state [`StressService::checkpoint`] saved.
    fn restore(&self, _state: &[u8]) -> Result<(), String> {
        Ok(())
    }

    /// Evaluate many points in parallel; results are independent of the thread count.
    fn evaluate_batch(
        &self,
        states: &mut [PointState],
        fs: &[Matrix3<f64>],
    ) -> Vec<Result<StressResult, StressError>> {
        assert_eq!(states.len(), fs.len(), "one F per point");
        states
            .par_iter_mut()
            .zip(fs.par_iter())
            .with_max_len(BATCH_GRAIN)
            .map(|(s, f)| self.evaluate(s, f))
            .collect()
    }
}
