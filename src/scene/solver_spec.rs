//! The `[solver]` table: which macro solver runs the mesh (explicit dynamics or quasi-static
//! Newton) and the quasi-static solver's settings, with their checks.

use serde::{Deserialize, Serialize};

use crate::error::base::{ConfigError, value_error};

/// How the mesh is solved (docs/solver.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SolverKind {
    /// Explicit central-difference dynamics, as in the paper (paper section 5.2).
    #[default]
    Explicit,
    /// Displacement-controlled load steps, each solved to equilibrium by Newton–Raphson with
    /// the cells' relaxed tangents: no inertia, no loading rate.
    QuasiStatic,
}

/// What a quasi-static increment does where Newton finds no equilibrium near the last one
/// (docs/solver.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Stabilization {
    /// Pseudo-transient continuation: a damped flow at the increment's load, down to the
    /// next stable equilibrium (past a limit point, where the static path snaps back).
    #[default]
    PseudoTransient,
    /// None: the increment is cut (down to `min_strain_step`, then the run stops).
    None,
}

/// The `[solver]` table. Only `kind = "quasi-static"` reads the other keys.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSpec {
    pub kind: SolverKind,
    /// Nominal strain of one load step.
    pub strain_step: f64,
    /// Smallest increment a load step is cut to before the run stops (default
    /// `strain_step / 64`).
    pub min_strain_step: Option<f64>,
    /// Residual force over the reactions at which an increment has converged.
    pub tolerance: f64,
    /// Newton iterations an increment may take before it is cut.
    pub max_iterations: usize,
    /// Backtracking line search on the residual norm.
    pub line_search: bool,
    /// A point relaxed exactly gets a new relaxed tangent when its F has moved by more than
    /// this (largest component) since its tangent was computed, or when it had a plastic
    /// event; else it keeps its tangent (0: a new tangent at every relaxation, full Newton).
    pub tangent_drift: f64,
    /// Where Newton finds no equilibrium near the last one.
    pub stabilization: Stabilization,
    /// Pseudo-time steps a stabilized increment may take.
    pub max_pseudo_steps: usize,
}

impl Default for SolverSpec {
    fn default() -> Self {
        Self {
            kind: SolverKind::Explicit,
            strain_step: 1e-3,
            min_strain_step: None,
            tolerance: 1e-4,
            max_iterations: 12,
            line_search: true,
            tangent_drift: 1e-2,
            stabilization: Stabilization::PseudoTransient,
            max_pseudo_steps: 200,
        }
    }
}

impl SolverSpec {
    /// Whether this is the default table (left out of a serialised scene, so that the
    /// identity of an explicit run does not change with the table's existence).
    pub fn is_explicit_default(&self) -> bool {
        *self == Self::default()
    }

    pub fn is_quasi_static(&self) -> bool {
        self.kind == SolverKind::QuasiStatic
    }

    /// The smallest increment.
    pub fn min_step(&self) -> f64 {
        self.min_strain_step.unwrap_or(self.strain_step / 64.0)
    }

    /// The Newton settings of a load step of `strain_step`.
    pub fn newton(&self) -> crate::fe::implicit::NewtonSettings {
        crate::fe::implicit::NewtonSettings {
            tolerance: self.tolerance,
            max_iterations: self.max_iterations,
            line_search: self.line_search,
            min_fraction: self.min_step() / self.strain_step,
            pseudo_transient: (self.stabilization == Stabilization::PseudoTransient).then_some(
                crate::fe::implicit::PseudoTransient {
                    max_steps: self.max_pseudo_steps,
                    shift: 1.0,
                },
            ),
        }
    }

    pub(super) fn validate(&self) -> Result<(), ConfigError> {
        if !(self.strain_step > 0.0 && self.strain_step <= 0.1) {
            return Err(value_error(
                "solver.strain_step",
                &format!("must be in (0, 0.1], found {}", self.strain_step),
            ));
        }
        let min = self.min_step();
        if !(min > 0.0 && min <= self.strain_step) {
            return Err(value_error(
                "solver.min_strain_step",
                &format!(
                    "must be > 0 and at most solver.strain_step ({}), found {min}",
                    self.strain_step
                ),
            ));
        }
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return Err(value_error(
                "solver.tolerance",
                &format!("must be in (0, 1), found {}", self.tolerance),
            ));
        }
        if !(self.tangent_drift >= 0.0 && self.tangent_drift.is_finite()) {
            return Err(value_error(
                "solver.tangent_drift",
                &format!("must be finite and >= 0, found {}", self.tangent_drift),
            ));
        }
        if !(1..=100_000).contains(&self.max_pseudo_steps) {
            return Err(value_error(
                "solver.max_pseudo_steps",
                &format!("must be in 1..=100000, found {}", self.max_pseudo_steps),
            ));
        }
        if !(1..=1000).contains(&self.max_iterations) {
            return Err(value_error(
                "solver.max_iterations",
                &format!("must be in 1..=1000, found {}", self.max_iterations),
            ));
        }
        Ok(())
    }
}
