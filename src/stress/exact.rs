//! The exact CG-PR stress service: Cauchy–Born guess, fixed-cell relaxation, P.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::{PointState, Provenance, StressError, StressResult, StressService};
use crate::atomistic::minimise::{MinimiseSettings, MinimiserKind, StaleNewton, StopReason};
use crate::atomistic::relax::relax_fixed_cell;
use crate::atomistic::system::{DEFAULT_SKIN, first_piola_kirchhoff};
use crate::atomistic::{LennardJones, PairPotential, Request, Workspace};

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
    pub guess: Guess,
    /// Largest change of any component of F relaxed in one go; a larger request is relaxed
    /// along the straight path from the last F in equal substeps no larger than this, as a
    /// quasi-static path would be (0: never substep). FE steps change F by ~1e-4.
    pub max_increment: f64,
    /// `newton` only: refactorise the Hessian when a step contracts the gradient norm by
    /// less than this factor (the kept factor has gone stale). Higher: fewer factorisations
    /// (≈ 20 force evaluations' worth each), more steps on a stale factor.
    pub refactor_contraction: f64,
    /// Estimate the lowest vibrational eigenvalue of each relaxed cell (`newton` only; set by
    /// a cache that looks ahead for instabilities, not a scene key).
    #[serde(skip)]
    pub lowest_mode: bool,
    /// Most force evaluations of a warm-started estimate, each followed by one update of the
    /// mode kept for the next estimate (0: iterate to convergence, at most
    /// [`MODE_ITERATIONS`] updates, as by default). Set by the cache
    /// (`cache.lookahead_evaluations`).
    #[serde(skip)]
    pub lowest_mode_evaluations: usize,
}

/// Below this det F a cell is too compressed to mean anything (atoms overlap): the request is
/// refused rather than relaxed into overflow.
pub const MIN_DET_F: f64 = 0.2;

impl Default for ServiceSettings {
    fn default() -> Self {
        Self {
            minimiser: MinimiserKind::Lbfgs,
            minimise: MinimiseSettings::default(),
            on_nonconvergence: NonConvergencePolicy::default(),
            plastic_displacement: 0.1,
            guess: Guess::CauchyBorn,
            max_increment: 0.02,
            refactor_contraction: StaleNewton::DEFAULT_CONTRACTION,
            lowest_mode: false,
            lowest_mode_evaluations: 0,
        }
    }
}

/// Exact relaxation of every request.
#[derive(Debug, Clone)]
pub struct ExactService {
    pub potential: LennardJones,
    pub settings: ServiceSettings,
}

impl ExactService {
    pub fn new(potential: LennardJones, settings: ServiceSettings) -> Self {
        Self {
            potential,
            settings,
        }
    }
}

impl StressService for ExactService {
    fn evaluate(
        &self,
        state: &mut PointState,
        f: &Matrix3<f64>,
    ) -> Result<StressResult, StressError> {
        let point = state.point;
        let det = super::checked_determinant(point, f)?;
        if det < MIN_DET_F {
            return Err(StressError::Degenerate { point, det });
        }
        if state.scaled.iter().flatten().any(|x| !x.is_finite())
            || state.last_f.iter().any(|x| !x.is_finite())
        {
            return Err(StressError::CorruptState { point });
        }
        let jump = (f - state.last_f).abs().max();
        let max = self.settings.max_increment;
        if max > 0.0 && jump > max {
            // Substeps along the straight path; the last one is the request itself.
            let n = (jump / max).ceil() as usize;
            let start = state.last_f;
            let mut evaluations = 0;
            let mut seconds = 0.0;
            let mut plastic = false;
            for k in 1..n {
                let fk = start + (f - start) * (k as f64 / n as f64);
                let r = self.relax(state, &fk)?;
                evaluations += r.relax.evaluations;
                seconds += r.seconds;
                plastic |= r.plastic_event;
            }
            let mut r = self.relax(state, f)?;
            r.relax.evaluations += evaluations;
            r.seconds += seconds;
            r.plastic_event |= plastic;
            state.counters.substeps += n as u64 - 1;
            return Ok(r);
        }
        self.relax(state, f)
    }
}

