//! Energy minimisation: problem, minimiser, driver.
//!
//! Following argmin's split, an [`Objective`] gives energy and gradient, a [`Minimiser`] does
//! one iteration, and [`minimise`] owns the loop, the stop criteria and the counts. The
//! convergence measure is the largest *atomic* force, `max_i |∇_i E|` over consecutive
//! 3-blocks of the gradient — LAMMPS's `min_modify norm max`.
//!
//! Hitting an iteration or evaluation budget is a result ([`StopReason`]), not an error: the
//! caller's policy decides what to do with an unconverged relaxation.
//!
//! To add a minimiser, implement [`Minimiser`] and add a [`MinimiserKind`] variant.

mod cg;
mod factor;
mod fire;
mod lbfgs;
mod line_search;
mod newton;

pub use cg::ConjugateGradient;
pub use factor::{HessianFactor, LowerFactor};
pub use fire::Fire;
pub use lbfgs::Lbfgs;
pub use line_search::{LineSearch, LineSearchFailure};
pub use newton::StaleNewton;

use serde::{Deserialize, Serialize};

use crate::error::base::ConfigError;

/// A differentiable function of `dim()` variables, 3 per atom.
pub trait Objective {
    fn dim(&self) -> usize;
    /// Energy at `x`; writes `∇E(x)` into `grad`.
    fn evaluate(&mut self, x: &[f64], grad: &mut [f64]) -> f64;
    /// The Hessian at `x`, with any zero modes lifted, if the problem can provide it.
    fn hessian(&mut self, _x: &[f64]) -> Option<nalgebra::DMatrix<f64>> {
        None
    }
    /// The lower triangle of [`Objective::hessian`] in single precision (column-major; the
    /// upper triangle is not read), for a single-precision factor. A problem that can
    /// assemble it directly should: this default converts the full matrix.
    fn hessian_lower_f32(&mut self, x: &[f64]) -> Option<faer::Mat<f32>> {
        let h = self.hessian(x)?;
        Some(faer::Mat::from_fn(h.nrows(), h.ncols(), |i, j| {
            if i >= j { h[(i, j)] as f32 } else { 0.0 }
        }))
    }
}

/// Current iterate of a minimisation.
#[derive(Debug, Clone)]
pub struct MinState {
    pub x: Vec<f64>,
    pub grad: Vec<f64>,
    pub energy: f64,
    /// Objective evaluations so far.
    pub evaluations: usize,
}

impl MinState {
    /// Evaluate `problem` at `x` into `grad`, counting the evaluation.
    pub fn eval(&mut self, problem: &mut dyn Objective, x: &[f64], grad: &mut [f64]) -> f64 {
        self.evaluations += 1;
        problem.evaluate(x, grad)
    }
}

/// Why a minimisation stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StopReason {
    /// Max atomic force ≤ ftol.
    Converged,
    MaxIterations,
    MaxEvaluations,
    /// The line search could not reduce the energy along a descent direction (usually the
    /// force is at round-off level, but above ftol).
    LineSearchFailed,
    /// Energy or gradient became NaN or infinite.
    NonFinite,
    /// FIRE: too many consecutive uphill steps.
    TooManyUphillSteps,
    /// A stop asked for the step to be abandoned (src/stop.rs) while this relaxation ran.
    Abandoned,
    /// An atom moved farther than the cell's longest edge: the minimiser ran away (a
    /// relaxation at fixed cell moves atoms by about one diameter at a plastic event).
    Runaway,
}

impl StopReason {
    pub fn is_converged(self) -> bool {
        self == Self::Converged
    }

    /// Whether the relaxation's end state is no state at all (non-finite, or atoms gone).
    pub fn is_broken(self) -> bool {
        matches!(self, Self::NonFinite | Self::Runaway | Self::Abandoned)
    }
}

/// Stop criteria and step limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MinimiseSettings {
    /// Convergence: largest atomic force (reduced force units).
    pub ftol: f64,
    pub max_iterations: usize,
    pub max_evaluations: usize,
    /// Largest displacement of any atom in one iteration (reduced length).
    pub max_step: f64,
}

