//! The linear algebra of a Newton iteration: the tangent stiffness `K = Σ_e V0·Bᵀ·(dP/dF)·B`
//! assembled at the free degrees of freedom from every element's tangent, with the
//! prescribed increment moved to the right-hand side, and solved by sparse Cholesky (sparse
//! LU where the tangent is not positive definite).

use faer::Side;
use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};

use super::{QuasiStatic, Tangent};
use crate::fe::dynamics::Model;
use crate::fe::mesh::TetGeometry;

impl QuasiStatic {
    /// The linear system `K_ff·δu_f = −r_f − K_fp·δu_p`.
    pub(super) fn assemble(
        &self,
        model: &Model,
        tangent: &[Tangent],
        r_free: &[f64],
        delta_p: &[f64],
    ) -> System {
        let mut rhs: Vec<f64> = r_free.iter().map(|r| -r).collect();
        let mut value_p = vec![0.0; self.free.len()];
        for (&(d, _), dp) in self.prescribed.iter().zip(delta_p) {
            value_p[d] = *dp;
        }
        let mut triplets = Vec::with_capacity(144 * model.elements());
        let mut diagonal = vec![0.0; self.free_count];
        for (e, tet) in model.mesh.tets.iter().enumerate() {
            let k = element_stiffness(&model.geometry[e], &tangent[e]);
            let dof = |a: usize, i: usize| 3 * tet[a] as usize + i;
            for a in 0..4 {
                for i in 0..3 {
                    let Some(row) = self.free[dof(a, i)] else {
                        continue;
                    };
                    for b in 0..4 {
                        for kk in 0..3 {
                            let v = k[3 * a + i][3 * b + kk];
                            match self.free[dof(b, kk)] {
                                Some(col) => {
                                    if col == row {
                                        diagonal[row] += v;
                                    }
                                    triplets.push(Triplet::new(row, col, v));
                                }
                                None => rhs[row] -= v * value_p[dof(b, kk)],
                            }
                        }
                    }
                }
            }
        }
        System {
            triplets,
            diagonal,
            rhs,
        }
    }
}

/// An assembled `K_ff·x = rhs`, as triplets (duplicates summed), with `K_ff`'s diagonal.
pub(super) struct System {
    triplets: Vec<Triplet<usize, usize, f64>>,
    diagonal: Vec<f64>,
    rhs: Vec<f64>,
}

impl System {
    /// `x` of `(K_ff + shift·|diag K_ff|)·x = rhs`, by sparse Cholesky; where that fails, by
    /// sparse LU unless `definite` (none then, nor where the system is singular). A degree of
    /// freedom the diagonal has (nearly) nothing on is shifted as the mean one.
    pub(super) fn solve(&self, shift: f64, definite: bool) -> Option<Vec<f64>> {
        let n = self.rhs.len();
        if n == 0 {
            return Some(Vec::new());
        }
        let mut triplets = std::borrow::Cow::Borrowed(&self.triplets);
        if shift > 0.0 {
            let mean = self.diagonal.iter().map(|d| d.abs()).sum::<f64>() / n as f64;
            let t = triplets.to_mut();
            for (i, d) in self.diagonal.iter().enumerate() {
                t.push(Triplet::new(i, i, shift * d.abs().max(1e-3 * mean)));
            }
        }
        let k = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &triplets).ok()?;
        let mut x = faer::Mat::<f64>::from_fn(n, 1, |i, _| self.rhs[i]);
        if let Ok(llt) = k.sp_cholesky(Side::Lower) {
            llt.solve_in_place(x.as_mut());
        } else if definite {
            return None;
        } else {
            k.sp_lu().ok()?.solve_in_place(x.as_mut());
        }
        let out: Vec<f64> = (0..n).map(|i| x[(i, 0)]).collect();
        out.iter().all(|v| v.is_finite()).then_some(out)
    }
}

/// The element stiffness `K_(a,i)(b,k) = V0·Σ_JL C_iJkL·∇N_a,J·∇N_b,L` (12×12, row `3a + i`).
pub fn element_stiffness(g: &TetGeometry, c: &Tangent) -> [[f64; 12]; 12] {
    let mut k = [[0.0; 12]; 12];
    for a in 0..4 {
        for b in 0..4 {
            let (ga, gb) = (g.grad[a], g.grad[b]);
            for i in 0..3 {
                for kk in 0..3 {
                    let mut v = 0.0;
                    for jj in 0..3 {
                        for l in 0..3 {
                            v += c[3 * i + jj][3 * kk + l] * ga[jj] * gb[l];
                        }
                    }
                    k[3 * a + i][3 * b + kk] = g.volume * v;
                }
            }
        }
    }
    k
}
