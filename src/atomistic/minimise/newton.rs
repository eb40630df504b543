//! Newton's method with a reused Hessian factorisation (the chord / modified Newton method),
//! in the spirit of the paper's eq. (9).
//!
//! A Cholesky factor of the (translation-lifted) Hessian is computed once and used for many
//! steps `d = −H⁻¹·g`, each checked by the strong-Wolfe line search; it is recomputed when the
//! gradient stops contracting quickly. Across the small strain increments of an AQS path the
//! Hessian barely changes, so one factor serves many steps and each relaxation takes a few
//! iterations. Where the Hessian is not positive definite (at an instability) the minimiser
//! continues with L-BFGS until the next successful factorisation.

use std::sync::Arc;

use nalgebra::{Cholesky, Dyn};

use super::line_search::{LineSearch, LineSearchFailure, alpha_limit};
use super::{Lbfgs, MinState, MinimiseSettings, Minimiser, Objective, StopReason, dot};

/// A shareable Cholesky factor `L` (lower, column-major) of a Hessian, `H = L·Lᵀ`.
#[derive(Clone)]
pub struct HessianFactor(pub Arc<LowerFactor>);

/// Dense lower-triangular factor with its own cache-friendly solves (both sweeps walk
/// contiguous columns). Stored in single precision: it only preconditions — the gradient,
/// the line search and the convergence test stay in double precision, so the minimum found
/// is the same — and half the bytes make the memory-bound solves twice as fast.
pub struct LowerFactor {
    n: usize,
    l: Vec<f32>,
}

impl LowerFactor {
    fn from_cholesky(c: &Cholesky<f32, Dyn>) -> Self {
        let l = c.l();
        Self {
            n: l.nrows(),
            l: l.as_slice().to_vec(),
        }
    }

    /// Solve `L·Lᵀ·x = b` in place.
    pub fn solve_in_place(&self, x: &mut [f64]) {
        let n = self.n;
        // forward: L y = b, column by column (axpy)
        for j in 0..n {
            let col = &self.l[j * n..(j + 1) * n];
            let yj = x[j] / col[j] as f64;
            x[j] = yj;
            for (xi, lij) in x[j + 1..].iter_mut().zip(&col[j + 1..]) {
                *xi -= *lij as f64 * yj;
            }
        }
        // backward: Lᵀ x = y, one dot product per column (four partial sums vectorise)
        for j in (0..n).rev() {
            let col = &self.l[j * n..(j + 1) * n];
            let mut acc = [0.0f64; 4];
            let (xs, ls) = (&x[j + 1..], &col[j + 1..]);
            let mut xc = xs.chunks_exact(4);
            let mut lc = ls.chunks_exact(4);
            for (a, b) in (&mut xc).zip(&mut lc) {
                for k in 0..4 {
                    acc[k] += a[k] * b[k] as f64;
                }
            }
            let mut s = acc[0] + acc[1] + acc[2] + acc[3];
            for (a, b) in xc.remainder().iter().zip(lc.remainder()) {
                s += a * *b as f64;
            }
            x[j] = (x[j] - s) / col[j] as f64;
        }
    }
}

/// Two factors are equal when they are the same factor.
impl PartialEq for HessianFactor {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// Saved as its order and the f32 factor (for checkpoints: a resumed relaxation then uses
/// the very factor the interrupted one would have).
impl serde::Serialize for HessianFactor {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        (self.0.n, &self.0.l).serialize(serializer)
    }
}

impl<'de> serde::Deserialize<'de> for HessianFactor {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let (n, l): (usize, Vec<f32>) = serde::Deserialize::deserialize(deserializer)?;
        if n.checked_mul(n) != Some(l.len()) {
            return Err(serde::de::Error::custom(format!(
                "Hessian factor of order {n} with {} entries",
                l.len()
            )));
        }
        Ok(Self(Arc::new(LowerFactor { n, l })))
    }
}

impl HessianFactor {
    /// Bytes the factor takes in memory.
    pub fn bytes(&self) -> usize {
        self.0.l.len() * 4
    }
}

impl std::fmt::Debug for HessianFactor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "HessianFactor({}×{})", self.0.n, self.0.n)
    }
}

