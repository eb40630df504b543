//! Newton's method with a reused Hessian factorisation (the chord / modified Newton method),
//! in the spirit of the paper's eq. (9).
//!
//! A Cholesky factor of the (translation-lifted) Hessian is computed once and used for many
//! steps, each checked by the strong-Wolfe line search; it is recomputed when the gradient
//! stops contracting quickly. Across the small strain increments of an AQS path the Hessian
//! barely changes, so one factor serves many relaxations. The steps are L-BFGS steps with the
//! factor as the initial inverse Hessian: the secant pairs of the relaxation correct the
//! stale factor, so the gradient contracts by orders of magnitude a step instead of the
//! chord method's fixed ratio. Where the Hessian is not positive definite (at an
//! instability) the steps are plain L-BFGS steps — the path CG and L-BFGS take, so AQS
//! curves stay in the same basins as theirs — and a factorisation is tried again each time
//! the gradient has fallen by [`StaleNewton::retry_drop`]: past the saddle, in the new basin,
//! a fresh factor finishes the relaxation in a few steps.

use std::sync::Arc;

use super::line_search::{LineSearch, LineSearchFailure, alpha_limit};
use super::{Lbfgs, MinState, MinimiseSettings, Minimiser, Objective, StopReason, dot};

/// A shareable Cholesky factor `L` (lower, column-major) of a Hessian, `H = L·Lᵀ`.
#[derive(Clone)]
pub struct HessianFactor(pub Arc<LowerFactor>);

/// Lower-triangular factor, packed by columns (column j holds rows j..n, contiguous), in
/// single precision: it only preconditions — the gradient, the line search and the
/// convergence test stay in double precision, so the minimum found is the same. Packing halves
/// the memory a point keeps (750 unknowns: 1.1 MB), and the solves, which are memory-bound,
/// run in f32 with AVX2 where the CPU has it.
pub struct LowerFactor {
    n: usize,
    l: Vec<f32>,
}

impl LowerFactor {
    /// Factorise a symmetric matrix (f64, only its lower triangle is read) in single
    /// precision; `None` if it is not positive definite.
    #[cfg(test)]
    fn factorise(h: &nalgebra::DMatrix<f64>) -> Option<Self> {
        let n = h.nrows();
        Self::factorise_lower(faer::Mat::<f32>::from_fn(n, n, |i, j| h[(i, j)] as f32))
    }

    /// Factorise in place a symmetric matrix of which only the lower triangle is read;
    /// `None` if it is not positive definite.
    pub fn factorise_lower(mut a: faer::Mat<f32>) -> Option<Self> {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::cholesky::llt::factor::{
            LltRegularization, cholesky_in_place, cholesky_in_place_scratch,
        };
        let n = a.nrows();
        let par = faer::Par::Seq;
        let mut buf = MemBuffer::new(cholesky_in_place_scratch::<f32>(n, par, Default::default()));
        cholesky_in_place(
            a.as_mut(),
            LltRegularization::default(),
            par,
            MemStack::new(&mut buf),
            Default::default(),
        )
        .ok()?;
        let mut l = Vec::with_capacity(n * (n + 1) / 2);
        for j in 0..n {
            l.extend_from_slice(&a.col_as_slice(j)[j..]);
        }
        let f = Self { n, l };
        f.l.iter().all(|v| v.is_finite()).then_some(f)
    }

    /// The order of the factorised matrix.
    pub fn order(&self) -> usize {
        self.n
    }

    fn column(&self, j: usize) -> &[f32] {
        let a = packed_offset(self.n, j);
        &self.l[a..a + self.n - j]
    }

    /// Solve `L·Lᵀ·x = b` in place.
    pub fn solve_in_place(&self, x: &mut [f64]) {
        assert_eq!(x.len(), self.n, "right-hand side of the wrong length");
        let mut y: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                // SAFETY: the CPU was just checked to support AVX2 and FMA.
                unsafe { self.solve_avx2(&mut y) };
            } else {
                self.solve_f32(&mut y);
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.solve_f32(&mut y);
        x.iter_mut().zip(&y).for_each(|(a, b)| *a = *b as f64);
    }