impl Default for MinimiseSettings {
    fn default() -> Self {
        Self {
            ftol: 1e-10,
            max_iterations: 20_000,
            max_evaluations: 40_000,
            max_step: 0.1,
        }
    }
}

/// The most iterations one relaxation may be given (a relaxation of 250 atoms needs tens to
/// a few thousand; a million takes about a minute).
pub const MAX_ITERATIONS: usize = 1_000_000;

impl MinimiseSettings {
    /// The settings of one relaxation to `ftol` in at most `max_iterations` iterations (and
    /// twice as many force evaluations, plus 100), as `mstz point` and `mstz aqs` take them;
    /// `ftol` must be finite and > 0.
    pub fn for_tolerance(ftol: f64, max_iterations: usize) -> Result<Self, ConfigError> {
        if !(ftol.is_finite() && ftol > 0.0) {
            return Err(ConfigError::value(
                "ftol",
                format!("must be finite and > 0, found {ftol}"),
            ));
        }
        if !(1..=MAX_ITERATIONS).contains(&max_iterations) {
            return Err(ConfigError::value(
                "max_iterations",
                format!("must be in 1..={MAX_ITERATIONS}, found {max_iterations}"),
            ));
        }
        Ok(Self {
            ftol,
            max_iterations,
            max_evaluations: 2 * max_iterations + 100,
            ..Default::default()
        })
    }
}

/// What one minimisation did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MinimiseReport {
    pub stop: StopReason,
    pub iterations: usize,
    pub evaluations: usize,
    pub initial_energy: f64,
    pub final_energy: f64,
    pub max_force: f64,
}

impl MinimiseReport {
    /// The report of an answer that needed no relaxation (a cached or analytic stress).
    pub fn not_run() -> Self {
        Self {
            stop: StopReason::Converged,
            iterations: 0,
            evaluations: 0,
            initial_energy: 0.0,
            final_energy: 0.0,
            max_force: 0.0,
        }
    }
}

/// One iteration of a minimisation algorithm.
pub trait Minimiser: Send {
    fn name(&self) -> &'static str;
    /// Forget history; called once before the first iteration with the evaluated start.
    fn reset(&mut self, state: &MinState);
    /// Advance `state` by one iteration (it must leave `state.grad` and `state.energy` at
    /// `state.x`). An `Err` stops the run with that reason.
    fn iterate(
        &mut self,
        problem: &mut dyn Objective,
        state: &mut MinState,
        settings: &MinimiseSettings,
    ) -> Result<(), StopReason>;
}

/// The minimisers mstz offers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum MinimiserKind {
    /// Polak–Ribière conjugate gradient (the paper's choice).
    Cg,
    /// FIRE 2.0 (Guénolé et al. 2020).
    Fire,
    /// Limited-memory BFGS.
    #[default]
    #[serde(alias = "l-bfgs")]
    Lbfgs,
    /// L-BFGS steps preconditioned by a factorised Hessian that is reused while it keeps
    /// contracting (refactorised when not); plain L-BFGS where the Hessian is indefinite.
    /// Keeps a 3N×3N factor
    /// per point (packed single precision: 1.1 MB at 250 atoms, 3.8 GB for 3,395 points).
    Newton,
}

impl MinimiserKind {
    pub fn parse(name: &str) -> Result<Self, ConfigError> {
        match name {
            "cg" => Ok(Self::Cg),
            "fire" => Ok(Self::Fire),
            "lbfgs" | "l-bfgs" => Ok(Self::Lbfgs),
            "newton" => Ok(Self::Newton),
            other => Err(ConfigError::UnknownName {
                what: "minimiser",
                found: other.into(),
                expected: "cg, fire, lbfgs, newton",
            }),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Cg => "cg",
            Self::Fire => "fire",
            Self::Lbfgs => "lbfgs",
            Self::Newton => "newton",
        }
    }

    pub fn all() -> [Self; 4] {
        [Self::Cg, Self::Fire, Self::Lbfgs, Self::Newton]
    }

    /// A fresh minimiser of this kind with default parameters.
    pub fn build(self) -> Box<dyn Minimiser> {
        match self {
            Self::Cg => Box::new(ConjugateGradient::default()),
            Self::Fire => Box::new(Fire::default()),
            Self::Lbfgs => Box::new(Lbfgs::default()),
            Self::Newton => Box::new(StaleNewton::default()),
        }
    }
}

