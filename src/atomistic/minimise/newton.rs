//! Newton's method with a reused Hessian factorisation (the chord / modified Newton method),
//! in the spirit of the paper's eq. (9).
//!
//! A Cholesky factor of the (translation-lifted) Hessian is computed once and used for many
//! steps, each checked by the strong-Wolfe line search; it is recomputed when the gradient
//! stops contracting quickly. Across the small strain increments of an AQS path the Hessian
//! barely changes, so one factor serves many relaxations. The steps are L-BFGS steps with the
//! factor as the initial inverse Hessian: the secant pairs of the relaxation correct the
//! stale factor, so the gradient contracts by orders of magnitude a step instead of the
//! chord method's fixed ratio. Where the Hessian is not positive definite (at an
//! instability) the steps are plain L-BFGS steps — the path CG and L-BFGS take, so AQS
//! curves stay in the same basins as theirs — and a factorisation is tried again each time
//! the gradient has fallen by [`StaleNewton::retry_drop`]: past the saddle, in the new basin,
//! a fresh factor finishes the relaxation in a few steps.

use super::line_search::{LineSearch, LineSearchFailure, alpha_limit};
use std::sync::Arc;

use super::factor::{HessianFactor, LowerFactor};
use super::{Lbfgs, MinState, MinimiseSettings, Minimiser, Objective, StopReason, dot};

/// Largest atomic force below which a slow contraction no longer asks for a new factor:
/// 1000 times the force tolerance (within three decades of convergence the contraction
/// ratio of the last steps is mostly round-off, and a factorisation costs ≈ 20 force
/// evaluations), but never above 1e-5. Without the cap a loose tolerance switched the test
/// off for most of a relaxation — at `ftol = 1e-4` (floor 0.1) a stale factor was kept
/// however slowly it contracted: the exact cyclic-shear cube took 594,173 force evaluations
/// against 244,929 with the cap (docs/ablation/cyclic-shear.md). At the scenes' 1e-8 and
/// below the cap changes nothing.
pub(crate) fn stale_test_floor(ftol: f64) -> f64 {
    (1e3 * ftol).min(1e-5)
}

/// Modified Newton with a stale factor, accelerated by L-BFGS corrections.
///
/// Each step is the L-BFGS two-loop direction with the kept factor's inverse as the initial
/// Hessian: with a fresh factor that is Newton's step; with a stale one the secant pairs of
/// this relaxation correct it where the Hessian has changed, so the gradient contracts much
/// faster than the bare chord method's (≈ 0.25 a step on the glass cells). Where a
/// factorisation fails (an indefinite Hessian at an instability) the steps are plain L-BFGS
/// steps (the scaled identity as the initial Hessian) until a new factorisation, tried each
/// time the gradient has fallen by [`StaleNewton::retry_drop`], succeeds; the old factor is
/// kept for the next relaxation.
#[derive(Debug)]
pub struct StaleNewton {
    pub line_search: LineSearch,
    /// Refactorise when `|g_new| > contraction · |g_old|`.
    pub contraction: f64,
    /// After a failed factorisation, try again once the gradient norm has fallen by this
    /// factor.
    pub retry_drop: f64,
    factor: Option<HessianFactor>,
    refactor: bool,
    /// A factorisation failed in this relaxation: the next try waits for the gradient norm
    /// to fall below `retry_below`.
    failed: bool,
    retry_below: f64,
    /// The correction pairs and the direction.
    corrections: Lbfgs,
    /// Factorisations tried (each assembles the Hessian), and those that found it indefinite.
    pub factorisations: usize,
    pub failed_factorisations: usize,
    /// Directions solved with the factor.
    pub solves: usize,
    x_trial: Vec<f64>,
    g_trial: Vec<f64>,
}

impl Default for StaleNewton {
    fn default() -> Self {
        Self {
            line_search: LineSearch::with_curvature(0.9),
            contraction: Self::DEFAULT_CONTRACTION,
            retry_drop: 0.1,
            factor: None,
            refactor: false,
            failed: false,
            retry_below: 0.0,
            corrections: Lbfgs::default(),
            factorisations: 0,
            failed_factorisations: 0,
            solves: 0,
            x_trial: Vec::new(),
            g_trial: Vec::new(),
        }
    }
}

