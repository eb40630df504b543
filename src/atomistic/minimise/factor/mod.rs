//! The Hessian factor a Newton relaxation keeps: a packed single-precision Cholesky factor
//! and its triangular solves (portable loops, and AVX2 where the CPU has it).

use std::sync::Arc;

#[cfg(target_arch = "x86_64")]
mod avx2;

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

/// Spent factors' buffers a thread keeps for its next factorisations. A relaxation that
/// refactorises drops its old factor just after making the new one, so one spare per thread
/// serves every refactorisation; a factor of 1.1 MB taken from the system each time
/// (src/output/memory.rs gives large blocks back to it) costs its page faults.
const SPARE_FACTORS: usize = 2;

thread_local! {
    static SPARE: std::cell::RefCell<Vec<Vec<f32>>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// An empty buffer with room for exactly `len` values: a spare one of this thread's when it
/// has one of that size (a larger one would hold memory the factor's `bytes` do not count),
/// else a new one.
fn buffer(len: usize) -> Vec<f32> {
    let spare = SPARE.with(|s| {
        let mut s = s.borrow_mut();
        let at = s.iter().position(|b| b.capacity() == len)?;
        Some(s.swap_remove(at))
    });
    let mut b = spare.unwrap_or_default();
    b.clear();
    b.reserve_exact(len);
    b
}

impl Drop for LowerFactor {
    fn drop(&mut self) {
        let l = std::mem::take(&mut self.l);
        // (a thread being torn down has no spares left to keep)
        let _ = SPARE.try_with(|s| {
            let mut s = s.borrow_mut();
            if s.len() < SPARE_FACTORS {
                s.push(l);
            }
        });
    }
}

impl LowerFactor {
    /// Factorise a symmetric matrix (f64, only its lower triangle is read) in single
    /// precision; `None` if it is not positive definite.
    #[cfg(test)]
    pub(crate) fn factorise(h: &nalgebra::DMatrix<f64>) -> Option<Self> {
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
        let factorised = cholesky_in_place(
            a.as_mut(),
            LltRegularization::default(),
            par,
            MemStack::new(&mut buf),
            Default::default(),
        );
        let f = factorised.is_ok().then(|| {
            let mut l = buffer(n * (n + 1) / 2);
            for j in 0..n {
                l.extend_from_slice(&a.col_as_slice(j)[j..]);
            }
            Self { n, l }
        });
        crate::atomistic::hessian::recycle_lower_f32(a);
        f.filter(|f| f.l.iter().all(|v| v.is_finite()))
    }

    /// The order of the factorised matrix.
    pub fn order(&self) -> usize {
        self.n
    }

    pub(super) fn column(&self, j: usize) -> &[f32] {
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
                unsafe { avx2::solve(self, &mut y) };
            } else {
                self.solve_f32(&mut y);
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.solve_f32(&mut y);
        x.iter_mut().zip(&y).for_each(|(a, b)| *a = *b as f64);
    }

    #[inline(always)]
    pub(super) fn solve_f32(&self, y: &mut [f32]) {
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
                unsafe { avx2::solve(&f, &mut fused) };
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

    /// A factor made in a spent one's buffer is bitwise the factor made in a new buffer and
    /// holds only its own values; a spare of another size is not taken.
    #[test]
    fn factors_in_spare_buffers_are_the_fresh_ones() {
        let spd = |n: usize| {
            let a = DMatrix::from_fn(n, n, |i, j| ((i * 5 + j * 11) % 7) as f64 - 3.0);
            &a * a.transpose() + DMatrix::identity(n, n) * n as f64
        };
        let bits = |f: &LowerFactor| f.l.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        let fresh = bits(&LowerFactor::factorise(&spd(40)).unwrap());
        for first in [40, 60] {
            drop(LowerFactor::factorise(&spd(first)).unwrap());
            let again = LowerFactor::factorise(&spd(40)).unwrap();
            assert_eq!(again.l.len(), 40 * 41 / 2, "after a factor of {first}");
            assert_eq!(again.l.capacity(), 40 * 41 / 2, "after a factor of {first}");
            assert_eq!(bits(&again), fresh, "after a factor of {first}");
        }
    }

    #[test]
    fn indefinite_matrix_has_no_factor() {
        let mut h = DMatrix::<f64>::identity(9, 9);
        h[(4, 4)] = -1.0;
        assert!(LowerFactor::factorise(&h).is_none());
    }
}
