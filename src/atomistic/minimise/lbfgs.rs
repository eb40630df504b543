//! Limited-memory BFGS (Nocedal 1980) with the strong-Wolfe line search and a per-atom
//! step cap, so that a long quasi-Newton step cannot throw the cell into another basin.

use std::collections::VecDeque;

use super::factor::LowerFactor;
use super::line_search::{LineSearch, LineSearchFailure, alpha_limit};
use super::{MinState, MinimiseSettings, Minimiser, Objective, StopReason, dot};

/// L-BFGS with `memory` correction pairs.
#[derive(Debug, Clone)]
pub struct Lbfgs {
    pub memory: usize,
    pub line_search: LineSearch,
    pairs: VecDeque<(Vec<f64>, Vec<f64>, f64)>, // (s, y, 1/(y·s))
    dir: Vec<f64>,
    x_old: Vec<f64>,
    g_old: Vec<f64>,
    x_trial: Vec<f64>,
    g_trial: Vec<f64>,
    alpha_buf: Vec<f64>,
}

impl Default for Lbfgs {
    fn default() -> Self {
        Self {
            memory: 8,
            line_search: LineSearch::with_curvature(0.9),
            pairs: VecDeque::new(),
            dir: Vec::new(),
            x_old: Vec::new(),
            g_old: Vec::new(),
            x_trial: Vec::new(),
            g_trial: Vec::new(),
            alpha_buf: Vec::new(),
        }
    }
}

impl Lbfgs {
    /// `dir = −H·g` by the two-loop recursion, with the scaled identity as `H₀`.
    fn compute_direction(&mut self, g: &[f64]) {
        self.direction_with(g, None);
    }

    /// `dir = −H·g` by the two-loop recursion. With a preconditioner, `H₀` is its inverse
    /// (a Hessian factor's solve); without one, the scaled identity `(s·y / y·y)·I`.
    pub(super) fn direction_with(&mut self, g: &[f64], preconditioner: Option<&LowerFactor>) {
        self.dir.clear();
        self.dir.extend(g.iter().map(|v| -v));
        let m = self.pairs.len();
        self.alpha_buf.resize(m, 0.0);
        for (k, (s, y, rho)) in self.pairs.iter().enumerate().rev() {
            let a = rho * dot(s, &self.dir);
            self.alpha_buf[k] = a;
            self.dir.iter_mut().zip(y).for_each(|(d, yi)| *d -= a * yi);
        }
        if let Some(factor) = preconditioner {
            factor.solve_in_place(&mut self.dir);
        } else if let Some((s, y, _)) = self.pairs.back() {
            let gamma = dot(s, y) / dot(y, y);
            self.dir.iter_mut().for_each(|d| *d *= gamma);
        } else {
            // No curvature yet: first step moves the fastest atom by 0.01 sigma.
            let scale = alpha_limit(g, 0.01);
            if scale.is_finite() {
                self.dir.iter_mut().for_each(|d| *d *= scale);
            }
        }
        for (k, (s, y, rho)) in self.pairs.iter().enumerate() {
            let b = rho * dot(y, &self.dir);
            let a = self.alpha_buf[k];
            self.dir
                .iter_mut()
                .zip(s)
                .for_each(|(d, si)| *d += (a - b) * si);
        }
    }

    /// The last direction computed.
    pub(super) fn direction(&self) -> &[f64] {
        &self.dir
    }

    /// Whether any correction pair is held.
    pub(super) fn has_pairs(&self) -> bool {
        !self.pairs.is_empty()
    }

    /// Forget the correction pairs.
    pub(super) fn clear_pairs(&mut self) {
        self.pairs.clear();
    }

    /// Remember the start of a step (before the line search moves `state`).
    pub(super) fn mark(&mut self, state: &MinState) {
        self.x_old.clone_from(&state.x);
        self.g_old.clone_from(&state.grad);
    }

    /// Add the pair of the step from the last [`Lbfgs::mark`] to `state`, if its curvature
    /// `s·y` is positive (it always is after a strong-Wolfe step on a smooth function).
    pub(super) fn record_pair(&mut self, state: &MinState) {
        if self.memory == 0 {
            return;
        }
        let (mut s, mut y) = if self.pairs.len() == self.memory {
            let (s, y, _) = self.pairs.pop_front().unwrap();
            (s, y)
        } else {
            (vec![0.0; state.x.len()], vec![0.0; state.x.len()])
        };
        for k in 0..state.x.len() {
            s[k] = state.x[k] - self.x_old[k];
            y[k] = state.grad[k] - self.g_old[k];
        }
        let sy = dot(&s, &y);
        if sy > 1e-16 * dot(&y, &y).sqrt() * dot(&s, &s).sqrt() && sy > 0.0 {
            self.pairs.push_back((s, y, 1.0 / sy));
        }
    }
}

impl Minimiser for Lbfgs {
    fn name(&self) -> &'static str {
        "lbfgs"
    }

    fn reset(&mut self, _state: &MinState) {
        self.pairs.clear();
    }

    fn iterate(
        &mut self,
        problem: &mut dyn Objective,
        state: &mut MinState,
        settings: &MinimiseSettings,
    ) -> Result<(), StopReason> {
        let g = std::mem::take(&mut state.grad);
        self.compute_direction(&g);
        state.grad = g;
        if dot(&self.dir, &state.grad) >= 0.0 {
            self.pairs.clear();
            self.compute_direction(&state.grad.clone());
        }
        self.mark(state);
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
            Err(_) if !self.pairs.is_empty() => {
                // Drop the curvature history and let the next iteration restart.
                self.pairs.clear();
                return Ok(());
            }
            Err(_) => return Err(StopReason::LineSearchFailed),
        }
        self.record_pair(state);
        Ok(())
    }
}
