//! The exact CG-PR stress service: Cauchy–Born guess, fixed-cell relaxation, P.
//!
//! One relaxation runs in four stages, each a method of [`ExactService`]: the guess (the
//! last relaxed scaled positions mapped by the new cell, paper eq. 7, optionally carried
//! along the last step's non-affine motion), the minimisation at fixed cell (eq. 8–9) with
//! the non-convergence policy, the stress of the relaxed cell (eq. 11) and the point's new
//! history. Large increments of F are relaxed in substeps along the straight path.
//!
//! To add a minimiser, add it to [`MinimiserKind`] (atomistic/minimise/mod.rs); one that
//! keeps state between a point's relaxations, as `newton` keeps its Hessian factor, keeps it
//! in the point's [`RelaxSlot`] and is set up in [`ExactService::minimise`].

mod mode;
pub mod pool;
mod settings;
pub mod slot;

use nalgebra::{Matrix3, Vector3};

use super::check::{MAX_DET_F, MAX_SUBSTEPS, MIN_DET_F, StressError, checked_determinant};
use super::point::PointState;
use super::result::{EventSignals, Provenance, RelaxWork, StressResult};
use super::service::{StressService, each_point};
use crate::atomistic::elastic::relaxed_tangent_kept;
use crate::atomistic::minimise::{
    MinimiseReport, MinimiseSettings, MinimiserKind, StaleNewton, StopReason,
};
use crate::atomistic::relax::relax_fixed_cell;
use crate::atomistic::system::{DEFAULT_SKIN, first_piola_kirchhoff};
use crate::atomistic::{LennardJones, PairPotential, Request, System, Workspace};

pub use pool::{
    DEFAULT_FACTOR_MEMORY_MB, FACTOR_CHUNK, FactorPool, FactorTotals, kept_bytes_estimate,
};
pub use settings::{
    DEFAULT_PLASTIC_DISSIPATION, DEFAULT_PLASTIC_STRESS_DROP, Guess, NonConvergencePolicy,
    ServiceSettings,
};
pub use slot::{KeptList, RelaxSlot};

/// Whether a relaxation also estimates the relaxed cell's lowest vibrational eigenvalue
/// (`newton` only: the estimate is preconditioned by the kept Hessian factor). A caller asks
/// per evaluation; the service keeps no such setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LowestMode {
    /// No estimate.
    #[default]
    Off,
    /// Estimate it. A warm-started estimate makes at most `evaluations` force evaluations,
    /// each followed by one update of the mode kept for the next estimate (0: iterate to
    /// convergence, at most a few updates); a point's first estimate iterates up to 30 times.
    Estimate { evaluations: usize },
    /// As `Estimate`, but only where the relaxation finds a plastic event (a new basin needs
    /// its first estimate): the caller holds a recent estimate for the old one.
    OnPlasticEvent { evaluations: usize },
}

impl LowestMode {
    /// The evaluation budget, if an estimate is wanted after a relaxation that did (or did
    /// not) find a plastic event.
    fn budget(self, plastic: bool) -> Option<usize> {
        match self {
            Self::Off => None,
            Self::Estimate { evaluations } => Some(evaluations),
            Self::OnPlasticEvent { evaluations } => plastic.then_some(evaluations),
        }
    }
}

/// Exact relaxation of every request.
#[derive(Debug, Clone)]
pub struct ExactService {
    pub potential: LennardJones,
    pub settings: ServiceSettings,
    /// What the service keeps of its points between relaxations, and its budget.
    pool: FactorPool,
}

impl StressService for ExactService {
    fn evaluate_batch(
        &self,
        states: &mut [PointState],
        fs: &[Matrix3<f64>],
    ) -> Vec<Result<StressResult, StressError>> {
        if self.unlimited_room() {
            return each_point(self, states, fs);
        }
        assert_eq!(states.len(), fs.len(), "one F per point");
        let items: Vec<(usize, &mut PointState)> = states.iter_mut().enumerate().collect();
        self.relax_batch(items, |i, s| self.evaluate(s, &fs[i]))
            .into_iter()
            .map(|(_, r)| r)
            .collect()
    }

    fn evaluate(
        &self,
        state: &mut PointState,
        f: &Matrix3<f64>,
    ) -> Result<StressResult, StressError> {
        self.evaluate_with(state, f, LowestMode::Off)
    }
}

/// The relaxed cell's stress and energy.
struct Relaxed {
    p: Matrix3<f64>,
    sigma: Matrix3<f64>,
    energy_per_atom: f64,
    forces: Vec<[f64; 3]>,
}

