//! Polak–Ribière (PR+) nonlinear conjugate gradient with a strong-Wolfe line search — the
//! minimiser named by the paper (and LAMMPS's default `min_style cg`).

use super::line_search::{LineSearch, alpha_limit};
use super::{MinState, MinimiseSettings, Minimiser, Objective, StopReason, dot};

/// PR+ conjugate gradient.
#[derive(Debug, Clone)]
pub struct ConjugateGradient {
    pub line_search: LineSearch,
    /// Restart along the steepest descent every this many iterations (0: never).
    pub restart_every: usize,
    dir: Vec<f64>,
    g_prev: Vec<f64>,
    x_trial: Vec<f64>,
    g_trial: Vec<f64>,
    last_alpha: f64,
    last_slope: f64,
    since_restart: usize,
}

impl Default for ConjugateGradient {
    fn default() -> Self {
        Self {
            line_search: LineSearch::with_curvature(0.2),
            restart_every: 0,
            dir: Vec::new(),
            g_prev: Vec::new(),
            x_trial: Vec::new(),
            g_trial: Vec::new(),
            last_alpha: 0.0,
            last_slope: 0.0,
            since_restart: 0,
        }
    }
}

impl Minimiser for ConjugateGradient {
    fn name(&self) -> &'static str {
        "cg"
    }

    fn reset(&mut self, state: &MinState) {
        self.dir = state.grad.iter().map(|g| -g).collect();
        self.g_prev = state.grad.clone();
        self.last_alpha = 0.0;
        self.since_restart = 0;
    }

    fn iterate(
        &mut self,
        problem: &mut dyn Objective,
        state: &mut MinState,
        settings: &MinimiseSettings,
    ) -> Result<(), StopReason> {
        let slope = dot(&state.grad, &self.dir);
        let alpha_max = alpha_limit(&self.dir, settings.max_step);
        let alpha0 = if self.last_alpha > 0.0 {
            // Nocedal & Wright (3.60): the first-order change matches the last step's.
            self.last_alpha * self.last_slope / slope
        } else {
            // First step: move the fastest atom by 0.01 sigma.
            alpha_limit(&self.dir, 0.01)
        };
        self.g_prev.copy_from_slice(&state.grad);
        let alpha = match self.line_search.search(
            problem,
            state,
            &self.dir,
            alpha0,
            alpha_max,
            &mut self.x_trial,
            &mut self.g_trial,
        ) {
            Ok(a) => a,
            Err(_) if self.since_restart > 0 => {
                // Retry once along the steepest descent.
                self.dir
                    .iter_mut()
                    .zip(&state.grad)
                    .for_each(|(d, g)| *d = -g);
                self.since_restart = 0;
                self.last_alpha = 0.0;
                return Ok(());
            }
            Err(super::LineSearchFailure::NonFinite) => return Err(StopReason::NonFinite),
            Err(_) => return Err(StopReason::LineSearchFailed),
        };
        self.last_alpha = alpha;
        // PR+ update
        let gg_prev = dot(&self.g_prev, &self.g_prev);
        let mut num = 0.0;
        for (g, gp) in state.grad.iter().zip(&self.g_prev) {
            num += g * (g - gp);
        }
        let mut beta = (num / gg_prev).max(0.0);
        self.since_restart += 1;
        if self.restart_every > 0 && self.since_restart >= self.restart_every {
            beta = 0.0;
        }
        for (d, g) in self.dir.iter_mut().zip(&state.grad) {
            *d = -g + beta * *d;
        }
        if beta == 0.0 || dot(&state.grad, &self.dir) >= 0.0 {
            self.dir
                .iter_mut()
                .zip(&state.grad)
                .for_each(|(d, g)| *d = -g);
            self.since_restart = 0;
        }
        self.last_slope = slope;
        Ok(())
    }
}
