//! Hessian and elastic tangents of a relaxed cell.
//!
//! With reference pair vectors `D = F⁻¹·d` held fixed, the energy is `E(F) = Σ V(|F·D|)` and
//! the affine (Born) tangent is `A = (1/Ω0) ∂²E/∂F∂F`. Relaxation adds the non-affine
//! correction: with `H = ∂²E/∂x∂x` the atomic Hessian and `Ξ = ∂²E/∂x∂F`, the relaxed tangent
//! of the first Piola–Kirchhoff stress is
//!
//! `dP/dF = A − (1/Ω0) Ξᵀ H⁺ Ξ`,
//!
//! `H⁺` the inverse on the complement of the three rigid translations (Ξ has no component
//! along them). Components are indexed `iJ = 3i + J`, so `tangent[iJ][kL] = dP_iJ/dF_kL`.
//! Reduced LJ units.

use nalgebra::{DMatrix, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

pub use super::hessian::{
    PairHessian, lifted_hessian, lifted_hessian_lower_f32, lifted_hessian_with_list,
};
use super::minimise::LowerFactor;
use super::neighbour::NeighbourList;
use super::potential::PairPotential;
use super::system::System;
use crate::error::base::AtomisticError;

/// Born and relaxed tangents `dP_iJ/dF_kL` (9×9, row-major `iJ = 3i + J`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ElasticTangent {
    pub born: [[f64; 9]; 9],
    pub relaxed: [[f64; 9]; 9],
}

/// Isotropic averages of a stiffness and the longitudinal wave speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IsotropicModuli {
    pub bulk: f64,
    pub shear: f64,
    /// sqrt((K + 4G/3)/ρ) with ρ the mass density (unit masses: number density).
    pub longitudinal_wave_speed: f64,
}

/// Isotropic (Voigt) projection of a 9×9 stiffness at zero stress.
pub fn isotropic_moduli(c: &[[f64; 9]; 9], mass_density: f64) -> IsotropicModuli {
    let idx = |i: usize, j: usize| 3 * i + j;
    let mut iijj = 0.0;
    let mut ijij = 0.0;
    for i in 0..3 {
        for j in 0..3 {
            iijj += c[idx(i, i)][idx(j, j)];
            ijij += c[idx(i, j)][idx(i, j)];
        }
    }
    let bulk = iijj / 9.0;
    let shear = (3.0 * ijij - iijj) / 30.0;
    IsotropicModuli {
        bulk,
        shear,
        longitudinal_wave_speed: ((bulk + 4.0 * shear / 3.0) / mass_density).sqrt(),
    }
}

/// The Born tangent, Ξ and the Hessian of `system` whose reference is `h0 = F⁻¹·h`.
pub fn relaxed_tangent<P: PairPotential>(
    potential: &P,
    system: &System,
    f: &Matrix3<f64>,
) -> Result<ElasticTangent, AtomisticError> {
    let (born, xi, omega0) = born_and_xi(potential, system, f)?;
    // H + λ·P_t (translations lifted) is positive definite at a stable minimum.
    let hess = lifted_hessian(potential, &system.cell, &system.types, &system.positions);
    let chol = hess.cholesky().ok_or_else(not_a_minimum)?;
    let y = chol.solve(&xi);
    Ok(tangent_of(born, &xi, &y, omega0))
}

fn not_a_minimum() -> AtomisticError {
    AtomisticError::NonFinite {
        what: "tangent: the Hessian is not positive definite (the cell is not at a stable minimum)"
            .into(),
    }
}

/// `born/Ω0` and `born/Ω0 − Ξᵀ·y/Ω0` with `y = H⁺·Ξ`.
fn tangent_of(
    mut born: [[f64; 9]; 9],
    xi: &DMatrix<f64>,
    y: &DMatrix<f64>,
    omega0: f64,
) -> ElasticTangent {
    let corr = xi.transpose() * y;
    let mut relaxed = [[0.0; 9]; 9];
    for p in 0..9 {
        for q in 0..9 {
            born[p][q] /= omega0;
            relaxed[p][q] = born[p][q] - corr[(p, q)] / omega0;
        }
    }
    ElasticTangent { born, relaxed }
}