impl ExactService {
    pub fn new(potential: LennardJones, settings: ServiceSettings) -> Self {
        Self {
            potential,
            settings,
            pool: FactorPool::new(settings.minimiser, settings.factor_memory_mb),
        }
    }

    /// The relaxed tangent `dP/dF` of `state` as last relaxed, at `f` (its last F), solved with
    /// its kept `newton` factor where it has one (atomistic/elastic.rs); none where the cell is
    /// not at a stable minimum.
    pub fn tangent(&self, state: &PointState, f: &Matrix3<f64>) -> Option<[[f64; 9]; 9]> {
        let system = state.system_at(f)?;
        let kept = state.slots.relax.factor.as_ref().map(|h| &*h.0);
        relaxed_tangent_kept(&self.potential, &system, f, kept)
            .ok()
            .map(|(t, _)| t.relaxed)
    }

    /// [`StressService::evaluate`], also estimating the lowest mode as `mode` asks.
    pub fn evaluate_with(
        &self,
        state: &mut PointState,
        f: &Matrix3<f64>,
        mode: LowestMode,
    ) -> Result<StressResult, StressError> {
        let point = state.point;
        let det = checked_determinant(point, f)?;
        if det < MIN_DET_F {
            return Err(StressError::Degenerate { point, det });
        }
        if det > MAX_DET_F {
            return Err(StressError::TornApart { point, det });
        }
        if state.scaled.iter().flatten().any(|x| !x.is_finite())
            || state.last_f.iter().any(|x| !x.is_finite())
        {
            return Err(StressError::CorruptState { point });
        }
        let jump = (f - state.last_f).abs().max();
        let max = self.settings.max_increment;
        if !(max > 0.0 && jump > max) {
            return self.relax(state, f, mode);
        }
        // Substeps along the straight path; the last one is the request itself.
        let substeps = (jump / max).ceil();
        if substeps > MAX_SUBSTEPS as f64 {
            return Err(StressError::IncrementTooLarge {
                point,
                jump,
                max,
                substeps,
            });
        }
        let n = substeps as usize;
        let start = state.last_f;
        let mut evaluations = 0;
        let mut seconds = 0.0;
        let mut work = RelaxWork::default();
        let mut plastic = false;
        for k in 1..n {
            let fk = start + (f - start) * (k as f64 / n as f64);
            let r = self.relax(state, &fk, mode)?;
            evaluations += r.relax.evaluations;
            seconds += r.seconds;
            work.add(&r.work);
            plastic |= r.plastic_event;
        }
        let mut r = self.relax(state, f, mode)?;
        r.relax.evaluations += evaluations;
        r.seconds += seconds;
        r.work.add(&work);
        r.plastic_event |= plastic;
        state.counters.substeps += n as u64 - 1;
        Ok(r)
    }

    /// One relaxation at `f` from the point's last state (inputs already checked).
    fn relax(
        &self,
        state: &mut PointState,
        f: &Matrix3<f64>,
        mode: LowestMode,
    ) -> Result<StressResult, StressError> {
        let point = state.point;
        if crate::stop::abandon_step() {
            return Err(StressError::Interrupted { point });
        }
        let started = std::time::Instant::now();
        let det = f.determinant();
        let mut system = state
            .system_at(f)
            .ok_or(StressError::Inverted { point, det })?;
        if self.settings.guess == Guess::Extrapolate {
            extrapolate(state, f, &mut system);
        }
        let guess = system.positions.clone();
        let mut ws = self.workspace(state);
        let builds = ws.list.builds();
        let before = state.counters;
        let (report, mut solves) = self.minimise(state, &mut system, &mut ws)?;
        let relaxed = self.stress_of(point, &system, &mut ws, f)?;
        let max_disp = largest_move(&system.positions, &guess);
        let (events, dissipation) = self.event_signals(state, f, &relaxed, max_disp);
        let plastic = events.any();
        state.counters.count_events(events);
        let (lowest_eigenvalue, mode_evaluations) = match mode.budget(plastic) {
            Some(budget) => {
                let (lambda, evaluations, mode_solves) =
                    self.estimate_mode(state, &system, &mut ws, &relaxed.forces, budget);
                solves += mode_solves;
                (lambda, evaluations)
            }
            None => (None, 0),
        };
        let after = state.counters;
        let work = RelaxWork {
            force_evaluations: after.force_evaluations - before.force_evaluations,
            solves,
            factorisations: after.factorisations - before.factorisations,
            failed_factorisations: after.failed_factorisations - before.failed_factorisations,
            list_builds: ws.list.builds() - builds,
        };
        self.keep_workspace(state, ws);
        self.store_history(state, &system, f, &relaxed, plastic);
        let n = system.len() as f64;
        Ok(StressResult {
            p: relaxed.p,
            sigma: relaxed.sigma,
            energy_per_atom: relaxed.energy_per_atom,
            provenance: Provenance::EXACT,
            relax: MinimiseReport {
                evaluations: report.evaluations + mode_evaluations as usize,
                ..report
            },
            plastic_event: plastic,
            events,
            dissipation_per_atom: dissipation,
            max_nonaffine_displacement: max_disp,
            relaxation_energy_per_atom: (report.initial_energy - report.final_energy) / n,
            lowest_eigenvalue,
            seconds: started.elapsed().as_secs_f64(),
            work,
        })
    }

