//! A data file's header: counts, box bounds and tilts, up to the first section keyword.

use std::path::Path;

use nalgebra::{Matrix3, Vector3};

use super::lines::{err, parse_f64, parse_int, strip};
use crate::atomistic::Cell;
use crate::error::base::AtomisticError;

/// The largest atom count a data file may declare (RS-cells hold hundreds).
pub const MAX_ATOMS: usize = 10_000_000;

/// What a data file's header says.
pub(super) struct Header {
    pub(super) natoms: usize,
    pub(super) ntypes: usize,
    /// The cell matrix (columns the box vectors) and the box's lower corner.
    pub(super) h: Matrix3<f64>,
    pub(super) cell: Cell,
    pub(super) origin: Vector3<f64>,
}

/// The header, from line 2 to the first section keyword; also returns the index of the
/// keyword's line.
pub(super) fn parse_header(
    lines: &[&str],
    path: &Path,
    max_types: usize,
) -> Result<(Header, usize), AtomisticError> {
    let mut said = HeaderLines::default();
    let mut k = 1;
    while k < lines.len() {
        let l = strip(lines[k]);
        if !l.is_empty() {
            let words: Vec<&str> = l.split_whitespace().collect();
            if words.len() == 1 && words[0].chars().next().is_some_and(|c| c.is_alphabetic()) {
                break; // a section keyword such as "Atoms" or "Masses"
            }
            said.read(&words, &l, path, k + 1, max_types)?;
        }
        k += 1;
    }
    Ok((said.header(path, k)?, k))
}

/// What the header's lines have said so far.
#[derive(Default)]
struct HeaderLines {
    natoms: Option<usize>,
    ntypes: Option<usize>,
    bounds: [Option<(f64, f64)>; 3],
    tilt: (f64, f64, f64),
    tilt_line: usize,
}

impl HeaderLines {
    /// Takes the header line `l` (its `words`), line number `lineno`.
    fn read(
        &mut self,
        words: &[&str],
        l: &str,
        path: &Path,
        lineno: usize,
        max_types: usize,
    ) -> Result<(), AtomisticError> {
        match words {
            [n, "atoms"] => {
                let v = parse_int(Some(n), path, lineno, "atom count")?;
                if v <= 0 || v > MAX_ATOMS as i128 {
                    return Err(err(
                        path,
                        lineno,
                        format!("atom count must lie in 1..={MAX_ATOMS}, found {v}"),
                    ));
                }
                self.natoms = Some(v as usize);
            }
            [n, "atom", "types"] => {
                let v = parse_int(Some(n), path, lineno, "atom type count")?;
                if v <= 0 || v > max_types as i128 {
                    return Err(err(
                        path,
                        lineno,
                        format!("{v} atom types; the potential has 1..={max_types}"),
                    ));
                }
                self.ntypes = Some(v as usize);
            }
            [lo, hi, dir_lo, dir_hi] if dir_lo.ends_with("lo") && dir_hi.ends_with("hi") => {
                let (axis, bound) = parse_bounds(lo, hi, dir_lo, dir_hi, path, lineno)?;
                self.bounds[axis] = Some(bound);
            }
            [xy, xz, yz, "xy", "xz", "yz"] => {
                self.tilt_line = lineno;
                self.tilt = (
                    parse_f64(Some(xy), path, lineno, "xy")?,
                    parse_f64(Some(xz), path, lineno, "xz")?,
                    parse_f64(Some(yz), path, lineno, "yz")?,
                );
            }
            [n, kind] | [n, _, kind]
                if ["bonds", "angles", "dihedrals", "impropers", "types"].contains(kind) =>
            {
                if parse_int(Some(n), path, lineno, kind)? != 0 {
                    return Err(err(
                        path,
                        lineno,
                        format!("'{l}': only atom_style atomic is supported"),
                    ));
                }
            }
            _ => return Err(err(path, lineno, format!("unrecognised header line '{l}'"))),
        }
        Ok(())
    }

