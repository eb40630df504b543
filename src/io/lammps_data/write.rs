//! Writing a LAMMPS data file (atomic style, triclinic) of a glass cell: mstz's cell rotated
//! into LAMMPS's restricted triclinic frame, its tilts reduced, every digit kept.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Matrix3, Vector3};

use crate::atomistic::{Cell, System};
use crate::error::base::AtomisticError;

/// `h = Q·R` with Q a proper rotation and R upper triangular with positive diagonal.
pub fn restricted_triclinic(h: &Matrix3<f64>) -> (Matrix3<f64>, Matrix3<f64>) {
    let a = h.column(0).into_owned();
    let b = h.column(1).into_owned();
    let e1 = a.normalize();
    let b_perp = b - e1 * e1.dot(&b);
    let e2 = b_perp.normalize();
    let e3 = e1.cross(&e2);
    let q = Matrix3::from_columns(&[e1, e2, e3]);
    let r = q.transpose() * h;
    let r = Matrix3::new(
        r[(0, 0)],
        r[(0, 1)],
        r[(0, 2)],
        0.0,
        r[(1, 1)],
        r[(1, 2)],
        0.0,
        0.0,
        r[(2, 2)],
    );
    (q, r)
}

/// Reduce LAMMPS tilt factors into `[-l/2, l/2]` by lattice-preserving basis changes.
pub fn reduce_tilts(r: &Matrix3<f64>) -> Matrix3<f64> {
    let a = r.column(0).into_owned();
    let mut b = r.column(1).into_owned();
    let mut c = r.column(2).into_owned();
    c -= b * (c.y / b.y).round();
    c -= a * (c.x / a.x).round();
    b -= a * (b.x / a.x).round();
    Matrix3::from_columns(&[a, b, c])
}

/// A data file written for LAMMPS, with the rotation that maps mstz's frame to LAMMPS's.
pub struct LammpsExport {
    pub text: String,
    /// `r_lammps = Qᵀ·r`; LAMMPS's stress rotates back as `σ = Q·σ_lammps·Qᵀ`.
    pub rotation: Matrix3<f64>,
}

/// Write `system` as a LAMMPS data file (atomic style, triclinic), all digits kept.
pub fn format_data(system: &System, title: &str, ntypes: usize) -> LammpsExport {
    let (q, r) = restricted_triclinic(system.cell.matrix());
    let r = reduce_tilts(&r);
    let cell = Cell::new(r).expect("rotation of a valid cell is valid");
    let mut out = String::new();
    let _ = writeln!(out, "{title}\n");
    let _ = writeln!(out, "{} atoms", system.len());
    let _ = writeln!(out, "{ntypes} atom types\n");
    let _ = writeln!(out, "0 {:e} xlo xhi", r[(0, 0)]);
    let _ = writeln!(out, "0 {:e} ylo yhi", r[(1, 1)]);
    let _ = writeln!(out, "0 {:e} zlo zhi", r[(2, 2)]);
    let _ = writeln!(
        out,
        "{:e} {:e} {:e} xy xz yz\n",
        r[(0, 1)],
        r[(0, 2)],
        r[(1, 2)]
    );
    let _ = writeln!(out, "Masses\n");
    for t in 1..=ntypes {
        let _ = writeln!(out, "{t} 1");
    }
    let _ = writeln!(out, "\nAtoms # atomic\n");
    for (i, (t, p)) in system.types.iter().zip(&system.positions).enumerate() {
        let rl = q.transpose() * Vector3::new(p[0], p[1], p[2]);
        let w = cell.wrap(&rl);
        let _ = writeln!(out, "{} {} {:e} {:e} {:e}", i + 1, t + 1, w.x, w.y, w.z);
    }
    LammpsExport {
        text: out,
        rotation: q,
    }
}

/// Write a data file atomically (temporary file, then rename); returns the rotation.
pub fn write_data_file(
    system: &System,
    path: &Path,
    title: &str,
    ntypes: usize,
) -> Result<Matrix3<f64>, AtomisticError> {
    let export = format_data(system, title, ntypes);
    crate::io::write_atomically(path, export.text.as_bytes()).map_err(|e| AtomisticError::Io {
        path: path.display().to_string(),
        source: e,
    })?;
    Ok(export.rotation)
}
