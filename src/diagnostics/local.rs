//! Per-atom local deformation: Falk–Langer D²_min and the windowed deformation gradient of
//! paper section 5.3 (eqs. 27–30).
//!
//! Conventions follow OVITO's "Atomic strain" modifier where they overlap: neighbours are
//! fixed in the reference configuration within a stated cutoff (periodic images included),
//! D²_min is unnormalised, and atoms with fewer than three neighbours or a singular moment
//! matrix are flagged invalid. Displacements are unwrapped in *scaled* coordinates: the
//! affine part of a deformation leaves scaled positions unchanged, so the scaled non-affine
//! displacement of a relaxed atom is far below half a box and the nearest integer shift
//! unwraps it exactly, also in strongly sheared cells where a minimum-image difference of
//! real-space positions would pick the wrong image.

use nalgebra::{Matrix3, Vector3};

/// One reference neighbour of an atom: atom `j` shifted by the lattice image `image`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    pub j: u32,
    pub image: [i32; 3],
}

/// A cell's reference state and one deformed state, ready for per-atom analysis.
#[derive(Debug, Clone)]
pub struct Pair {
    /// Reference cell matrix (columns are the lattice vectors).
    pub h0: Matrix3<f64>,
    /// Deformed cell matrix `F·h0`.
    pub h: Matrix3<f64>,
    /// Reference scaled positions (wrapped to [0, 1)).
    pub s0: Vec<Vector3<f64>>,
    /// Unwrapped scaled displacements from the reference, rigid drift removed.
    pub ds: Vec<Vector3<f64>>,
}

impl Pair {
    /// Pairs reference and deformed scaled positions (both wrapped or not; any integer
    /// shifts are removed, and so is the mean displacement: a rigid translation of all atoms
    /// is not a deformation).
    pub fn new(h0: Matrix3<f64>, h: Matrix3<f64>, s0: &[[f64; 3]], s: &[[f64; 3]]) -> Self {
        assert_eq!(s0.len(), s.len(), "same atoms in both states");
        let s0: Vec<Vector3<f64>> = s0.iter().map(|a| Vector3::from(*a)).collect();
        let mut ds: Vec<Vector3<f64>> = s0
            .iter()
            .zip(s)
            .map(|(a, b)| (Vector3::from(*b) - a).map(|x| x - x.round()))
            .collect();
        let n = ds.len().max(1) as f64;
        let mean = ds.iter().fold(Vector3::zeros(), |acc, d| acc + d) / n;
        ds.iter_mut().for_each(|d| *d -= mean);
        Self { h0, h, s0, ds }
    }

    /// The deformation gradient of the cell, `h·h0⁻¹`.
    pub fn cell_f(&self) -> Matrix3<f64> {
        self.h * self.h0.try_inverse().expect("reference cell is invertible")
    }

    /// Reference vector from atom `i` to neighbour `n`.
    pub fn reference_vector(&self, i: usize, n: &Neighbour) -> Vector3<f64> {
        self.h0 * (self.s0[n.j as usize] + image(n) - self.s0[i])
    }

    /// Current vector from atom `i` to neighbour `n` (unwrapped displacements).
    pub fn current_vector(&self, i: usize, n: &Neighbour) -> Vector3<f64> {
        let j = n.j as usize;
        self.h * (self.s0[j] + self.ds[j] + image(n) - self.s0[i] - self.ds[i])
    }

    /// Current unwrapped position of atom `i`, continuous with its reference position.
    pub fn current_position(&self, i: usize) -> Vector3<f64> {
        self.h * (self.s0[i] + self.ds[i])
    }
}

fn image(n: &Neighbour) -> Vector3<f64> {
    Vector3::new(n.image[0] as f64, n.image[1] as f64, n.image[2] as f64)
}

/// Every atom's neighbours within `cutoff` in the reference configuration, periodic images
/// included (also an atom's own images when the cutoff exceeds a box width). Sorted by
/// (j, image) so results do not depend on search order.
pub fn reference_neighbours(
    h0: &Matrix3<f64>,
    s0: &[[f64; 3]],
    cutoff: f64,
) -> Vec<Vec<Neighbour>> {
    let inv = h0.try_inverse().expect("reference cell is invertible");
    // Distance between opposite faces along each scaled axis is 1/|row d of h0⁻¹|.
    let reach: [i32; 3] = std::array::from_fn(|d| (cutoff * inv.row(d).norm()).ceil() as i32);
    let s: Vec<Vector3<f64>> = s0.iter().map(|a| Vector3::from(*a)).collect();
    let c2 = cutoff * cutoff;
    let mut out = vec![Vec::new(); s.len()];
    for (i, list) in out.iter_mut().enumerate() {
        for (j, sj) in s.iter().enumerate() {
            let base = sj - s[i];
            // Nearest image of the pair first, then the shells around it.
            let near = base.map(|x| -x.round());
            for a in -reach[0]..=reach[0] {
                for b in -reach[1]..=reach[1] {
                    for c in -reach[2]..=reach[2] {
                        let shift = near + Vector3::new(a as f64, b as f64, c as f64);
                        if i == j && shift == Vector3::zeros() {
                            continue;
                        }
                        let r = h0 * (base + shift);
                        if r.norm_squared() < c2 {
                            list.push(Neighbour {
                                j: j as u32,
                                image: [shift.x as i32, shift.y as i32, shift.z as i32],
                            });
                        }
                    }
                }
            }
        }
    }
    out
}

