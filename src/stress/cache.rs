//! The history-aware stress cache (docs/cache.md).
//!
//! [`CachedService`] wraps the exact service. Exact results are stored per *branch* — a
//! library cell and a basin: every point starts on its cell's virgin branch (the quenched
//! glass's own basin) and moves to a new branch of its own whenever an exact relaxation finds
//! a plastic event. Entries are keyed on the Green–Lagrange strain in the cell's own frame,
//! `E' = Qᵀ·E·Q` (Q the point's orientation), so rigid rotations and differently oriented
//! points that sample the same cell share entries, and hold the second Piola–Kirchhoff stress
//! `S'` with a local tangent `dS'/dE'`. A kiddo kd-tree per branch finds the nearest entries.
//!
//! A query is served by the prediction of the nearest entry — linear, `S'_i + C_i·(E' − E'_i)`,
//! or with the curvature of the stress along the path into the entry (the default
//! [`Predictor::PathQuadratic`]) — when it lies within the point's trust radius, the second-nearest entry's prediction
//! agrees within the tolerance, the point's own record of prediction errors says so, no
//! instability marker of the branch is near, and the query is not drawn for a random
//! re-check. Otherwise the point is relaxed exactly; that result is compared with the
//! prediction (adapting the point's trust radius), stored (unless it missed the force
//! tolerance), and, if it was a plastic event, marks the old branch there as unstable.
//!
//! Tangents: each point's first entry uses its cell's relaxed tangent at zero strain (and, for
//! the path-quadratic predictor, the cell's measured zero-strain curvature); later entries of
//! the same branch update it by Broyden's rank-one rule along the point's path, with the
//! path's curvature from its last three exact states.
//!
//! Determinism: a batch is looked up in parallel against a read-only store, relaxed in
//! parallel, and only then inserted sequentially in point order, so results do not depend on
//! the thread count.

use std::collections::{HashMap, VecDeque};
use std::path::Path;
use std::sync::RwLock;

use kiddo::{KdTree, SquaredEuclidean};
use nalgebra::{Matrix3, SMatrix, SVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::{ExactService, PointState, Provenance, StressError, StressResult, StressService};
use crate::atomistic::elastic::relaxed_tangent;
use crate::atomistic::minimise::MinimiseReport;
use crate::rs_cell::Library;

type V6 = SVector<f64, 6>;
type M6 = SMatrix<f64, 6, 6>;

/// Settings of the cache (a scene's `[cache]` table).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CacheSettings {
    /// Off: every point is relaxed exactly (bitwise the exact service).
    pub enabled: bool,
    /// Largest accepted error of a predicted `S'` (Frobenius norm, reduced stress units;
    /// 0.005 ≈ 0.5 MPa, about 0.3 % of the flow stress).
    pub tolerance: f64,
    /// Initial trust radius: the largest strain distance ‖ΔE'‖ (Frobenius) from the nearest
    /// entry that may be served.
    pub trust_radius: f64,
    /// Bounds of the adaptive trust radius.
    pub min_radius: f64,
    pub max_radius: f64,
    /// Queries this close (strain distance) to a point where the branch was seen to become
    /// unstable (a plastic event) are always relaxed exactly.
    pub marker_radius: f64,
    /// Trust radius a point restarts with after a plastic event (its new basin is unknown).
    pub event_radius: f64,
    /// Fraction of would-be hits relaxed exactly anyway, to measure the served error.
    pub recheck_fraction: f64,
    /// Seed of the re-check draw.
    pub recheck_seed: u64,
    /// Most entries kept (about 400 bytes each); the oldest are evicted first.
    pub capacity: usize,
    /// Cache file to load before the run (if it exists) and save after it; relative to the
    /// working directory. A corrupt file is refused; one made for another library is
    /// ignored with a warning.
    pub file: Option<String>,
    /// Load `file` before the run.
    pub load: bool,
    /// Save to `file` after the run (also after a failed one).
    pub save: bool,
    /// How a stored entry predicts: `linear` (its tangent) or `path-quadratic` (its tangent
    /// plus the curvature of the stress along the path that made it). Default
    /// `path-quadratic`.
    pub predictor: Predictor,
    /// Instability look-ahead: with the `newton` minimiser every exact relaxation also
    /// estimates the cell's lowest vibrational eigenvalue λ; where λ² falls along the point's
    /// path, its linear extrapolation to zero says how far the basin reaches, and a query
    /// farther than this fraction of that distance from the point's last exact state is
    /// relaxed exactly; before a point has two exact states, its cell's zero-strain λ and the
    /// gradient of λ² (measured with the cell's curvature) stand in. 0: off (default; 0.5
    /// tried: docs/cache.md).
    pub lookahead: f64,
    /// With `lookahead`: an exact relaxation closer than this (strain distance) to the
    /// point's last eigenvalue estimate on its branch, and closer than half the distance
    /// that estimate allows to be served, leaves the estimate out and keeps the last one's
    /// extrapolated limit, unless the look-ahead itself asked for the relaxation (the limit
    /// is reached) or it finds a plastic event (a new basin's first estimate).
    /// 0: estimate at every exact relaxation (default).
    pub lookahead_spacing: f64,
    /// With `lookahead`: most force evaluations of an estimate warm-started from the point's
    /// last mode, each followed by one update of the mode (so the iteration continues at
    /// the next estimate); 0: iterate each estimate to convergence, at most 4 evaluations
    /// (default). A point's first estimate always iterates up to 30 times.
    pub lookahead_evaluations: usize,
}

/// How an entry's stress is extended to a nearby strain (docs/cache.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Predictor {
    /// `S' = S'_i + C_i·(E' − E'_i)`.
    Linear,
    /// `S' = S'_i + C_i·ΔE' + b_i·(t_i·ΔE')²`: `t_i` is the direction of the path into the
    /// entry and `b_i` half the second derivative of `S'` along it, from the last three exact
    /// states of a straight stretch of one point's path; `C_i·t_i` is the tangent at the
    /// entry, not the secant of the last stretch. A glass softens along a loading path long
    /// before it yields (the relaxed modulus falls by ≈ 15 % per 1 % strain in the default
    /// library), so a linear prediction is biased stiff by about half the step's curvature.
    #[default]
    PathQuadratic,
}

/// Shortest stretch of a path (strain distance) over which a curvature is estimated: below
/// it the relaxations' own noise (force tolerance 1e-8) would dominate a second difference.
const MIN_CURVATURE_STEP: f64 = 1e-4;

/// Straightness a path must have (cosine between its last two stretches) for a curvature.
const MIN_CURVATURE_COSINE: f64 = 0.95;

