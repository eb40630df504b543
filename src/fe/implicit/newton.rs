//! One increment by Newton–Raphson: the secant predictor where the last increment went the
//! same way, the tangent predictor otherwise, a backtracking line search on the residual
//! norm, and exact answers asked for where approximate ones stall the residual.

use nalgebra::{Matrix3, Vector3};

use super::{
    Equilibrium, IncrementFailure, IncrementReport, LastIncrement, Material, QuasiStatic, Residual,
    Response, Tangent,
};
use crate::fe::dynamics::Model;
use crate::fe::explicit::{Explicit, Inverted};

impl QuasiStatic {
    /// One increment from `eq` to `load` by Newton–Raphson; the material is not committed.
    pub fn increment<M: Material>(
        &self,
        model: &Model,
        eq: &Equilibrium,
        load: f64,
        material: &mut M,
        reference: &mut f64,
    ) -> Result<(Equilibrium, IncrementReport), IncrementFailure<M::Error>> {
        let s = &self.settings;
        let mut report = IncrementReport::default();
        let mut u = eq.u.clone();
        let (mut p, mut tangent) = (eq.p.clone(), eq.tangent.clone());
        let mut f: Vec<Matrix3<f64>>;
        let mut forces = vec![Vector3::zeros(); model.nodes()];
        model.internal_forces(&p, &mut forces);
        let mut residual = self.residual(&forces);
        let mut secant = Self::secant(eq, load);
        // iterations allowed, and the first iteration since the material was refined
        let (mut budget, mut since) = (s.max_iterations, 1);
        let mut iteration = 0;
        while iteration < budget {
            iteration += 1;
            let predicted = match secant.take() {
                Some(trial) => {
                    // with the Newton correction of the residual left at `eq`
                    let still = vec![0.0; self.prescribed.len()];
                    let correction =
                        self.newton_direction(model, &tangent, &residual.free, &still)?;
                    let trial = self.moved(&trial, &correction, &still, 1.0);
                    self.evaluate(model, trial, material, &mut forces, &mut report)
                }
                None => None,
            };
            if let Some((trial, f_trial, r, next)) = predicted {
                residual = next;
                (u, f, p, tangent) = (trial, f_trial, r.p, r.tangent);
                if self.record(&residual, reference, &mut report, iteration) {
                    return Ok((Self::reached(eq, u, f, p, tangent, load), report));
                }
                continue;
            }
            // the prescribed values still to apply (all of the increment's, at the first)
            let delta_p = self.prescribed_left(&u, load);
            let direction = self.newton_direction(model, &tangent, &residual.free, &delta_p)?;
            let searching = s.line_search && iteration > since;
            let (trial, f_trial, r, next) = self.line_search(
                model,
                material,
                (&u, &direction, &delta_p),
                residual.free_norm,
                searching,
                &mut forces,
                &mut report,
            )?;
            residual = next;
            (u, f, p, tangent) = (trial, f_trial, r.p, r.tangent);
            if self.record(&residual, reference, &mut report, iteration) {
                return Ok((Self::reached(eq, u, f, p, tangent, load), report));
            }
            let stalled = stagnating(&report.residuals[since - 1..]);
            if (stalled || iteration == budget) && material.refine() {
                // the residual was of approximate answers: go on with exact ones
                (budget, since) = (iteration + s.max_iterations, iteration + 1);
            } else if stalled {
                break;
            }
        }
        Err(IncrementFailure::NotConverged {
            iterations: report.iterations,
            residual: report.residuals.last().copied().unwrap_or(f64::INFINITY),
            history: report.residuals,
        })
    }

    /// The Newton step from `u` along `direction` (with the prescribed `delta_p`), halved
    /// down to an eighth while the residual does not fall below `merit0` by the
    /// sufficient-decrease margin or the material refuses it, where `searching`; otherwise
    /// whole.
    #[allow(clippy::too_many_arguments)]
    fn line_search<M: Material>(
        &self,
        model: &Model,
        material: &mut M,
        (u, direction, delta_p): (&[Vector3<f64>], &[f64], &[f64]),
        merit0: f64,
        searching: bool,
        forces: &mut [Vector3<f64>],
        report: &mut IncrementReport,
    ) -> Result<Evaluated, IncrementFailure<M::Error>> {
        let mut alpha = 1.0;
        loop {
            let trial = self.moved(u, direction, delta_p, alpha);
            let (f_trial, outcome) = Self::answer(model, &trial, material, report);
            let last_try = !searching || alpha <= 0.125;
            match outcome {
                Ok(r) => {
                    model.internal_forces(&r.p, forces);
                    let next = self.residual(forces);
                    let better = next.free_norm <= (1.0 - 1e-4 * alpha) * merit0;
                    if last_try || better {
                        return Ok((trial, f_trial, r, next));
                    }
                }
                Err(e) if last_try => return Err(e),
                Err(_) => {}
            }
            alpha *= 0.5;
        }
    }

