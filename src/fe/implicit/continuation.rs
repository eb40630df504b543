//! Pseudo-transient continuation: the quasi-static solver's way past a limit point, where
//! the static path snaps back and Newton finds no equilibrium near the last one
//! (docs/solver.md, "Past a limit point").

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::assembly::System;
use super::{Equilibrium, IncrementFailure, IncrementReport, Material, QuasiStatic, Residual};
use crate::fe::dynamics::Model;

/// The settings of pseudo-transient continuation ([`QuasiStatic::pseudo_transient`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PseudoTransient {
    /// Pseudo-time steps (each a material evaluation) before the increment fails.
    pub max_steps: usize,
    /// The first shift `δ` where one is needed, in units of the tangent's diagonal.
    pub shift: f64,
}

impl PseudoTransient {
    /// Below this the shift is dropped: the steps are Newton's.
    const SHIFT_FLOOR: f64 = 1e-6;
    /// Past this the flow has stalled.
    const SHIFT_CEILING: f64 = 1e8;

    /// The shift after a step taken: halved, and dropped below the floor.
    fn lowered(shift: f64) -> f64 {
        let half = 0.5 * shift;
        if half < Self::SHIFT_FLOOR { 0.0 } else { half }
    }
}

impl QuasiStatic {
    /// One increment from `eq` to `load` by pseudo-transient continuation; the material is
    /// not committed. Each pseudo-time step solves `(K_ff + δ·|diag K_ff|)·δu_f = −r_f −
    /// K_fp·δu_p` (the prescribed increment goes in at the first, as the tangent predictor),
    /// with `δ` raised (to `pt.shift`, then fourfold) until the shifted stiffness is positive
    /// definite, so that the step goes downhill on the mesh's energy. A step is taken whole
    /// when it did go downhill: the free forces' work along it (trapezoidal) is not positive,
    /// or the residual fell. Then `δ` halves, and below `SHIFT_FLOOR` is dropped (Newton near
    /// the equilibrium). A step that went uphill, inverted an element, failed a relaxation or
    /// left a residual past the reactions is not taken, and `δ` is raised. The increment has
    /// converged at the Newton tolerance.
    pub fn pseudo_transient<M: Material>(
        &self,
        model: &Model,
        eq: &Equilibrium,
        load: f64,
        material: &mut M,
        reference: &mut f64,
        pt: PseudoTransient,
    ) -> Result<(Equilibrium, IncrementReport), IncrementFailure<M::Error>> {
        let mut report = IncrementReport::default();
        let (mut u, mut p, mut tangent) = (eq.u.clone(), eq.p.clone(), eq.tangent.clone());
        let mut f: Vec<Matrix3<f64>>;
        let mut forces = vec![Vector3::zeros(); model.nodes()];
        model.internal_forces(&p, &mut forces);
        let mut residual = self.residual(&forces);
        let mut shift = 0.0;
        let raise = |shift: f64| (4.0 * shift).max(pt.shift);
        let mut failure = None;
        for step in 1..=pt.max_steps {
            let delta_p = self.prescribed_left(&u, load);
            let system = self.assemble(model, &tangent, &residual.free, &delta_p);
            let Some(direction) = shifted_solve(&system, &mut shift, raise) else {
                return Err(IncrementFailure::Singular);
            };
            let moving_grips = delta_p.iter().any(|d| *d != 0.0);
            let trial = self.moved(&u, &direction, &delta_p, 1.0);
            let (f_trial, outcome) = Self::answer(model, &trial, material, &mut report);
            report.pseudo_steps = step;
            let taken = outcome.and_then(|r| {
                model.internal_forces(&r.p, &mut forces);
                let next = self.residual(&forces);
                let downhill = moving_grips || downhill(&residual, &next, &direction);
                match taken_residual(&next, *reference, downhill) {
                    Ok(()) => Ok((r, next)),
                    Err(residual) => Err(IncrementFailure::NotConverged {
                        iterations: step,
                        residual,
                        history: report.residuals.clone(),
                    }),
                }
            });
            match taken {
                Ok((r, next)) => {
                    shift = PseudoTransient::lowered(shift);
                    (u, f, p, tangent, residual) = (trial, f_trial, r.p, r.tangent, next);
                    *reference = reference.max(residual.reaction_norm);
                    let relative = residual.free_norm / reference.max(f64::MIN_POSITIVE);
                    report.residuals.push(relative);
                    if relative <= self.settings.tolerance {
                        // (no secant predictor from a fall)
                        let eq = Equilibrium {
                            u,
                            f,
                            p,
                            tangent,
                            load,
                            last: None,
                        };
                        return Ok((eq, report));
                    }
                }
                Err(e) => {
                    shift = raise(shift);
                    if shift > PseudoTransient::SHIFT_CEILING {
                        return Err(e);
                    }
                    failure = Some(e);
                }
            }
        }
        Err(exhausted(failure, report, pt.max_steps))
    }
}

/// The solution of the system shifted by `shift`, raised by `raise` until the shifted
/// stiffness is positive definite; none past the ceiling.
fn shifted_solve(system: &System, shift: &mut f64, raise: impl Fn(f64) -> f64) -> Option<Vec<f64>> {
    loop {
        if let Some(x) = system.solve(*shift, true) {
            return Some(x);
        }
        *shift = raise(*shift);
        if *shift > PseudoTransient::SHIFT_CEILING {
            return None;
        }
    }
}

/// The failure of an increment whose `max_steps` pseudo-time steps found no equilibrium: the
/// last step's own failure where none was taken, else the residual it got down to.
fn exhausted<E>(
    failure: Option<IncrementFailure<E>>,
    report: IncrementReport,
    max_steps: usize,
) -> IncrementFailure<E> {
    match failure {
        Some(e) if report.residuals.is_empty() => e,
        _ => IncrementFailure::NotConverged {
            iterations: max_steps,
            residual: report.residuals.last().copied().unwrap_or(f64::INFINITY),
            history: report.residuals,
        },
    }
}

/// Whether a pseudo-time step that left the residual `next` is taken: finite, within the
/// reactions' scale (`reference` or the step's own reactions) and `downhill`; if not, its
/// residual on that scale.
fn taken_residual(next: &Residual, reference: f64, downhill: bool) -> Result<(), f64> {
    let scale = reference.max(next.reaction_norm).max(f64::MIN_POSITIVE);
    if next.free_norm.is_finite() && next.free_norm <= scale && downhill {
        Ok(())
    } else {
        Err(next.free_norm / scale)
    }
}

/// Whether a step along `direction` from the residual `from` to `to` went downhill on the
/// mesh's energy: the free forces' work along it (trapezoidal) is not positive, or the
/// residual fell.
fn downhill(from: &Residual, to: &Residual, direction: &[f64]) -> bool {
    let work: f64 = (from.free.iter().zip(&to.free))
        .zip(direction)
        .map(|((a, b), d)| 0.5 * (a + b) * d)
        .sum();
    work <= 0.0 || to.free_norm < from.free_norm
}
