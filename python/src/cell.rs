//! `Library` and `Cell`: a glass library file and one periodic cell with its potential, its
//! energy and stress, its relaxation at fixed cell and its elastic tangent.

use std::path::PathBuf;
use std::sync::Arc;

use nalgebra::Matrix3;
use numpy::PyArray1;
use pyo3::exceptions::{PyIndexError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use mstz::atomistic::elastic::relaxed_tangent;
use mstz::atomistic::minimise::{MinimiseSettings, MinimiserKind};
use mstz::atomistic::relax::relax_fixed_cell;
use mstz::atomistic::system::{DEFAULT_SKIN, first_piola_kirchhoff, max_atom_force};
use mstz::atomistic::{
    Cell as Periodic, CutoffKind, LennardJones, Mixture, PairPotential, Request, System, Workspace,
};
use mstz::io::lammps_data::{read_data_file, write_data_file};
use mstz::stress::{MAX_DET_F, MIN_DET_F};

use crate::{array, array33, matrix, to_py};

/// An RS-cell library file (`mstz library build` or `mstz library import`).
#[pyclass(module = "mstz._mstz", frozen)]
pub struct Library {
    inner: Arc<mstz::rs_cell::Library>,
    path: PathBuf,
}

#[pymethods]
impl Library {
    /// Loads a library file; its checksum and version are checked.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let inner = py
            .detach(|| mstz::rs_cell::Library::load(&path))
            .map_err(to_py)?;
        Ok(Self {
            inner: Arc::new(inner),
            path,
        })
    }

    fn __len__(&self) -> usize {
        self.inner.cells.len()
    }

    /// Cell `k` (0-based) with the library's mixture and cutoff.
    fn cell(&self, k: usize) -> PyResult<Cell> {
        let glass = self
            .inner
            .cell(k)
            .map_err(|e| PyIndexError::new_err(e.to_string()))?;
        Ok(Cell {
            system: glass.system(),
            potential: self.inner.potential(),
            origin: format!("{}:{k}", self.path.display()),
            library_id: Some(k),
        })
    }

    /// The path it was loaded from.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// The library's settings and provenance as JSON (the Python side decodes it).
    fn info_json(&self) -> PyResult<String> {
        let lib = &*self.inner;
        let cells: Vec<_> = lib
            .cells
            .iter()
            .map(|c| {
                serde_json::json!({
                    "id": c.id,
                    "seed": c.seed,
                    "atoms": c.types.len(),
                    "energy_per_atom": c.energy_per_atom,
                    "residual_stress": c.residual_stress,
                    "max_force": c.max_force,
                    "density": c.density,
                })
            })
            .collect();
        let info = serde_json::json!({
            "spec": lib.spec,
            "built_by": lib.built_by,
            "build_seconds": lib.build_seconds,
            "sources": lib.sources,
            "fingerprint": lib.fingerprint(),
            "cells": cells,
        });
        Ok(info.to_string())
    }
}

/// One periodic cell of atoms, its potential, and where it came from.
#[pyclass(module = "mstz._mstz", frozen)]
#[derive(Clone)]
pub struct Cell {
    system: System,
    potential: LennardJones,
    origin: String,
    library_id: Option<usize>,
}

/// The potential of `mixture` (a name or a TOML file) and `cutoff`, Kob–Andersen smooth by
/// default.
fn potential(mixture: Option<&str>, cutoff: Option<&str>) -> PyResult<LennardJones> {
    let mixture = match mixture {
        Some(spec) => Mixture::from_name_or_file(spec).map_err(to_py)?,
        None => Mixture::kob_andersen(),
    };
    let cutoff = match cutoff {
        Some(name) => CutoffKind::parse(name).map_err(to_py)?,
        None => CutoffKind::Smooth,
    };
    Ok(LennardJones::new(mixture, cutoff))
}

/// The settings of one relaxation.
pub(crate) fn settings(
    minimiser: &str,
    ftol: f64,
    max_iterations: usize,
) -> PyResult<(MinimiserKind, MinimiseSettings)> {
    let kind = MinimiserKind::parse(minimiser).map_err(to_py)?;
    let settings = MinimiseSettings::for_tolerance(ftol, max_iterations).map_err(to_py)?;
    Ok((kind, settings))
}

impl Cell {
    fn checked(system: System, potential: LennardJones, origin: String) -> PyResult<Self> {
        system
            .check_range(potential.mixture().cutoff)
            .map_err(|e| PyValueError::new_err(format!("{origin}: {e}")))?;
        Ok(Self {
            system,
            potential,
            origin,
            library_id: None,
        })
    }