impl StaleNewton {
    /// The default of [`StaleNewton::contraction`].
    pub const DEFAULT_CONTRACTION: f64 = 0.7;

    /// Start from a factor kept from an earlier relaxation.
    pub fn with_factor(factor: Option<HessianFactor>) -> Self {
        Self {
            factor,
            ..Self::default()
        }
    }

    /// The factor to keep for the next relaxation.
    pub fn into_factor(self) -> Option<HessianFactor> {
        self.factor
    }

    /// Factorise at `x`; on failure keep the old factor and schedule the next try.
    fn factorise(&mut self, problem: &mut dyn Objective, x: &[f64], g_norm: f64) -> bool {
        self.refactor = false;
        let Some(h) = problem.hessian_lower_f32(x) else {
            return false;
        };
        self.factorisations += 1;
        match LowerFactor::factorise_lower(h) {
            Some(c) => {
                self.factor = Some(HessianFactor(Arc::new(c)));
                self.failed = false;
                self.corrections.clear_pairs();
                true
            }
            None => {
                self.failed_factorisations += 1;
                self.failed = true;
                self.retry_below = self.retry_drop * g_norm;
                false
            }
        }
    }

    fn compute_direction(&mut self, g: &[f64]) {
        // After a failed factorisation the old factor is a poor guide across the instability
        // (and leads into other basins than steepest-descent-like paths): the scaled identity.
        let factor = if self.failed {
            None
        } else {
            self.factor.as_ref().map(|f| &*f.0)
        };
        self.solves += usize::from(factor.is_some());
        self.corrections.direction_with(g, factor);
    }
}

