//! The history-aware stress cache (docs/cache.md).
//!
//! [`CachedService`] wraps the exact service. Exact results are stored per *branch* — a
//! library cell and a basin: every point starts on its cell's virgin branch (the quenched
//! glass's own basin) and moves to a new branch of its own whenever an exact relaxation finds
//! a plastic event. Entries are keyed on the Green–Lagrange strain in the cell's own frame
//! (stress/cache/frame.rs) and hold the second Piola–Kirchhoff stress with a local tangent;
//! a kiddo kd-tree per branch finds the nearest entries (stress/cache/store.rs).
//!
//! A batch runs in three phases:
//!
//! 1. **lookup**, in parallel against the read-only store: the point's strain key, the
//!    nearest entries and their predictions (stress/cache/predict.rs), the instability
//!    markers and the look-ahead (stress/cache/lookahead.rs), handed to the [`ServePolicy`]
//!    (stress/cache/policy.rs), which serves or names why it relaxes;
//! 2. **serve or relax**, in parallel: hits are answered from the prediction, the rest are
//!    relaxed exactly, the longest strain gaps first;
//! 3. **record**, sequentially in point order: each exact result is compared with its
//!    prediction (adapting the point's trust radius), stored, and, if it was a plastic event,
//!    marks the old branch there as unstable and opens a new one (stress/cache/record.rs).
//!
//! Tangents: each point's first entry uses its cell's relaxed tangent at zero strain (and, for
//! the path-quadratic predictor, the cell's measured zero-strain curvature); later entries of
//! the same branch update it by Broyden's rank-one rule along the point's path, with the
//! path's curvature from its last three exact states.
//!
//! Determinism: the store is only read in phases 1–2 and written in point order in phase 3,
//! so results do not depend on the thread count. The cache's state of each point is its slot
//! [`CacheTrack`]; persistence (cache files, checkpoints) is in stress/cache/persist.rs.

mod frame;
mod lookahead;
mod persist;
mod policy;
mod predict;
mod record;
mod settings;
mod stats;
mod store;
pub mod track;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{OnceLock, RwLock};

use kiddo::SquaredEuclidean;
use nalgebra::Matrix3;
use rayon::prelude::*;

pub use persist::{CacheCells, CacheCheckpoint, CacheFileError, CacheInfo, RestoreError};
pub use policy::{Decision, Guarded, NearestOnly, PolicyKind, Query, ServePolicy};
pub use settings::CacheSettings;
pub use stats::{CacheReport, CacheSamples, CacheStats, ServedAcross};
pub use track::{CacheTrack, ExactState, ModeEstimate, PathPoint, PredictionError};

pub use crate::stress::result::Predictor;

use frame::{cell_frame_pk2, cell_frame_strain, lab_frame_pk1};
use predict::CellCurvature;
use store::{Entry, Store};

use crate::atomistic::elastic::relaxed_tangent;
use crate::atomistic::minimise::MinimiseReport;
use crate::atomistic::voigt::{M6, V6, mandel_tangent};
use crate::rs_cell::{Fingerprints, GlassCell, Library};
use crate::stress::check::{StressError, checked_determinant};
use crate::stress::exact::{ExactService, LowestMode};
use crate::stress::point::PointState;
use crate::stress::result::{EventSignals, Fallback, Provenance, StressResult};
use crate::stress::service::{BATCH_GRAIN, StressService};

/// What the lookup of one point found and decided.
struct Lookup {
    decision: Decision,
    e: V6,
    /// Prediction of the nearest entry and its distance (if the branch has an entry).
    prediction: Option<(V6, f64)>,
}

impl Lookup {
    /// Why the point is relaxed (none: it is served).
    fn fallback(&self) -> Option<Fallback> {
        match self.decision {
            Decision::Serve => None,
            Decision::Relax(why) => Some(why),
        }
    }
}

/// The caching stress service.
pub struct CachedService {
    pub exact: ExactService,
    pub settings: CacheSettings,
    policy: Box<dyn ServePolicy>,
    /// Relaxed tangents of the library cells at zero strain (Mandel, cell frame).
    cell_tangents: Vec<OnceLock<M6>>,
    /// Second-order terms of the library cells' virgin branches at zero strain (measured
    /// when a cell is first looked up, for the path-quadratic predictor).
    cell_curvatures: Vec<OnceLock<Option<CellCurvature>>>,
    library_cells: Vec<GlassCell>,
    library_fingerprints: Fingerprints,
    store: RwLock<Store>,
    /// Every point is relaxed until this is lowered ([`CachedService::set_exact_only`]).
    exact_only: AtomicBool,
}