/// A least-squares local fit at one atom: `F = N·M⁻¹` with `M = Σ w R⊗R`, `N = Σ w r⊗R`,
/// and the weighted residual `Σ w |r − F·R|²`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFit {
    pub f: Matrix3<f64>,
    pub residual: f64,
    pub neighbours: usize,
}

impl LocalFit {
    /// Green–Lagrange strain `(FᵀF − I)/2`.
    pub fn green_lagrange(&self) -> Matrix3<f64> {
        0.5 * (self.f.transpose() * self.f - Matrix3::identity())
    }

    /// OVITO's von Mises shear strain invariant of the Green–Lagrange strain.
    pub fn shear_strain(&self) -> f64 {
        let e = self.green_lagrange();
        let d = |a: usize, b: usize| e[(a, a)] - e[(b, b)];
        (e[(0, 1)].powi(2)
            + e[(1, 2)].powi(2)
            + e[(0, 2)].powi(2)
            + (d(0, 1).powi(2) + d(1, 2).powi(2) + d(0, 2).powi(2)) / 6.0)
            .sqrt()
    }
}

/// The local fit of every atom over `neighbours` with weight `weight(|R|)`; `None` for an
/// atom with fewer than three neighbours or a singular moment matrix (OVITO's "invalid").
pub fn local_fits(
    pair: &Pair,
    neighbours: &[Vec<Neighbour>],
    weight: impl Fn(f64) -> f64,
) -> Vec<Option<LocalFit>> {
    neighbours
        .iter()
        .enumerate()
        .map(|(i, list)| {
            if list.len() < 3 {
                return None;
            }
            let mut m = Matrix3::zeros();
            let mut n = Matrix3::zeros();
            let vectors: Vec<(Vector3<f64>, Vector3<f64>, f64)> = list
                .iter()
                .map(|nb| {
                    let r0 = pair.reference_vector(i, nb);
                    let r = pair.current_vector(i, nb);
                    (r0, r, weight(r0.norm()))
                })
                .collect();
            for (r0, r, w) in &vectors {
                m += *w * r0 * r0.transpose();
                n += *w * r * r0.transpose();
            }
            // Relative conditioning check: a moment matrix of coplanar neighbours is singular.
            let scale = m.norm();
            if !(scale > 0.0) || m.determinant().abs() < 1e-12 * scale.powi(3) {
                return None;
            }
            let f = n * m.try_inverse()?;
            let residual = vectors
                .iter()
                .map(|(r0, r, w)| w * (r - f * r0).norm_squared())
                .sum();
            Some(LocalFit {
                f,
                residual,
                neighbours: list.len(),
            })
        })
        .collect()
}

/// Falk–Langer D²_min of every atom: unweighted fit over the reference neighbours
/// (unnormalised, as in OVITO), with the fitted local F.
pub fn d2min(pair: &Pair, neighbours: &[Vec<Neighbour>]) -> Vec<Option<LocalFit>> {
    local_fits(pair, neighbours, |_| 1.0)
}

/// The paper's per-atom deformation gradient (eqs. 27–30): Gaussian window
/// `ω(x) = exp(−x²/h²)/(π h²)^{3/2}` of radius `h` over the reference neighbours (which
/// should reach a few `h`; see [`window_cutoff`]).
pub fn windowed_f(pair: &Pair, neighbours: &[Vec<Neighbour>], h: f64) -> Vec<Option<LocalFit>> {
    let norm = (std::f64::consts::PI * h * h).powf(-1.5);
    local_fits(pair, neighbours, |r| norm * (-(r * r) / (h * h)).exp())
}

/// Neighbour reach used for the Gaussian window of radius `h`: `2.5 h`, where the weight has
/// fallen to e^(−6.25) ≈ 0.2 % of its centre value.
pub fn window_cutoff(h: f64) -> f64 {
    2.5 * h
}
