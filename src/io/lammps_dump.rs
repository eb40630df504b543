//! LAMMPS text dump files (`ITEM:` format) with extra per-atom columns, as OVITO and
//! LAMMPS's own `read_dump` read them.
//!
//! The cell is written in LAMMPS's restricted triclinic form: the general cell `h` is
//! factored as `h = Q·R` and positions are rotated by `Qᵀ` (see
//! [`super::lammps_data::restricted_triclinic`]); per-atom tensor columns are written as
//! given (the caller says in which frame).

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Matrix3, Vector3};

use super::lammps_data::restricted_triclinic;

/// One frame of a dump: positions are unwrapped (`xu yu zu`), types 0-based in memory and
/// 1-based in the file. `columns` are extra per-atom values, one slice per name.
pub struct DumpFrame<'a> {
    pub timestep: usize,
    pub h: Matrix3<f64>,
    pub types: &'a [u8],
    pub positions: &'a [Vector3<f64>],
    pub columns: &'a [(&'a str, Vec<f64>)],
}

/// The dump text of one frame.
pub fn format_dump(frame: &DumpFrame) -> String {
    let (q, r) = restricted_triclinic(&frame.h);
    let (xy, xz, yz) = (r[(0, 1)], r[(0, 2)], r[(1, 2)]);
    let (lx, ly, lz) = (r[(0, 0)], r[(1, 1)], r[(2, 2)]);
    // LAMMPS's bounding box of a triclinic cell with its origin at 0.
    let xlo = 0f64.min(xy).min(xz).min(xy + xz);
    let xhi = lx + 0f64.max(xy).max(xz).max(xy + xz);
    let ylo = 0f64.min(yz);
    let yhi = ly + 0f64.max(yz);
    let mut out = String::new();
    let _ = writeln!(out, "ITEM: TIMESTEP\n{}", frame.timestep);
    let _ = writeln!(out, "ITEM: NUMBER OF ATOMS\n{}", frame.types.len());
    let _ = writeln!(out, "ITEM: BOX BOUNDS xy xz yz pp pp pp");
    let _ = writeln!(out, "{xlo:e} {xhi:e} {xy:e}");
    let _ = writeln!(out, "{ylo:e} {yhi:e} {xz:e}");
    let _ = writeln!(out, "0 {lz:e} {yz:e}");
    let names: Vec<&str> = frame.columns.iter().map(|c| c.0).collect();
    let _ = writeln!(out, "ITEM: ATOMS id type xu yu zu {}", names.join(" "));
    for (i, (t, p)) in frame.types.iter().zip(frame.positions).enumerate() {
        let rl = q.transpose() * p;
        let _ = write!(out, "{} {} {:e} {:e} {:e}", i + 1, t + 1, rl.x, rl.y, rl.z);
        for (_, values) in frame.columns {
            let v = values[i];
            // LAMMPS and OVITO parse "nan"; keep the column count fixed.
            let _ = if v.is_finite() {
                write!(out, " {v:e}")
            } else {
                write!(out, " nan")
            };
        }
        out.push('\n');
    }
    out
}

/// Writes one frame to `path` atomically.
pub fn write_dump(path: &Path, frame: &DumpFrame) -> std::io::Result<()> {
    super::write_atomically(path, format_dump(frame).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sheared_cell_header_and_columns() {
        let h = Matrix3::new(2.0, 0.0, 0.5, 0.0, 2.0, 0.0, 0.0, 0.0, 2.0);
        let pos = [Vector3::new(0.1, 0.2, 0.3), Vector3::new(1.0, 1.0, 1.9)];
        let cols = [("d2min", vec![0.5, f64::NAN])];
        let text = format_dump(&DumpFrame {
            timestep: 7,
            h,
            types: &[0, 1],
            positions: &pos,
            columns: &cols,
        });
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[1], "7");
        assert_eq!(lines[5], "0e0 2.5e0 0e0");
        assert_eq!(lines[6], "0e0 2e0 5e-1");
        assert_eq!(lines[8], "ITEM: ATOMS id type xu yu zu d2min");
        assert_eq!(lines[9], "1 1 1e-1 2e-1 3e-1 5e-1");
        assert!(lines[10].ends_with(" nan"));
    }
}
