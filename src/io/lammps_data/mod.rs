//! LAMMPS data files, `atom_style atomic`, orthogonal or triclinic.
//!
//! Reading maps LAMMPS types 1..T to mstz types 0..T−1 and applies image flags, so the
//! positions are unwrapped Cartesian coordinates relative to the box origin. Writing turns a
//! general cell `h` into LAMMPS's restricted triclinic form by `h = Q·R` (Q a rotation, R upper
//! triangular with a positive diagonal) and, by default, reduces the tilt factors to
//! LAMMPS's limits with lattice-preserving basis changes; the rotation Q is returned so that
//! a caller can rotate LAMMPS's stress back (`σ = Q·σ_lammps·Qᵀ`).

use std::path::Path;

use nalgebra::Vector3;

use crate::atomistic::{Cell, System};
use crate::error::base::AtomisticError;

mod header;
mod lines;

pub use header::MAX_ATOMS;
use header::{Header, parse_header};
use lines::{err, parse_f64, parse_int, strip};

/// Read a LAMMPS data file (atomic style) with at most `max_types` atom types.
pub fn read_data_file(path: &Path, max_types: usize) -> Result<System, AtomisticError> {
    let input = super::Input {
        // (an atom line of a data file written by LAMMPS or mstz is well under 200 bytes)
        limit: 200 * MAX_ATOMS as u64 + (1 << 20),
        magic: b"",
        text: true,
        kind: "a LAMMPS data file",
    };
    let bytes = super::read_input(path, input).map_err(|e| AtomisticError::Io {
        path: path.display().to_string(),
        source: e,
    })?;
    let text = super::utf8_text(bytes)
        .map_err(|(line, column)| err(path, line, format!("not UTF-8 text (column {column})")))?;
    parse_data(&text, path, max_types)
}

/// An atom as its line gives it: type, position and the line's number (atoms by id).
type AtomLine = (u8, [f64; 3], usize);

/// Parse data-file text; `path` is only used in messages.
pub fn parse_data(text: &str, path: &Path, max_types: usize) -> Result<System, AtomisticError> {
    let lines: Vec<&str> = text.lines().collect();
    if lines.is_empty() {
        return Err(err(path, 1, "empty file"));
    }
    let (header, k) = parse_header(&lines, path, max_types)?;
    let natoms = header.natoms;
    // Each atom takes a line of its own: slots beyond the lines left in the file are never
    // allocated (a corrupt header may claim 10^18 atoms); such a file fails below, with the
    // count of atoms it does have.
    let slots = natoms.min(lines.len() - k.min(lines.len()));
    let mut atoms: Vec<Option<AtomLine>> = vec![None; slots];
    if !read_sections(&lines, k, path, &header, &mut atoms)? {
        return Err(err(path, lines.len(), "no Atoms section"));
    }
    system_of(atoms, header.cell, path, lines.len())
}

/// The sections from line index `k` to the end, the Atoms section's atoms into `atoms`;
/// whether there was an Atoms section.
fn read_sections(
    lines: &[&str],
    mut k: usize,
    path: &Path,
    header: &Header,
    atoms: &mut [Option<AtomLine>],
) -> Result<bool, AtomisticError> {
    let mut seen_atoms = false;
    while k < lines.len() {
        let l = strip(lines[k]);
        let lineno = k + 1;
        k += 1;
        if l.is_empty() {
            continue;
        }
        match l.split_whitespace().next().unwrap_or("") {
            "Atoms" => {
                seen_atoms = true;
                k = read_atoms(lines, k, path, header, atoms)?;
            }
            "Masses" => {
                let end = skip_section(lines, k);
                check_masses(&lines[..end], k, path)?;
                k = end;
            }
            // (a relaxation has no velocities; the run's dynamics are the finite elements')
            "Velocities" => k = skip_section(lines, k),
            other if seen_atoms && other.parse::<i64>().is_ok() => {
                return Err(err(
                    path,
                    lineno,
                    format!(
                        "an atom line after the Atoms section's {} atoms (the header's 'N atoms' count)",
                        header.natoms
                    ),
                ));
            }
            other => {
                return Err(err(
                    path,
                    lineno,
                    format!(
                        "unsupported section '{other}' (atom_style atomic: Atoms, Masses, Velocities)"
                    ),
                ));
            }
        }
    }
    Ok(seen_atoms)
}