impl ExactService {
    /// One relaxation at `f` from the point's last state (inputs already checked).
    fn relax(&self, state: &mut PointState, f: &Matrix3<f64>) -> Result<StressResult, StressError> {
        let started = std::time::Instant::now();
        let point = state.point;
        let det = f.determinant();
        let mut system = state
            .system_at(f)
            .ok_or(StressError::Inverted { point, det })?;
        if self.settings.guess == Guess::Extrapolate {
            extrapolate(state, f, &mut system);
        }
        let guess = system.positions.clone();
        let cutoff = self.potential.cutoff();
        let mut ws = match state.kept_list.0.take() {
            Some(ws) if ws.list.cutoff() == cutoff => ws,
            _ => Box::new(Workspace::new(cutoff, DEFAULT_SKIN)),
        };
        let s = &self.settings;
        let mut report = if s.minimiser == MinimiserKind::Newton {
            let mut m = StaleNewton::with_factor(state.preconditioner.take());
            m.contraction = s.refactor_contraction;
            let r = relax_fixed_cell(&self.potential, &mut system, &mut ws, &mut m, &s.minimise);
            state.counters.factorisations += m.factorisations as u64;
            state.counters.failed_factorisations += m.failed_factorisations as u64;
            state.preconditioner = m.into_factor();
            r
        } else {
            let mut m = s.minimiser.build();
            relax_fixed_cell(
                &self.potential,
                &mut system,
                &mut ws,
                m.as_mut(),
                &s.minimise,
            )
        };
        let mut evaluations = report.evaluations;
        if !report.stop.is_converged()
            && report.stop != StopReason::NonFinite
            && s.on_nonconvergence == NonConvergencePolicy::RetryThenFail
        {
            state.counters.retries += 1;
            let mut fire = MinimiserKind::Fire.build();
            let budget = MinimiseSettings {
                max_iterations: 4 * s.minimise.max_iterations,
                max_evaluations: 4 * s.minimise.max_evaluations,
                ..s.minimise
            };
            let second = relax_fixed_cell(
                &self.potential,
                &mut system,
                &mut ws,
                fire.as_mut(),
                &budget,
            );
            evaluations += second.evaluations;
            report = crate::atomistic::minimise::MinimiseReport {
                initial_energy: report.initial_energy,
                iterations: report.iterations + second.iterations,
                evaluations,
                ..second
            };
        }
        state.counters.evaluations += 1;
        state.counters.force_evaluations += evaluations as u64;
        if report.stop == StopReason::NonFinite {
            return Err(StressError::NonFinite { point });
        }
        if !report.stop.is_converged() {
            if s.on_nonconvergence == NonConvergencePolicy::Accept {
                state.counters.unconverged += 1;
            } else {
                return Err(StressError::NotConverged {
                    point,
                    stop: report.stop,
                    evaluations,
                    max_force: report.max_force,
                    ftol: s.minimise.ftol,
                });
            }
        }
        let mut forces = vec![[0.0; 3]; system.len()];
        let ev = ws.evaluate_system(&self.potential, &system, &mut forces, Request::ALL);
        let sigma = ev.cauchy_stress(&system.cell);
        let p = first_piola_kirchhoff(&sigma, f).ok_or(StressError::Inverted { point, det })?;
        if p.iter().any(|v| !v.is_finite()) {
            return Err(StressError::NonFinite { point });
        }
        let max_disp = system
            .positions
            .iter()
            .zip(&guess)
            .map(|(a, b)| (Vector3::from(*a) - Vector3::from(*b)).norm())
            .fold(0.0, f64::max);
        let n = system.len() as f64;
        let plastic = max_disp > s.plastic_displacement;
        if plastic {
            state.counters.plastic_events += 1;
        }
        // The eigenvalue estimate, unless the caller left it out for this relaxation (never
        // at a plastic event: a new basin needs its first estimate); its force evaluations
        // are counted as the relaxation's work.
        let wanted = !state.skip_lowest_mode || plastic;
        let (lowest_eigenvalue, mode_evaluations) = match &state.preconditioner {
            Some(factor) if s.lowest_mode && wanted && s.minimiser == MinimiserKind::Newton => {
                let (lambda, mode, mode_evaluations) = lowest_mode(
                    &self.potential,
                    &system,
                    &mut ws,
                    &forces,
                    factor,
                    state.lowest_mode.take(),
                    s.lowest_mode_evaluations,
                );
                state.lowest_mode = Some(mode);
                state.counters.force_evaluations += mode_evaluations;
                (Some(lambda), mode_evaluations)
            }
            _ => (None, 0),
        };
        state.kept_list.0 = Some(ws);
        // store the new history: scaled positions (and the previous ones), not wrapped: an
        // atom that crosses a face keeps continuous coordinates, so the next relaxation starts
        // where the kept neighbour list expects it (a wrapped atom jumps by a box vector and
        // forces a rebuild: 15 % of a cached run's time went to those)
        if self.settings.guess == Guess::Extrapolate {
            state.previous = (!plastic).then(|| (state.last_f, state.scaled.clone()));
        }
        let h_inv = system.cell.inverse();
        for (sc, r) in state.scaled.iter_mut().zip(&system.positions) {
            let v = h_inv * Vector3::from(*r);
            *sc = [v.x, v.y, v.z];
        }
        state.last_f = *f;
        state.last_p = p;
        state.energy_per_atom = ev.energy / n;
        Ok(StressResult {
            p,
            sigma,
            energy_per_atom: ev.energy / n,
            provenance: Provenance::Relaxed,
            relax: crate::atomistic::minimise::MinimiseReport {
                evaluations: report.evaluations + mode_evaluations as usize,
                ..report
            },
            plastic_event: plastic,
            max_nonaffine_displacement: max_disp,
            relaxation_energy_per_atom: (report.initial_energy - report.final_energy) / n,
            lowest_eigenvalue,
            seconds: started.elapsed().as_secs_f64(),
        })
    }
}

