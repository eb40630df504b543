//! A strong-Wolfe line search that stays reliable at round-off level.
//!
//! Near convergence at ftol ~ 1e-10 an energy decrease is ~1e-20 while the total energy of a
//! 250-atom cell carries a round-off of ~1e-12, so energy comparisons are noise. The search
//! therefore brackets the minimum with the *directional derivative* (secant steps on
//! `φ'(α)`), and accepts the approximate-Wolfe condition of Hager and Zhang (2005): a slope
//! reduced as required and an energy no higher than the start within round-off.

use super::{MinState, Objective, dot};

/// Why a line search failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineSearchFailure {
    /// The direction is not a descent direction.
    NotDescent,
    /// The bracket collapsed or the evaluation budget ran out.
    NoProgress,
    /// NaN or Inf along the line.
    NonFinite,
}

/// Strong-Wolfe parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineSearch {
    /// Sufficient-decrease constant.
    pub c1: f64,
    /// Curvature constant: accept `|φ'(α)| ≤ c2·|φ'(0)|`.
    pub c2: f64,
    /// Relative energy round-off allowed by the approximate-Wolfe test.
    pub energy_roundoff: f64,
    /// Trial evaluations per search.
    pub max_evaluations: usize,
}

impl LineSearch {
    pub fn with_curvature(c2: f64) -> Self {
        Self {
            c1: 1e-4,
            c2,
            energy_roundoff: 1e-12,
            max_evaluations: 30,
        }
    }

    /// Search along `dir` from `state`, first trying `alpha0`, never beyond `alpha_max`.
    /// On success `state` holds the accepted point and the step is returned.
    /// `x_trial` and `g_trial` are scratch buffers of the problem's dimension.
    #[allow(clippy::too_many_arguments)]
    pub fn search(
        &self,
        problem: &mut dyn Objective,
        state: &mut MinState,
        dir: &[f64],
        alpha0: f64,
        alpha_max: f64,
        x_trial: &mut Vec<f64>,
        g_trial: &mut Vec<f64>,
    ) -> Result<f64, LineSearchFailure> {
        let n = state.x.len();
        x_trial.resize(n, 0.0);
        g_trial.resize(n, 0.0);
        let phi0 = state.energy;
        let dphi0 = dot(&state.grad, dir);
        if !(dphi0 < 0.0) {
            return Err(LineSearchFailure::NotDescent);
        }
        let slack = self.energy_roundoff * phi0.abs().max(1.0);
        // The low end (descending) and, once found, the high end.
        let mut lo: Trial = (0.0, phi0, dphi0);
        let mut hi: Option<Trial> = None;
        let mut alpha = alpha0.min(alpha_max);
        for _ in 0..self.max_evaluations {
            for k in 0..n {
                x_trial[k] = state.x[k] + alpha * dir[k];
            }
            let phi = state.eval(problem, x_trial, g_trial);
            let dphi = dot(g_trial, dir);
            if !phi.is_finite() || !dphi.is_finite() {
                hi = Some((alpha, f64::INFINITY, f64::INFINITY));
                alpha = lo.0 + 0.25 * (alpha - lo.0);
                continue;
            }
            let armijo = phi <= phi0 + self.c1 * alpha * dphi0
                || (phi <= phi0 + slack && dphi <= (2.0 * self.c1 - 1.0) * dphi0);
            if armijo && dphi.abs() <= self.c2 * dphi0.abs() {
                accept(state, x_trial, g_trial, phi);
                return Ok(alpha);
            }
            if !armijo || dphi >= 0.0 {
                hi = Some((alpha, phi, dphi));
            } else {
                lo = (alpha, phi, dphi);
            }
            alpha = match next_step(lo, hi, alpha_max) {
                Next::Try(alpha) => alpha,
                Next::TakeLargest => {
                    // Still steeply descending at the largest allowed step: take it.
                    accept(state, x_trial, g_trial, phi);
                    return Ok(lo.0);
                }
                Next::Collapsed => return Err(LineSearchFailure::NoProgress),
            };
        }
        if lo.0 > 0.0 {
            // Accept the best descending point found rather than nothing.
            for k in 0..n {
                x_trial[k] = state.x[k] + lo.0 * dir[k];
            }
            let phi = state.eval(problem, x_trial, g_trial);
            accept(state, x_trial, g_trial, phi);
            return Ok(lo.0);
        }
        Err(LineSearchFailure::NoProgress)
    }
}

/// A point on the line: (alpha, phi, dphi).
type Trial = (f64, f64, f64);

/// What the search does after a trial that was not accepted.
enum Next {
    /// Evaluate at this step.
    Try(f64),
    /// No high end yet and the low end is already the largest step allowed.
    TakeLargest,
    /// The bracket has shrunk to round-off.
    Collapsed,
}

/// The next step: expand while no high end is known, else a secant step on the derivative
/// inside the bracket, kept a twentieth of its width from either end.
fn next_step(lo: Trial, hi: Option<Trial>, alpha_max: f64) -> Next {
    let Some((ah, _, dh)) = hi else {
        if lo.0 >= alpha_max {
            return Next::TakeLargest;
        }
        return Next::Try((lo.0 * 3.0).min(alpha_max));
    };
    let width = ah - lo.0;
    if width <= 1e-14 * ah.abs().max(1e-300) {
        return Next::Collapsed;
    }
    let trial = if dh.is_finite() && dh > lo.2 {
        lo.0 - lo.2 * width / (dh - lo.2)
    } else {
        lo.0 + 0.5 * width
    };
    Next::Try(trial.clamp(lo.0 + 0.05 * width, ah - 0.05 * width))
}

/// Make the trial point the state.
fn accept(state: &mut MinState, x_trial: &mut Vec<f64>, g_trial: &mut Vec<f64>, phi: f64) {
    std::mem::swap(&mut state.x, x_trial);
    std::mem::swap(&mut state.grad, g_trial);
    state.energy = phi;
}

/// Largest step along `dir` that moves no atom (3-block) farther than `max_step`.
pub(crate) fn alpha_limit(dir: &[f64], max_step: f64) -> f64 {
    let dmax = super::max_block_norm(dir);
    if dmax > 0.0 {
        max_step / dmax
    } else {
        f64::INFINITY
    }
}
