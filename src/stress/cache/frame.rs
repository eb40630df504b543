//! The cache's key and value: the Green–Lagrange strain and the second Piola–Kirchhoff
//! stress in the cell's own frame, `E' = Qᵀ·E·Q` and `S' = Qᵀ·S·Q` (Q the point's
//! orientation), as Mandel vectors. A rigid rotation after the deformation leaves both
//! unchanged, and differently oriented points that sample the same cell share entries.

use nalgebra::Matrix3;

use crate::atomistic::voigt::{V6, from_mandel, mandel};

/// Green–Lagrange strain of F in the cell frame of orientation Q.
pub(super) fn cell_frame_strain(f: &Matrix3<f64>, q: &Matrix3<f64>) -> V6 {
    let fc = q.transpose() * f * q;
    let e = 0.5 * (fc.transpose() * fc - Matrix3::identity());
    V6::from(mandel(&e))
}

/// Second Piola–Kirchhoff stress in the cell frame from the lab-frame P.
pub(super) fn cell_frame_pk2(p: &Matrix3<f64>, f: &Matrix3<f64>, q: &Matrix3<f64>) -> Option<V6> {
    let s = f.try_inverse()? * p;
    Some(V6::from(mandel(&(q.transpose() * s * q))))
}

/// The lab-frame P of a cell-frame S' at F: `P = F·Q·S'·Qᵀ`.
pub(super) fn lab_frame_pk1(s: &V6, f: &Matrix3<f64>, q: &Matrix3<f64>) -> Matrix3<f64> {
    f * (q * from_mandel(&(*s).into()) * q.transpose())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strain_key_is_rotation_invariant_in_the_cell_frame() {
        // F → R·F (a rigid rotation after the deformation) leaves E' unchanged.
        let q = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let f = Matrix3::new(1.01, 0.02, 0.0, 0.0, 0.99, 0.01, 0.0, 0.0, 1.0);
        let r = nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 0.7).into_inner();
        let a = cell_frame_strain(&f, &q);
        let b = cell_frame_strain(&(r * f), &q);
        assert!((a - b).norm() < 1e-15);
    }

    #[test]
    fn the_served_stress_maps_back_to_the_stress_it_was_made_from() {
        let q = nalgebra::Rotation3::from_euler_angles(0.1, 0.5, -0.4).into_inner();
        let f = Matrix3::new(1.02, 0.03, 0.0, 0.01, 0.98, 0.02, 0.0, 0.0, 1.01);
        let s_lab = Matrix3::new(0.3, 0.1, 0.0, 0.1, -0.2, 0.05, 0.0, 0.05, 0.1);
        let p = f * s_lab;
        let s = cell_frame_pk2(&p, &f, &q).unwrap();
        assert!((lab_frame_pk1(&s, &f, &q) - p).norm() < 1e-14);
    }
}