/// The system of the atoms read, every id present and no two atoms overlapping; a missing
/// id is reported at the file's last line (`nlines`).
fn system_of(
    atoms: Vec<Option<AtomLine>>,
    cell: Cell,
    path: &Path,
    nlines: usize,
) -> Result<System, AtomisticError> {
    let natoms = atoms.len();
    let mut types = Vec::with_capacity(natoms);
    let mut positions = Vec::with_capacity(natoms);
    let mut atom_lines = Vec::with_capacity(natoms);
    for (i, a) in atoms.into_iter().enumerate() {
        let (t, r, line) =
            a.ok_or_else(|| err(path, nlines, format!("atom id {} missing", i + 1)))?;
        types.push(t);
        positions.push(r);
        atom_lines.push(line);
    }
    let system = System::new(cell, types, positions).map_err(|e| err(path, 0, e.to_string()))?;
    if let Some((i, j, d)) = system.closest_pair(MIN_PAIR_DISTANCE) {
        return Err(err(
            path,
            atom_lines[j],
            format!(
                "atoms {} (line {}) and {} are {d:.3e} apart (periodic images included): overlapping atoms (at least {MIN_PAIR_DISTANCE} sigma expected)",
                i + 1,
                atom_lines[i],
                j + 1
            ),
        ));
    }
    Ok(system)
}

/// How far outside the cell (in cell lengths, image flags applied) an atom may lie.
pub const MAX_CELL_LENGTHS: f64 = 100.0;

/// Atoms closer than this (reduced length) overlap: their energy is beyond any glass's.
pub const MIN_PAIR_DISTANCE: f64 = 0.2;

/// Reads the body of an `Atoms` section starting at line index `k` into `atoms` (by id);
/// returns the index after it.
fn read_atoms(
    lines: &[&str],
    mut k: usize,
    path: &Path,
    header: &Header,
    atoms: &mut [Option<(u8, [f64; 3], usize)>],
) -> Result<usize, AtomisticError> {
    let natoms = header.natoms;
    let mut count = 0;
    while k < lines.len() && count < natoms {
        let l = strip(lines[k]);
        let lineno = k + 1;
        k += 1;
        if l.is_empty() {
            if count == 0 {
                continue;
            }
            break;
        }
        let (id, atom) = parse_atom(&l, path, lineno, header)?;
        let Some(slot) = atoms.get_mut(id - 1) else {
            return Err(err(
                path,
                lineno,
                format!(
                    "atom id {id}: the file has lines for at most {} atoms",
                    atoms.len()
                ),
            ));
        };
        if slot.is_some() {
            return Err(err(path, lineno, format!("atom id {id} appears twice")));
        }
        *slot = Some((atom.0, atom.1, lineno));
        count += 1;
    }
    if count < natoms {
        return Err(err(
            path,
            k,
            format!("Atoms section has {count} atoms, header says {natoms}"),
        ));
    }
    Ok(k)
}

/// One `id type x y z [ix iy iz]` line: the id, the type (from 0) and the position in the
/// cell's frame (image flags applied).
fn parse_atom(
    l: &str,
    path: &Path,
    lineno: usize,
    header: &Header,
) -> Result<(usize, (u8, [f64; 3])), AtomisticError> {
    let (natoms, ntypes) = (header.natoms, header.ntypes);
    let w: Vec<&str> = l.split_whitespace().collect();
    if w.len() != 5 && w.len() != 8 {
        return Err(err(
            path,
            lineno,
            format!(
                "atomic style needs 'id type x y z [ix iy iz]', found {} fields",
                w.len()
            ),
        ));
    }
    let id = parse_int(Some(w[0]), path, lineno, "atom id")?;
    if id < 1 || id > natoms as i128 {
        return Err(err(
            path,
            lineno,
            format!("atom id {id} outside 1..={natoms}"),
        ));
    }
    let t = parse_int(Some(w[1]), path, lineno, "atom type")?;
    if t < 1 || t > ntypes as i128 {
        return Err(err(
            path,
            lineno,
            format!("unknown atom type {t} (file declares {ntypes})"),
        ));
    }
    let mut r = Vector3::new(
        parse_f64(Some(w[2]), path, lineno, "x")?,
        parse_f64(Some(w[3]), path, lineno, "y")?,
        parse_f64(Some(w[4]), path, lineno, "z")?,
    ) - header.origin;
    if w.len() == 8 {
        let n = Vector3::new(
            parse_int(Some(w[5]), path, lineno, "ix")? as f64,
            parse_int(Some(w[6]), path, lineno, "iy")? as f64,
            parse_int(Some(w[7]), path, lineno, "iz")? as f64,
        );
        r += header.h * n;
    }
    let s = header.cell.inverse() * r;
    if s.iter().any(|x| !(x.abs() <= MAX_CELL_LENGTHS)) {
        return Err(err(
            path,
            lineno,
            format!(
                "atom id {id}: at ({:e}, {:e}, {:e}) (image flags applied), {:.3e} cell lengths from the cell; at most {MAX_CELL_LENGTHS} accepted",
                r.x,
                r.y,
                r.z,
                s.amax()
            ),
        ));
    }
    Ok((id as usize, ((t - 1) as u8, [r.x, r.y, r.z])))
}

