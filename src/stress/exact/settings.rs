//! What the exact service is asked to do: the minimiser and its tolerances, the guess, the
//! policy where a relaxation does not converge, and the memory its kept factors may take.

use serde::{Deserialize, Serialize};

use super::pool::DEFAULT_FACTOR_MEMORY_MB;
use crate::atomistic::minimise::{MinimiseSettings, MinimiserKind, StaleNewton};

/// What to do when a relaxation stops on its budget instead of the force tolerance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum NonConvergencePolicy {
    /// Return an error naming the point.
    Fail,
    /// Continue from where it stopped with FIRE and four times the budget; fail if that also
    /// misses the tolerance. (Default.)
    #[default]
    RetryThenFail,
    /// Accept the unconverged state, counting it in the point's `unconverged` counter.
    Accept,
}

/// How the relaxation's starting positions are guessed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Guess {
    /// The last relaxed scaled positions mapped by the new cell (paper eq. 7). (Default.)
    #[default]
    CauchyBorn,
    /// Also continue the last step's non-affine motion, scaled by how far F moved along the
    /// last step's direction: `s = s_1 + α·(s_1 − s_0)`, `α = ΔF:ΔF_1 / |ΔF_1|²` clamped to
    /// [0, 2]. Not after a plastic event. Same minima away from instabilities, from a start
    /// much closer to them on smooth paths.
    Extrapolate,
}

/// Settings of the exact service.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServiceSettings {
    pub minimiser: MinimiserKind,
    pub minimise: MinimiseSettings,
    pub on_nonconvergence: NonConvergencePolicy,
    /// A relaxation that moves any atom farther than this (reduced length, about a tenth
    /// of the nearest-neighbour distance) from its Cauchy–Born guess has left the elastic
    /// basin: it is reported as a plastic event. Elastic steps of |ΔF| = 1e-3 move atoms by
    /// ~1e-3–1e-2.
    pub plastic_displacement: f64,
    /// A relaxation whose step dissipated more than this energy per atom (reduced units) is
    /// a plastic event, displacement or not: work along the step (trapezoidal in P) less the
    /// energy gained. On elastic steps of |ΔF| = 1e-3 that is the rule's third-order error:
    /// median 2e-8, but up to ±2e-5 next to an instability, where the stress curves
    /// sharply; the smallest events of a 250-atom glass dissipate a few 1e-6
    /// (docs/model.md).
    pub plastic_dissipation: f64,
    /// A relaxation after which the stress along the step's direction, `ΔP:ΔF/|ΔF|`, fell by
    /// more than this (reduced stress) is a plastic event. Off (`inf`) by default: next to an
    /// instability the relaxed modulus goes to −∞, and the stress falls on elastic steps.
    pub plastic_stress_drop: f64,
    pub guess: Guess,
    /// Largest change of any component of F relaxed in one go; a larger request is relaxed
    /// along the straight path from the last F in equal substeps no larger than this, as a
    /// quasi-static path would be (0: never substep). FE steps change F by ~1e-4.
    pub max_increment: f64,
    /// `newton` only: refactorise the Hessian when a step contracts the gradient norm by
    /// less than this factor (the kept factor has gone stale). Higher: fewer factorisations
    /// (≈ 20 force evaluations' worth each), more steps on a stale factor.
    pub refactor_contraction: f64,
    /// `newton` only: the most memory (MB, per process) the points' kept Hessian factors and
    /// neighbour lists may hold after a step of a run ([`FactorPool`]; `inf`: no limit).
    pub factor_memory_mb: f64,
}

/// Default of [`ServiceSettings::plastic_dissipation`] (reduced energy per atom).
pub const DEFAULT_PLASTIC_DISSIPATION: f64 = 1e-6;
/// Default of [`ServiceSettings::plastic_stress_drop`]: off.
pub const DEFAULT_PLASTIC_STRESS_DROP: f64 = f64::INFINITY;

impl Default for ServiceSettings {
    fn default() -> Self {
        Self {
            minimiser: MinimiserKind::Lbfgs,
            minimise: MinimiseSettings::default(),
            on_nonconvergence: NonConvergencePolicy::default(),
            plastic_displacement: 0.1,
            plastic_dissipation: DEFAULT_PLASTIC_DISSIPATION,
            plastic_stress_drop: DEFAULT_PLASTIC_STRESS_DROP,
            guess: Guess::CauchyBorn,
            max_increment: 0.02,
            refactor_contraction: StaleNewton::DEFAULT_CONTRACTION,
            factor_memory_mb: DEFAULT_FACTOR_MEMORY_MB,
        }
    }
}