    /// [`Self::solve_f32`] with explicit 8-wide fused multiply-adds, four columns at a time
    /// (each segment of y is loaded and stored once per four columns, not once per column).
    /// Left to the compiler, the backward dot products came out as 2- and 4-wide pieces: 76 µs
    /// for order 750 against 60 µs one column at a time with FMA (see `benches/minimise.rs`,
    /// `newton/solve_750`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn solve_avx2(&self, y: &mut [f32]) {
        use std::arch::x86_64::*;
        let n = self.n;
        let blocks = n / 4;
        // forward: L z = b
        for b in 0..blocks {
            let j = 4 * b;
            let c: [&[f32]; 4] = std::array::from_fn(|q| self.column(j + q));
            let mut z = [0.0f32; 4];
            for q in 0..4 {
                z[q] = y[j + q] / c[q][0];
                for r in q + 1..4 {
                    y[j + r] -= c[q][r - q] * z[q];
                }
            }
            y[j..j + 4].copy_from_slice(&z);
            let rest = &mut y[j + 4..];
            let m = rest.len();
            let cs: [&[f32]; 4] = std::array::from_fn(|q| &c[q][4 - q..]);
            let vz: [__m256; 4] = std::array::from_fn(|q| _mm256_set1_ps(z[q]));
            let mut k = 0;
            while k + 8 <= m {
                // SAFETY: k + 8 ≤ m, the length of `rest` and of every `cs[q]`.
                unsafe {
                    let mut a = _mm256_loadu_ps(rest.as_ptr().add(k));
                    for q in 0..4 {
                        a = _mm256_fnmadd_ps(_mm256_loadu_ps(cs[q].as_ptr().add(k)), vz[q], a);
                    }
                    _mm256_storeu_ps(rest.as_mut_ptr().add(k), a);
                }
                k += 8;
            }
            for i in k..m {
                rest[i] -= cs[0][i] * z[0] + cs[1][i] * z[1] + cs[2][i] * z[2] + cs[3][i] * z[3];
            }
        }
        for j in 4 * blocks..n {
            let col = self.column(j);
            let zj = y[j] / col[0];
            y[j] = zj;
            for (yi, lij) in y[j + 1..].iter_mut().zip(&col[1..]) {
                *yi -= *lij * zj;
            }
        }
        // backward: Lᵀ x = z; the columns past the last whole block one at a time
        for j in (4 * blocks..n).rev() {
            let col = self.column(j);
            let s: f32 = y[j + 1..].iter().zip(&col[1..]).map(|(a, b)| a * b).sum();
            y[j] = (y[j] - s) / col[0];
        }
        for b in (0..blocks).rev() {
            let j = 4 * b;
            let c: [&[f32]; 4] = std::array::from_fn(|q| self.column(j + q));
            // the four dot products with the solved part below the block, y loaded once
            let ys = &y[j + 4..];
            let m = ys.len();
            let cs: [&[f32]; 4] = std::array::from_fn(|q| &c[q][4 - q..]);
            let mut acc = [_mm256_setzero_ps(); 4];
            let mut k = 0;
            while k + 8 <= m {
                // SAFETY: k + 8 ≤ m, the length of `ys` and of every `cs[q]`.
                unsafe {
                    let yv = _mm256_loadu_ps(ys.as_ptr().add(k));
                    for q in 0..4 {
                        acc[q] =
                            _mm256_fmadd_ps(_mm256_loadu_ps(cs[q].as_ptr().add(k)), yv, acc[q]);
                    }
                }
                k += 8;
            }
            let mut dot = [0.0f32; 4];
            for q in 0..4 {
                let mut lanes = [0.0f32; 8];
                // SAFETY: `lanes` holds eight f32.
                unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), acc[q]) };
                dot[q] = lanes.iter().sum::<f32>()
                    + ys[k..]
                        .iter()
                        .zip(&cs[q][k..])
                        .map(|(a, b)| a * b)
                        .sum::<f32>();
            }
            // the 4×4 triangle of the block, bottom up
            for q in (0..4).rev() {
                let mut v = y[j + q] - dot[q];
                for r in q + 1..4 {
                    v -= c[q][r - q] * y[j + r];
                }
                y[j + q] = v / c[q][0];
            }
        }
    }

    #[inline(always)]
    fn solve_f32(&self, y: &mut [f32]) {
        let n = self.n;
        // forward: L z = b, column by column (axpy over a contiguous column)
        for j in 0..n {
            let col = self.column(j);
            let zj = y[j] / col[0];
            y[j] = zj;
            for (yi, lij) in y[j + 1..].iter_mut().zip(&col[1..]) {
                *yi -= *lij * zj;
            }
        }
        // backward: Lᵀ x = z, one dot product per column (eight partial sums vectorise)
        for j in (0..n).rev() {
            let col = self.column(j);
            let mut acc = [0.0f32; 8];
            let (ys, ls) = (&y[j + 1..], &col[1..]);
            let mut yc = ys.chunks_exact(8);
            let mut lc = ls.chunks_exact(8);
            for (a, b) in (&mut yc).zip(&mut lc) {
                for k in 0..8 {
                    acc[k] += a[k] * b[k];
                }
            }
            let mut s = acc.iter().sum::<f32>();
            for (a, b) in yc.remainder().iter().zip(lc.remainder()) {
                s += a * b;
            }
            y[j] = (y[j] - s) / col[0];
        }
    }
}