    /// The header, once the section keyword at line index `k` has ended it.
    fn header(self, path: &Path, k: usize) -> Result<Header, AtomisticError> {
        let natoms = self
            .natoms
            .ok_or_else(|| err(path, k, "header has no 'N atoms' line"))?;
        let ntypes = self
            .ntypes
            .ok_or_else(|| err(path, k, "header has no 'N atom types' line"))?;
        let mut lohi = [(0.0, 0.0); 3];
        for (axis, b) in self.bounds.iter().enumerate() {
            lohi[axis] = b.ok_or_else(|| {
                err(
                    path,
                    k,
                    format!("header has no {0}lo {0}hi line", ["x", "y", "z"][axis]),
                )
            })?;
        }
        let (lx, ly, lz) = (
            lohi[0].1 - lohi[0].0,
            lohi[1].1 - lohi[1].0,
            lohi[2].1 - lohi[2].0,
        );
        let tilt = reduced_tilt(self.tilt, (lx, ly), path, self.tilt_line)?;
        let h = Matrix3::new(lx, tilt.0, tilt.1, 0.0, ly, tilt.2, 0.0, 0.0, lz);
        let cell = Cell::new(h).map_err(|e| err(path, self.tilt_line.max(1), e.to_string()))?;
        let origin = Vector3::new(lohi[0].0, lohi[1].0, lohi[2].0);
        Ok(Header {
            natoms,
            ntypes,
            h,
            cell,
            origin,
        })
    }
}

/// The most box lengths a tilt may span: beyond it the reduction below loses digits.
const MAX_TILT_LENGTHS: f64 = 1e3;

/// The tilts `(xy, xz, yz)` brought within half a box length, as LAMMPS flips a triclinic box:
/// the same lattice, so the same periodic glass (atoms keep their positions), with cell
/// widths that do not vanish. A tilt of more than [`MAX_TILT_LENGTHS`] box lengths is refused
/// at its line.
fn reduced_tilt(
    (mut xy, mut xz, mut yz): (f64, f64, f64),
    (lx, ly): (f64, f64),
    path: &Path,
    line: usize,
) -> Result<(f64, f64, f64), AtomisticError> {
    for (name, t, l, ln) in [
        ("xy", xy, lx, "lx"),
        ("xz", xz, lx, "lx"),
        ("yz", yz, ly, "ly"),
    ] {
        if t.abs() > MAX_TILT_LENGTHS * l {
            return Err(err(
                path,
                line,
                format!(
                    "tilt {name} = {t:e} spans more than {MAX_TILT_LENGTHS} box lengths ({ln} = {l:e}): not a cell to reduce without losing precision"
                ),
            ));
        }
    }
    let n = (yz / ly).round();
    yz -= n * ly;
    xz -= n * xy;
    xz -= (xz / lx).round() * lx;
    xy -= (xy / lx).round() * lx;
    Ok((xy, xz, yz))
}

/// A `lo hi xlo xhi` line: the axis and its bounds.
fn parse_bounds(
    lo: &str,
    hi: &str,
    dir_lo: &str,
    dir_hi: &str,
    path: &Path,
    lineno: usize,
) -> Result<(usize, (f64, f64)), AtomisticError> {
    let axis = match dir_lo {
        "xlo" => 0,
        "ylo" => 1,
        "zlo" => 2,
        other => return Err(err(path, lineno, format!("unknown bound '{other}'"))),
    };
    let lo = parse_f64(Some(lo), path, lineno, dir_lo)?;
    let hi = parse_f64(Some(hi), path, lineno, dir_hi)?;
    if hi <= lo {
        return Err(err(
            path,
            lineno,
            format!("{dir_hi} ({hi}) must exceed {dir_lo} ({lo}): zero or negative box length"),
        ));
    }
    Ok((axis, (lo, hi)))
}