    /// The point's kept neighbour list, or a new one.
    fn workspace(&self, state: &mut PointState) -> Box<Workspace> {
        let cutoff = self.potential.cutoff();
        match state.slots.relax.list.0.take() {
            Some(ws) if ws.list.cutoff() == cutoff => ws,
            _ => Box::new(Workspace::new(cutoff, DEFAULT_SKIN)),
        }
    }

    /// Keeps the list for the point's next relaxation: a rebuilt one relaxes bitwise the
    /// same, and a list is about 107 kB for 250 atoms. With `newton` the run's factor budget
    /// holds it with the factor. Otherwise nothing bounds the lists, so none is kept after a
    /// point's first relaxation: on a large mesh every point relaxes at the first step and
    /// most are then served by the cache, and the run drops the lists of served points.
    fn keep_workspace(&self, state: &mut PointState, ws: Box<Workspace>) {
        if self.settings.minimiser == MinimiserKind::Newton || state.counters.evaluations > 1 {
            state.slots.relax.list.0 = Some(ws);
        }
    }

    /// Minimises at fixed cell with the configured minimiser, applies the non-convergence
    /// policy and counts the work in the point's counters. Also returns the solves made with
    /// a kept factor.
    fn minimise(
        &self,
        state: &mut PointState,
        system: &mut System,
        ws: &mut Workspace,
    ) -> Result<(MinimiseReport, u64), StressError> {
        let s = &self.settings;
        let mut solves = 0;
        let mut report = match s.minimiser {
            // The one minimiser with state between relaxations: its factor lives in the slot.
            MinimiserKind::Newton => {
                let mut m = StaleNewton::with_factor(state.slots.relax.factor.take());
                m.contraction = s.refactor_contraction;
                let r = relax_fixed_cell(&self.potential, system, ws, &mut m, &s.minimise);
                state.counters.factorisations += m.factorisations as u64;
                state.counters.failed_factorisations += m.failed_factorisations as u64;
                solves = m.solves as u64;
                state.slots.relax.factor = m.into_factor();
                r
            }
            other => {
                let mut m = other.build();
                relax_fixed_cell(&self.potential, system, ws, m.as_mut(), &s.minimise)
            }
        };
        if !report.stop.is_converged()
            && !report.stop.is_broken()
            && s.on_nonconvergence == NonConvergencePolicy::RetryThenFail
        {
            state.counters.retries += 1;
            report = self.retry(system, ws, report);
        }
        state.counters.evaluations += 1;
        state.counters.force_evaluations += report.evaluations as u64;
        let point = state.point;
        match report.stop {
            StopReason::NonFinite => return Err(StressError::NonFinite { point }),
            StopReason::Runaway => return Err(StressError::Runaway { point }),
            StopReason::Abandoned => return Err(StressError::Interrupted { point }),
            _ => {}
        }
        if !report.stop.is_converged() {
            if s.on_nonconvergence != NonConvergencePolicy::Accept {
                return Err(StressError::NotConverged {
                    point,
                    stop: report.stop,
                    evaluations: report.evaluations,
                    max_force: report.max_force,
                    ftol: s.minimise.ftol,
                });
            }
            state.counters.unconverged += 1;
        }
        Ok((report, solves))
    }

    /// The second try of [`NonConvergencePolicy::RetryThenFail`]: FIRE from where the first
    /// stopped, with four times the budget; the report covers both.
    fn retry(
        &self,
        system: &mut System,
        ws: &mut Workspace,
        first: MinimiseReport,
    ) -> MinimiseReport {
        let s = &self.settings;
        let mut fire = MinimiserKind::Fire.build();
        let budget = MinimiseSettings {
            max_iterations: 4 * s.minimise.max_iterations,
            max_evaluations: 4 * s.minimise.max_evaluations,
            ..s.minimise
        };
        let second = relax_fixed_cell(&self.potential, system, ws, fire.as_mut(), &budget);
        MinimiseReport {
            initial_energy: first.initial_energy,
            iterations: first.iterations + second.iterations,
            evaluations: first.evaluations + second.evaluations,
            ..second
        }
    }

