//! Explicit dynamics as a run's macro solver: each step drives the grips, advances the
//! nodes (fe/explicit.rs), evaluates every quadrature point at its element's F, and corrects
//! the velocities with the internal forces of the answers.

use std::time::Instant;

use super::runner::Runner;
use super::solver::{MacroSolver, Stepped};
use crate::fe::explicit::{Explicit, Inverted};
use crate::fe::grips::Drive;
use crate::scene::DampingReference;
use crate::scene::error::RunError;
use crate::scene::loading::{Leg, Program};
use crate::stress::RunService;

/// The central-difference scheme and the grips' speed program.
pub(super) struct ExplicitSolver {
    pub explicit: Explicit,
    pub drive: Drive,
}

impl MacroSolver for ExplicitSolver {
    fn step(
        &mut self,
        run: &mut Runner,
        service: &dyn RunService,
        program: &mut Program,
        direction: f64,
    ) -> Result<Stepped, RunError> {
        // The grips slow onto a strain target only where another leg follows; the last
        // leg ends at full speed, as a constant-speed pull does (slowing onto it would
        // change the loading of the last ramp's worth of strain, and make a shorter
        // program a different experiment from a longer one up to half its target).
        let to_target = match program.current().filter(|_| !program.on_last_leg()) {
            Some(Leg::Strain { strain }) => Some(strain - run.s.strain),
            _ => None,
        };
        let dt = self.explicit.dt;
        (run.grips).drive(&self.drive, &mut run.s.v_drive, direction, to_target, dt);
        self.advance(run, service)?;
        Ok(Stepped::Advanced)
    }
}

impl ExplicitSolver {
    /// One explicit step: advance, evaluate every point, correct, measure.
    fn advance(&self, run: &mut Runner, service: &dyn RunService) -> Result<(), RunError> {
        let s = &mut run.s;
        s.step += 1;
        let fe_start = Instant::now();
        let v_drive = s.v_drive;
        s.f = (self.explicit).advance(&run.model, &mut s.kin, &run.grips.dofs, v_drive);
        s.time += self.explicit.dt;
        if let Some(Inverted { element, det }) = Explicit::first_inverted(&s.f) {
            return Err(RunError::Inverted {
                step: s.step,
                element,
                det,
            });
        }
        s.phases.finite_elements += fe_start.elapsed().as_secs_f64();
        // (F is lent out of the state for the evaluation, which adds to the state's counters)
        let f = std::mem::take(&mut s.f);
        let answers = super::runner::evaluate_points(&mut run.points, s, service, run.ranks, &f);
        s.f = f;
        let answers = answers?;
        let fe_start = Instant::now();
        if let Some(exact) = service.exact() {
            let relaxed = run.points.local_flags(&answers.relaxed);
            (exact.pool()).after_batch(&mut run.points.local, &relaxed, s.step);
        }
        let p: Vec<_> = answers.p.iter().map(|p| p * run.stress_pa).collect();
        for (sigma, a) in s.sigma.iter_mut().zip(&answers.sigma) {
            *sigma = a * run.stress_pa;
        }
        let damped = run.scene.time.damping != 0.0
            && run.scene.time.damping_reference != DampingReference::Rest;
        let v_ref =
            damped.then(|| (run.grips).reference_velocities(&run.model.mesh.nodes, v_drive));
        self.explicit.correct(
            &run.model,
            &mut s.kin,
            &p,
            &mut s.f_int,
            &run.grips.dofs,
            v_ref.as_deref(),
        );
        let reaction = run.grips.plus_reaction(&s.f_int);
        s.strain = run.grips.nominal_strain(&s.kin.u);
        s.stress_mpa = reaction / run.grips.area / 1e6;
        s.peak = s.peak.max(s.stress_mpa);
        s.trough = s.trough.min(s.stress_mpa);
        s.curve.push((s.strain, s.stress_mpa));
        s.phases.finite_elements += fe_start.elapsed().as_secs_f64();
        Ok(())
    }
}