impl Default for CacheSettings {
    fn default() -> Self {
        Self {
            enabled: false,
            tolerance: 0.005,
            trust_radius: 1e-3,
            min_radius: 1e-4,
            max_radius: 4e-3,
            marker_radius: 1e-3,
            event_radius: 1e-3,
            recheck_fraction: 0.002,
            recheck_seed: 7,
            capacity: 500_000,
            file: None,
            load: true,
            save: true,
            predictor: Predictor::default(),
            lookahead: 0.0,
            lookahead_spacing: 0.0,
            lookahead_evaluations: 0,
        }
    }
}

impl CacheSettings {
    /// Checks the values, naming the field.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("tolerance", self.tolerance),
            ("trust_radius", self.trust_radius),
            ("min_radius", self.min_radius),
            ("max_radius", self.max_radius),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("cache.{name} must be finite and > 0, found {v}"));
            }
        }
        if !(self.min_radius <= self.trust_radius && self.trust_radius <= self.max_radius) {
            return Err(format!(
                "cache: need min_radius <= trust_radius <= max_radius, found {} {} {}",
                self.min_radius, self.trust_radius, self.max_radius
            ));
        }
        if !(self.min_radius <= self.event_radius && self.event_radius <= self.max_radius) {
            return Err(format!(
                "cache: need min_radius <= event_radius <= max_radius, found {} {} {}",
                self.min_radius, self.event_radius, self.max_radius
            ));
        }
        if !(0.0..=1.0).contains(&self.recheck_fraction) {
            return Err(format!(
                "cache.recheck_fraction must be in [0, 1], found {}",
                self.recheck_fraction
            ));
        }
        for (name, v) in [
            ("marker_radius", self.marker_radius),
            ("lookahead", self.lookahead),
            ("lookahead_spacing", self.lookahead_spacing),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("cache.{name} must be finite and >= 0, found {v}"));
            }
        }
        if self.capacity == 0 {
            return Err("cache.capacity must be >= 1".into());
        }
        Ok(())
    }
}

/// A point's record for the cache: its branch and trust radius, and its last exact state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct CacheTrack {
    /// Branch id: 0 is the cell's virgin branch; others are `(point << 32) | counter`.
    pub branch: u64,
    pub branch_counter: u32,
    /// Current trust radius (0: not yet set).
    pub radius: f64,
    /// Last exact result: E' and S' (cell frame, √2-Voigt), its tangent, and whether set.
    pub has_last: bool,
    pub last_e: [f64; 6],
    pub last_s: [f64; 6],
    pub last_c: Vec<f64>,
    /// Last observed prediction error and the distance it was predicted over.
    pub last_error: f64,
    pub last_error_distance: f64,
    /// The exact state before the last one on the same branch (for the path's curvature).
    #[serde(default)]
    pub has_prev: bool,
    #[serde(default)]
    pub prev_e: [f64; 6],
    #[serde(default)]
    pub prev_s: [f64; 6],
    /// Lowest eigenvalue at the last estimate on the branch (0: unknown) and how far from
    /// that estimate's strain `mode_e` the point may be served before the extrapolated
    /// instability (none: no limit); `mode_estimates` counts the branch's estimates.
    #[serde(default)]
    pub last_lambda: f64,
    #[serde(default)]
    pub lookahead_limit: Option<f64>,
    #[serde(default)]
    pub mode_e: [f64; 6],
    #[serde(default)]
    pub mode_estimates: u32,
}

/// How an answer was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Served {
    Hit,
    Disabled,
    NoEntry,
    OutsideRadius,
    ErrorEstimate,
    NearInstability,
    Lookahead,
    Recheck,
}

/// Counters of a cache (also in `summary.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CacheStats {
    pub queries: u64,
    pub hits: u64,
    /// Exact relaxations by reason.
    pub exact_no_entry: u64,
    pub exact_outside_radius: u64,
    pub exact_error_estimate: u64,
    pub exact_near_instability: u64,
    /// Relaxed because the point's extrapolated lowest eigenvalue said an instability is near.
    #[serde(default)]
    pub exact_lookahead: u64,
    /// Exact relaxations (with `lookahead`) that estimated the lowest eigenvalue, and those
    /// that left it out (`lookahead_spacing`, or no Hessian factor kept to estimate with).
    #[serde(default)]
    pub lowest_mode_estimates: u64,
    #[serde(default)]
    pub lowest_mode_skipped: u64,
    pub exact_recheck: u64,
    pub exact_disabled: u64,
    /// Exact results not stored because they missed the force tolerance.
    pub not_stored_unconverged: u64,
    pub plastic_events: u64,
    pub entries: usize,
    pub branches: usize,
    pub markers: usize,
    pub evicted: u64,
    /// Errors ‖S'_pred − S'_exact‖ of predictions checked by an exact relaxation (re-checks
    /// and radius-limited fallbacks), reduced stress units.
    pub checked_predictions: u64,
    pub check_error_mean: f64,
    pub check_error_max: f64,
    /// Errors of the random re-checks only (answers that would have been served).
    pub recheck_errors: Vec<f64>,
}

impl CacheStats {
    pub fn hit_rate(&self) -> f64 {
        if self.queries == 0 {
            0.0
        } else {
            self.hits as f64 / self.queries as f64
        }
    }