impl Minimiser for StaleNewton {
    fn name(&self) -> &'static str {
        "newton"
    }

    fn reset(&mut self, _state: &MinState) {
        self.refactor = false;
        self.failed = false;
        self.corrections.clear_pairs();
    }

    fn iterate(
        &mut self,
        problem: &mut dyn Objective,
        state: &mut MinState,
        settings: &MinimiseSettings,
    ) -> Result<(), StopReason> {
        let g_norm = dot(&state.grad, &state.grad).sqrt();
        let mut fresh = false;
        if (self.factor.is_none() || self.refactor || self.failed)
            && (!self.failed || g_norm < self.retry_below)
        {
            fresh = self.factorise(problem, &state.x, g_norm);
        }
        self.compute_direction(&state.grad);
        if dot(self.corrections.direction(), &state.grad) >= 0.0 {
            // The pairs spoiled the direction (or round-off did): the preconditioner alone.
            self.corrections.clear_pairs();
            self.compute_direction(&state.grad);
            if dot(self.corrections.direction(), &state.grad) >= 0.0 {
                if fresh {
                    return Err(StopReason::LineSearchFailed);
                }
                if self.failed {
                    return Err(StopReason::LineSearchFailed);
                }
                self.refactor = true;
                return Ok(());
            }
        }
        self.corrections.mark(state);
        let alpha_max = alpha_limit(self.corrections.direction(), settings.max_step);
        match self.line_search.search(
            problem,
            state,
            self.corrections.direction(),
            1.0,
            alpha_max,
            &mut self.x_trial,
            &mut self.g_trial,
        ) {
            Ok(_) => {}
            Err(LineSearchFailure::NonFinite) => return Err(StopReason::NonFinite),
            Err(_) if self.corrections.has_pairs() => {
                self.corrections.clear_pairs();
                return Ok(());
            }
            Err(_) if fresh || self.failed => return Err(StopReason::LineSearchFailed),
            Err(_) => {
                self.refactor = true;
                return Ok(());
            }
        }
        self.corrections.record_pair(state);
        let g_new = dot(&state.grad, &state.grad).sqrt();
        // Slow contraction means the factor is stale — unless the gradient is already near
        // the round-off floor, where the ratio says nothing about the factor.
        let floor = stale_test_floor(settings.ftol) * (state.grad.len() as f64 / 3.0).sqrt();
        if g_new > self.contraction * g_norm && g_norm > floor {
            self.refactor = true;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// A separable double well in three variables, `Σ (x² − 1)² + (y² − 1)²/4 + z²`, with
    /// its exact Hessian: indefinite near x = 0, convex near the minima.
    struct DoubleWell;

    impl Objective for DoubleWell {
        fn dim(&self) -> usize {
            3
        }
        fn evaluate(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
            grad[0] = 4.0 * x[0] * (x[0] * x[0] - 1.0);
            grad[1] = x[1] * (x[1] * x[1] - 1.0);
            grad[2] = 2.0 * x[2];
            (x[0] * x[0] - 1.0).powi(2) + 0.25 * (x[1] * x[1] - 1.0).powi(2) + x[2] * x[2]
        }
        fn hessian(&mut self, x: &[f64]) -> Option<DMatrix<f64>> {
            Some(DMatrix::from_diagonal(&DVector::from_vec(vec![
                12.0 * x[0] * x[0] - 4.0,
                3.0 * x[1] * x[1] - 1.0,
                2.0,
            ])))
        }
    }

    /// `½ xᵀA x − bᵀx` with its Hessian.
    struct Quadratic {
        a: DMatrix<f64>,
        b: DVector<f64>,
    }

    impl Objective for Quadratic {
        fn dim(&self) -> usize {
            self.b.len()
        }
        fn evaluate(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
            let x = DVector::from_column_slice(x);
            let g = &self.a * &x - &self.b;
            grad.copy_from_slice(g.as_slice());
            0.5 * x.dot(&(&self.a * &x)) - self.b.dot(&x)
        }
        fn hessian(&mut self, _x: &[f64]) -> Option<DMatrix<f64>> {
            Some(self.a.clone())
        }
    }

    #[test]
    fn a_loose_tolerance_still_replaces_a_stale_factor() {
        // A kept factor of another Hessian (the same eigenvalues 1…30 in reverse order): it
        // contracts slowly. The largest force starts at 0.05, well inside 1000·ftol for
        // ftol = 1e-4, where the stale-factor test used to be switched off: the relaxation
        // crawled on the old factor and its L-BFGS corrections. With the floor capped at 1e-5
        // the first slow step asks for a factor, and Newton's steps finish.
        let n = 30;
        let diag = |k: usize| 30f64.powf(k as f64 / (n - 1) as f64);
        let a = DMatrix::from_fn(n, n, |i, j| if i == j { diag(i) } else { 0.0 });
        let old = DMatrix::from_fn(n, n, |i, j| if i == j { diag(n - 1 - i) } else { 0.0 });
        let b = DVector::from_fn(n, |i, _| 0.05 * if i % 2 == 0 { 1.0 } else { -0.7 });
        let settings = MinimiseSettings {
            ftol: 1e-4,
            ..Default::default()
        };
        let stale = LowerFactor::factorise(&old).unwrap();
        let mut m = StaleNewton::with_factor(Some(HessianFactor(Arc::new(stale))));
        let mut problem = Quadratic { a, b };
        let (_, report) = super::super::minimise(&mut m, &mut problem, vec![0.0; n], &settings);
        assert!(report.stop.is_converged(), "{report:?}");
        assert!(
            m.factorisations >= 1,
            "the stale factor was kept: {report:?}"
        );
        assert!(report.evaluations <= 12, "{report:?}");
        assert_eq!(
            stale_test_floor(1e-8),
            1e-5,
            "the scenes' tolerance is not capped"
        );
        assert!((stale_test_floor(1e-10) - 1e-7).abs() < 1e-20);
    }

    #[test]
    fn newton_comes_back_after_the_lbfgs_fallback() {
        // From near the barrier top the Hessian is indefinite and there is no factor yet:
        // L-BFGS steps take over, and once the gradient has fallen by `retry_drop` a
        // factorisation succeeds and finishes the relaxation.
        let mut problem = DoubleWell;
        let settings = MinimiseSettings {
            ftol: 1e-12,
            ..Default::default()
        };
        let mut m = StaleNewton::default();
        let (state, report) =
            super::super::minimise(&mut m, &mut problem, vec![0.05, 0.1, 0.3], &settings);
        assert!(report.stop.is_converged(), "{report:?}");
        assert!((state.x[0].abs() - 1.0).abs() < 1e-9, "{:?}", state.x);
        assert!((state.x[1].abs() - 1.0).abs() < 1e-9, "{:?}", state.x);
        assert!(state.x[2].abs() < 1e-9);
        assert!(
            m.factorisations >= 2,
            "one failed, one kept: {}",
            m.factorisations
        );
        assert!(
            m.into_factor().is_some(),
            "the relaxation ended on Newton, with a factor"
        );
    }
}
