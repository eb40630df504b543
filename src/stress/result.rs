//! What an evaluation returns, and how the answer was made.

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::atomistic::minimise::MinimiseReport;

/// How a stored cache entry extends its stress to a nearby strain (docs/cache.md).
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

/// Why a caching service relaxed a point instead of serving it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fallback {
    /// The cache is switched off (`cache.enabled = false`).
    Disabled,
    /// The point's branch holds no entry yet.
    NoEntry,
    /// The nearest entry lies beyond the point's trust radius.
    OutsideRadius,
    /// The second-nearest entry or the point's own error record says the prediction would
    /// miss the tolerance.
    ErrorEstimate,
    /// An instability marker of the branch is near.
    NearInstability,
    /// The extrapolated lowest eigenvalue says the basin ends near.
    Lookahead,
    /// Drawn for a random re-check of what would have been served.
    Recheck,
    /// The caller asked for exact answers: the quasi-static solver, where its residual
    /// stalled on served ones (docs/solver.md, "The cache").
    Requested,
}

/// How a stress was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Provenance {
    /// Relaxed exactly (the result's `relax` is the report); `fallback` says why a cache in
    /// front did not serve (none: no cache asked).
    Relaxed { fallback: Option<Fallback> },
    /// Served by a cache: the prediction of the entry `distance` away (strain distance
    /// ‖ΔE'‖), made by `predictor`.
    Served { distance: f64, predictor: Predictor },
}

impl Provenance {
    /// An exact relaxation, with no cache in front.
    pub const EXACT: Self = Self::Relaxed { fallback: None };

    /// Whether the answer took an exact relaxation.
    pub fn is_relaxed(&self) -> bool {
        matches!(self, Self::Relaxed { .. })
    }

    /// Whether the answer was served from a cache.
    pub fn is_served(&self) -> bool {
        matches!(self, Self::Served { .. })
    }
}

/// The criteria that mark a relaxation as a plastic event, each on its own: an atom moved
/// far from its guess, the step dissipated energy, or the stress fell along the step
/// ([`crate::stress::ServiceSettings`] holds the thresholds; docs/model.md the definitions).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct EventSignals {
    /// Some atom ended farther than `plastic_displacement` from its guess.
    pub displacement: bool,
    /// Work less energy gain exceeded `plastic_dissipation` per atom.
    pub dissipation: bool,
    /// The stress along the step's direction, `ΔP:ΔF/|ΔF|`, fell by more than
    /// `plastic_stress_drop` (off by default: it also falls on elastic steps next to an
    /// instability).
    pub stress_drop: bool,
}

impl EventSignals {
    /// Whether any criterion fired.
    pub fn any(self) -> bool {
        self.displacement || self.dissipation || self.stress_drop
    }
}

/// The work of one exact relaxation (substeps and the lowest-mode estimate included).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RelaxWork {
    pub force_evaluations: u64,
    /// Solves with a kept Hessian factor (`newton` directions and lowest-mode updates).
    pub solves: u64,
    /// Hessian factorisations tried, and those that found it indefinite.
    pub factorisations: u64,
    pub failed_factorisations: u64,
    /// Neighbour lists built from scratch.
    pub list_builds: u64,
}

impl RelaxWork {
    /// Adds `o` to these counts.
    pub fn add(&mut self, o: &Self) {
        self.force_evaluations += o.force_evaluations;
        self.solves += o.solves;
        self.factorisations += o.factorisations;
        self.failed_factorisations += o.failed_factorisations;
        self.list_builds += o.list_builds;
    }

    /// Work in force evaluations, a factorisation counted as `per_factorisation` of them
    /// (its Hessian assembly and Cholesky factorisation: the weight of the ablation tables;
    /// docs/benchmarks.md times one at about 35 force evaluations).
    pub fn weighted(&self, per_factorisation: f64) -> f64 {
        self.force_evaluations as f64 + per_factorisation * self.factorisations as f64
    }
}

/// What one evaluation returns. Two results are equal when their answers are: the time a
/// relaxation took and its work are left out of the comparison.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct StressResult {
    /// First Piola–Kirchhoff stress (reduced units).
    pub p: Matrix3<f64>,
    /// Cauchy stress, tension positive (reduced units).
    pub sigma: Matrix3<f64>,
    pub energy_per_atom: f64,
    pub provenance: Provenance,
    /// The relaxation's report; its `evaluations` also count those of the lowest-mode
    /// estimate ([`crate::stress::LowestMode`]), so that run summaries hold all the work.
    pub relax: MinimiseReport,
    /// The relaxation left the elastic basin: one of `events`' criteria marked it.
    pub plastic_event: bool,
    /// Which criteria marked the relaxation as a plastic event (none for a served answer).
    #[serde(default)]
    pub events: EventSignals,
    /// Work done on the cell along the step (trapezoidal in P) less the energy it gained,
    /// per atom (reduced energy): ≈ 0 on an elastic step, the energy dissipated on a plastic
    /// one. NaN where the last energy is unknown; 0 for a served answer.
    #[serde(default)]
    pub dissipation_per_atom: f64,
    /// Largest displacement of any atom during the relaxation (reduced length).
    pub max_nonaffine_displacement: f64,
    /// Energy released by the relaxation, per atom.
    pub relaxation_energy_per_atom: f64,
    /// Lowest vibrational eigenvalue of the relaxed cell (reduced units), when asked for.
    pub lowest_eigenvalue: Option<f64>,
    /// Wall time of the relaxation on its thread (s); 0 for an answer that needed none.
    #[serde(default)]
    pub seconds: f64,
    /// The relaxation's work (force evaluations, solves, factorisations, list builds); zero
    /// for an answer that needed none.
    #[serde(default)]
    pub work: RelaxWork,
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
            events,
            dissipation_per_atom,
            max_nonaffine_displacement,
            relaxation_energy_per_atom,
            lowest_eigenvalue,
            seconds: _,
            work: _,
        } = self;
        *p == other.p
            && *sigma == other.sigma
            && *energy_per_atom == other.energy_per_atom
            && *provenance == other.provenance
            && *relax == other.relax
            && *plastic_event == other.plastic_event
            && *events == other.events
            && dissipation_per_atom.to_bits() == other.dissipation_per_atom.to_bits()
            && *max_nonaffine_displacement == other.max_nonaffine_displacement
            && *relaxation_energy_per_atom == other.relaxation_energy_per_atom
            && *lowest_eigenvalue == other.lowest_eigenvalue
    }
}
