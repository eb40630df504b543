//! FIRE 2.0 (Guénolé, Nöhring, Vaid, Houllé, Xie, Prakash & Bitzek, Comput. Mater. Sci.
//! 175, 109584, 2020): damped dynamics with semi-implicit Euler integration, an initial delay,
//! and a half step back after an uphill move. Unit masses, one force evaluation per iteration.

use super::{MinState, MinimiseSettings, Minimiser, Objective, StopReason, dot, max_block_norm};

/// FIRE 2.0 parameters (defaults from the paper, time step in reduced units).
#[derive(Debug, Clone)]
pub struct Fire {
    pub dt_start: f64,
    pub dt_max: f64,
    pub dt_min: f64,
    pub n_delay: usize,
    pub f_inc: f64,
    pub f_dec: f64,
    pub alpha_start: f64,
    pub f_alpha: f64,
    pub max_uphill: usize,
    /// Step back half of `dt·v` after an uphill move, as FIRE did before it stepped back half
    /// the move it made: only the library's quench sets it, so that the default library's
    /// glasses stay those every figure was measured on (src/rs_cell/quench.rs).
    pub legacy_back_step: bool,
    dt: f64,
    alpha: f64,
    n_pos: usize,
    n_neg: usize,
    iter: usize,
    /// The time step the last move was made with (below `dt` where `max_step` capped it).
    last_step: f64,
    v: Vec<f64>,
    x_new: Vec<f64>,
    g_new: Vec<f64>,
}

impl Default for Fire {
    fn default() -> Self {
        Self {
            dt_start: 0.005,
            dt_max: 0.05,
            dt_min: 0.0001,
            n_delay: 5,
            f_inc: 1.1,
            f_dec: 0.5,
            alpha_start: 0.25,
            f_alpha: 0.99,
            max_uphill: 2000,
            legacy_back_step: false,
            dt: 0.005,
            alpha: 0.25,
            n_pos: 0,
            n_neg: 0,
            iter: 0,
            last_step: 0.0,
            v: Vec::new(),
            x_new: Vec::new(),
            g_new: Vec::new(),
        }
    }
}

impl Minimiser for Fire {
    fn name(&self) -> &'static str {
        "fire"
    }

    fn reset(&mut self, state: &MinState) {
        self.dt = self.dt_start;
        self.alpha = self.alpha_start;
        self.n_pos = 0;
        self.n_neg = 0;
        self.iter = 0;
        self.last_step = 0.0;
        self.v = vec![0.0; state.x.len()];
    }

    fn iterate(
        &mut self,
        problem: &mut dyn Objective,
        state: &mut MinState,
        settings: &MinimiseSettings,
    ) -> Result<(), StopReason> {
        self.iter += 1;
        // force = −gradient; P = F·v
        let power = -dot(&state.grad, &self.v);
        if power > 0.0 {
            self.n_pos += 1;
            self.n_neg = 0;
            if self.n_pos > self.n_delay {
                self.dt = (self.dt * self.f_inc).min(self.dt_max);
                self.alpha *= self.f_alpha;
            }
        } else {
            self.n_pos = 0;
            self.n_neg += 1;
            if self.n_neg > self.max_uphill {
                return Err(StopReason::TooManyUphillSteps);
            }
            if self.iter > self.n_delay {
                self.dt = (self.dt * self.f_dec).max(self.dt_min);
                self.alpha = self.alpha_start;
            }
            // half of the last move back, then stop (half of the step it was made with: at
            // large forces `v` is far above what `max_step` let the atoms move)
            let half = 0.5
                * if self.legacy_back_step {
                    self.dt
                } else {
                    self.last_step
                };
            state
                .x
                .iter_mut()
                .zip(&self.v)
                .for_each(|(x, v)| *x -= half * v);
            self.v.iter_mut().for_each(|v| *v = 0.0);
        }
        // semi-implicit Euler: v += dt F, mix, x += dt v
        let dt = self.dt;
        self.v
            .iter_mut()
            .zip(&state.grad)
            .for_each(|(v, g)| *v -= dt * g);
        let v_norm = dot(&self.v, &self.v).sqrt();
        let f_norm = dot(&state.grad, &state.grad).sqrt();
        if f_norm > 0.0 && power > 0.0 {
            let a = self.alpha;
            let scale = a * v_norm / f_norm;
            self.v
                .iter_mut()
                .zip(&state.grad)
                .for_each(|(v, g)| *v = (1.0 - a) * *v - scale * g);
        }
        let mut step = dt;
        let vmax = max_block_norm(&self.v);
        if vmax * step > settings.max_step {
            step = settings.max_step / vmax;
        }
        self.last_step = step;
        self.x_new.clear();
        self.x_new
            .extend(state.x.iter().zip(&self.v).map(|(x, v)| x + step * v));
        self.g_new.resize(state.x.len(), 0.0);
        let mut g_new = std::mem::take(&mut self.g_new);
        let x_new = std::mem::take(&mut self.x_new);
        let e = state.eval(problem, &x_new, &mut g_new);
        self.x_new = std::mem::replace(&mut state.x, x_new);
        self.g_new = std::mem::replace(&mut state.grad, g_new);
        state.energy = e;
        if !e.is_finite() {
            return Err(StopReason::NonFinite);
        }
        Ok(())
    }
}
