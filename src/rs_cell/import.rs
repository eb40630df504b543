//! A library from glasses made elsewhere: LAMMPS data files (atomic style, two atom types),
//! so that a glass quenched with the user's own protocol feeds an FE² run.
//!
//! Each file is checked before anything is kept: it parses (atom count against the header,
//! types, finite coordinates, a cell that is not inverted), it holds both atom types, no
//! atom lies far outside the cell, no atoms overlap (finite, bounded energy), its
//! relaxation converges and the relaxed glass is mechanically stable (positive relaxed
//! moduli). The atoms are relaxed at the file's fixed cell, or with `relax_to_zero_stress`
//! atoms and cell together to zero stress, as a quenched library glass is.

use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

use super::library::{GlassCell, Library, LibrarySpec};
use super::quench::{QuenchProtocol, ZeroStressReport, relax_to_zero_stress};
use crate::atomistic::minimise::{Lbfgs, MinimiseSettings};
use crate::atomistic::relax::relax_fixed_cell;
use crate::atomistic::system::{DEFAULT_SKIN, Request};
use crate::atomistic::{CutoffKind, LennardJones, Mixture, PairPotential, System, Workspace};
use crate::error::base::LibraryError;
use crate::io::lammps_data::read_data_file;

/// The farthest an atom may lie outside the cell, in cell lengths, before wrapping: beyond
/// it the file's coordinates (or image flags) are wrong, and wrapping would lose digits.
const MAX_CELLS_OUTSIDE: f64 = 100.0;

/// The highest energy per atom (ε) a glass may start with; above it atoms overlap.
const MAX_ENERGY_PER_ATOM: f64 = 100.0;

/// How imported glasses are relaxed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImportOptions {
    /// Relax atoms and cell to zero stress (else the atoms only, at the file's cell).
    pub relax_to_zero_stress: bool,
    /// Largest atomic force after relaxation (reduced units).
    pub ftol: f64,
    /// Largest residual stress component of a zero-stress relaxation (reduced units).
    pub stress_tol: f64,
}

impl Default for ImportOptions {
    fn default() -> Self {
        let protocol = QuenchProtocol::default();
        Self {
            relax_to_zero_stress: false,
            ftol: protocol.ftol,
            stress_tol: protocol.stress_tol,
        }
    }
}

