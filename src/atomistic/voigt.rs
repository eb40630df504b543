//! Symmetric tensors as six-vectors, in one order, `[xx, yy, zz, yz, xz, xy]`:
//!
//! - [`voigt`], [`from_voigt`]: the plain components (stress tables, LAMMPS-style outputs);
//! - [`mandel`]: the shear components times √2, so that the Euclidean norm of the vector is
//!   the Frobenius norm of the tensor and `a·b = A:B` (the cache's keys and values);
//! - [`mandel_tangent`]: a 9×9 tangent `dP_iJ/dF_kL` at F = I as the 6×6 `dS/dE` acting on
//!   Mandel vectors.

use nalgebra::{Matrix3, SMatrix, SVector};

/// A Mandel six-vector.
pub type V6 = SVector<f64, 6>;
/// A 6×6 operator on Mandel vectors.
pub type M6 = SMatrix<f64, 6, 6>;

/// The index pairs of the six components.
const PAIRS: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)];

/// Stress tensor as Voigt `[xx, yy, zz, yz, xz, xy]`.
pub fn voigt(m: &Matrix3<f64>) -> [f64; 6] {
    [
        m[(0, 0)],
        m[(1, 1)],
        m[(2, 2)],
        m[(1, 2)],
        m[(0, 2)],
        m[(0, 1)],
    ]
}

/// The symmetric tensor of a Voigt `[xx, yy, zz, yz, xz, xy]` (the inverse of [`voigt`]).
pub fn from_voigt(v: &[f64; 6]) -> Matrix3<f64> {
    Matrix3::new(v[0], v[5], v[4], v[5], v[1], v[3], v[4], v[3], v[2])
}

/// Mandel vector of a symmetric tensor (the shear parts averaged and times √2).
pub fn mandel(m: &Matrix3<f64>) -> [f64; 6] {
    let r = std::f64::consts::SQRT_2;
    [
        m[(0, 0)],
        m[(1, 1)],
        m[(2, 2)],
        r * 0.5 * (m[(1, 2)] + m[(2, 1)]),
        r * 0.5 * (m[(0, 2)] + m[(2, 0)]),
        r * 0.5 * (m[(0, 1)] + m[(1, 0)]),
    ]
}

/// The symmetric tensor of a Mandel vector.
pub fn from_mandel(v: &[f64; 6]) -> Matrix3<f64> {
    let r = std::f64::consts::FRAC_1_SQRT_2;
    Matrix3::new(
        v[0],
        r * v[5],
        r * v[4],
        r * v[5],
        v[1],
        r * v[3],
        r * v[4],
        r * v[3],
        v[2],
    )
}

/// The Mandel 6×6 `dS/dE` from a 9×9 `dP_iJ/dF_kL` at F = I (index 3i + J), symmetrised
/// over both index pairs.
pub fn mandel_tangent(a: &[[f64; 9]; 9]) -> M6 {
    let w = |k: usize| if k < 3 { 1.0 } else { std::f64::consts::SQRT_2 };
    let idx = |i: usize, j: usize| 3 * i + j;
    M6::from_fn(|r, c| {
        let (i, j) = PAIRS[r];
        let (k, l) = PAIRS[c];
        let sym = 0.25
            * (a[idx(i, j)][idx(k, l)]
                + a[idx(j, i)][idx(k, l)]
                + a[idx(i, j)][idx(l, k)]
                + a[idx(j, i)][idx(l, k)]);
        w(r) * w(c) * sym
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mandel_round_trip_and_norm() {
        let m = Matrix3::new(1.0, 0.2, 0.3, 0.2, 2.0, 0.4, 0.3, 0.4, 3.0);
        let v = mandel(&m);
        assert!((from_mandel(&v) - m).norm() < 1e-15);
        let n: f64 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((n - m.norm()).abs() < 1e-14);
        let p = voigt(&m);
        assert_eq!(p, [1.0, 2.0, 3.0, 0.4, 0.3, 0.2]);
    }

    #[test]
    fn the_tangent_of_an_isotropic_solid_is_diagonal_in_mandel_form() {
        // dP/dF = λ δij δkl + μ (δik δjl + δil δjk): 2μ on the shear diagonal, λ + 2μ normal.
        let (lambda, mu) = (3.0, 2.0);
        let d = |a: usize, b: usize| f64::from(u8::from(a == b));
        let mut a = [[0.0; 9]; 9];
        for i in 0..3 {
            for j in 0..3 {
                for k in 0..3 {
                    for l in 0..3 {
                        a[3 * i + j][3 * k + l] = lambda * d(i, j) * d(k, l)
                            + mu * (d(i, k) * d(j, l) + d(i, l) * d(j, k));
                    }
                }
            }
        }
        let c = mandel_tangent(&a);
        for r in 0..6 {
            for s in 0..6 {
                let expected = match (r < 3, s < 3) {
                    (true, true) => lambda + if r == s { 2.0 * mu } else { 0.0 },
                    (false, false) if r == s => 2.0 * mu,
                    _ => 0.0,
                };
                assert!((c[(r, s)] - expected).abs() < 1e-12, "({r}, {s})");
            }
        }
    }
}