    /// P, σ and the energy of the relaxed cell at `f`, with its forces.
    fn stress_of(
        &self,
        point: usize,
        system: &System,
        ws: &mut Workspace,
        f: &Matrix3<f64>,
    ) -> Result<Relaxed, StressError> {
        let mut forces = vec![[0.0; 3]; system.len()];
        let ev = ws.evaluate_system(&self.potential, system, &mut forces, Request::ALL);
        let sigma = ev.cauchy_stress(&system.cell);
        let p = first_piola_kirchhoff(&sigma, f).ok_or(StressError::Inverted {
            point,
            det: f.determinant(),
        })?;
        if p.iter().any(|v| !v.is_finite()) {
            return Err(StressError::NonFinite { point });
        }
        Ok(Relaxed {
            p,
            sigma,
            energy_per_atom: ev.energy / system.len() as f64,
            forces,
        })
    }

    /// The lowest-mode estimate of the relaxed cell (with the kept `newton` factor only); its
    /// force evaluations are counted as the relaxation's work. Returns the estimate, its force
    /// evaluations and its solves with the factor.
    fn estimate_mode(
        &self,
        state: &mut PointState,
        system: &System,
        ws: &mut Workspace,
        forces: &[[f64; 3]],
        budget: usize,
    ) -> (Option<f64>, u64, u64) {
        let slot = &mut state.slots.relax;
        let Some(factor) = slot.factor.as_ref() else {
            return (None, 0, 0);
        };
        if self.settings.minimiser != MinimiserKind::Newton {
            return (None, 0, 0);
        }
        let (lambda, mode, evaluations, solves) = mode::lowest_mode(
            &self.potential,
            system,
            ws,
            forces,
            factor,
            slot.mode.take(),
            budget,
        );
        slot.mode = Some(mode);
        state.counters.force_evaluations += evaluations;
        (Some(lambda), evaluations, solves)
    }

    /// The point's new history: scaled positions (and the previous ones), F, P and energy.
    /// Positions are not wrapped: an atom that crosses a face keeps continuous coordinates,
    /// so the next relaxation starts where the kept neighbour list expects it (a wrapped atom
    /// jumps by a box vector and forces a rebuild: 15 % of a cached run's time went to those).
    /// Which criteria mark the relaxation at `f` from `state`'s last one as a plastic
    /// event, and the step's dissipation per atom: `½(P₀ + P₁):(F₁ − F₀)·Ω₀/N − (e₁ − e₀)`.
    fn event_signals(
        &self,
        state: &PointState,
        f: &Matrix3<f64>,
        relaxed: &Relaxed,
        max_disp: f64,
    ) -> (EventSignals, f64) {
        let s = &self.settings;
        let df = f - state.last_f;
        let atoms = state.scaled.len() as f64;
        let work = 0.5 * (state.last_p + relaxed.p).dot(&df) * state.reference_volume().abs();
        let dissipation = work / atoms - (relaxed.energy_per_atom - state.energy_per_atom);
        let step = df.norm();
        let fall = if step > 0.0 {
            -(relaxed.p - state.last_p).dot(&df) / step
        } else {
            0.0
        };
        let events = EventSignals {
            displacement: max_disp > s.plastic_displacement,
            dissipation: dissipation > s.plastic_dissipation,
            stress_drop: fall > s.plastic_stress_drop,
        };
        (events, dissipation)
    }

    fn store_history(
        &self,
        state: &mut PointState,
        system: &System,
        f: &Matrix3<f64>,
        relaxed: &Relaxed,
        plastic: bool,
    ) {
        if self.settings.guess == Guess::Extrapolate {
            state.previous = (!plastic).then(|| (state.last_f, state.scaled.clone()));
        }
        let h_inv = system.cell.inverse();
        for (sc, r) in state.scaled.iter_mut().zip(&system.positions) {
            let v = h_inv * Vector3::from(*r);
            *sc = [v.x, v.y, v.z];
        }
        state.last_f = *f;
        state.last_p = relaxed.p;
        state.energy_per_atom = relaxed.energy_per_atom;
    }
}

/// Moves the Cauchy–Born guess along the previous step's non-affine motion.
fn extrapolate(state: &PointState, f: &Matrix3<f64>, system: &mut System) {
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

/// The farthest an atom moved from `guess` to `positions`.
fn largest_move(positions: &[[f64; 3]], guess: &[[f64; 3]]) -> f64 {
    positions
        .iter()
        .zip(guess)
        .map(|(a, b)| (Vector3::from(*a) - Vector3::from(*b)).norm())
        .fold(0.0, f64::max)
}
