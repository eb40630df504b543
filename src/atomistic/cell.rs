//! A periodic cell with a general 3×3 cell matrix.
//!
//! The cell matrix `h` holds the cell vectors a, b, c as its *columns*, so a Cartesian
//! position is `r = h·s` with scaled coordinates `s`. Unlike LAMMPS's restricted triclinic
//! box (a along x, b in the xy plane), `h` may be any matrix with `det h > 0`: the
//! deformation gradient from a finite element (rotation and shear included) maps it as
//! `h = F·h0`. Reduced LJ units.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::base::AtomisticError;

/// A periodic parallelepiped cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    h: Matrix3<f64>,
    h_inv: Matrix3<f64>,
}

impl Cell {
    /// A cell from its matrix (cell vectors as columns); `det h` must be finite and > 0.
    pub fn new(h: Matrix3<f64>) -> Result<Self, AtomisticError> {
        let det = h.determinant();
        if !det.is_finite() || h.iter().any(|v| !v.is_finite()) {
            return Err(AtomisticError::NonFinite {
                what: "cell matrix".into(),
            });
        }
        if det <= 1e-12 * h.norm().powi(3).max(1e-300) {
            return Err(AtomisticError::BadCell { det });
        }
        let h_inv = h.try_inverse().ok_or(AtomisticError::BadCell { det })?;
        Ok(Self { h, h_inv })
    }

    /// A cube of edge `l`.
    pub fn cubic(l: f64) -> Result<Self, AtomisticError> {
        Self::new(Matrix3::from_diagonal_element(l))
    }

    /// Cell matrix (columns are the cell vectors).
    pub fn matrix(&self) -> &Matrix3<f64> {
        &self.h
    }

    /// Inverse cell matrix.
    pub fn inverse(&self) -> &Matrix3<f64> {
        &self.h_inv
    }

    /// Volume `det h`.
    pub fn volume(&self) -> f64 {
        self.h.determinant()
    }

    /// Distances between opposite faces: `w_k = V / |a_l × a_m|`. A sphere of radius `r`
    /// fits in the cell without touching its own images only if `2r < min w_k`.
    pub fn perpendicular_widths(&self) -> [f64; 3] {
        // The rows of h^-1 are the reciprocal vectors b_k with a_l·b_k = δ_lk; the spacing of
        // the lattice planes normal to b_k is 1/|b_k|.
        let mut w = [0.0; 3];
        for (k, wk) in w.iter_mut().enumerate() {
            *wk = 1.0 / self.h_inv.row(k).norm();
        }
        w
    }

    /// Scaled coordinates of a Cartesian position.
    #[inline]
    pub fn to_scaled(&self, r: &Vector3<f64>) -> Vector3<f64> {
        self.h_inv * r
    }

    /// Cartesian position of scaled coordinates.
    #[inline]
    pub fn to_cartesian(&self, s: &Vector3<f64>) -> Vector3<f64> {
        self.h * s
    }

    /// The cell mapped by a deformation gradient: `h' = F·h`.
    pub fn deformed(&self, f: &Matrix3<f64>) -> Result<Self, AtomisticError> {
        let det = f.determinant();
        if !(det > 0.0) {
            return Err(AtomisticError::InvertedDeformation {
                det,
                context: String::new(),
            });
        }
        Self::new(f * self.h)
    }

    /// Wrap a Cartesian position into the cell (scaled coordinates in `[0, 1)`).
    pub fn wrap(&self, r: &Vector3<f64>) -> Vector3<f64> {
        let s = self.to_scaled(r).map(|x| x - x.floor());
        self.to_cartesian(&s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn widths_of_cube_and_sheared_cube() {
        let c = Cell::cubic(5.0).unwrap();
        for w in c.perpendicular_widths() {
            assert!((w - 5.0).abs() < 1e-12);
        }
        // simple shear xz: c = (gamma L, 0, L); the planes normal to x are now closer.
        let f = Matrix3::new(1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        let s = c.deformed(&f).unwrap();
        let w = s.perpendicular_widths();
        assert!((w[0] - 5.0 / 2f64.sqrt()).abs() < 1e-12, "{w:?}");
        assert!((w[1] - 5.0).abs() < 1e-12);
        assert!((w[2] - 5.0).abs() < 1e-12);
        assert!((s.volume() - 125.0).abs() < 1e-9);
    }

    #[test]
    fn rejects_inverted_cells() {
        assert!(Cell::new(Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0))).is_err());
        assert!(Cell::new(Matrix3::zeros()).is_err());
        let c = Cell::cubic(2.0).unwrap();
        assert!(
            c.deformed(&Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0)))
                .is_err()
        );
    }
}
