//! The atomic Hessian `∂²E/∂x∂x` of a pair potential, with the three rigid translations
//! lifted so that it is positive definite at a stable minimum: in double precision (for the
//! elastic tangents and the tests) or as the single-precision lower triangle a Cholesky
//! factor needs (the `newton` minimiser). Built from a neighbour list, so that a
//! [`super::Workspace`] can assemble it from the list it keeps.

use nalgebra::{DMatrix, Vector3};

use super::neighbour::NeighbourList;
use super::potential::PairPotential;

/// The atomic Hessian `∂²E/∂x∂x` (3N×3N) with the three translational zero modes lifted
/// (`H + λ·P_t`, λ the mean diagonal), so that it is positive definite at a stable minimum.
pub fn lifted_hessian<P: PairPotential>(
    potential: &P,
    cell: &super::Cell,
    types: &[u8],
    positions: &[[f64; 3]],
) -> DMatrix<f64> {
    let mut list = NeighbourList::new(potential.cutoff(), 0.0);
    list.build(cell, positions);
    let mut shifts = Vec::new();
    list.populate_shifts(cell, &mut shifts);
    lifted_hessian_with_list(potential, &list, &shifts, types, positions)
}

/// [`lifted_hessian`] from a neighbour list valid for `positions` (any skin: pairs beyond
/// the cutoff are skipped), `shifts[k]` the Cartesian vector of the list's image `k`.
pub fn lifted_hessian_with_list<P: PairPotential>(
    potential: &P,
    list: &NeighbourList,
    shifts: &[[f64; 3]],
    types: &[u8],
    positions: &[[f64; 3]],
) -> DMatrix<f64> {
    let n = positions.len();
    let mut hess = DMatrix::<f64>::zeros(3 * n, 3 * n);
    for_each_pair_block(potential, list, shifts, types, positions, |a, b, k| {
        for p in 0..3 {
            for q in 0..3 {
                hess[(3 * a + p, 3 * a + q)] += k[p][q];
                hess[(3 * b + p, 3 * b + q)] += k[p][q];
                hess[(3 * a + p, 3 * b + q)] -= k[p][q];
                hess[(3 * b + p, 3 * a + q)] -= k[p][q];
            }
        }
    });
    lift_translations(&mut hess);
    hess
}

thread_local! {
    /// This thread's spent single-precision Hessian, for its next assembly: a relaxation
    /// factorises many times, and a fresh 2.25 MB matrix each time (for 250 atoms) leaves the
    /// allocator's heaps fragmented between the kept factors.
    static SPARE_LOWER_F32: std::cell::RefCell<Option<faer::Mat<f32>>> =
        const { std::cell::RefCell::new(None) };
}

/// A zero `dim`×`dim` matrix: this thread's spare one when it has that size, else a new one.
fn zeroed_lower_f32(dim: usize) -> faer::Mat<f32> {
    let spare = SPARE_LOWER_F32.with(|s| s.borrow_mut().take());
    match spare {
        Some(mut m) if m.nrows() == dim && m.ncols() == dim => {
            m.as_mut().fill(0.0);
            m
        }
        _ => faer::Mat::<f32>::zeros(dim, dim),
    }
}

/// Hands a matrix of [`lifted_hessian_lower_f32`] back once it is spent (factorised), for
/// this thread's next assembly.
pub fn recycle_lower_f32(m: faer::Mat<f32>) {
    SPARE_LOWER_F32.with(|s| *s.borrow_mut() = Some(m));
}

/// The lower triangle of [`lifted_hessian_with_list`] in single precision (column-major,
/// the upper triangle left zero): what a single-precision Cholesky factor needs, assembled
/// without the double-precision matrix, its copy and its full translation update.
pub fn lifted_hessian_lower_f32<P: PairPotential>(
    potential: &P,
    list: &NeighbourList,
    shifts: &[[f64; 3]],
    types: &[u8],
    positions: &[[f64; 3]],
) -> faer::Mat<f32> {
    let n = positions.len();
    let dim = 3 * n;
    let mut hess = zeroed_lower_f32(dim);
    // Diagonal blocks sum many pairs: accumulate them in double precision.
    let mut diag = vec![[[0.0f64; 3]; 3]; n];
    for_each_pair_block(potential, list, shifts, types, positions, |a, b, k| {
        // the off-diagonal block (symmetric) goes where it lies in the lower triangle
        let (hi, lo) = if a > b { (a, b) } else { (b, a) };
        for q in 0..3 {
            let col = hess.col_as_slice_mut(3 * lo + q);
            for p in 0..3 {
                diag[a][p][q] += k[p][q];
                diag[b][p][q] += k[p][q];
                col[3 * hi + p] -= k[p][q] as f32;
            }
        }
    });
    let lambda = (diag
        .iter()
        .map(|k| k[0][0] + k[1][1] + k[2][2])
        .sum::<f64>()
        / dim as f64)
        .abs()
        .max(1.0);
    let lift = (lambda / n as f64) as f32;
    for b in 0..n {
        for q in 0..3 {
            let col = hess.col_as_slice_mut(3 * b + q);
            for p in q..3 {
                let own = if p == q { lambda / n as f64 } else { 0.0 };
                col[3 * b + p] = (diag[b][p][q] + own) as f32;
            }
            for a in b + 1..n {
                col[3 * a + q] += lift;
            }
        }
    }
    hess
}