impl CachedService {
    /// A cache around `exact` for points sampling `library`, deciding by the policy the
    /// settings name.
    pub fn new(exact: ExactService, library: &Library, settings: CacheSettings) -> Self {
        let policy = settings.policy.build();
        Self::with_policy(exact, library, settings, policy)
    }

    /// [`CachedService::new`] with a policy of the caller's.
    pub fn with_policy(
        exact: ExactService,
        library: &Library,
        settings: CacheSettings,
        policy: Box<dyn ServePolicy>,
    ) -> Self {
        let cells = library.cells.len();
        Self {
            exact,
            settings,
            policy,
            cell_tangents: (0..cells).map(|_| OnceLock::new()).collect(),
            cell_curvatures: (0..cells).map(|_| OnceLock::new()).collect(),
            library_cells: library.cells.clone(),
            library_fingerprints: library.fingerprints(),
            store: RwLock::new(Store::default()),
            exact_only: AtomicBool::new(false),
        }
    }

    /// The bytes the store holds at its capacity (an entry with its kd-tree node: key, value,
    /// tangent, path, curvature).
    pub fn memory_estimate(&self) -> f64 {
        const ENTRY_BYTES: f64 = 700.0;
        self.settings.capacity as f64 * ENTRY_BYTES
    }

    /// The bytes the store holds now ([`Store::bytes`]).
    pub fn bytes(&self) -> usize {
        self.store.read().expect("cache lock").bytes()
    }

    /// While `on`, every point is relaxed exactly ([`Fallback::Requested`]); the lookups are
    /// still made, so each relaxation is stored and checks the prediction it replaced.
    pub fn set_exact_only(&self, on: bool) {
        self.exact_only.store(on, Ordering::Relaxed);
    }

    /// Whether [`CachedService::set_exact_only`] holds.
    pub fn exact_only(&self) -> bool {
        self.exact_only.load(Ordering::Relaxed)
    }

    /// A copy of the counters.
    pub fn stats(&self) -> CacheStats {
        self.store.read().expect("cache lock").stats()
    }

    /// The counters and the samples, unreduced (to merge the ranks' caches).
    pub fn report_parts(&self) -> (CacheStats, CacheSamples) {
        let store = self.store.read().expect("cache lock");
        (store.stats(), store.samples.clone())
    }

    /// The counters with the re-checks' error distribution, for a run's summary.
    pub fn report(&self) -> CacheReport {
        let store = self.store.read().expect("cache lock");
        CacheReport::new(store.stats(), &store.samples)
    }

    fn cell_tangent(&self, cell: usize) -> M6 {
        *self.cell_tangents[cell].get_or_init(|| {
            let system = self.library_cells[cell].system();
            match relaxed_tangent(&self.exact.potential, &system, &Matrix3::identity()) {
                Ok(t) => mandel_tangent(&t.relaxed),
                // Without a tangent, predictions are constant: the radius control copes.
                Err(_) => M6::zeros(),
            }
        })
    }

    /// The cell's zero-strain curvature (path-quadratic predictor only), measured on first use.
    fn cell_curvature(&self, cell: usize) -> Option<&CellCurvature> {
        if self.settings.predictor != Predictor::PathQuadratic {
            return None;
        }
        self.cell_curvatures[cell]
            .get_or_init(|| {
                let mode = self.settings.lowest_mode();
                CellCurvature::measure(&self.exact, &self.library_cells[cell], mode)
            })
            .as_ref()
    }

    /// The prediction of stored entry `item` at `e`: the entry's own model, plus on the
    /// virgin branch, for an entry with no path into it yet, the cell's zero-strain curvature.
    fn predict(&self, store: &Store, item: usize, e: &V6) -> V6 {
        let en = store.entry(item);
        let p = en.predict(e, self.settings.predictor);
        if en.branch.1 == 0
            && en.t == [0.0; 6]
            && let Some(k) = self.cell_curvature(en.branch.0)
        {
            return p + k.quadratic(&(e - V6::from(en.e)));
        }
        p
    }

