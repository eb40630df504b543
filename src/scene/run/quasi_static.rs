//! The quasi-static run (`solver.kind = "quasi-static"`, docs/solver.md): the loading program
//! in displacement-controlled load steps of `solver.strain_step`, each solved to equilibrium
//! by fe/implicit.rs with the cells as its material.
//!
//! The material ([`Cells`]) evaluates every point from its state at the last converged load
//! (a copy of it, so an iterate that overshoots, or an increment that is cut, leaves no trace
//! in the histories of the points that stay elastic; a plastic event, once found, is kept:
//! [`Cells::keep_events`]), through the run's stress service (the cache serves here as in an
//! explicit run). A point relaxed exactly gets a new relaxed tangent, from its kept `newton`
//! factor, when its F has drifted past `solver.tangent_drift` or it had a plastic event; any
//! other point keeps the tangent it has. Every rank solves
//! the same assembled system from the same gathered numbers, so a run is bitwise the same on
//! any number of ranks.

use std::time::Instant;

use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

use super::runner::Runner;
use super::solver::{MacroSolver, Stepped};
use crate::fe::implicit::{
    Equilibrium, Material, QuasiStatic, Response, StepFailure, StepReport, Tangent,
};
use crate::fe::supports::hold_rigid_motions;
use crate::parallel::Ranks;
use crate::scene::Scene;
use crate::scene::error::RunError;
use crate::scene::loading::{Leg, Program};
use crate::scene::points::{Points, StepAnswers};
use crate::scene::state::{LoadStepLog, LoopState, QuasiRecord};
use crate::stress::{PointState, RunService};

/// The cells of a run as the quasi-static solver's material.
struct Cells<'r> {
    points: &'r mut Points,
    s: &'r mut LoopState,
    service: &'r dyn RunService,
    ranks: &'r dyn Ranks,
    step: usize,
    stress_pa: f64,
    /// The points' states and plastic-event counts at the last converged load.
    committed: Vec<PointState>,
    committed_events: Vec<u64>,
    /// Every point's tangent (Pa) at the last converged load, and at the last trial.
    tangents: Vec<Tangent>,
    trial_tangents: Vec<Tangent>,
    /// The F at which each point's tangent was computed, committed and at the last trial,
    /// and the drift past which a relaxed point gets a new one (`solver.tangent_drift`).
    tangent_at: Vec<Matrix3<f64>>,
    trial_tangent_at: Vec<Matrix3<f64>>,
    drift: f64,
    /// Every point's Cauchy stress (Pa) and whether it relaxed exactly, at the last trial.
    trial_sigma: Vec<Matrix3<f64>>,
    trial_relaxed: Vec<bool>,
    sigma: Vec<Matrix3<f64>>,
    /// The service relaxes every point until the next commit ([`Material::refine`]).
    refined: bool,
    /// A stop abandoned a trial (src/stop.rs): every later trial of the step fails at once.
    abandoned: bool,
}

impl<'r> Cells<'r> {
    /// While `on`, the cache (if any) relaxes every point and serves none.
    fn exact_only(&self, on: bool) {
        if let Some(cache) = self.service.cache() {
            cache.set_exact_only(on);
        }
    }

    /// Numbers per point in the tangents' exchange: a flag and the 81 components.
    const TANGENT_RECORD: usize = 82;