/// Skips a section's body from line index `k`; returns the index of the next keyword.
/// The `Masses` section's lines `k..` of `lines`: every mass must be 1, the unit mass of the
/// reduced units mstz works in (all of a cell's atoms move with unit mass), so that a file
/// with other masses is refused instead of read as something it is not.
fn check_masses(lines: &[&str], k: usize, path: &Path) -> Result<(), AtomisticError> {
    for (i, line) in lines.iter().enumerate().skip(k) {
        let l = strip(line);
        let mut w = l.split_whitespace();
        let Some(ty) = w.next() else { continue };
        let lineno = i + 1;
        let mass = parse_f64(w.next(), path, lineno, "mass")?;
        if mass != 1.0 {
            return Err(err(
                path,
                lineno,
                format!(
                    "atom type {ty} has mass {mass}: mstz works in reduced Lennard-Jones units with unit mass for every type; write the file with masses 1 (the Kob-Andersen glass) or without a Masses section"
                ),
            ));
        }
    }
    Ok(())
}

fn skip_section(lines: &[&str], mut k: usize) -> usize {
    let mut started = false;
    while k < lines.len() {
        let l = strip(lines[k]);
        if l.is_empty() {
            k += 1;
            if started {
                break;
            }
            continue;
        }
        if l.chars().next().is_some_and(|c| c.is_alphabetic()) {
            break;
        }
        started = true;
        k += 1;
    }
    k
}

mod write;

pub use write::{LammpsExport, format_data, reduce_tilts, restricted_triclinic, write_data_file};

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    #[test]
    fn qr_reproduces_general_cell() {
        let h = Matrix3::new(5.0, 0.3, 1.2, -0.4, 5.5, 0.2, 0.7, -0.1, 4.8);
        let (q, r) = restricted_triclinic(&h);
        assert!((q * r - h).norm() < 1e-12);
        assert!((q.transpose() * q - Matrix3::identity()).norm() < 1e-12);
        assert!(q.determinant() > 0.0);
        assert!(r[(1, 0)] == 0.0 && r[(2, 0)] == 0.0 && r[(2, 1)] == 0.0);
    }

    #[test]
    fn round_trip_keeps_every_digit() {
        let h = Matrix3::new(5.0, 0.3, 1.2, 0.0, 5.5, 0.2, 0.0, 0.0, 4.8);
        let cell = Cell::new(h).unwrap();
        let sys = System::new(
            cell,
            vec![0, 1, 0],
            vec![[0.1, 0.2, 0.3], [1.0 / 3.0, 2.5, 4.0], [4.9, 5.1, 0.01]],
        )
        .unwrap();
        let text = format_data(&sys, "test", 2).text;
        let back = parse_data(&text, Path::new("mem"), 2).unwrap();
        assert_eq!(back.types, sys.types);
        for (a, b) in back.positions.iter().zip(&sys.positions) {
            let wa = sys.cell.wrap(&Vector3::from(*a));
            let wb = sys.cell.wrap(&Vector3::from(*b));
            assert!((wa - wb).norm() < 1e-12, "{a:?} {b:?}");
        }
    }

    #[test]
    fn bad_files_name_the_line() {
        let good = "t\n\n2 atoms\n1 atom types\n0 2 xlo xhi\n0 2 ylo yhi\n0 2 zlo zhi\n\nAtoms\n\n1 1 0 0 0\n2 1 1 1 1\n";
        assert!(parse_data(good, Path::new("g"), 2).is_ok());
        let cases = [
            (good.replace("2 1 1 1 1\n", ""), "has 1 atoms"),
            (good.replace("0 2 zlo", "2 2 zlo"), ":7:"),
            (
                good.replace("2 1 1 1 1", "2 3 1 1 1"),
                "unknown atom type 3",
            ),
            (good.replace("2 1 1 1 1", "2 1 1 x 1"), ":12:"),
            (good.replace("2 atoms", "two atoms"), ":3:"),
            (
                good.replace("2 atoms", "5504538195551781160 atoms"),
                "atom count must lie in 1..=10000000, found 5504538195551781160",
            ),
        ];
        for (text, needle) in cases {
            let e = parse_data(&text, Path::new("bad.data"), 2)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains(needle) && e.contains("bad.data"),
                "{e} lacks {needle}"
            );
        }
    }
}