/// A library of the glasses in `files` (cell K from file K), made with `mixture` and
/// `cutoff`. Every file is read and checked; the first bad one (in the files' order) is the
/// error, and no library is made.
pub fn import_library(
    files: &[PathBuf],
    mixture: Mixture,
    cutoff: CutoffKind,
    options: ImportOptions,
    show_progress: bool,
) -> Result<Library, LibraryError> {
    if files.is_empty() {
        return Err(LibraryError::Import {
            path: "command line".into(),
            message: "no data files given".into(),
        });
    }
    let start = std::time::Instant::now();
    let potential = LennardJones::new(mixture.clone(), cutoff);
    let bar = if show_progress {
        let bar = ProgressBar::new(files.len() as u64);
        bar.set_style(
            ProgressStyle::with_template("importing [{bar:40}] {pos}/{len} glasses ({elapsed})")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar
    } else {
        ProgressBar::hidden()
    };
    let cells: Vec<Result<GlassCell, LibraryError>> = files
        .par_iter()
        .enumerate()
        .map(|(id, path)| {
            let cell = import_cell(id, path, &potential, options);
            bar.inc(1);
            cell
        })
        .collect();
    bar.finish_and_clear();
    let cells = cells.into_iter().collect::<Result<Vec<_>, _>>()?;
    Ok(Library {
        spec: LibrarySpec {
            cells: cells.len(),
            seed: 0,
            mixture,
            cutoff,
            protocol: QuenchProtocol::default(),
        },
        cells,
        built_by: env!("CARGO_PKG_VERSION").into(),
        build_seconds: start.elapsed().as_secs_f64(),
        sources: files.iter().map(|p| p.display().to_string()).collect(),
        fingerprint: Default::default(),
    })
}

/// One checked, relaxed glass from the LAMMPS data file at `path`.
pub fn import_cell(
    id: usize,
    path: &Path,
    potential: &LennardJones,
    options: ImportOptions,
) -> Result<GlassCell, LibraryError> {
    let bad = |message: String| LibraryError::Import {
        path: path.display().to_string(),
        message,
    };
    let mut system = read_data_file(path, 2).map_err(LibraryError::Read)?;
    check_composition(&system).map_err(|e| bad(e.into()))?;
    check_inside(&system).map_err(|e| bad(e.into()))?;
    system
        .check_range(potential.cutoff())
        .map_err(|e| bad(e.to_string()))?;
    system.wrap();
    let mut ws = Workspace::new(potential.cutoff(), DEFAULT_SKIN);
    let mut forces = vec![[0.0; 3]; system.len()];
    let start = ws.evaluate_system(potential, &system, &mut forces, Request::ALL);
    let e0 = start.energy / system.len() as f64;
    if !(e0.is_finite() && e0 <= MAX_ENERGY_PER_ATOM) {
        return Err(bad(format!(
            "energy per atom {e0:e} ε (above {MAX_ENERGY_PER_ATOM}): atoms overlap"
        )));
    }
    let relaxed = relax(potential, &mut system, &mut ws, options);
    let mut cell = GlassCell::from_system(id, &system, potential);
    let zero_stress = relaxed.report(&cell);
    if !zero_stress.converged {
        let what = if options.relax_to_zero_stress {
            "to zero stress"
        } else {
            "at fixed cell"
        };
        return Err(bad(format!(
            "the relaxation {what} did not converge (max force {:.2e}, residual stress {:?})",
            zero_stress.max_force, zero_stress.residual_stress
        )));
    }
    cell.zero_stress = zero_stress;
    match cell.moduli {
        Some(m) if m.bulk > 0.0 && m.shear > 0.0 && m.longitudinal_wave_speed.is_finite() => {
            Ok(cell)
        }
        Some(m) => Err(bad(format!(
            "mechanically unstable after relaxation: bulk modulus {:e}, shear modulus {:e}",
            m.bulk, m.shear
        ))),
        None => Err(bad(
            "mechanically unstable after relaxation: the Hessian is not positive definite".into(),
        )),
    }
}

/// What is wrong with an imported glass (the caller names the file).
struct NotAGlass(String);

impl From<NotAGlass> for String {
    fn from(e: NotAGlass) -> Self {
        e.0
    }
}

/// Both atom types present (a binary glass).
fn check_composition(system: &System) -> Result<(), NotAGlass> {
    let n = system.len();
    if n < 2 {
        return Err(NotAGlass(format!(
            "{n} atoms: a glass cell needs at least 2"
        )));
    }
    let of_b = system.types.iter().filter(|&&t| t == 1).count();
    if of_b == 0 || of_b == n {
        let only = if of_b == 0 { 1 } else { 2 };
        return Err(NotAGlass(format!(
            "all {n} atoms are of type {only}: a binary glass needs atoms of types 1 and 2"
        )));
    }
    Ok(())
}

/// No atom farther than [`MAX_CELLS_OUTSIDE`] cell lengths outside the cell.
fn check_inside(system: &System) -> Result<(), NotAGlass> {
    for (k, s) in system.scaled_positions().iter().enumerate() {
        let worst = s.iter().map(|x| (x - 0.5).abs()).fold(0.0, f64::max);
        if !(worst <= MAX_CELLS_OUTSIDE) {
            return Err(NotAGlass(format!(
                "atom {} (in file order) lies {worst:.3e} cell lengths from the cell: \
                 coordinates or image flags are wrong",
                k + 1
            )));
        }
    }
    Ok(())
}

/// How a glass was relaxed.
enum Relaxed {
    ToZeroStress(ZeroStressReport),
    AtFixedCell { evaluations: usize, converged: bool },
}

impl Relaxed {
    /// The relaxation's report; at fixed cell the residual stress and force are the stored
    /// glass's own (`GlassCell::from_system` evaluates them).
    fn report(self, cell: &GlassCell) -> ZeroStressReport {
        match self {
            Self::ToZeroStress(report) => report,
            Self::AtFixedCell {
                evaluations,
                converged,
            } => ZeroStressReport {
                cell_iterations: 0,
                force_evaluations: evaluations,
                residual_stress: cell.residual_stress,
                max_force: cell.max_force,
                converged,
            },
        }
    }
}

/// Relaxes atoms and cell to zero stress, or the atoms only at fixed cell; leaves the atoms
/// wrapped into the cell.
fn relax(
    potential: &LennardJones,
    system: &mut System,
    ws: &mut Workspace,
    options: ImportOptions,
) -> Relaxed {
    if options.relax_to_zero_stress {
        return Relaxed::ToZeroStress(relax_to_zero_stress(
            potential,
            system,
            options.ftol,
            options.stress_tol,
        ));
    }
    let settings = MinimiseSettings {
        ftol: options.ftol,
        ..Default::default()
    };
    let report = relax_fixed_cell(potential, system, ws, &mut Lbfgs::default(), &settings);
    system.wrap();
    Relaxed::AtFixedCell {
        evaluations: report.evaluations,
        converged: report.stop.is_converged(),
    }
}