/// Offset of column `j` in a packed lower factor of order `n`: the columns before it hold
/// `n + (n−1) + … + (n−j+1)` entries.
#[inline]
fn packed_offset(n: usize, j: usize) -> usize {
    j * n - j * j.saturating_sub(1) / 2
}

/// Two factors are equal when they are the same factor.
impl PartialEq for HessianFactor {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// Saved as its order and the f32 factor (for checkpoints: a resumed relaxation then uses
/// the very factor the interrupted one would have).
impl serde::Serialize for HessianFactor {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        (self.0.n, &self.0.l).serialize(serializer)
    }
}

impl<'de> serde::Deserialize<'de> for HessianFactor {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let (n, l): (usize, Vec<f32>) = serde::Deserialize::deserialize(deserializer)?;
        if n.checked_mul(n + 1).map(|m| m / 2) != Some(l.len()) {
            return Err(serde::de::Error::custom(format!(
                "Hessian factor of order {n} with {} entries",
                l.len()
            )));
        }
        Ok(Self(Arc::new(LowerFactor { n, l })))
    }
}

impl HessianFactor {
    /// Bytes the factor takes in memory.
    pub fn bytes(&self) -> usize {
        self.0.l.len() * 4
    }
}

impl std::fmt::Debug for HessianFactor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "HessianFactor({}×{})", self.0.n, self.0.n)
    }
}

/// Largest atomic force below which a slow contraction no longer asks for a new factor:
/// 1000 times the force tolerance (within three decades of convergence the contraction
/// ratio of the last steps is mostly round-off, and a factorisation costs ≈ 20 force
/// evaluations), but never above 1e-5. Without the cap a loose tolerance switched the test
/// off for most of a relaxation — at `ftol = 1e-4` (floor 0.1) a stale factor was kept
/// however slowly it contracted: the exact cyclic-shear cube took 594,173 force evaluations
/// against 244,929 with the cap (docs/ablation/cyclic-shear.md). At the scenes' 1e-8 and
/// below the cap changes nothing.
pub(crate) fn stale_test_floor(ftol: f64) -> f64 {
    (1e3 * ftol).min(1e-5)
}