    /// New tangents of the points relaxed exactly in the last evaluation that had a plastic
    /// event or whose F drifted past `solver.tangent_drift` from their tangent's, computed by
    /// their owners and gathered from every rank into `trial_tangents` (the others keep the
    /// committed ones).
    fn gather_tangents(&mut self, f: &[Matrix3<f64>], answers: &StepAnswers) {
        let owned = self.points.owned().to_vec();
        let (service, drift, at) = (self.service, self.drift, &self.tangent_at);
        let due = |g: usize| {
            answers.relaxed[g]
                && (answers.times[g].1 || drift == 0.0 || (f[g] - at[g]).abs().max() > drift)
        };
        let local: Vec<Option<Tangent>> = self
            .points
            .local
            .par_iter()
            .zip(owned.par_iter())
            .with_max_len(1)
            .map(|(state, &g)| {
                due(g)
                    .then(|| service.exact().and_then(|e| e.tangent(state, &f[g])))
                    .flatten()
            })
            .collect();
        let mut packed = Vec::with_capacity(Self::TANGENT_RECORD * local.len());
        for t in &local {
            match t {
                Some(t) => {
                    packed.push(1.0);
                    packed.extend(t.iter().flatten());
                }
                None => packed.extend(std::iter::repeat_n(0.0, Self::TANGENT_RECORD)),
            }
        }
        self.trial_tangents.clone_from(&self.tangents);
        self.trial_tangent_at.clone_from(&self.tangent_at);
        let all = self.ranks.all_gather(&packed);
        for (r, part) in all.iter().enumerate() {
            self.s.ranks.bytes_exchanged += 8 * part.len() as u64;
            let owners = &self.points.partition.owned[r];
            for (&g, x) in owners.iter().zip(part.chunks(Self::TANGENT_RECORD)) {
                if x[0] == 1.0 {
                    self.trial_tangent_at[g] = f[g];
                    let t = &mut self.trial_tangents[g];
                    for (row, values) in t.iter_mut().zip(x[1..].chunks(9)) {
                        for (v, x) in row.iter_mut().zip(values) {
                            *v = x * self.stress_pa;
                        }
                    }
                }
            }
        }
    }
}

impl Cells<'_> {
    /// A cell that found a plastic event in a trial stays in its new basin for the rest of the
    /// load step: its post-event state becomes the state its later trials start from, with its
    /// new tangent. Events are irreversible. Evaluated from its old state, a cell at its
    /// instability jumps at one iterate and not at the next, and Newton swings between the
    /// two branches without end (residuals 1.6e-4, 6.7e-2, … 9.9e-4, 6.7e-2 on the shear cube,
    /// docs/solver.md).
    fn keep_events(&mut self, answers: &StepAnswers) {
        let points = &mut *self.points;
        for (i, &g) in points.partition.owned[points.rank].iter().enumerate() {
            if answers.times[g].1 {
                self.committed[i].clone_from(&points.local[i]);
            }
        }
        for (g, t) in answers.times.iter().enumerate() {
            if t.1 {
                self.committed_events[g] = points.plastic_events[g];
                self.tangents[g] = self.trial_tangents[g];
                self.tangent_at[g] = self.trial_tangent_at[g];
            }
        }
    }
}

impl Material for Cells<'_> {
    type Error = RunError;

    fn trial(&mut self, f: &[Matrix3<f64>]) -> Result<Response, RunError> {
        if self.abandoned {
            return Err(RunError::Abandoned {
                step: self.step,
                checkpoint: None,
                dir: String::new(),
            });
        }
        self.points.local.clone_from(&self.committed);
        self.points
            .plastic_events
            .clone_from(&self.committed_events);
        let s = &mut *self.s;
        let answers = super::runner::evaluate_points(self.points, s, self.service, self.ranks, f)
            .inspect_err(|e| self.abandoned = matches!(e, RunError::Abandoned { .. }))?;
        if let Some(q) = &mut s.quasi {
            q.point_evaluations += f.len() as u64;
        }
        let start = Instant::now();
        self.gather_tangents(f, &answers);
        self.s.phases.tangents += start.elapsed().as_secs_f64();
        self.keep_events(&answers);
        self.trial_sigma = answers.sigma.iter().map(|a| a * self.stress_pa).collect();
        self.trial_relaxed = answers.relaxed;
        Ok(Response {
            p: answers.p.iter().map(|p| p * self.stress_pa).collect(),
            tangent: self.trial_tangents.clone(),
        })
    }

    fn commit(&mut self) {
        let points = &mut *self.points;
        if let Some(exact) = self.service.exact() {
            let relaxed = points.local_flags(&self.trial_relaxed);
            exact
                .pool()
                .after_batch(&mut points.local, &relaxed, self.step);
        }
        self.committed.clone_from(&points.local);
        self.committed_events.clone_from(&points.plastic_events);
        std::mem::swap(&mut self.tangents, &mut self.trial_tangents);
        std::mem::swap(&mut self.tangent_at, &mut self.trial_tangent_at);
        self.sigma.clone_from(&self.trial_sigma);
        if std::mem::take(&mut self.refined) {
            self.exact_only(false);
        }
    }

    /// Where the cache served some points in the last trial, the service relaxes every point
    /// until the next commit. The same on every rank: `trial_relaxed` is gathered.
    fn refine(&mut self) -> bool {
        if self.refined || self.trial_relaxed.iter().all(|&r| r) {
            return false;
        }
        self.exact_only(true);
        self.refined = true;
        true
    }
}