    fn radius(&self, state: &PointState) -> f64 {
        (state.slots.cache.radius)
            .filter(|r| *r > 0.0)
            .unwrap_or(self.settings.trust_radius)
    }

    /// Deterministic re-check draw for this point's n-th query.
    fn draw_recheck(&self, point: usize, n: u64) -> bool {
        if self.settings.recheck_fraction <= 0.0 {
            return false;
        }
        let mut z = self.settings.recheck_seed
            ^ (point as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ n.wrapping_mul(0xD1B5_4A32_D192_ED03);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 / (1u64 << 53) as f64) < self.settings.recheck_fraction
    }

    /// Phase 1 for one point.
    fn lookup(&self, store: &Store, state: &PointState, f: &Matrix3<f64>) -> Lookup {
        let e = cell_frame_strain(f, &state.orientation);
        let track = &state.slots.cache;
        let key = (state.cell_id, track.branch);
        // Measured here, in the parallel phase, rather than when the first entry is stored.
        let curvature = self.cell_curvature(state.cell_id);
        let ea: [f64; 6] = e.into();
        let radius = self.radius(state);
        let near_marker = store.branches.get(&key).is_some_and(|b| {
            b.markers
                .iter()
                .any(|m| (V6::from(*m) - e).norm() <= self.settings.marker_radius)
        });
        let nearest = store
            .trees
            .get(&key)
            .filter(|t| t.size() > 0)
            .map(|tree| tree.nearest_n::<SquaredEuclidean>(&ea, 2))
            .unwrap_or_default();
        let predict = |item: u64| self.predict(store, item as usize, &e);
        let prediction = nearest.first().map(|n| {
            let d0 = n.distance.sqrt();
            (predict(n.item), d0)
        });
        let spread = || match (&prediction, nearest.get(1)) {
            (Some((p0, _)), Some(n)) if n.distance.sqrt() <= radius => {
                (predict(n.item) - p0).norm()
            }
            _ => 0.0,
        };
        let own_error = match (prediction, track.last_error) {
            (Some((_, d0)), Some(last)) => last.error * (d0 / last.distance).powi(2),
            _ => 0.0,
        };
        let query = Query {
            nearest: prediction.map(|(_, d)| d),
            radius,
            tolerance: self.settings.tolerance,
            near_marker,
            beyond_lookahead: lookahead::beyond(&self.settings, track, &e, curvature),
            own_error,
            recheck: self.draw_recheck(state.point, state.counters.evaluations + track.queries),
            spread: &spread,
        };
        let decision = if self.exact_only() {
            Decision::Relax(Fallback::Requested)
        } else {
            self.policy.decide(&query)
        };
        Lookup {
            decision,
            e,
            prediction,
        }
    }

    /// The answer of a hit.
    fn served_result(
        &self,
        state: &PointState,
        f: &Matrix3<f64>,
        s: &V6,
        distance: f64,
    ) -> StressResult {
        let p = lab_frame_pk1(s, f, &state.orientation);
        StressResult {
            p,
            sigma: p * f.transpose() / f.determinant(),
            energy_per_atom: state.energy_per_atom,
            provenance: Provenance::Served {
                distance,
                predictor: self.settings.predictor,
            },
            relax: MinimiseReport::not_run(),
            plastic_event: false,
            events: EventSignals::default(),
            dissipation_per_atom: 0.0,
            max_nonaffine_displacement: 0.0,
            relaxation_energy_per_atom: 0.0,
            lowest_eigenvalue: None,
            seconds: 0.0,
            work: Default::default(),
        }
    }