/// Modified Newton with a stale factor, accelerated by L-BFGS corrections.
///
/// Each step is the L-BFGS two-loop direction with the kept factor's inverse as the initial
/// Hessian: with a fresh factor that is Newton's step; with a stale one the secant pairs of
/// this relaxation correct it where the Hessian has changed, so the gradient contracts much
/// faster than the bare chord method's (≈ 0.25 a step on the glass cells). Where a
/// factorisation fails (an indefinite Hessian at an instability) the steps are plain L-BFGS
/// steps (the scaled identity as the initial Hessian) until a new factorisation, tried each
/// time the gradient has fallen by [`StaleNewton::retry_drop`], succeeds; the old factor is
/// kept for the next relaxation.
#[derive(Debug)]
pub struct StaleNewton {
    pub line_search: LineSearch,
    /// Refactorise when `|g_new| > contraction · |g_old|`.
    pub contraction: f64,
    /// After a failed factorisation, try again once the gradient norm has fallen by this
    /// factor.
    pub retry_drop: f64,
    factor: Option<HessianFactor>,
    refactor: bool,
    /// A factorisation failed in this relaxation: the next try waits for the gradient norm
    /// to fall below `retry_below`.
    failed: bool,
    retry_below: f64,
    /// The correction pairs and the direction.
    corrections: Lbfgs,
    /// Factorisations tried (each assembles the Hessian), and those that found it indefinite.
    pub factorisations: usize,
    pub failed_factorisations: usize,
    /// Directions solved with the factor.
    pub solves: usize,
    x_trial: Vec<f64>,
    g_trial: Vec<f64>,
}

impl Default for StaleNewton {
    fn default() -> Self {
        Self {
            line_search: LineSearch::with_curvature(0.9),
            contraction: Self::DEFAULT_CONTRACTION,
            retry_drop: 0.1,
            factor: None,
            refactor: false,
            failed: false,
            retry_below: 0.0,
            corrections: Lbfgs::default(),
            factorisations: 0,
            failed_factorisations: 0,
            solves: 0,
            x_trial: Vec::new(),
            g_trial: Vec::new(),
        }
    }
}

impl StaleNewton {
    /// The default of [`StaleNewton::contraction`].
    pub const DEFAULT_CONTRACTION: f64 = 0.7;

    /// Start from a factor kept from an earlier relaxation.
    pub fn with_factor(factor: Option<HessianFactor>) -> Self {
        Self {
            factor,
            ..Self::default()
        }
    }

    /// The factor to keep for the next relaxation.
    pub fn into_factor(self) -> Option<HessianFactor> {
        self.factor
    }

    /// Factorise at `x`; on failure keep the old factor and schedule the next try.
    fn factorise(&mut self, problem: &mut dyn Objective, x: &[f64], g_norm: f64) -> bool {
        self.refactor = false;
        let Some(h) = problem.hessian_lower_f32(x) else {
            return false;
        };
        self.factorisations += 1;
        match LowerFactor::factorise_lower(h) {
            Some(c) => {
                self.factor = Some(HessianFactor(Arc::new(c)));
                self.failed = false;
                self.corrections.clear_pairs();
                true
            }
            None => {
                self.failed_factorisations += 1;
                self.failed = true;
                self.retry_below = self.retry_drop * g_norm;
                false
            }
        }
    }

    fn compute_direction(&mut self, g: &[f64]) {
        // After a failed factorisation the old factor is a poor guide across the instability
        // (and leads into other basins than steepest-descent-like paths): the scaled identity.
        let factor = if self.failed {
            None
        } else {
            self.factor.as_ref().map(|f| &*f.0)
        };
        self.solves += usize::from(factor.is_some());
        self.corrections.direction_with(g, factor);
    }
}