    /// The cell mapped affinely by `f` (identity for none), refusing an inverted, crushed or
    /// torn one.
    fn deformed(&self, f: Option<Vec<f64>>) -> PyResult<(System, Matrix3<f64>)> {
        let f = match f {
            Some(v) => matrix(&v, "F")?,
            None => Matrix3::identity(),
        };
        let det = f.determinant();
        if det > 0.0 && det < MIN_DET_F {
            return Err(PyValueError::new_err(format!(
                "F: det F = {det:e} is below {MIN_DET_F} (the cell would be crushed)"
            )));
        }
        if det > MAX_DET_F {
            return Err(PyValueError::new_err(format!(
                "F: det F = {det:e} is above {MAX_DET_F} (the cell would be torn apart)"
            )));
        }
        let mut system = self.system.clone();
        system.deform(&f).map_err(to_py)?;
        Ok((system, f))
    }

    /// Energy per atom, Cauchy and first Piola–Kirchhoff stress (reduced units, tension
    /// positive) and forces of `system` at deformation `f` from this cell.
    fn state<'py>(
        &self,
        py: Python<'py>,
        system: &System,
        f: &Matrix3<f64>,
        workspace: &mut Workspace,
    ) -> PyResult<Bound<'py, PyDict>> {
        let mut forces = vec![[0.0; 3]; system.len()];
        let ev = workspace.evaluate_system(&self.potential, system, &mut forces, Request::ALL);
        let sigma = ev.cauchy_stress(&system.cell);
        let p = first_piola_kirchhoff(&sigma, f)
            .ok_or_else(|| PyValueError::new_err("F is singular"))?;
        let d = PyDict::new(py);
        d.set_item("energy_per_atom", ev.energy / system.len() as f64)?;
        d.set_item("cauchy", array33(py, &sigma)?)?;
        d.set_item("pk1", array33(py, &p)?)?;
        d.set_item("max_force", max_atom_force(&forces))?;
        d.set_item(
            "forces",
            array(py, forces.as_flattened().to_vec(), &[forces.len(), 3])?,
        )?;
        Ok(d)
    }
}

#[pymethods]
impl Cell {
    /// Reads a LAMMPS data file (atomic style, at most two atom types).
    #[staticmethod]
    #[pyo3(signature = (path, mixture=None, cutoff=None))]
    fn from_lammps(path: PathBuf, mixture: Option<&str>, cutoff: Option<&str>) -> PyResult<Self> {
        let system = read_data_file(&path, 2).map_err(to_py)?;
        Self::checked(
            system,
            potential(mixture, cutoff)?,
            path.display().to_string(),
        )
    }

    /// A cell from arrays: `h` (cell vectors as columns, row-major), 0-based `types` and
    /// Cartesian `positions` (3 per atom, flattened).
    #[staticmethod]
    #[pyo3(signature = (h, types, positions, mixture=None, cutoff=None))]
    fn from_arrays(
        h: Vec<f64>,
        types: Vec<u8>,
        positions: Vec<f64>,
        mixture: Option<&str>,
        cutoff: Option<&str>,
    ) -> PyResult<Self> {
        let h = matrix(&h, "cell")?;
        let cell = Periodic::new(h).map_err(to_py)?;
        if positions.len() != 3 * types.len() {
            return Err(PyValueError::new_err(format!(
                "positions: {} values for {} atoms (expected 3 per atom)",
                positions.len(),
                types.len()
            )));
        }
        if let Some(t) = types.iter().find(|&&t| t > 1) {
            return Err(PyValueError::new_err(format!(
                "types: {t} (a binary mixture has types 0 and 1)"
            )));
        }
        let (chunks, _) = positions.as_chunks::<3>();
        let system = System::new(cell, types, chunks.to_vec()).map_err(to_py)?;
        Self::checked(system, potential(mixture, cutoff)?, "arrays".into())
    }