/// How [`relaxed_tangent_kept`] solved `H·y = Ξ`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TangentSolve {
    /// Conjugate gradients preconditioned by the kept factor, in this many iterations.
    Preconditioned(usize),
    /// A new double-precision Cholesky factorisation of the dense Hessian.
    Factorised,
}

/// Relative residual at which the preconditioned solve of [`relaxed_tangent_kept`] stops.
/// The tangent then matches the factorised one to about seven digits
/// (tests/stress.rs), far more than Newton's iterations need; 1e-9 took 10 iterations
/// against 7.
pub const KEPT_TANGENT_RTOL: f64 = 1e-6;

/// The relaxed tangent as [`relaxed_tangent`] defines it, solving `H·y = Ξ` by conjugate
/// gradients on the pair Hessian preconditioned by `kept`, a Cholesky factor of a Hessian
/// near this one (the `newton` minimiser's: single precision, perhaps a few steps stale).
/// Nine columns of a few iterations each cost a few triangular solves, against a new
/// factorisation (docs/solver.md). Without a factor, or if the iteration stalls, the dense
/// Hessian is factorised in double precision.
pub fn relaxed_tangent_kept<P: PairPotential>(
    potential: &P,
    system: &System,
    f: &Matrix3<f64>,
    kept: Option<&LowerFactor>,
) -> Result<(ElasticTangent, TangentSolve), AtomisticError> {
    let (born, xi, omega0) = born_and_xi(potential, system, f)?;
    if let Some(factor) = kept.filter(|l| l.order() == xi.nrows()) {
        let h = PairHessian::new(potential, &system.cell, &system.types, &system.positions);
        if let Some((y, iterations)) = preconditioned_solve(&h, factor, &xi, 60) {
            let t = tangent_of(born, &xi, &y, omega0);
            return Ok((t, TangentSolve::Preconditioned(iterations)));
        }
    }
    let hess = lifted_hessian(potential, &system.cell, &system.types, &system.positions);
    let n = hess.nrows();
    let a = faer::Mat::<f64>::from_fn(n, n, |i, j| hess[(i, j)]);
    let llt = a.llt(faer::Side::Lower).map_err(|_| not_a_minimum())?;
    let mut rhs = faer::Mat::<f64>::from_fn(n, 9, |i, j| xi[(i, j)]);
    {
        use faer::linalg::solvers::Solve;
        llt.solve_in_place(rhs.as_mut());
    }
    let y = DMatrix::from_fn(n, 9, |i, j| rhs[(i, j)]);
    Ok((tangent_of(born, &xi, &y, omega0), TangentSolve::Factorised))
}

/// Preconditioned conjugate gradients for the nine columns of `H·y = Ξ`; the largest number
/// of iterations a column took, or none when a column misses [`KEPT_TANGENT_RTOL`] within
/// `max_iterations` (or the preconditioner is not positive on it).
fn preconditioned_solve(
    h: &PairHessian,
    m: &LowerFactor,
    xi: &DMatrix<f64>,
    max_iterations: usize,
) -> Option<(DMatrix<f64>, usize)> {
    let n = xi.nrows();
    let mut y = DMatrix::<f64>::zeros(n, 9);
    let mut most = 0;
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    for c in 0..9 {
        let b: Vec<f64> = xi.column(c).iter().copied().collect();
        let b_norm = dot(&b, &b).sqrt();
        if b_norm == 0.0 {
            continue;
        }
        let mut x = vec![0.0; n];
        let mut r = b.clone();
        let mut z = r.clone();
        m.solve_in_place(&mut z);
        let mut p = z.clone();
        let mut rz = dot(&r, &z);
        let mut hp = vec![0.0; n];
        let mut done = false;
        for it in 1..=max_iterations {
            h.apply(&p, &mut hp);
            let php = dot(&p, &hp);
            if !(php > 0.0 && rz > 0.0) {
                return None;
            }
            let alpha = rz / php;
            for i in 0..n {
                x[i] += alpha * p[i];
                r[i] -= alpha * hp[i];
            }
            if dot(&r, &r).sqrt() <= KEPT_TANGENT_RTOL * b_norm {
                most = most.max(it);
                done = true;
                break;
            }
            z.copy_from_slice(&r);
            m.solve_in_place(&mut z);
            let rz_new = dot(&r, &z);
            let beta = rz_new / rz;
            rz = rz_new;
            for i in 0..n {
                p[i] = z[i] + beta * p[i];
            }
        }
        if !done {
            return None;
        }
        y.column_mut(c).copy_from_slice(&x);
    }
    Some((y, most))
}