impl Minimiser for StaleNewton {
    fn name(&self) -> &'static str {
        "newton"
    }

    fn reset(&mut self, _state: &MinState) {
        self.refactor = false;
        self.failed = false;
        self.corrections.clear_pairs();
    }

    fn iterate(
        &mut self,
        problem: &mut dyn Objective,
        state: &mut MinState,
        settings: &MinimiseSettings,
    ) -> Result<(), StopReason> {
        let g_norm = dot(&state.grad, &state.grad).sqrt();
        let mut fresh = false;
        if (self.factor.is_none() || self.refactor || self.failed)
            && (!self.failed || g_norm < self.retry_below)
        {
            fresh = self.factorise(problem, &state.x, g_norm);
        }
        self.compute_direction(&state.grad);
        if dot(self.corrections.direction(), &state.grad) >= 0.0 {
            // The pairs spoiled the direction (or round-off did): the preconditioner alone.
            self.corrections.clear_pairs();
            self.compute_direction(&state.grad);
            if dot(self.corrections.direction(), &state.grad) >= 0.0 {
                if fresh {
                    return Err(StopReason::LineSearchFailed);
                }
                if self.failed {
                    return Err(StopReason::LineSearchFailed);
                }
                self.refactor = true;
                return Ok(());
            }
        }
        self.corrections.mark(state);
        let alpha_max = alpha_limit(self.corrections.direction(), settings.max_step);
        match self.line_search.search(
            problem,
            state,
            self.corrections.direction(),
            1.0,
            alpha_max,
            &mut self.x_trial,
            &mut self.g_trial,
        ) {
            Ok(_) => {}
            Err(LineSearchFailure::NonFinite) => return Err(StopReason::NonFinite),
            Err(_) if self.corrections.has_pairs() => {
                self.corrections.clear_pairs();
                return Ok(());
            }
            Err(_) if fresh || self.failed => return Err(StopReason::LineSearchFailed),
            Err(_) => {
                self.refactor = true;
                return Ok(());
            }
        }
        self.corrections.record_pair(state);
        let g_new = dot(&state.grad, &state.grad).sqrt();
        // Slow contraction means the factor is stale — unless the gradient is already near
        // the round-off floor, where the ratio says nothing about the factor.
        let floor = stale_test_floor(settings.ftol) * (state.grad.len() as f64 / 3.0).sqrt();
        if g_new > self.contraction * g_norm && g_norm > floor {
            self.refactor = true;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    #[test]
    fn factor_solve_matches_nalgebra() {
        // orders 4k … 4k+3: the blocked loops, the eight-wide ones and their remainders all run
        for n in [37, 76, 77, 78, 83] {
            let a = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 5) as f64 - 2.0);
            let h = &a * a.transpose() + DMatrix::identity(n, n) * n as f64;
            let c = h.clone().cholesky().unwrap();
            let b = DVector::from_fn(n, |i, _| i as f64 - 1.5);
            // the portable loops and the fused AVX2 kernel agree to f32 round-off
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                let f = LowerFactor::factorise(&h).unwrap();
                let mut portable: Vec<f32> = b.iter().map(|&v| v as f32).collect();
                let mut fused = portable.clone();
                f.solve_f32(&mut portable);
                // SAFETY: the CPU supports AVX2 and FMA (checked above).
                unsafe { f.solve_avx2(&mut fused) };
                let top = portable.iter().fold(0.0f32, |m, v| m.max(v.abs()));
                for (p, q) in portable.iter().zip(&fused) {
                    assert!((p - q).abs() <= 1e-5 * top, "{p} against {q}");
                }
            }
            let expect = c.solve(&b);
            let mut x: Vec<f64> = b.iter().copied().collect();
            LowerFactor::factorise(&h).unwrap().solve_in_place(&mut x);
            for k in 0..n {
                assert!((x[k] - expect[k]).abs() < 1e-5 * expect.amax(), "{k}");
            }
        }
    }

    #[test]
    fn indefinite_matrix_has_no_factor() {
        let mut h = DMatrix::<f64>::identity(9, 9);
        h[(4, 4)] = -1.0;
        assert!(LowerFactor::factorise(&h).is_none());
    }

    /// A separable double well in three variables, `Σ (x² − 1)² + (y² − 1)²/4 + z²`, with
    /// its exact Hessian: indefinite near x = 0, convex near the minima.
    struct DoubleWell;

    impl Objective for DoubleWell {
        fn dim(&self) -> usize {
            3
        }
        fn evaluate(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
            grad[0] = 4.0 * x[0] * (x[0] * x[0] - 1.0);
            grad[1] = x[1] * (x[1] * x[1] - 1.0);
            grad[2] = 2.0 * x[2];
            (x[0] * x[0] - 1.0).powi(2) + 0.25 * (x[1] * x[1] - 1.0).powi(2) + x[2] * x[2]
        }
        fn hessian(&mut self, x: &[f64]) -> Option<DMatrix<f64>> {
            Some(DMatrix::from_diagonal(&DVector::from_vec(vec![
                12.0 * x[0] * x[0] - 4.0,
                3.0 * x[1] * x[1] - 1.0,
                2.0,
            ])))
        }
    }

    /// `½ xᵀA x − bᵀx` with its Hessian.
    struct Quadratic {
        a: DMatrix<f64>,
        b: DVector<f64>,
    }

    impl Objective for Quadratic {
        fn dim(&self) -> usize {
            self.b.len()
        }
        fn evaluate(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
            let x = DVector::from_column_slice(x);
            let g = &self.a * &x - &self.b;
            grad.copy_from_slice(g.as_slice());
            0.5 * x.dot(&(&self.a * &x)) - self.b.dot(&x)
        }
        fn hessian(&mut self, _x: &[f64]) -> Option<DMatrix<f64>> {
            Some(self.a.clone())
        }
    }

    #[test]
    fn a_loose_tolerance_still_replaces_a_stale_factor() {
        // A kept factor of another Hessian (the same eigenvalues 1…30 in reverse order): it
        // contracts slowly. The largest force starts at 0.05, well inside 1000·ftol for
        // ftol = 1e-4, where the stale-factor test used to be switched off: the relaxation
        // crawled on the old factor and its L-BFGS corrections. With the floor capped at 1e-5
        // the first slow step asks for a factor, and Newton's steps finish.
        let n = 30;
        let diag = |k: usize| 30f64.powf(k as f64 / (n - 1) as f64);
        let a = DMatrix::from_fn(n, n, |i, j| if i == j { diag(i) } else { 0.0 });
        let old = DMatrix::from_fn(n, n, |i, j| if i == j { diag(n - 1 - i) } else { 0.0 });
        let b = DVector::from_fn(n, |i, _| 0.05 * if i % 2 == 0 { 1.0 } else { -0.7 });
        let settings = MinimiseSettings {
            ftol: 1e-4,
            ..Default::default()
        };
        let stale = LowerFactor::factorise(&old).unwrap();
        let mut m = StaleNewton::with_factor(Some(HessianFactor(Arc::new(stale))));
        let mut problem = Quadratic { a, b };
        let (_, report) = super::super::minimise(&mut m, &mut problem, vec![0.0; n], &settings);
        assert!(report.stop.is_converged(), "{report:?}");
        assert!(
            m.factorisations >= 1,
            "the stale factor was kept: {report:?}"
        );
        assert!(report.evaluations <= 12, "{report:?}");
        assert_eq!(
            stale_test_floor(1e-8),
            1e-5,
            "the scenes' tolerance is not capped"
        );
        assert!((stale_test_floor(1e-10) - 1e-7).abs() < 1e-20);
    }

    #[test]
    fn newton_comes_back_after_the_lbfgs_fallback() {
        // From near the barrier top the Hessian is indefinite and there is no factor yet:
        // L-BFGS steps take over, and once the gradient has fallen by `retry_drop` a
        // factorisation succeeds and finishes the relaxation.
        let mut problem = DoubleWell;
        let settings = MinimiseSettings {
            ftol: 1e-12,
            ..Default::default()
        };
        let mut m = StaleNewton::default();
        let (state, report) =
            super::super::minimise(&mut m, &mut problem, vec![0.05, 0.1, 0.3], &settings);
        assert!(report.stop.is_converged(), "{report:?}");
        assert!((state.x[0].abs() - 1.0).abs() < 1e-9, "{:?}", state.x);
        assert!((state.x[1].abs() - 1.0).abs() < 1e-9, "{:?}", state.x);
        assert!(state.x[2].abs() < 1e-9);
        assert!(
            m.factorisations >= 2,
            "one failed, one kept: {}",
            m.factorisations
        );
        assert!(
            m.into_factor().is_some(),
            "the relaxation ended on Newton, with a factor"
        );
    }
}