/// The lifted Hessian as an operator: the pairs' 3×3 blocks, applied without forming the
/// 3N×3N matrix (a few hundred kB for 250 atoms against 4.5 MB dense), for iterative solves.
#[derive(Debug, Clone)]
pub struct PairHessian {
    /// `(a, b, k)`: the pair's block `k`; it adds `k` to the `(a, a)` and `(b, b)` blocks
    /// and `−k` to `(a, b)` and `(b, a)`.
    pairs: Vec<(u32, u32, [[f64; 3]; 3])>,
    atoms: usize,
    /// The translations' lift, as in [`lifted_hessian`] (λ the mean diagonal).
    lambda: f64,
}

impl PairHessian {
    /// The operator of `lifted_hessian(potential, cell, types, positions)`.
    pub fn new<P: PairPotential>(
        potential: &P,
        cell: &super::Cell,
        types: &[u8],
        positions: &[[f64; 3]],
    ) -> Self {
        let mut list = NeighbourList::new(potential.cutoff(), 0.0);
        list.build(cell, positions);
        let mut shifts = Vec::new();
        list.populate_shifts(cell, &mut shifts);
        let mut pairs = Vec::new();
        let mut trace = 0.0;
        for_each_pair_block(potential, &list, &shifts, types, positions, |a, b, k| {
            trace += 2.0 * (k[0][0] + k[1][1] + k[2][2]);
            pairs.push((a as u32, b as u32, *k));
        });
        let atoms = positions.len();
        let lambda = (trace / (3 * atoms).max(1) as f64).abs().max(1.0);
        Self {
            pairs,
            atoms,
            lambda,
        }
    }

    /// `y = (H + λ·P_t)·x` for vectors of length 3N.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        let n = self.atoms;
        assert!(x.len() == 3 * n && y.len() == 3 * n, "vectors of length 3N");
        let mut mean = [0.0; 3];
        for a in 0..n {
            for p in 0..3 {
                mean[p] += x[3 * a + p];
            }
        }
        for ya in y.chunks_exact_mut(3) {
            for p in 0..3 {
                ya[p] = self.lambda / n as f64 * mean[p];
            }
        }
        for (a, b, k) in &self.pairs {
            let (a, b) = (3 * *a as usize, 3 * *b as usize);
            for p in 0..3 {
                let mut d = 0.0;
                for q in 0..3 {
                    d += k[p][q] * (x[a + q] - x[b + q]);
                }
                y[a + p] += d;
                y[b + p] -= d;
            }
        }
    }
}

/// Calls `f(a, b, k)` for every pair of the list within the cutoff, `k` the pair's 3×3
/// Hessian block `∂²V/∂r_a∂r_a` (the `(a, b)` block is `−k`).
fn for_each_pair_block<P: PairPotential>(
    potential: &P,
    list: &NeighbourList,
    shifts: &[[f64; 3]],
    types: &[u8],
    positions: &[[f64; 3]],
    mut f: impl FnMut(usize, usize, &[[f64; 3]; 3]),
) {
    let rc_sq = potential.cutoff() * potential.cutoff();
    for a in 0..positions.len() {
        let (js, imgs) = list.neighbours_of(a);
        let ra = Vector3::from(positions[a]);
        for (&b, &img) in js.iter().zip(imgs) {
            let b = b as usize;
            if a == b {
                continue;
            }
            let d = Vector3::from(positions[b]) - ra + Vector3::from(shifts[img as usize]);
            let r_sq = d.norm_squared();
            if r_sq >= rc_sq {
                continue;
            }
            let pair = potential.pair_index(types[a] as usize, types[b] as usize);
            let (_, fpair) = potential.energy_fpair(pair, r_sq);
            let r = r_sq.sqrt();
            let phi = -fpair;
            let dphi_over_r = (potential.second_derivative(pair, r_sq) / r - phi / r) / r;
            let mut k = [[0.0; 3]; 3];
            for p in 0..3 {
                for q in 0..3 {
                    k[p][q] = dphi_over_r * d[p] * d[q];
                }
                k[p][p] += phi;
            }
            f(a, b, &k);
        }
    }
}

fn lift_translations(hess: &mut DMatrix<f64>) {
    let n = hess.nrows() / 3;
    let lambda = hess.diagonal().mean().abs().max(1.0);
    for a in 0..n {
        for b in 0..n {
            for p in 0..3 {
                hess[(3 * a + p, 3 * b + p)] += lambda / n as f64;
            }
        }
    }
}