    fn count(&mut self, served: Served) {
        self.queries += 1;
        match served {
            Served::Hit => self.hits += 1,
            Served::Disabled => self.exact_disabled += 1,
            Served::NoEntry => self.exact_no_entry += 1,
            Served::OutsideRadius => self.exact_outside_radius += 1,
            Served::ErrorEstimate => self.exact_error_estimate += 1,
            Served::NearInstability => self.exact_near_instability += 1,
            Served::Lookahead => self.exact_lookahead += 1,
            Served::Recheck => self.exact_recheck += 1,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Entry {
    branch: (usize, u64),
    e: [f64; 6],
    s: [f64; 6],
    c: Vec<f64>,
    /// Unit direction of the path into the entry and the stress curvature along it (zero:
    /// none known; version-1 files have none).
    #[serde(default)]
    t: [f64; 6],
    #[serde(default)]
    b: [f64; 6],
}

impl Entry {
    /// The entry's prediction at strain `e`.
    fn predict(&self, e: &V6, predictor: Predictor) -> V6 {
        let de = e - V6::from(self.e);
        let linear = V6::from(self.s) + m6_from(&self.c) * de;
        match predictor {
            Predictor::Linear => linear,
            Predictor::PathQuadratic => {
                let along = V6::from(self.t).dot(&de);
                linear + V6::from(self.b) * (along * along)
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct BranchInfo {
    /// Where the branch was created (E') and the energy per atom there: a persisted branch
    /// is trusted only when a new run creates it at the same place with the same energy.
    origin: [f64; 6],
    origin_energy: f64,
    markers: Vec<[f64; 6]>,
}

#[derive(Default)]
struct Store {
    entries: Vec<Option<Entry>>,
    free: Vec<usize>,
    order: VecDeque<usize>,
    trees: HashMap<(usize, u64), KdTree<f64, 6>>,
    branches: HashMap<(usize, u64), BranchInfo>,
    stats: CacheStats,
    recheck_sum: f64,
}

impl Store {
    fn entry(&self, i: usize) -> &Entry {
        self.entries[i]
            .as_ref()
            .expect("tree items point at live entries")
    }

    fn insert(&mut self, entry: Entry, capacity: usize) {
        let tree = self.trees.entry(entry.branch).or_default();
        // An identical key replaces the stored one (kd-trees dislike duplicates).
        if tree.size() > 0 {
            let nearest = tree.nearest_one::<SquaredEuclidean>(&entry.e);
            if nearest.distance == 0.0 {
                self.entries[nearest.item as usize] = Some(entry);
                return;
            }
        }
        let slot = match self.free.pop() {
            Some(s) => {
                self.entries[s] = Some(entry.clone());
                s
            }
            None => {
                self.entries.push(Some(entry.clone()));
                self.entries.len() - 1
            }
        };
        tree.add(&entry.e, slot as u64);
        self.order.push_back(slot);
        while self.order.len() > capacity {
            let old = self.order.pop_front().expect("non-empty");
            if let Some(e) = self.entries[old].take() {
                if let Some(t) = self.trees.get_mut(&e.branch) {
                    t.remove(&e.e, old as u64);
                }
                self.free.push(old);
                self.stats.evicted += 1;
            }
        }
    }

    fn purge_branch(&mut self, key: (usize, u64)) {
        if self.trees.remove(&key).is_some() {
            for slot in 0..self.entries.len() {
                if self.entries[slot].as_ref().is_some_and(|e| e.branch == key) {
                    self.entries[slot] = None;
                    self.free.push(slot);
                }
            }
            self.order.retain(|&s| self.entries[s].is_some());
        }
        self.branches.remove(&key);
    }
}

/// What the lookup of one point decided.
struct Lookup {
    served: Served,
    e: V6,
    /// Prediction of the nearest entry and its distance (if any entry was within reach).
    prediction: Option<(V6, f64)>,
}

/// The caching stress service.
pub struct CachedService {
    pub exact: ExactService,
    pub settings: CacheSettings,
    /// Relaxed tangents of the library cells at zero strain (√2-Voigt, cell frame).
    cell_tangents: Vec<std::sync::OnceLock<M6>>,
    /// Second-order terms of the library cells' virgin branches at zero strain (measured
    /// when a cell is first looked up, for the path-quadratic predictor).
    cell_curvatures: Vec<std::sync::OnceLock<Option<CellCurvature>>>,
    library_cells: Vec<crate::rs_cell::GlassCell>,
    library_fingerprint: u32,
    store: RwLock<Store>,
}

/// Errors reading or writing a cache file.
#[derive(Debug, Error)]
pub enum CacheFileError {
    #[error("{path}: {message}")]
    Bad { path: String, message: String },
    #[error("{path}: made for a different RS-cell library (fingerprint mismatch): stale")]
    Stale { path: String },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

const MAGIC: &[u8; 8] = b"MSTZCACH";
/// Version 2 added the path direction and curvature of an entry; version-1 files are read
/// with none (linear predictions).
const VERSION: u32 = 2;

#[derive(Serialize, Deserialize)]
struct CacheFile {
    library_fingerprint: u32,
    entries: Vec<Entry>,
    branches: Vec<((usize, u64), BranchInfo)>,
}

/// The whole in-memory store, for a run checkpoint: slots, free list and eviction order as
/// they are, so a resumed run evicts and answers exactly as the uninterrupted one. The
/// kd-trees are rebuilt from the live slots (nearest-entry queries do not depend on a tree's
/// internal layout).
#[derive(Serialize, Deserialize)]
struct StoreCheckpoint {
    library_fingerprint: u32,
    entries: Vec<Option<Entry>>,
    free: Vec<usize>,
    order: Vec<usize>,
    branches: Vec<((usize, u64), BranchInfo)>,
    stats: CacheStats,
    recheck_sum: f64,
}

/// What `mstz cache info` prints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CacheInfo {
    pub entries: usize,
    pub branches: usize,
    pub library_fingerprint: u32,
}

/// Reads a cache file and checks magic, version, length, checksum and encoding.
fn read_cache_file(path: &Path) -> Result<CacheFile, CacheFileError> {
    let bad = |message: String| CacheFileError::Bad {
        path: path.display().to_string(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|source| CacheFileError::Io {
        path: path.display().to_string(),
        source,
    })?;
    if bytes.len() < 24 || &bytes[..8] != MAGIC {
        return Err(bad("not an mstz cache file (bad magic)".into()));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != VERSION && version != 1 {
        return Err(bad(format!(
            "cache format version {version}, this mstz reads versions 1 and {VERSION}"
        )));
    }
    let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes")) as usize;
    let crc = u32::from_le_bytes(bytes[20..24].try_into().expect("4 bytes"));
    let payload = &bytes[24..];
    if payload.len() != len {
        return Err(bad(format!(
            "truncated or padded: header says {len} payload bytes, file has {}",
            payload.len()
        )));
    }
    if crc32fast::hash(payload) != crc {
        return Err(bad("checksum mismatch: the file is corrupt".into()));
    }
    rmp_serde::from_slice(payload).map_err(|e| bad(format!("cannot decode: {e}")))
}

/// √2-Voigt vector of a symmetric tensor: the Euclidean norm is the Frobenius norm.
pub fn to_v6(m: &Matrix3<f64>) -> [f64; 6] {
    let r = std::f64::consts::SQRT_2;
    [
        m[(0, 0)],
        m[(1, 1)],
        m[(2, 2)],
        r * 0.5 * (m[(1, 2)] + m[(2, 1)]),
        r * 0.5 * (m[(0, 2)] + m[(2, 0)]),
        r * 0.5 * (m[(0, 1)] + m[(1, 0)]),
    ]
}

/// The symmetric tensor of a √2-Voigt vector.
pub fn from_v6(v: &[f64; 6]) -> Matrix3<f64> {
    let r = std::f64::consts::FRAC_1_SQRT_2;
    Matrix3::new(
        v[0],
        r * v[5],
        r * v[4],
        r * v[5],
        v[1],
        r * v[3],
        r * v[4],
        r * v[3],
        v[2],
    )
}

/// Green–Lagrange strain of F in the cell frame of orientation Q, √2-Voigt.
fn cell_frame_strain(f: &Matrix3<f64>, q: &Matrix3<f64>) -> V6 {
    let fc = q.transpose() * f * q;
    let e = 0.5 * (fc.transpose() * fc - Matrix3::identity());
    V6::from(to_v6(&e))
}

/// Second Piola–Kirchhoff stress in the cell frame from the lab-frame P.
fn cell_frame_pk2(p: &Matrix3<f64>, f: &Matrix3<f64>, q: &Matrix3<f64>) -> Option<V6> {
    let s = f.try_inverse()? * p;
    Some(V6::from(to_v6(&(q.transpose() * s * q))))
}

/// The √2-Voigt 6×6 `dS/dE` from a 9×9 `dP_iJ/dF_kL` at F = I (index 3i + J).
fn voigt_tangent(a: &[[f64; 9]; 9]) -> M6 {
    const PAIRS: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)];
    let w = |k: usize| if k < 3 { 1.0 } else { std::f64::consts::SQRT_2 };
    let idx = |i: usize, j: usize| 3 * i + j;
    M6::from_fn(|r, c| {
        let (i, j) = PAIRS[r];
        let (k, l) = PAIRS[c];
        let sym = 0.25
            * (a[idx(i, j)][idx(k, l)]
                + a[idx(j, i)][idx(k, l)]
                + a[idx(i, j)][idx(l, k)]
                + a[idx(j, i)][idx(l, k)]);
        w(r) * w(c) * sym
    })
}

fn m6_from(v: &[f64]) -> M6 {
    M6::from_column_slice(v)
}

/// How far beyond the newest of two exact states on a path the basin reaches, from the
/// lowest eigenvalues there (`last` the older, 0 or none if unknown) and the strain distance
/// between them: λ² extrapolated linearly to zero, as near a saddle-node instability where
/// λ ∝ √(γc − γ). None when λ does not fall; zero when the cell is already (nearly) unstable.
fn lookahead_limit(last: Option<f64>, lambda: f64, distance: f64) -> Option<f64> {
    if !(lambda > 0.0) {
        return Some(0.0);
    }
    let last = last.filter(|l| *l > 0.0)?;
    let (a, b) = (last * last, lambda * lambda);
    (distance > 0.0 && b < a).then(|| distance * b / (a - b))
}

/// Strain step of the finite differences that measure a cell's zero-strain curvature: small
/// enough to stay in the quenched basin, large enough that the relaxations' noise (force
/// tolerance 1e-10) is 1e-4 of the second difference.
const CURVATURE_PROBE: f64 = 1e-3;

/// `½·∂²S'/∂E'²` of a library cell at zero strain on its virgin branch (√2-Voigt, cell
/// frame): component m of the quadratic term is `xᵀ·h[m]·x`.
#[derive(Debug, Clone)]
struct CellCurvature {
    h: [M6; 6],
    /// The lowest eigenvalue λ₀ at zero strain and the gradient of λ² with respect to E'
    /// (`newton` only): how far the virgin basin reaches in each direction.
    mode: Option<(f64, V6)>,
}

impl CellCurvature {
    /// Strain distance from zero along the direction of `e` at which λ², extrapolated
    /// linearly from zero strain, vanishes (none if it does not fall that way).
    fn virgin_reach(&self, e: &V6) -> Option<f64> {
        let (lambda0, grad) = self.mode?;
        let n = e.norm();
        let slope = grad.dot(e) / n;
        (n > 0.0 && slope < 0.0).then(|| lambda0 * lambda0 / -slope)
    }

    fn quadratic(&self, x: &V6) -> V6 {
        V6::from_fn(|m, _| x.dot(&(self.h[m] * x)))
    }

    /// Central second differences of exact relaxations of the cell at strains `±δ·e_k` and
    /// `±δ·(e_k + e_l)` (43 relaxations); `None` if any of them is a plastic event, misses
    /// its tolerance or fails (the prediction stays linear there).
    fn measure(exact: &ExactService, glass: &crate::rs_cell::GlassCell) -> Option<Self> {
        use super::Guess;
        let mut settings = exact.settings;
        settings.minimise.ftol = settings.minimise.ftol.min(1e-10);
        settings.guess = Guess::CauchyBorn;
        settings.max_increment = 0.0;
        // (λ only where the cache looks ahead: `lowest_mode` is set then)
        let probe = ExactService::new(exact.potential.clone(), settings);
        let stress_at = |v: V6| -> Option<(V6, Option<f64>)> {
            let c = Matrix3::identity() + 2.0 * from_v6(&v.into());
            let eig = c.symmetric_eigen();
            if eig.eigenvalues.iter().any(|&l| !(l > 0.0)) {
                return None;
            }
            let u = eig.eigenvectors
                * Matrix3::from_diagonal(&eig.eigenvalues.map(f64::sqrt))
                * eig.eigenvectors.transpose();
            let mut state = PointState::new(0, glass, Matrix3::identity());
            let r = probe.evaluate(&mut state, &u).ok()?;
            if r.plastic_event || !r.relax.stop.is_converged() {
                return None;
            }
            Some((
                cell_frame_pk2(&r.p, &u, &Matrix3::identity())?,
                r.lowest_eigenvalue,
            ))
        };
        let d = CURVATURE_PROBE;
        // (F = I needs no relaxation, so no factor and no λ there: λ₀² is the mean of λ² at
        // the probes ±δ·e_k, exact to second order)
        let (s0, _) = stress_at(V6::zeros())?;
        // second differences of S' along v, and λ² at +δ·v and −δ·v
        let second = |v: V6| -> Option<(V6, Option<(f64, f64)>)> {
            let (sp, lp) = stress_at(v * d)?;
            let (sm, lm) = stress_at(-v * d)?;
            Some((
                (sp + sm - 2.0 * s0) / (d * d),
                lp.zip(lm).map(|(a, b)| (a * a, b * b)),
            ))
        };
        let unit = |k: usize| V6::from_fn(|i, _| if i == k { 1.0 } else { 0.0 });
        let mut dd = [[V6::zeros(); 6]; 6];
        let mut grad = Some(V6::zeros());
        let mut lambda_sq = 0.0;
        for (k, row) in dd.iter_mut().enumerate() {
            let (s2, l2) = second(unit(k))?;
            row[k] = s2;
            grad = grad.zip(l2).map(|(mut g, (p, m))| {
                g[k] = (p - m) / (2.0 * d);
                lambda_sq += (p + m) / 12.0;
                g
            });
        }
        let lambda0 = grad.map(|_| lambda_sq.max(0.0).sqrt());
        for k in 0..6 {
            for l in k + 1..6 {
                let mixed = (second(unit(k) + unit(l))?.0 - dd[k][k] - dd[l][l]) * 0.5;
                dd[k][l] = mixed;
                dd[l][k] = mixed;
            }
        }
        Some(Self {
            h: std::array::from_fn(|m| M6::from_fn(|k, l| 0.5 * dd[k][l][m])),
            mode: lambda0.zip(grad),
        })
    }
}

/// Half the second derivative of S' along a straight stretch of path through three exact
/// states `(E', S')`, oldest first: `b = (m₂ − m₁)/(h₁ + h₂)` with `m` the secants and `h`
/// the lengths of the two stretches, so that `S'(σ) = S'₃ + (m₂ + b·h₂)·σ + b·σ²` passes
/// through all three (σ the distance along the path from the newest). `None` when a stretch
/// is shorter than [`MIN_CURVATURE_STEP`] or the path turns.
fn path_curvature(first: (&V6, &V6), second: (&V6, &V6), third: (&V6, &V6)) -> Option<V6> {
    let d1 = second.0 - first.0;
    let d2 = third.0 - second.0;
    let (h1, h2) = (d1.norm(), d2.norm());
    if h1.min(h2) < MIN_CURVATURE_STEP || d1.dot(&d2) < MIN_CURVATURE_COSINE * h1 * h2 {
        return None;
    }
    let m1 = (second.1 - first.1) / h1;
    let m2 = (third.1 - second.1) / h2;
    Some((m2 - m1) / (h1 + h2))
}

impl CachedService {
    /// A cache around `exact` for points sampling `library`.
    pub fn new(mut exact: ExactService, library: &Library, settings: CacheSettings) -> Self {
        let fingerprint = library.to_bytes().map(|b| crc32fast::hash(&b)).unwrap_or(0);
        exact.settings.lowest_mode = settings.enabled && settings.lookahead > 0.0;
        exact.settings.lowest_mode_evaluations = settings.lookahead_evaluations;
        Self {
            exact,
            settings,
            cell_tangents: (0..library.cells.len())
                .map(|_| std::sync::OnceLock::new())
                .collect(),
            cell_curvatures: (0..library.cells.len())
                .map(|_| std::sync::OnceLock::new())
                .collect(),
            library_cells: library.cells.clone(),
            library_fingerprint: fingerprint,
            store: RwLock::new(Store::default()),
        }
    }

    /// A copy of the counters.
    pub fn stats(&self) -> CacheStats {
        let store = self.store.read().expect("cache lock");
        let mut s = store.stats.clone();
        s.entries = store.order.len();
        s.branches = store.trees.len();
        s.markers = store.branches.values().map(|b| b.markers.len()).sum();
        s
    }

    fn cell_tangent(&self, cell: usize) -> M6 {
        *self.cell_tangents[cell].get_or_init(|| {
            let system = self.library_cells[cell].system();
            match relaxed_tangent(&self.exact.potential, &system, &Matrix3::identity()) {
                Ok(t) => voigt_tangent(&t.relaxed),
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
            .get_or_init(|| CellCurvature::measure(&self.exact, &self.library_cells[cell]))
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
        if state.cache.radius > 0.0 {
            state.cache.radius
        } else {
            self.settings.trust_radius
        }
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

    fn lookup(&self, store: &Store, state: &PointState, f: &Matrix3<f64>) -> Lookup {
        let e = cell_frame_strain(f, &state.orientation);
        if !self.settings.enabled {
            return Lookup {
                served: Served::Disabled,
                e,
                prediction: None,
            };
        }
        let key = (state.cell_id, state.cache.branch);
        // Measured here, in the parallel phase, rather than when the first entry is stored.
        let _ = self.cell_curvature(state.cell_id);
        let ea: [f64; 6] = e.into();
        let radius = self.radius(state);
        let near_marker = store.branches.get(&key).is_some_and(|b| {
            b.markers
                .iter()
                .any(|m| (V6::from(*m) - e).norm() <= self.settings.marker_radius)
        });
        let Some(tree) = store.trees.get(&key).filter(|t| t.size() > 0) else {
            return Lookup {
                served: Served::NoEntry,
                e,
                prediction: None,
            };
        };
        let nearest = tree.nearest_n::<SquaredEuclidean>(&ea, 2);
        let predict = |item: u64| self.predict(store, item as usize, &e);
        let d0 = nearest[0].distance.sqrt();
        let p0 = predict(nearest[0].item);
        let prediction = Some((p0, d0));
        let own = state
            .cache
            .lookahead_limit
            .is_some_and(|l| (e - V6::from(state.cache.mode_e)).norm() > l);
        // Before a point has two estimates on its path, its cell's virgin basin tells.
        let virgin = self.settings.lookahead > 0.0
            && state.cache.branch == 0
            && state.cache.mode_estimates < 2
            && self
                .cell_curvature(state.cell_id)
                .and_then(|k| k.virgin_reach(&e))
                .is_some_and(|r| e.norm() > self.settings.lookahead * r);
        let beyond_lookahead = own || virgin;
        let served = if near_marker {
            Served::NearInstability
        } else if beyond_lookahead {
            Served::Lookahead
        } else if d0 > radius {
            Served::OutsideRadius
        } else {
            let spread = nearest
                .get(1)
                .filter(|n| n.distance.sqrt() <= radius)
                .map(|n| (predict(n.item) - p0).norm())
                .unwrap_or(0.0);
            let own = if state.cache.last_error_distance > 0.0 {
                state.cache.last_error * (d0 / state.cache.last_error_distance).powi(2)
            } else {
                0.0
            };
            if spread.max(own) > self.settings.tolerance {
                Served::ErrorEstimate
            } else if self.draw_recheck(
                state.point,
                state.counters.evaluations + state.cache_queries,
            ) {
                Served::Recheck
            } else {
                Served::Hit
            }
        };
        Lookup {
            served,
            e,
            prediction,
        }
    }

    /// The answer of a hit: `P = F·Q·S'·Qᵀ`.
    fn served_result(state: &PointState, f: &Matrix3<f64>, s: &V6) -> StressResult {
        let q = &state.orientation;
        let s_lab = q * from_v6(&(*s).into()) * q.transpose();
        let p = f * s_lab;
        StressResult {
            p,
            sigma: p * f.transpose() / f.determinant(),
            energy_per_atom: state.energy_per_atom,
            provenance: Provenance::Cached,
            relax: MinimiseReport::not_run(),
            plastic_event: false,
            max_nonaffine_displacement: 0.0,
            relaxation_energy_per_atom: 0.0,
            lowest_eigenvalue: None,
            seconds: 0.0,
        }
    }

    /// Whether the point's last eigenvalue estimate is close enough to this exact relaxation
    /// to stand for it (`lookahead_spacing`, and half the distance the last estimate allows
    /// to be served: λ² bends down towards an instability, so a limit extrapolated from
    /// far off is too long and is refined as the point nears it); never when the look-ahead
    /// asked for the relaxation.
    fn estimate_recent(&self, state: &PointState, lookup: &Lookup) -> bool {
        let s = &self.settings;
        let near = s.lookahead_spacing.min(
            state
                .cache
                .lookahead_limit
                .map_or(f64::INFINITY, |l| 0.5 * l),
        );
        s.lookahead > 0.0
            && s.lookahead_spacing > 0.0
            && lookup.served != Served::Lookahead
            && state.cache.mode_estimates > 0
            && (lookup.e - V6::from(state.cache.mode_e)).norm() < near
    }

    /// Stores one exact result (sequential phase) and updates the point's record.
    fn record(
        &self,
        store: &mut Store,
        state: &mut PointState,
        f: &Matrix3<f64>,
        lookup: &Lookup,
        result: &StressResult,
    ) {
        let s = &self.settings;
        store.stats.count(lookup.served);
        if !s.enabled {
            return;
        }
        if s.lookahead > 0.0 {
            if result.lowest_eigenvalue.is_some() {
                store.stats.lowest_mode_estimates += 1;
            } else {
                store.stats.lowest_mode_skipped += 1;
            }
        }
        if !result.relax.stop.is_converged() {
            store.stats.not_stored_unconverged += 1;
            return;
        }
        let Some(s_exact) = cell_frame_pk2(&result.p, f, &state.orientation) else {
            return;
        };
        let e = lookup.e;
        let old_key = (state.cell_id, state.cache.branch);
        let mut radius = self.radius(state);
        let mut tangent = if state.cache.has_last {
            m6_from(&state.cache.last_c)
        } else {
            self.cell_tangent(state.cell_id)
        };
        let mut direction = V6::zeros();
        let mut curvature = V6::zeros();
        if result.plastic_event {
            store.stats.plastic_events += 1;
            store
                .branches
                .entry(old_key)
                .or_insert_with(|| BranchInfo {
                    origin: [0.0; 6],
                    origin_energy: f64::NAN,
                    markers: Vec::new(),
                })
                .markers
                .push(e.into());
            state.cache.branch_counter += 1;
            state.cache.branch = ((state.point as u64) << 32) | state.cache.branch_counter as u64;
            let new_key = (state.cell_id, state.cache.branch);
            let origin: [f64; 6] = e.into();
            let fresh = match store.branches.get(&new_key) {
                Some(b) => b.origin != origin || b.origin_energy != result.energy_per_atom,
                None => true,
            };
            if fresh {
                // A persisted branch of this id is another basin: drop it.
                store.purge_branch(new_key);
                store.branches.insert(
                    new_key,
                    BranchInfo {
                        origin,
                        origin_energy: result.energy_per_atom,
                        markers: Vec::new(),
                    },
                );
            }
            radius = s.event_radius;
            state.cache.last_error = 0.0;
            state.cache.last_error_distance = 0.0;
            // The new basin's path starts here.
            state.cache.has_prev = false;
            state.cache.last_lambda = result.lowest_eigenvalue.unwrap_or(0.0);
            state.cache.lookahead_limit = None;
            state.cache.mode_e = e.into();
            state.cache.mode_estimates = u32::from(result.lowest_eigenvalue.is_some());
        } else {
            if s.lookahead > 0.0
                && let Some(lambda) = result.lowest_eigenvalue
            {
                state.cache.lookahead_limit = lookahead_limit(
                    (state.cache.mode_estimates > 0).then_some(state.cache.last_lambda),
                    lambda,
                    (e - V6::from(state.cache.mode_e)).norm(),
                )
                .map(|d| s.lookahead * d);
                state.cache.last_lambda = lambda;
                state.cache.mode_e = e.into();
                state.cache.mode_estimates = state.cache.mode_estimates.saturating_add(1);
            }
            if let Some((pred, d)) = lookup.prediction {
                let err = (pred - s_exact).norm();
                store.stats.checked_predictions += 1;
                let n = store.stats.checked_predictions as f64;
                store.stats.check_error_mean += (err - store.stats.check_error_mean) / n;
                store.stats.check_error_max = store.stats.check_error_max.max(err);
                if lookup.served == Served::Recheck {
                    store.stats.recheck_errors.push(err);
                    store.recheck_sum += err;
                }
                if d > 0.0 {
                    state.cache.last_error = err;
                    state.cache.last_error_distance = d;
                    // Grow or shrink the radius from how well the prediction did.
                    if err > s.tolerance {
                        radius = (0.5 * radius.min(d)).max(s.min_radius);
                    } else if err < 0.25 * s.tolerance && d >= 0.5 * radius {
                        radius = (1.5 * radius).min(s.max_radius);
                    }
                }
            }
            // Broyden's update along the point's own path in the same branch: the secant
            // of the last stretch, or with a curvature the tangent at its end.
            if state.cache.has_last {
                let last_e = V6::from(state.cache.last_e);
                let last_s = V6::from(state.cache.last_s);
                let de = e - last_e;
                let ds = s_exact - last_s;
                let n2 = de.norm_squared();
                if n2 > 1e-14 {
                    let h2 = n2.sqrt();
                    direction = de / h2;
                    let mut change = ds;
                    if s.predictor == Predictor::PathQuadratic
                        && state.cache.has_prev
                        && let Some(b) = path_curvature(
                            (&V6::from(state.cache.prev_e), &V6::from(state.cache.prev_s)),
                            (&last_e, &last_s),
                            (&e, &s_exact),
                        )
                    {
                        curvature = b;
                        change += b * n2;
                    } else if state.cache.branch == 0
                        && let Some(k) = self.cell_curvature(state.cell_id)
                    {
                        // Not yet measurable on the path: the cell's zero-strain curvature.
                        curvature = k.quadratic(&direction);
                        change += curvature * n2;
                    }
                    tangent += (change - tangent * de) * de.transpose() / n2;
                }
                state.cache.has_prev = true;
                state.cache.prev_e = state.cache.last_e;
                state.cache.prev_s = state.cache.last_s;
            }
        }
        state.cache.radius = radius;
        state.cache.has_last = true;
        state.cache.last_e = e.into();
        state.cache.last_s = s_exact.into();
        state.cache.last_c = tangent.as_slice().to_vec();
        store.insert(
            Entry {
                branch: (state.cell_id, state.cache.branch),
                e: e.into(),
                s: s_exact.into(),
                c: state.cache.last_c.clone(),
                t: direction.into(),
                b: curvature.into(),
            },
            s.capacity,
        );
    }

    /// Stores a synthetic entry (key E' and value S' in √2-Voigt form, the cell's zero-strain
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

    /// Writes the cache (entries and branches) atomically with a version and checksum.
    pub fn save(&self, path: &Path) -> Result<(), CacheFileError> {
        let store = self.store.read().expect("cache lock");
        let file = CacheFile {
            library_fingerprint: self.library_fingerprint,
            entries: store
                .order
                .iter()
                .map(|&i| store.entry(i).clone())
                .collect(),
            branches: store
                .branches
                .iter()
                .map(|(k, v)| (*k, v.clone()))
                .collect(),
        };
        let payload = rmp_serde::to_vec_named(&file).map_err(|e| CacheFileError::Bad {
            path: path.display().to_string(),
            message: format!("cannot encode the cache: {e}"),
        })?;
        let mut bytes = Vec::with_capacity(payload.len() + 24);
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&VERSION.to_le_bytes());
        bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        bytes.extend_from_slice(&payload);
        crate::io::write_atomically(path, &bytes).map_err(|source| CacheFileError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    /// Reads and checks a saved cache without a library: its size and fingerprint.
    pub fn inspect(path: &Path) -> Result<CacheInfo, CacheFileError> {
        let file = read_cache_file(path)?;
        Ok(CacheInfo {
            entries: file.entries.len(),
            branches: file.branches.len(),
            library_fingerprint: file.library_fingerprint,
        })
    }

    /// Loads a saved cache. A corrupt or foreign file is an error; a cache made for another
    /// library is refused too (its entries would be wrong for these cells).
    pub fn load(&self, path: &Path) -> Result<usize, CacheFileError> {
        let file = read_cache_file(path)?;
        if file.library_fingerprint != self.library_fingerprint {
            return Err(CacheFileError::Stale {
                path: path.display().to_string(),
            });
        }
        // Check everything before storing anything: a bad file leaves the cache as it was.
        if let Some(e) = file
            .entries
            .iter()
            .find(|e| e.branch.0 >= self.library_cells.len() || e.c.len() != 36)
        {
            return Err(CacheFileError::Bad {
                path: path.display().to_string(),
                message: format!(
                    "entry for library cell {} with a {}-value tangent, but the library has {} cells and tangents have 36 values",
                    e.branch.0,
                    e.c.len(),
                    self.library_cells.len()
                ),
            });
        }
        let mut store = self.store.write().expect("cache lock");
        let n = file.entries.len();
        for e in file.entries {
            store.insert(e, self.settings.capacity);
        }
        store.branches.extend(file.branches);
        Ok(n)
    }
}

impl CachedService {
    fn checkpoint_bytes(&self) -> Vec<u8> {
        let store = self.store.read().expect("cache lock");
        let mut branches: Vec<((usize, u64), BranchInfo)> = store
            .branches
            .iter()
            .map(|(k, v)| (*k, v.clone()))
            .collect();
        branches.sort_by_key(|(k, _)| *k);
        let state = StoreCheckpoint {
            library_fingerprint: self.library_fingerprint,
            entries: store.entries.clone(),
            free: store.free.clone(),
            order: store.order.iter().copied().collect(),
            branches,
            stats: store.stats.clone(),
            recheck_sum: store.recheck_sum,
        };
        rmp_serde::to_vec_named(&state).expect("the cache store serialises")
    }

    fn restore_bytes(&self, bytes: &[u8]) -> Result<(), String> {
        let state: StoreCheckpoint = rmp_serde::from_slice(bytes)
            .map_err(|e| format!("cannot decode the cache state: {e}"))?;
        if state.library_fingerprint != self.library_fingerprint {
            return Err("the checkpoint's cache was made with a different RS-cell library".into());
        }
        let mut trees: HashMap<(usize, u64), KdTree<f64, 6>> = HashMap::new();
        for &slot in &state.order {
            let e = state
                .entries
                .get(slot)
                .and_then(Option::as_ref)
                .ok_or_else(|| format!("cache state: eviction order names empty slot {slot}"))?;
            if e.branch.0 >= self.library_cells.len() {
                return Err(format!(
                    "cache state: entry for missing library cell {}",
                    e.branch.0
                ));
            }
            trees.entry(e.branch).or_default().add(&e.e, slot as u64);
        }
        let mut store = self.store.write().expect("cache lock");
        *store = Store {
            entries: state.entries,
            free: state.free,
            order: state.order.into_iter().collect(),
            trees,
            branches: state.branches.into_iter().collect(),
            stats: state.stats,
            recheck_sum: state.recheck_sum,
        };
        Ok(())
    }
}

impl StressService for CachedService {
    fn checkpoint(&self) -> Option<Vec<u8>> {
        Some(self.checkpoint_bytes())
    }

    fn restore(&self, state: &[u8]) -> Result<(), String> {
        self.restore_bytes(state)
    }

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
                store.stats.count(Served::Disabled);
            }
            return results;
        }
        // Phase 1: look up against a read-only store.
        let lookups: Vec<Lookup> = {
            let store = self.store.read().expect("cache lock");
            states
                .par_iter()
                .zip(fs.par_iter())
                .with_max_len(super::BATCH_GRAIN)
                .map(|(s, f)| self.lookup(&store, s, f))
                .collect()
        };
        // Phase 2: serve hits, relax the rest. The relaxations run as single jobs, those after
        // the longest strain gaps first (a longest-first schedule: the large gaps hold most
        // of the plastic events, the relaxations each step waits for); each point is relaxed
        // alone and the results go back in point order, so the order changes no result.
        let mut results: Vec<Option<Result<StressResult, StressError>>> = states
            .par_iter_mut()
            .zip(fs.par_iter())
            .zip(lookups.par_iter())
            .with_max_len(super::BATCH_GRAIN)
            .map(|((s, f), l)| {
                s.cache_queries += 1;
                if let Err(e) = super::checked_determinant(s.point, f) {
                    return Some(Err(e));
                }
                match (l.served, &l.prediction) {
                    (Served::Hit, Some((pred, _))) => Some(Ok(Self::served_result(s, f, pred))),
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
        let relaxed: Vec<(usize, Result<StressResult, StressError>)> = pending
            .into_par_iter()
            .with_max_len(1)
            .map(|(_, i, s)| {
                s.skip_lowest_mode = self.estimate_recent(s, &lookups[i]);
                let r = self.exact.evaluate(s, &fs[i]);
                s.skip_lowest_mode = false;
                (i, r)
            })
            .collect();
        for (i, r) in relaxed {
            results[i] = Some(r);
        }
        let results: Vec<Result<StressResult, StressError>> = results
            .into_iter()
            .map(|r| r.expect("every point served or relaxed"))
            .collect();
        // Phase 3: store exact results in point order.
        let mut store = self.store.write().expect("cache lock");
        for (i, r) in results.iter().enumerate() {
            match r {
                Ok(res) if res.provenance == Provenance::Relaxed => {
                    self.record(&mut store, &mut states[i], &fs[i], &lookups[i], res)
                }
                Ok(_) => store.stats.count(Served::Hit),
                Err(_) => {}
            }
        }
        results
    }

    fn report(&self) -> Option<serde_json::Value> {
        let stats = self.stats();
        let mut v = serde_json::to_value(&stats).ok()?;
        let errors = &stats.recheck_errors;
        if let Some(obj) = v.as_object_mut() {
            let mut sorted = errors.clone();
            sorted.sort_by(f64::total_cmp);
            let q = |p: f64| {
                if sorted.is_empty() {
                    0.0
                } else {
                    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
                }
            };
            obj.insert("hit_rate".into(), stats.hit_rate().into());
            obj.insert("recheck_error_median".into(), q(0.5).into());
            obj.insert("recheck_error_p95".into(), q(0.95).into());
            obj.insert("recheck_error_max".into(), q(1.0).into());
            obj.remove("recheck_errors");
            obj.insert("rechecks".into(), errors.len().into());
        }
        Some(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voigt_round_trip_and_norm() {
        let m = Matrix3::new(1.0, 0.2, 0.3, 0.2, 2.0, 0.4, 0.3, 0.4, 3.0);
        let v = to_v6(&m);
        assert!((from_v6(&v) - m).norm() < 1e-15);
        let n: f64 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((n - m.norm()).abs() < 1e-14);
    }

    #[test]
    fn strain_key_is_rotation_invariant_in_the_cell_frame() {
        // F → R·F (a rigid rotation after the deformation) leaves E' unchanged.
        let q = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let f = Matrix3::new(1.01, 0.02, 0.0, 0.0, 0.99, 0.01, 0.0, 0.0, 1.0);
        let r = nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 0.7).into_inner();
        let a = cell_frame_strain(&f, &q);
        let b = cell_frame_strain(&(r * f), &q);
        assert!((a - b).norm() < 1e-15);
    }

    #[test]
    fn path_curvature_recovers_a_quadratic_and_the_entry_reproduces_it() {
        // S'(σ) = S0 + a·σ + q·σ² along the unit direction t; three states at σ = 0, 2e-3,
        // 5e-3 (unequal stretches).
        let t = V6::new(1.0, -0.3, -0.3, 0.1, 0.0, 0.2).normalize();
        let (s0, a, q) = (
            V6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.0),
            V6::new(40.0, 12.0, 12.0, 0.5, 0.0, 1.0),
            V6::new(-300.0, -80.0, -70.0, 5.0, 0.0, -9.0),
        );
        let at = |sig: f64| (t * sig, s0 + a * sig + q * (sig * sig));
        let (p1, p2, p3) = (at(0.0), at(2e-3), at(5e-3));
        let b = path_curvature((&p1.0, &p1.1), (&p2.0, &p2.1), (&p3.0, &p3.1)).unwrap();
        assert!((b - q).norm() < 1e-9 * q.norm(), "b = {b:?}");
        // The entry at the newest state, its tangent along t the quadratic's slope there.
        let c = M6::identity() * 30.0;
        let slope = a + q * (2.0 * 5e-3);
        let c = c + (slope - c * t) * t.transpose();
        let entry = Entry {
            branch: (0, 0),
            e: p3.0.into(),
            s: p3.1.into(),
            c: c.as_slice().to_vec(),
            t: t.into(),
            b: b.into(),
        };
        for sig in [-4e-3, 1e-3, 8e-3] {
            let (e, exact) = at(5e-3 + sig);
            let quad = entry.predict(&e, Predictor::PathQuadratic);
            let lin = entry.predict(&e, Predictor::Linear);
            assert!(
                (quad - exact).norm() < 1e-9,
                "σ {sig}: {:e}",
                (quad - exact).norm()
            );
            let expected = (q * (sig * sig)).norm();
            assert!(((lin - exact).norm() - expected).abs() < 1e-9);
        }
        // Turning paths and too short stretches give no curvature.
        let turned = (p3.0 - t * 1e-2, p3.1);
        assert!(path_curvature((&p1.0, &p1.1), (&p3.0, &p3.1), (&turned.0, &turned.1)).is_none());
        let (near, _) = at(2e-3 + 0.5 * MIN_CURVATURE_STEP);
        assert!(path_curvature((&p1.0, &p1.1), (&p2.0, &p2.1), (&near, &p2.1)).is_none());
    }

    #[test]
    fn negative_or_non_finite_lookahead_settings_are_refused_by_name() {
        let cases = [
            (
                CacheSettings {
                    lookahead: -0.5,
                    ..Default::default()
                },
                "cache.lookahead must",
            ),
            (
                CacheSettings {
                    lookahead_spacing: f64::NAN,
                    ..Default::default()
                },
                "cache.lookahead_spacing must",
            ),
            (
                CacheSettings {
                    lookahead_spacing: -1e-3,
                    ..Default::default()
                },
                "cache.lookahead_spacing must",
            ),
        ];
        for (settings, name) in cases {
            let err = settings.validate().unwrap_err();
            assert!(err.contains(name), "{err}");
        }
        let fine = CacheSettings {
            lookahead: 0.75,
            lookahead_spacing: 4e-3,
            lookahead_evaluations: 1,
            ..Default::default()
        };
        assert_eq!(fine.validate(), Ok(()));
    }

    #[test]
    fn lookahead_extrapolates_the_square_of_the_lowest_eigenvalue() {
        // λ² = 4·(γc − γ) with γc = 0.01: λ = 0.2 at γ = 0, √0.02 at 0.005
        let d = lookahead_limit(Some(0.2), 0.02f64.sqrt(), 0.005).unwrap();
        assert!((d - 0.005).abs() < 1e-12, "{d}");
        assert_eq!(
            lookahead_limit(Some(0.2), 0.3, 0.005),
            None,
            "a rising λ sets no limit"
        );
        assert_eq!(
            lookahead_limit(None, 0.3, 0.005),
            None,
            "one sample sets no limit"
        );
        assert_eq!(
            lookahead_limit(Some(0.2), -1e-3, 0.005),
            Some(0.0),
            "unstable: relax"
        );
    }
}