    /// Phase 2: serves the hits and relaxes the rest. The relaxations run as single jobs,
    /// those after the longest strain gaps first (a longest-first schedule: the large gaps
    /// hold most of the plastic events, the relaxations each step waits for); each point is
    /// relaxed alone and the results go back in point order, so the order changes no result.
    fn serve_or_relax(
        &self,
        states: &mut [PointState],
        fs: &[Matrix3<f64>],
        lookups: &[Lookup],
    ) -> Vec<Result<StressResult, StressError>> {
        let mut results: Vec<Option<Result<StressResult, StressError>>> = states
            .par_iter_mut()
            .zip(fs.par_iter())
            .zip(lookups.par_iter())
            .with_max_len(BATCH_GRAIN)
            .map(|((s, f), l)| {
                s.slots.cache.queries += 1;
                if let Err(e) = checked_determinant(s.point, f) {
                    return Some(Err(e));
                }
                match (l.decision, &l.prediction) {
                    (Decision::Serve, Some((pred, d))) => {
                        s.slots.cache.served_since_exact += 1;
                        Some(Ok(self.served_result(s, f, pred, *d)))
                    }
                    _ => None,
                }
            })
            .collect();
        // (gap, point, state) of the points to relax, longest gap first
        let mut pending: Vec<(f64, usize, &mut PointState)> = states
            .iter_mut()
            .enumerate()
            .filter(|(i, _)| results[*i].is_none())
            .map(|(i, s)| ((fs[i] - s.last_f).abs().max(), i, s))
            .collect();
        pending.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let pending: Vec<(usize, &mut PointState)> =
            pending.into_iter().map(|(_, i, s)| (i, s)).collect();
        let relaxed = self.exact.relax_batch(pending, |i, s| {
            let l = &lookups[i];
            let why = l.fallback().unwrap_or(Fallback::NoEntry);
            let mode = match self.settings.lowest_mode() {
                LowestMode::Estimate { evaluations }
                    if lookahead::estimate_recent(&self.settings, &s.slots.cache, &l.e, why) =>
                {
                    LowestMode::OnPlasticEvent { evaluations }
                }
                mode => mode,
            };
            self.exact.evaluate_with(s, &fs[i], mode).map(|mut r| {
                r.provenance = Provenance::Relaxed {
                    fallback: Some(why),
                };
                r
            })
        });
        for (i, r) in relaxed {
            results[i] = Some(r);
        }
        results
            .into_iter()
            .map(|r| r.expect("every point served or relaxed"))
            .collect()
    }

    /// Stores a synthetic entry (key E' and value S' as Mandel vectors, the cell's zero-strain
    /// tangent) on `branch` of `cell`: for benchmarks and tests of the store itself.
    #[doc(hidden)]
    pub fn insert_synthetic(&self, cell: usize, branch: u64, e: [f64; 6], s: [f64; 6]) {
        let c = self.cell_tangent(cell).as_slice().to_vec();
        let mut store = self.store.write().expect("cache lock");
        store.insert(
            Entry {
                branch: (cell, branch),
                e,
                s,
                c,
                t: [0.0; 6],
                b: [0.0; 6],
            },
            self.settings.capacity,
        );
    }
}

impl StressService for CachedService {
    fn evaluate(
        &self,
        state: &mut PointState,
        f: &Matrix3<f64>,
    ) -> Result<StressResult, StressError> {
        self.evaluate_batch(std::slice::from_mut(state), std::slice::from_ref(f))
            .pop()
            .expect("one result")
    }

    fn evaluate_batch(
        &self,
        states: &mut [PointState],
        fs: &[Matrix3<f64>],
    ) -> Vec<Result<StressResult, StressError>> {
        assert_eq!(states.len(), fs.len(), "one F per point");
        if !self.settings.enabled {
            let results = self.exact.evaluate_batch(states, fs);
            let mut store = self.store.write().expect("cache lock");
            for _ in &results {
                store.stats.count_fallback(Fallback::Disabled);
            }
            return results;
        }
        let lookups: Vec<Lookup> = {
            let store = self.store.read().expect("cache lock");
            states
                .par_iter()
                .zip(fs.par_iter())
                .with_max_len(BATCH_GRAIN)
                .map(|(s, f)| self.lookup(&store, s, f))
                .collect()
        };
        let results = self.serve_or_relax(states, fs, &lookups);
        let mut store = self.store.write().expect("cache lock");
        for (i, r) in results.iter().enumerate() {
            match r {
                Ok(res) if res.provenance.is_relaxed() => {
                    self.record(&mut store, &mut states[i], &fs[i], &lookups[i], res)
                }
                Ok(_) => store.stats.count_hit(),
                Err(_) => {}
            }
        }
        results
    }
}