/// Modified Newton with a stale factor.
#[derive(Debug)]
pub struct StaleNewton {
    pub line_search: LineSearch,
    /// Refactorise when `|g_new| > contraction · |g_old|`.
    pub contraction: f64,
    factor: Option<HessianFactor>,
    refactor: bool,
    fallback: Option<Lbfgs>,
    pub factorisations: usize,
    dir: Vec<f64>,
    x_trial: Vec<f64>,
    g_trial: Vec<f64>,
}

impl Default for StaleNewton {
    fn default() -> Self {
        Self {
            line_search: LineSearch::with_curvature(0.9),
            contraction: 0.7,
            factor: None,
            refactor: false,
            fallback: None,
            factorisations: 0,
            dir: Vec::new(),
            x_trial: Vec::new(),
            g_trial: Vec::new(),
        }
    }
}

impl StaleNewton {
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

    fn factorise(&mut self, problem: &mut dyn Objective, x: &[f64]) -> bool {
        self.refactor = false;
        let Some(h) = problem.hessian(x) else {
            return false;
        };
        self.factorisations += 1;
        match h.map(|v| v as f32).cholesky() {
            Some(c) => {
                self.factor = Some(HessianFactor(Arc::new(LowerFactor::from_cholesky(&c))));
                self.fallback = None;
                true
            }
            None => {
                self.factor = None;
                false
            }
        }
    }
}

impl Minimiser for StaleNewton {
    fn name(&self) -> &'static str {
        "newton"
    }

    fn reset(&mut self, _state: &MinState) {
        self.refactor = false;
        self.fallback = None;
    }

    fn iterate(
        &mut self,
        problem: &mut dyn Objective,
        state: &mut MinState,
        settings: &MinimiseSettings,
    ) -> Result<(), StopReason> {
        if let Some(lbfgs) = &mut self.fallback {
            // An indefinite Hessian was met in this relaxation: finish it with L-BFGS; the
            // next relaxation factorises afresh.
            return lbfgs.iterate(problem, state, settings);
        }
        if (self.factor.is_none() || self.refactor) && !self.factorise(problem, &state.x) {
            let mut lbfgs = Lbfgs::default();
            lbfgs.reset(state);
            lbfgs.iterate(problem, state, settings)?;
            self.fallback = Some(lbfgs);
            return Ok(());
        }
        let factor = self.factor.as_ref().expect("factor present").clone();
        self.dir.clear();
        self.dir.extend(state.grad.iter().map(|g| -g));
        factor.0.solve_in_place(&mut self.dir);
        if dot(&self.dir, &state.grad) >= 0.0 {
            self.refactor = true;
            return Ok(());
        }
        let g_norm = dot(&state.grad, &state.grad).sqrt();
        let alpha_max = alpha_limit(&self.dir, settings.max_step);
        match self.line_search.search(
            problem,
            state,
            &self.dir,
            1.0,
            alpha_max,
            &mut self.x_trial,
            &mut self.g_trial,
        ) {
            Ok(_) => {}
            Err(LineSearchFailure::NonFinite) => return Err(StopReason::NonFinite),
            Err(_) => {
                if self.refactor {
                    return Err(StopReason::LineSearchFailed);
                }
                self.refactor = true;
                return Ok(());
            }
        }
        let g_new = dot(&state.grad, &state.grad).sqrt();
        // Slow contraction means the factor is stale — unless the gradient is already near
        // the round-off floor, where the ratio says nothing about the factor.
        let floor = 1e3 * settings.ftol * (state.grad.len() as f64 / 3.0).sqrt();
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

    #[test]
    fn factor_solve_matches_nalgebra() {
        let n = 7;
        let a = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 5) as f64 - 2.0);
        let h = &a * a.transpose() + DMatrix::identity(n, n) * 3.0;
        let c = h.clone().cholesky().unwrap();
        let b = DVector::from_fn(n, |i, _| i as f64 - 1.5);
        let expect = c.solve(&b);
        let mut x: Vec<f64> = b.iter().copied().collect();
        let c32 = h.map(|v| v as f32).cholesky().unwrap();
        LowerFactor::from_cholesky(&c32).solve_in_place(&mut x);
        for k in 0..n {
            assert!((x[k] - expect[k]).abs() < 1e-5 * expect.amax(), "{k}");
        }
    }
}
