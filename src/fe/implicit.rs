//! Quasi-static equilibrium of the mesh: Newton–Raphson on the nodal force balance
//! `f_int(u) = 0` at the free degrees of freedom, with the prescribed ones held at
//! `weight × load` (the grips' [`Dof::Driven`] weights, [`Dof::Fixed`] at zero).
//!
//! Each iteration assembles the tangent stiffness `K = Σ_e V0·Bᵀ·(dP/dF)·B` from every
//! element's tangent, solves `K_ff·δu_f = −r_f − K_fp·δu_p` with faer's sparse Cholesky
//! (sparse LU where the tangent is not positive definite, after a plastic event), and
//! evaluates the material at the new F. The prescribed increment goes in whole at the first
//! iteration, as its tangent predictor; later iterations are damped by a backtracking line
//! search on the residual norm. An increment converges when `‖r_f‖ ≤ tolerance·max(‖r_p‖,
//! reference)`: the residual over the reactions, the reference being the largest reaction
//! the run has met (so an increment near zero load is judged on the run's scale). One that
//! does not is cut in half, down to `min_fraction` of the load step ([`QuasiStatic::advance`]).
//! Where Newton finds no equilibrium (at a limit point the static path snaps back, and there
//! is none near the last one), the increment is taken by pseudo-transient continuation
//! instead ([`QuasiStatic::pseudo_transient`]): backward-Euler steps of a damped flow,
//! `(K + δ·D)·δu = −r`, with `D` the tangent's diagonal and `δ` just large enough for a
//! downhill step, until the state is an equilibrium again. The flow goes downhill, so it
//! leaves an unstable branch for a stable one, as the cells' own AQS relaxations do.
//!
//! The material is evaluated from its committed state at every trial
//! ([`Material::trial`]), and only a converged increment is committed: the answer at a load
//! does not depend on the iterates that led there, and a cut increment leaves no trace.
//! Every loop runs in mesh order, so the result does not depend on the thread count.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::dynamics::{Dof, Model};

/// `dP_iJ/dF_kL`, row-major `iJ = 3i + J` (Pa).
pub type Tangent = [[f64; 9]; 9];

/// What a material returns for every element at a trial F.
#[derive(Debug, Clone, PartialEq)]
pub struct Response {
    /// First Piola–Kirchhoff stress (Pa).
    pub p: Vec<Matrix3<f64>>,
    pub tangent: Vec<Tangent>,
}

/// The elements' material: trial evaluations from a committed state.
pub trait Material {
    type Error: std::fmt::Display;
    /// Every element's P and tangent at `f`, each from the committed state.
    fn trial(&mut self, f: &[Matrix3<f64>]) -> Result<Response, Self::Error>;
    /// Makes the last trial the committed state.
    fn commit(&mut self);
    /// Makes the trials exact until the next commit, where the last one was not (a cache
    /// served some points): returns whether anything changed. Newton asks where its residual
    /// stalls, as approximate answers that are not one smooth function of F set a floor to
    /// it.
    fn refine(&mut self) -> bool {
        false
    }
}

/// The Newton–Raphson settings (the scene's `[solver]` table).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NewtonSettings {
    /// Residual force over the reactions at which an increment has converged.
    pub tolerance: f64,
    pub max_iterations: usize,
    /// Backtrack along a Newton direction that does not lower the residual.
    pub line_search: bool,
    /// Smallest increment, as a fraction of the load step, before the step fails.
    pub min_fraction: f64,
    /// What takes an increment whose Newton iterations find no equilibrium (none: it is
    /// cut).
    #[serde(default)]
    pub pseudo_transient: Option<PseudoTransient>,
}

/// A committed equilibrium: displacements (m), every element's F, P (Pa) and tangent, at
/// prescribed displacements `weight × load`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Equilibrium {
    pub u: Vec<Vector3<f64>>,
    pub f: Vec<Matrix3<f64>>,
    pub p: Vec<Matrix3<f64>>,
    pub tangent: Vec<Tangent>,
    pub load: f64,
    /// The Newton increment that reached it, if one did (the next one's secant predictor).
    #[serde(default)]
    pub last: Option<LastIncrement>,
}

/// A converged increment's displacements (m) and load.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LastIncrement {
    pub du: Vec<Vector3<f64>>,
    pub dload: f64,
}