impl Drop for Cells<'_> {
    fn drop(&mut self) {
        if self.refined {
            self.exact_only(false);
        }
    }
}

impl<'r> Cells<'r> {
    /// The material of `points` at their present (converged) states.
    #[allow(clippy::too_many_arguments)]
    fn new(
        points: &'r mut Points,
        s: &'r mut LoopState,
        service: &'r dyn RunService,
        ranks: &'r dyn Ranks,
        scene: &Scene,
        stress_pa: f64,
        tangents: Vec<Tangent>,
        tangent_at: Vec<Matrix3<f64>>,
        sigma: Vec<Matrix3<f64>>,
    ) -> Self {
        let committed = points.local.clone();
        let committed_events = points.plastic_events.clone();
        Self {
            step: s.step,
            points,
            s,
            service,
            ranks,
            stress_pa,
            committed,
            committed_events,
            trial_tangents: tangents.clone(),
            tangents,
            trial_tangent_at: tangent_at.clone(),
            tangent_at,
            drift: scene.solver.tangent_drift,
            trial_sigma: sigma.clone(),
            trial_relaxed: Vec::new(),
            sigma,
            refined: false,
            abandoned: false,
        }
    }
}

/// Quasi-static Newton as a run's macro solver: each step a load step to the next strain of
/// the leg, at equilibrium (fe/implicit.rs), with the cells as the material.
pub(super) struct QuasiStaticSolver {
    quasi: QuasiStatic,
    /// The rigid motions the grips leave free, held at nodes of the fixed grip.
    pinned: usize,
}

impl QuasiStaticSolver {
    /// The solver of `run`'s mesh and grips, holding the rigid motions they leave free (said
    /// on the progress bar).
    pub(super) fn new(run: &Runner) -> Self {
        let mut dofs = run.grips.dofs.clone();
        let pinned = hold_rigid_motions(&run.model.mesh, &mut dofs, &run.grips.minus);
        if !pinned.is_empty() {
            let held: Vec<String> = pinned
                .iter()
                .map(|(n, c)| format!("node {n} {}", ["x", "y", "z"][*c]))
                .collect();
            run.progress.say(format!(
                "quasi-static: the grips leave {} rigid motion(s) free; held: {}",
                pinned.len(),
                held.join(", ")
            ));
        }
        Self {
            quasi: QuasiStatic::new(&dofs, run.scene.solver.newton()),
            pinned: pinned.len(),
        }
    }
}

impl MacroSolver for QuasiStaticSolver {
    fn start(&mut self, run: &mut Runner, service: &dyn RunService) -> Result<(), RunError> {
        run.quasi_start(&self.quasi, service)?;
        let record = run.s.quasi.as_mut().expect("the start makes the record");
        record.rigid_motions_held = self.pinned;
        Ok(())
    }

    fn step(
        &mut self,
        run: &mut Runner,
        service: &dyn RunService,
        program: &mut Program,
        direction: f64,
    ) -> Result<Stepped, RunError> {
        if let Some(Leg::Hold { hold_seconds }) = program.current() {
            // (a quasi-static state has no time to spend: the hold ends at once)
            program.advance(run.s.strain, run.s.stress_mpa, hold_seconds);
            return Ok(Stepped::LegEnded);
        }
        run.load_step(&self.quasi, service, program, direction)?;
        Ok(Stepped::Advanced)
    }
}