    /// F at the displacements `trial` and the material's answer there, refused where an
    /// element is inverted; counts the evaluation.
    pub(super) fn answer<M: Material>(
        model: &Model,
        trial: &[Vector3<f64>],
        material: &mut M,
        report: &mut IncrementReport,
    ) -> Answer<M::Error> {
        let f = model.deformation_gradients(trial);
        report.evaluations += 1;
        let outcome = match Explicit::first_inverted(&f) {
            Some(Inverted { element, det }) => Err(IncrementFailure::Inverted { element, det }),
            None => material.trial(&f).map_err(IncrementFailure::Material),
        };
        (f, outcome)
    }

    /// The secant predictor of the increment from `eq` to `load`: `eq`'s displacements moved
    /// by the last increment's, scaled to this one, where the last went the same way (the
    /// prescribed ones land on `weight × load`, as they are linear in the load). Its error
    /// is the path's curvature, where the tangent predictor's is the tangent's staleness.
    /// The residual left at `eq` (within the tolerance) is corrected by a Newton step on
    /// top.
    fn secant(eq: &Equilibrium, load: f64) -> Option<Vec<Vector3<f64>>> {
        let last = eq.last.as_ref()?;
        let ratio = (load - eq.load) / last.dload;
        (ratio > 0.0 && ratio.is_finite()).then(|| {
            eq.u.iter()
                .zip(&last.du)
                .map(|(u, du)| u + du * ratio)
                .collect()
        })
    }

    /// The material at displacements `trial`, with its residual, if it answers and no element
    /// is inverted.
    fn evaluate<M: Material>(
        &self,
        model: &Model,
        trial: Vec<Vector3<f64>>,
        material: &mut M,
        forces: &mut [Vector3<f64>],
        report: &mut IncrementReport,
    ) -> Option<Evaluated> {
        let f = model.deformation_gradients(&trial);
        if Explicit::first_inverted(&f).is_some() {
            return None;
        }
        report.evaluations += 1;
        let r = material.trial(&f).ok()?;
        model.internal_forces(&r.p, forces);
        let residual = self.residual(forces);
        Some((trial, f, r, residual))
    }

    /// Records the residual after `iteration` (raising the reference to the reactions);
    /// whether it meets the tolerance.
    fn record(
        &self,
        residual: &Residual,
        reference: &mut f64,
        report: &mut IncrementReport,
        iteration: usize,
    ) -> bool {
        *reference = reference.max(residual.reaction_norm);
        let relative = residual.free_norm / reference.max(f64::MIN_POSITIVE);
        report.iterations = iteration;
        report.residuals.push(relative);
        relative <= self.settings.tolerance
    }

    /// The equilibrium an increment from `from` reached, with that increment.
    fn reached(
        from: &Equilibrium,
        u: Vec<Vector3<f64>>,
        f: Vec<Matrix3<f64>>,
        p: Vec<Matrix3<f64>>,
        tangent: Vec<Tangent>,
        load: f64,
    ) -> Equilibrium {
        let last = (load != from.load).then(|| LastIncrement {
            du: u.iter().zip(&from.u).map(|(a, b)| a - b).collect(),
            dload: load - from.load,
        });
        Equilibrium {
            u,
            f,
            p,
            tangent,
            load,
            last,
        }
    }
}

/// Whether the last two Newton iterations each lowered the residual by less than a tenth:
/// past a limit point the residual stalls (1.0e-3, 8.2e-4, 8.1e-4, 7.7e-4, … on the uniaxial
/// cube, docs/solver.md), and the iterations left would not reach the tolerance.
fn stagnating(residuals: &[f64]) -> bool {
    match residuals {
        [.., a, b, c] => *b > 0.9 * a && *c > 0.9 * b,
        _ => false,
    }
}

/// A trial's displacements, F, the material's answer and the residual.
type Evaluated = (Vec<Vector3<f64>>, Vec<Matrix3<f64>>, Response, Residual);

/// F at a trial and the material's answer there.
type Answer<E> = (Vec<Matrix3<f64>>, Result<Response, IncrementFailure<E>>);