/// Why an increment failed.
#[derive(Debug, Clone, PartialEq)]
pub enum IncrementFailure<E> {
    /// The material could not answer (a relaxation failed).
    Material(E),
    /// An iterate inverted an element.
    Inverted { element: usize, det: f64 },
    /// The tangent stiffness could not be factorised.
    Singular,
    /// The residual still exceeded the tolerance after the last iteration (`history`: the
    /// residual over the reactions after each iteration).
    NotConverged {
        iterations: usize,
        residual: f64,
        history: Vec<f64>,
    },
}

impl<E: std::fmt::Display> std::fmt::Display for IncrementFailure<E> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Material(e) => write!(f, "{e}"),
            Self::Inverted { element, det } => {
                write!(
                    f,
                    "an iterate inverted element {element} (det F = {det:.3e})"
                )
            }
            Self::Singular => f.write_str("the tangent stiffness is singular"),
            Self::NotConverged {
                iterations,
                residual,
                history,
            } => {
                let h: Vec<String> = history.iter().map(|r| format!("{r:.2e}")).collect();
                write!(
                    f,
                    "the residual was {residual:.3e} of the reactions after {iterations} iterations ({})",
                    h.join(", ")
                )
            }
        }
    }
}

/// One converged increment.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct IncrementReport {
    /// Newton iterations (each a material evaluation, besides those of the line search; 0
    /// for an increment taken by pseudo-transient continuation).
    pub iterations: usize,
    /// Material evaluations, line-search trials included.
    pub evaluations: usize,
    /// The residual over the reactions after each iteration.
    pub residuals: Vec<f64>,
    /// Pseudo-time steps, where the increment was taken by pseudo-transient continuation
    /// (its iterations; 0 for a Newton increment).
    #[serde(default)]
    pub pseudo_steps: usize,
}

/// A load step: the increments it took.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StepReport {
    pub increments: Vec<IncrementReport>,
    /// Increments that failed and were halved.
    pub cuts: usize,
}

impl StepReport {
    pub fn iterations(&self) -> usize {
        self.increments.iter().map(|i| i.iterations).sum()
    }

    pub fn evaluations(&self) -> usize {
        self.increments.iter().map(|i| i.evaluations).sum()
    }

    /// Increments taken by pseudo-transient continuation.
    pub fn stabilized(&self) -> usize {
        self.increments
            .iter()
            .filter(|i| i.pseudo_steps > 0)
            .count()
    }

    pub fn pseudo_steps(&self) -> usize {
        self.increments.iter().map(|i| i.pseudo_steps).sum()
    }

    /// The last increment's final residual over the reactions.
    pub fn residual(&self) -> f64 {
        self.increments
            .last()
            .and_then(|i| i.residuals.last().copied())
            .unwrap_or(0.0)
    }
}

/// A load step that failed: the load reached (committed), the smallest increment tried and
/// why it failed.
#[derive(Debug, Clone, PartialEq)]
pub struct StepFailure<E> {
    pub reached: f64,
    pub smallest: f64,
    pub cuts: usize,
    pub last: IncrementFailure<E>,
}

/// The quasi-static solver of a mesh with fixed prescribed degrees of freedom.
#[derive(Debug, Clone)]
pub struct QuasiStatic {
    pub settings: NewtonSettings,
    /// Every degree of freedom `3·node + c`: its index among the free ones, or none.
    free: Vec<Option<usize>>,
    /// The prescribed degrees of freedom and their weights.
    prescribed: Vec<(usize, f64)>,
    free_count: usize,
}

impl QuasiStatic {
    pub fn new(dofs: &[[Dof; 3]], settings: NewtonSettings) -> Self {
        let mut free = Vec::with_capacity(3 * dofs.len());
        let mut prescribed = Vec::new();
        let mut free_count = 0;
        for (n, d) in dofs.iter().enumerate() {
            for (c, dof) in d.iter().enumerate() {
                match dof {
                    Dof::Free => {
                        free.push(Some(free_count));
                        free_count += 1;
                    }
                    Dof::Fixed => {
                        free.push(None);
                        prescribed.push((3 * n + c, 0.0));
                    }
                    Dof::Driven(w) => {
                        free.push(None);
                        prescribed.push((3 * n + c, *w));
                    }
                }
            }
        }
        Self {
            settings,
            free,
            prescribed,
            free_count,
        }
    }