impl Runner<'_> {
    /// The grips' displacement (m) at nominal strain `strain`.
    fn grip_load(&self, strain: f64) -> f64 {
        let per_grip = if self.grips.both_ends { 0.5 } else { 1.0 };
        strain * self.grips.gauge * per_grip
    }

    /// Step 0 of a quasi-static run: every point relaxed at F = I for its stress and tangent,
    /// and the mesh brought to equilibrium under the cells' residual stresses at zero load.
    fn quasi_start(
        &mut self,
        solver: &QuasiStatic,
        service: &dyn RunService,
    ) -> Result<(), RunError> {
        let model = &self.model;
        let n = model.elements();
        let identity = vec![Matrix3::identity(); n];
        let mut reference = 1e6 * self.grips.area;
        self.s.quasi = Some(QuasiRecord::default());
        let mut cells = Cells::new(
            &mut self.points,
            &mut self.s,
            service,
            self.ranks,
            self.scene,
            self.stress_pa,
            vec![[[0.0; 9]; 9]; n],
            vec![Matrix3::from_element(f64::INFINITY); n],
            vec![Matrix3::zeros(); n],
        );
        let first = cells.trial(&identity)?;
        cells.commit();
        let eq = Equilibrium {
            u: vec![Vector3::zeros(); model.nodes()],
            f: identity,
            p: first.p,
            tangent: first.tangent,
            load: 0.0,
            last: None,
        };
        let settled = solver.increment(model, &eq, 0.0, &mut cells, &mut reference);
        let (eq, report) = settled.map_err(|e| RunError::NoEquilibrium {
            step: 0,
            from: 0.0,
            to: 0.0,
            reached: 0.0,
            smallest: 0.0,
            cuts: 0,
            reason: format!("under the cells' residual stresses at zero load: {e}"),
        })?;
        cells.commit();
        let sigma = std::mem::take(&mut cells.sigma);
        let tangent_at = std::mem::take(&mut cells.tangent_at);
        drop(cells);
        self.progress.say(format!(
            "quasi-static: equilibrium at zero load in {} iterations",
            report.iterations
        ));
        self.s.sigma = sigma;
        self.take_equilibrium(&eq, 0.0);
        let q = self.s.quasi.as_mut().expect("set above");
        q.equilibrium = Some(eq);
        q.reference_force = reference;
        q.tangent_at = tangent_at;
        Ok(())
    }

    /// The nominal strain the next load step goes to, on `leg` in `direction`.
    fn next_strain(&self, leg: Leg, direction: f64) -> f64 {
        let spec = &self.scene.solver;
        let h = spec.strain_step;
        let at = self.s.strain;
        let step = match leg {
            Leg::Strain { strain } => (strain - at).abs().min(h),
            Leg::Stress { stress_mpa } => {
                // aim just past the target along the last step's secant, if it is closer
                let n = self.s.curve.len();
                let slope = (n >= 2).then(|| {
                    let (a, b) = (self.s.curve[n - 2], self.s.curve[n - 1]);
                    (b.1 - a.1) / (b.0 - a.0)
                });
                match slope.filter(|k| k.is_finite() && *k != 0.0) {
                    Some(k) => {
                        let needed = ((self.s.stress_mpa - stress_mpa) / k).abs() * 1.05;
                        needed.clamp(spec.min_step(), h)
                    }
                    None => h,
                }
            }
            Leg::Hold { .. } => 0.0,
        };
        at + direction * step
    }

    /// One load step to the next strain of the program's current leg.
    fn load_step(
        &mut self,
        solver: &QuasiStatic,
        service: &dyn RunService,
        program: &Program,
        direction: f64,
    ) -> Result<(), RunError> {
        let leg = program
            .current()
            .expect("a load step is asked for on a leg");
        let target = self.next_strain(leg, direction);
        let from = self.s.strain;
        let mut record = self.s.quasi.take().unwrap_or_default();
        let evaluated = record.point_evaluations;
        let mut eq = record
            .equilibrium
            .take()
            .expect("the first equilibrium precedes the load steps");
        let (exact0, start) = (self.s.exact, Instant::now());
        self.s.step += 1;
        let load = self.grip_load(target);
        let (tangents, sigma) = (eq.tangent.clone(), self.s.sigma.clone());
        let tangent_at = std::mem::take(&mut record.tangent_at);
        let mut reference = record.reference_force;
        self.s.quasi = Some(record);
        let mut cells = Cells::new(
            &mut self.points,
            &mut self.s,
            service,
            self.ranks,
            self.scene,
            self.stress_pa,
            tangents,
            tangent_at,
            sigma,
        );
        let outcome = solver.advance(&self.model, &mut eq, load, &mut cells, &mut reference);
        let abandoned = cells.abandoned;
        if outcome.is_err() {
            // the points go back to the last converged load
            cells.points.local.clone_from(&cells.committed);
            cells
                .points
                .plastic_events
                .clone_from(&cells.committed_events);
        }
        let sigma = std::mem::take(&mut cells.sigma);
        let tangent_at = std::mem::take(&mut cells.tangent_at);
        drop(cells);
        let mut record = self.s.quasi.take().expect("put back above");
        record.tangent_at = tangent_at;
        let report = match outcome {
            Ok(report) => report,
            Err(failure) => {
                record.equilibrium = Some(eq);
                self.s.quasi = Some(record);
                return Err(self.step_failed(failure, abandoned, (from, target)));
            }
        };
        self.s.sigma = sigma;
        self.take_equilibrium(&eq, target);
        self.s.time += (target - from).abs() / self.rate;
        record.reference_force = reference;
        // every evaluation of the mesh, those of the tries that failed included
        let evaluations = (record.point_evaluations - evaluated) / self.model.elements() as u64;
        let line = self.log_line(&report, target - from, evaluations as usize, exact0, start);
        record.log.push(line);
        record.equilibrium = Some(eq);
        self.s.quasi = Some(record);
        self.say_step(&report);
        Ok(())
    }

    /// The log's line for the load step just taken, of `strain_step`, that evaluated the mesh
    /// `evaluations` times and began at `start` with `exact0` exact relaxations done.
    fn log_line(
        &self,
        report: &StepReport,
        strain_step: f64,
        evaluations: usize,
        exact0: u64,
        start: Instant,
    ) -> LoadStepLog {
        LoadStepLog {
            step: self.s.step,
            strain: self.s.strain,
            stress_mpa: self.s.stress_mpa,
            strain_step,
            increments: report.increments.len(),
            cuts: report.cuts,
            iterations: report.iterations(),
            evaluations,
            stabilized: report.stabilized(),
            pseudo_steps: report.pseudo_steps(),
            residual: report.residual(),
            exact: self.s.exact - exact0,
            seconds: start.elapsed().as_secs_f64(),
        }
    }

    /// The error of a load step from strain `span.0` to `span.1` that found no equilibrium
    /// (or was `abandoned` to a stop).
    fn step_failed(&self, f: StepFailure<RunError>, abandoned: bool, span: (f64, f64)) -> RunError {
        if abandoned {
            return RunError::Abandoned {
                step: self.s.step,
                checkpoint: None,
                dir: String::new(),
            };
        }
        let per_strain = self.grip_load(1.0);
        RunError::NoEquilibrium {
            step: self.s.step,
            from: span.0,
            to: span.1,
            reached: f.reached / per_strain,
            smallest: f.smallest / per_strain,
            cuts: f.cuts,
            reason: f.last.to_string(),
        }
    }

    /// A progress line for a load step that was cut or continued.
    fn say_step(&self, report: &StepReport) {
        if report.cuts > 0 || report.stabilized() > 0 {
            let plural = |n: usize| if n == 1 { "" } else { "s" };
            let mut line = format!(
                "step {}: strain {:.5}: {} increment{}, {} cut{}",
                self.s.step,
                self.s.strain,
                report.increments.len(),
                plural(report.increments.len()),
                report.cuts,
                plural(report.cuts)
            );
            if report.stabilized() > 0 {
                line += &format!(
                    "; no equilibrium near the last one: continued ({} pseudo-time steps), stress {:.2} MPa",
                    report.pseudo_steps(),
                    self.s.stress_mpa
                );
            }
            self.progress.say(line);
        }
    }

    /// The loop state of a converged equilibrium at nominal strain `strain`: displacements
    /// at rest, F, forces, the nominal stress. (The strain is the one the grips were moved
    /// to: measured from the displacements it can differ in the last bit, and a leg must
    /// end on its target exactly.)
    fn take_equilibrium(&mut self, eq: &Equilibrium, strain: f64) {
        let s = &mut self.s;
        s.kin.u.clone_from(&eq.u);
        s.kin.v.iter_mut().for_each(|v| *v = Vector3::zeros());
        s.f.clone_from(&eq.f);
        self.model.internal_forces(&eq.p, &mut s.f_int);
        debug_assert!((self.grips.nominal_strain(&s.kin.u) - strain).abs() < 1e-9);
        s.strain = strain;
        s.stress_mpa = self.grips.plus_reaction(&s.f_int) / self.grips.area / 1e6;
        if s.step > 0 {
            s.peak = s.peak.max(s.stress_mpa);
            s.trough = s.trough.min(s.stress_mpa);
            s.curve.push((s.strain, s.stress_mpa));
        }
    }
}
