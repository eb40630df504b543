//! [`LowerFactor::solve_f32`] with explicit 8-wide fused multiply-adds, four columns at a
//! time: each segment of y is loaded and stored once per four columns, not once per column.
//! Left to the compiler, the backward dot products came out as 2- and 4-wide pieces: 76 µs
//! for order 750 against 60 µs one column at a time with FMA (see `benches/minimise.rs`,
//! `newton/solve_750`).

use std::arch::x86_64::*;

use super::LowerFactor;

/// Solve `L·Lᵀ·x = y` in place.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn solve(f: &LowerFactor, y: &mut [f32]) {
    // SAFETY: the caller vouches for AVX2 and FMA.
    unsafe {
        forward(f, y);
        backward(f, y);
    }
}

/// `L z = y`: a 4×4 triangle, then the four columns' updates of the rest of y in one sweep.
#[target_feature(enable = "avx2,fma")]
unsafe fn forward(f: &LowerFactor, y: &mut [f32]) {
    let n = f.order();
    let blocks = n / 4;
    for b in 0..blocks {
        let j = 4 * b;
        let c: [&[f32]; 4] = std::array::from_fn(|q| f.column(j + q));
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
        let col = f.column(j);
        let zj = y[j] / col[0];
        y[j] = zj;
        for (yi, lij) in y[j + 1..].iter_mut().zip(&col[1..]) {
            *yi -= *lij * zj;
        }
    }
}

/// `Lᵀ x = z`: the columns past the last whole block one at a time, then per block the four
/// dot products with the solved part below it (y loaded once) and the block's triangle.
#[target_feature(enable = "avx2,fma")]
unsafe fn backward(f: &LowerFactor, y: &mut [f32]) {
    let n = f.order();
    let blocks = n / 4;
    for j in (4 * blocks..n).rev() {
        let col = f.column(j);
        let s: f32 = y[j + 1..].iter().zip(&col[1..]).map(|(a, b)| a * b).sum();
        y[j] = (y[j] - s) / col[0];
    }
    for b in (0..blocks).rev() {
        let j = 4 * b;
        let c: [&[f32]; 4] = std::array::from_fn(|q| f.column(j + q));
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
                    acc[q] = _mm256_fmadd_ps(_mm256_loadu_ps(cs[q].as_ptr().add(k)), yv, acc[q]);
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