    /// Takes `eq` from its load to `load`: in one increment, or, where one fails, in halves
    /// (committing each that converges, and doubling again after two that converge in at
    /// most a third of the iterations allowed). An increment whose Newton iterations find no
    /// equilibrium is taken by pseudo-transient continuation instead, where the settings allow
    /// it; one that inverts an element, fails a relaxation or cannot be continued is halved.
    /// `reference` is the largest reaction norm of the run so far (N), raised as reactions
    /// grow.
    pub fn advance<M: Material>(
        &self,
        model: &Model,
        eq: &mut Equilibrium,
        load: f64,
        material: &mut M,
        reference: &mut f64,
    ) -> Result<StepReport, StepFailure<M::Error>> {
        let full = load - eq.load;
        let smallest = full.abs() * self.settings.min_fraction;
        let mut report = StepReport::default();
        let mut h = full;
        let mut easy = 0;
        while eq.load != load {
            let remaining = load - eq.load;
            let target = if h.abs() >= remaining.abs() {
                load
            } else {
                eq.load + h
            };
            match self.increment(model, eq, target, material, reference) {
                Ok((next, inc)) => {
                    material.commit();
                    *eq = next;
                    if inc.iterations * 3 <= self.settings.max_iterations {
                        easy += 1;
                    } else {
                        easy = 0;
                    }
                    if easy >= 2 && h.abs() < full.abs() {
                        h = (2.0 * h).clamp(-full.abs(), full.abs());
                        easy = 0;
                    }
                    report.increments.push(inc);
                }
                Err(last) => {
                    easy = 0;
                    // Newton found no equilibrium near the last one: follow the fall to the
                    // next, where the settings allow it
                    let continued = match (&last, self.settings.pseudo_transient) {
                        (IncrementFailure::NotConverged { .. }, Some(pt)) => {
                            Some(self.pseudo_transient(model, eq, target, material, reference, pt))
                        }
                        _ => None,
                    };
                    let last = match continued {
                        Some(Ok((next, inc))) => {
                            material.commit();
                            *eq = next;
                            report.increments.push(inc);
                            continue;
                        }
                        Some(Err(failure)) => failure,
                        None => last,
                    };
                    if 0.5 * h.abs() < smallest * (1.0 - 1e-12) {
                        return Err(StepFailure {
                            reached: eq.load,
                            smallest: h.abs(),
                            cuts: report.cuts,
                            last,
                        });
                    }
                    h *= 0.5;
                    report.cuts += 1;
                }
            }
        }
        Ok(report)
    }

    /// The prescribed displacements still to apply to `u` to reach `load`.
    fn prescribed_left(&self, u: &[Vector3<f64>], load: f64) -> Vec<f64> {
        self.prescribed
            .iter()
            .map(|&(d, w)| w * load - u[d / 3][d % 3])
            .collect()
    }

    /// `u` moved by `alpha` times the free direction and the prescribed increment.
    fn moved(
        &self,
        u: &[Vector3<f64>],
        direction: &[f64],
        delta_p: &[f64],
        alpha: f64,
    ) -> Vec<Vector3<f64>> {
        let mut out = u.to_vec();
        for (d, slot) in self.free.iter().enumerate() {
            if let Some(i) = slot {
                out[d / 3][d % 3] += alpha * direction[*i];
            }
        }
        for (&(d, _), dp) in self.prescribed.iter().zip(delta_p) {
            out[d / 3][d % 3] += alpha * dp;
        }
        out
    }

    /// The residual at the free degrees of freedom and the norms of it and of the reactions.
    fn residual(&self, forces: &[Vector3<f64>]) -> Residual {
        let mut free = vec![0.0; self.free_count];
        for (d, slot) in self.free.iter().enumerate() {
            if let Some(i) = slot {
                free[*i] = forces[d / 3][d % 3];
            }
        }
        let reaction_norm = self
            .prescribed
            .iter()
            .map(|&(d, _)| forces[d / 3][d % 3].powi(2))
            .sum::<f64>()
            .sqrt();
        let free_norm = free.iter().map(|x| x * x).sum::<f64>().sqrt();
        Residual {
            free,
            free_norm,
            reaction_norm,
        }
    }

    /// Solves `K_ff·δu_f = −r_f − K_fp·δu_p` with the tangent stiffness of `tangent`: by
    /// sparse Cholesky, or sparse LU where `K_ff` is not positive definite.
    fn newton_direction<E>(
        &self,
        model: &Model,
        tangent: &[Tangent],
        r_free: &[f64],
        delta_p: &[f64],
    ) -> Result<Vec<f64>, IncrementFailure<E>> {
        let system = self.assemble(model, tangent, r_free, delta_p);
        system.solve(0.0, false).ok_or(IncrementFailure::Singular)
    }
}

struct Residual {
    free: Vec<f64>,
    free_norm: f64,
    reaction_norm: f64,
}

mod assembly;
mod continuation;
mod newton;
#[cfg(test)]
mod tests;

pub use assembly::element_stiffness;
pub use continuation::PseudoTransient;