/// Most preconditioned inverse iterations (PINVIT) of the lowest-mode estimate per
/// relaxation, warm-started from the point's last mode; each is one Hessian product (one
/// force evaluation) and one solve.
const MODE_ITERATIONS: usize = 3;

/// A warm-started estimate stops as soon as an iteration moves the Rayleigh quotient by less
/// than this fraction of it: between a point's relaxations the mode changes little, and near
/// an instability, where the estimate matters (ρ → 0), the relative test keeps iterating.
const MODE_RTOL: f64 = 1e-3;

/// The same from a cold start (a point's first estimate).
const MODE_ITERATIONS_COLD: usize = 30;

/// Displacement (reduced length) of the finite difference that applies the Hessian.
const MODE_PROBE: f64 = 1e-5;

/// The lowest eigenvalue of the relaxed cell's Hessian (translations excluded) and its mode,
/// by preconditioned inverse iteration, `x ← x − P⁻¹·(H·x − ρ·x)` with ρ the Rayleigh
/// quotient: `P` is the kept `newton` factor (a Hessian of some recent state along the path,
/// so plain inverse iteration with it would find that state's mode), `H·x` a finite
/// difference of the forces at the relaxed positions. Near a saddle-node instability this
/// eigenvalue falls to zero as √(γc − γ) (Maloney & Lemaître), so its square, extrapolated
/// along the path, says how far the basin reaches. `forces` are those at the relaxed
/// positions. Also returns the force evaluations it made (counted in the point's work).
/// With `budget > 0` a warm start makes at most `budget` evaluations and updates the mode
/// after each, the last update only for the next estimate: the iteration is spread along the
/// path, and ρ is the Rayleigh quotient of a mode one update old (an upper bound on λ).
fn lowest_mode(
    potential: &LennardJones,
    system: &crate::atomistic::System,
    ws: &mut Workspace,
    forces: &[[f64; 3]],
    factor: &crate::atomistic::minimise::HessianFactor,
    start: Option<Vec<f64>>,
    budget: usize,
) -> (f64, Vec<f64>, u64) {
    let n = system.len();
    let untranslate = |x: &mut [f64]| {
        for p in 0..3 {
            let mean = x.iter().skip(p).step_by(3).sum::<f64>() / n as f64;
            x.iter_mut().skip(p).step_by(3).for_each(|v| *v -= mean);
        }
        let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm > 0.0 {
            x.iter_mut().for_each(|v| *v /= norm);
        }
    };
    let (mut iterations, mut warm) = (MODE_ITERATIONS, true);
    let mut x = match start {
        Some(v) if v.len() == 3 * n => v,
        // A fixed, deterministic start with a component along every mode, turned towards the
        // factor's lowest modes.
        _ => {
            let mut v: Vec<f64> = (0..3 * n)
                .map(|i| ((i * 7919 + 13) % 1009) as f64 / 1009.0 - 0.5)
                .collect();
            for _ in 0..3 {
                untranslate(&mut v);
                factor.0.solve_in_place(&mut v);
            }
            (iterations, warm) = (MODE_ITERATIONS_COLD, false);
            v
        }
    };
    untranslate(&mut x);
    let mut probe = system.clone();
    let mut shifted = vec![[0.0; 3]; n];
    let mut hx = vec![0.0; 3 * n];
    let mut r = vec![0.0; 3 * n];
    let (mut rho, mut evaluations) = (0.0, 0);
    for it in 0..=iterations {
        // H·x ≈ −(f(r + ε·x) − f(r))/ε
        for ((p, r), d) in probe
            .positions
            .iter_mut()
            .zip(&system.positions)
            .zip(x.chunks_exact(3))
        {
            for k in 0..3 {
                p[k] = r[k] + MODE_PROBE * d[k];
            }
        }
        ws.evaluate_system(potential, &probe, &mut shifted, Request::ENERGY_FORCES);
        for ((h, a), b) in hx.chunks_exact_mut(3).zip(&shifted).zip(forces) {
            for k in 0..3 {
                h[k] = -(a[k] - b[k]) / MODE_PROBE;
            }
        }
        evaluations += 1;
        let previous = rho;
        rho = x.iter().zip(&hx).map(|(a, b)| a * b).sum();
        let converged = warm && it > 0 && (rho - previous).abs() <= MODE_RTOL * rho.abs();
        let spread = warm && budget > 0;
        if !spread && (it == iterations || converged) {
            break;
        }
        r.iter_mut()
            .zip(hx.iter().zip(&x))
            .for_each(|(w, (h, v))| *w = h - rho * v);
        factor.0.solve_in_place(&mut r);
        x.iter_mut().zip(&r).for_each(|(v, w)| *v -= w);
        untranslate(&mut x);
        if spread && (it + 1 >= budget || converged) {
            break;
        }
    }
    (rho, x, evaluations)
}

/// Moves the Cauchy–Born guess along the previous step's non-affine motion.
fn extrapolate(state: &PointState, f: &Matrix3<f64>, system: &mut crate::atomistic::System) {
    let Some((f0, s0)) = &state.previous else {
        return;
    };
    let d1 = state.last_f - f0;
    let n1 = d1.norm_squared();
    if !(n1 > 0.0) {
        return;
    }
    let alpha = ((f - state.last_f).dot(&d1) / n1).clamp(0.0, 2.0);
    if alpha == 0.0 {
        return;
    }
    let h = *system.cell.matrix();
    for ((r, s1), s0) in system.positions.iter_mut().zip(&state.scaled).zip(s0) {
        let mut ds = Vector3::new(s1[0] - s0[0], s1[1] - s0[1], s1[2] - s0[2]);
        ds.iter_mut().for_each(|x| *x -= x.round());
        let dr = h * (alpha * ds);
        r[0] += dr.x;
        r[1] += dr.y;
        r[2] += dr.z;
    }
}