/// The unscaled Born tangent, Ξ and the reference volume.
type BornAndXi = ([[f64; 9]; 9], DMatrix<f64>, f64);

/// The unscaled Born tangent `∂²E/∂F∂F`, Ξ `= ∂²E/∂x∂F` (3N×9) and the reference volume.
fn born_and_xi<P: PairPotential>(
    potential: &P,
    system: &System,
    f: &Matrix3<f64>,
) -> Result<BornAndXi, AtomisticError> {
    let n = system.len();
    let f_inv = f.try_inverse().ok_or(AtomisticError::InvertedDeformation {
        det: f.determinant(),
        context: " (tangent)".into(),
    })?;
    let omega0 = system.cell.volume() / f.determinant();
    let rc_sq = potential.cutoff() * potential.cutoff();
    let mut list = NeighbourList::new(potential.cutoff(), 0.0);
    list.build(&system.cell, &system.positions);
    let mut shifts = Vec::new();
    list.populate_shifts(&system.cell, &mut shifts);

    let mut born = [[0.0f64; 9]; 9];
    let dim = 3 * n;
    let mut xi = DMatrix::<f64>::zeros(dim, 9);
    for a in 0..n {
        let (js, imgs) = list.neighbours_of(a);
        let ra = Vector3::from(system.positions[a]);
        for (&b, &img) in js.iter().zip(imgs) {
            let b = b as usize;
            let d = Vector3::from(system.positions[b]) - ra + Vector3::from(shifts[img as usize]);
            let r_sq = d.norm_squared();
            if r_sq >= rc_sq {
                continue;
            }
            let pair = potential.pair_index(system.types[a] as usize, system.types[b] as usize);
            let (_, fpair) = potential.energy_fpair(pair, r_sq);
            let r = r_sq.sqrt();
            let phi = -fpair; // V'(r)/r
            let v2 = potential.second_derivative(pair, r_sq);
            let dphi_over_r = (v2 / r - phi / r) / r; // φ'(r)/r
            let dd = f_inv * d; // reference pair vector D
            for i in 0..3 {
                for jj in 0..3 {
                    for k in 0..3 {
                        for l in 0..3 {
                            let mut v = dphi_over_r * d[i] * dd[jj] * d[k] * dd[l];
                            if i == k {
                                v += phi * dd[jj] * dd[l];
                            }
                            born[3 * i + jj][3 * k + l] += v;
                        }
                    }
                }
            }
            if a == b {
                continue; // a self image moves rigidly with its atom
            }
            // T_{k,iJ} = ∂(φ d_i D_J)/∂x_{b,k}
            for k in 0..3 {
                for i in 0..3 {
                    for jj in 0..3 {
                        let mut t =
                            dphi_over_r * d[k] * d[i] * dd[jj] + phi * d[i] * f_inv[(jj, k)];
                        if i == k {
                            t += phi * dd[jj];
                        }
                        xi[(3 * b + k, 3 * i + jj)] += t;
                        xi[(3 * a + k, 3 * i + jj)] -= t;
                    }
                }
            }
        }
    }
    Ok((born, xi, omega0))
}