/// Largest 3-block norm of a gradient: the max atomic force.
pub fn max_block_norm(g: &[f64]) -> f64 {
    g.chunks_exact(3)
        .map(|b| b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
        .fold(0.0, f64::max)
        .sqrt()
}

pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Minimise `problem` from `x0` with `minimiser`; returns the final state and a report.
pub fn minimise(
    minimiser: &mut dyn Minimiser,
    problem: &mut dyn Objective,
    x0: Vec<f64>,
    settings: &MinimiseSettings,
) -> (MinState, MinimiseReport) {
    let n = problem.dim();
    assert_eq!(x0.len(), n, "start vector has the wrong length");
    let mut state = MinState {
        x: x0,
        grad: vec![0.0; n],
        energy: 0.0,
        evaluations: 0,
    };
    let mut grad = std::mem::take(&mut state.grad);
    let x = std::mem::take(&mut state.x);
    state.energy = state.eval(problem, &x, &mut grad);
    state.x = x;
    state.grad = grad;
    let initial_energy = state.energy;
    let mut iterations = 0;
    let stop = loop {
        if !state.energy.is_finite() || state.grad.iter().any(|g| !g.is_finite()) {
            break StopReason::NonFinite;
        }
        if max_block_norm(&state.grad) <= settings.ftol {
            break StopReason::Converged;
        }
        if iterations >= settings.max_iterations {
            break StopReason::MaxIterations;
        }
        if state.evaluations >= settings.max_evaluations {
            break StopReason::MaxEvaluations;
        }
        // (a long relaxation gives way to a stop that abandons the step: src/stop.rs)
        if iterations % 1024 == 1023 && crate::stop::abandon_step() {
            break StopReason::Abandoned;
        }
        if iterations == 0 {
            minimiser.reset(&state);
        }
        iterations += 1;
        if let Err(reason) = minimiser.iterate(problem, &mut state, settings) {
            // The state is still a valid iterate; a failure after convergence is success.
            if max_block_norm(&state.grad) <= settings.ftol {
                break StopReason::Converged;
            }
            break reason;
        }
    };
    let report = MinimiseReport {
        stop,
        iterations,
        evaluations: state.evaluations,
        initial_energy,
        final_energy: state.energy,
        max_force: max_block_norm(&state.grad),
    };
    (state, report)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A badly scaled quadratic plus a quartic term, 3 "atoms".
    struct Bowl;
    impl Objective for Bowl {
        fn dim(&self) -> usize {
            9
        }
        fn evaluate(&mut self, x: &[f64], g: &mut [f64]) -> f64 {
            let mut e = 0.0;
            for (k, (xi, gi)) in x.iter().zip(g.iter_mut()).enumerate() {
                let c = 1.0 + 10.0 * k as f64;
                let y = xi - 0.1 * k as f64;
                e += 0.5 * c * y * y + 0.25 * y.powi(4);
                *gi = c * y + y.powi(3);
            }
            e
        }
    }

    #[test]
    fn every_minimiser_converges_on_a_bowl() {
        for kind in MinimiserKind::all() {
            let mut m = kind.build();
            let settings = MinimiseSettings {
                ftol: 1e-10,
                ..Default::default()
            };
            let (state, report) = minimise(m.as_mut(), &mut Bowl, vec![0.3; 9], &settings);
            assert_eq!(report.stop, StopReason::Converged, "{kind:?}: {report:?}");
            for (k, x) in state.x.iter().enumerate() {
                assert!((x - 0.1 * k as f64).abs() < 1e-9, "{kind:?}: x[{k}] = {x}");
            }
        }
    }

    #[test]
    fn budget_exhaustion_is_reported() {
        let mut m = MinimiserKind::Cg.build();
        let settings = MinimiseSettings {
            ftol: 1e-14,
            max_iterations: 2,
            ..Default::default()
        };
        let (_, report) = minimise(m.as_mut(), &mut Bowl, vec![0.3; 9], &settings);
        assert_eq!(report.stop, StopReason::MaxIterations);
        assert!(report.max_force > 1e-14);
    }
}