    /// Writes the cell as a LAMMPS data file (atomic style, types 1 and 2), rotated into
    /// LAMMPS's restricted triclinic frame; returns that rotation R (x_lammps = R·x).
    #[pyo3(signature = (path, title=None))]
    fn write_lammps<'py>(
        &self,
        py: Python<'py>,
        path: PathBuf,
        title: Option<&str>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let title = title.unwrap_or(&self.origin);
        let rotation = write_data_file(&self.system, &path, title, 2).map_err(to_py)?;
        array33(py, &rotation)
    }

    fn __len__(&self) -> usize {
        self.system.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Cell({} atoms, volume {:.6}, {} {}, from {})",
            self.system.len(),
            self.system.cell.volume(),
            self.potential.mixture().name,
            self.potential.cutoff_kind().name(),
            self.origin
        )
    }

    /// Cartesian positions (natoms × 3).
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let p = &self.system.positions;
        array(py, p.as_flattened().to_vec(), &[p.len(), 3])
    }

    /// 0-based atom types (0 = A, 1 = B).
    #[getter]
    fn types<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        PyArray1::from_vec(
            py,
            self.system.types.iter().map(|&t| i64::from(t)).collect(),
        )
    }

    /// The cell matrix h, the cell vectors as its columns (3 × 3).
    #[getter]
    fn h<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array33(py, self.system.cell.matrix())
    }

    #[getter]
    fn volume(&self) -> f64 {
        self.system.cell.volume()
    }

    /// The mixture's parameters as JSON (the Python side decodes it).
    fn mixture_json(&self) -> PyResult<String> {
        serde_json::to_string(self.potential.mixture()).map_err(to_py)
    }

    /// The cutoff treatment: smooth, shifted or truncated.
    #[getter]
    fn cutoff(&self) -> &'static str {
        self.potential.cutoff_kind().name()
    }

    /// Where the cell came from: a file, `library-file:K` or `arrays`.
    #[getter]
    fn origin(&self) -> String {
        self.origin.clone()
    }

    /// The index of the cell in its library, if it came from one.
    #[getter]
    fn library_id(&self) -> Option<usize> {
        self.library_id
    }

    /// Energy and stress of the cell mapped affinely by F, without relaxation.
    #[pyo3(signature = (f=None))]
    fn energy_stress<'py>(
        &self,
        py: Python<'py>,
        f: Option<Vec<f64>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (system, f) = self.deformed(f)?;
        let mut ws = Workspace::new(self.potential.cutoff(), DEFAULT_SKIN);
        self.state(py, &system, &f, &mut ws)
    }

    /// Maps the cell by F and relaxes its atoms at fixed cell; the relaxed cell is in the
    /// result's `cell`.
    #[pyo3(signature = (f=None, minimiser="newton", ftol=1e-10, max_iterations=20_000))]
    fn relax<'py>(
        &self,
        py: Python<'py>,
        f: Option<Vec<f64>>,
        minimiser: &str,
        ftol: f64,
        max_iterations: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (mut system, f) = self.deformed(f)?;
        let (kind, settings) = settings(minimiser, ftol, max_iterations)?;
        let mut ws = Workspace::new(self.potential.cutoff(), DEFAULT_SKIN);
        let (report, seconds) = py.detach(|| {
            let t0 = std::time::Instant::now();
            let r = self.relax_atoms(&mut system, &mut ws, kind, &settings);
            (r, t0.elapsed().as_secs_f64())
        });
        let d = self.state(py, &system, &f, &mut ws)?;
        d.set_item("evaluations", report.evaluations)?;
        d.set_item("iterations", report.iterations)?;
        let stop = serde_json::to_value(report.stop).map_err(to_py)?;
        d.set_item("stop", stop.as_str().unwrap_or("unknown"))?;
        d.set_item("converged", report.stop.is_converged())?;
        d.set_item("seconds", seconds)?;
        let relaxed = Cell {
            system,
            potential: self.potential.clone(),
            origin: format!("{} relaxed", self.origin),
            library_id: self.library_id,
        };
        d.set_item("cell", relaxed)?;
        Ok(d)
    }

    /// The elastic tangent dP/dF (3×3×3×3, `[i, J, k, L] = dP_iJ/dF_kL`) of the cell mapped
    /// by F, relaxed first unless `relax` is false; `born` gives the affine (Born) part
    /// instead of the relaxed tangent.
    #[pyo3(signature = (f=None, relax=true, born=false, minimiser="newton", ftol=1e-10, max_iterations=20_000))]
    #[allow(clippy::too_many_arguments)]
    fn tangent<'py>(
        &self,
        py: Python<'py>,
        f: Option<Vec<f64>>,
        relax: bool,
        born: bool,
        minimiser: &str,
        ftol: f64,
        max_iterations: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (mut system, f) = self.deformed(f)?;
        let (kind, settings) = settings(minimiser, ftol, max_iterations)?;
        let tangent = py.detach(|| {
            if relax {
                let mut ws = Workspace::new(self.potential.cutoff(), DEFAULT_SKIN);
                let r = self.relax_atoms(&mut system, &mut ws, kind, &settings);
                if !r.stop.is_converged() {
                    return Err(PyValueError::new_err(format!(
                        "tangent: the relaxation did not converge ({:?}, max force {:e} > ftol {ftol:e})",
                        r.stop, r.max_force
                    )));
                }
            }
            relaxed_tangent(&self.potential, &system, &f).map_err(to_py)
        })?;
        let c = if born { tangent.born } else { tangent.relaxed };
        array(py, c.as_flattened().to_vec(), &[3, 3, 3, 3])
    }
}

impl Cell {
    /// Relaxes the atoms of `system` at fixed cell with a fresh minimiser of `kind`.
    fn relax_atoms(
        &self,
        system: &mut System,
        workspace: &mut Workspace,
        kind: MinimiserKind,
        settings: &MinimiseSettings,
    ) -> mstz::atomistic::minimise::MinimiseReport {
        let mut m = kind.build();
        relax_fixed_cell(&self.potential, system, workspace, m.as_mut(), settings)
    }

    pub(crate) fn system(&self) -> &System {
        &self.system
    }

    pub(crate) fn potential(&self) -> &LennardJones {
        &self.potential
    }
}
