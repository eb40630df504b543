//! `aqs`, `read_run` and `read_fields`: an AQS curve of one cell, and a run folder's data.

use std::ops::ControlFlow;
use std::path::PathBuf;

use numpy::PyArray1;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use mstz::analysis::run_folder::{RunFolder, Table};
use mstz::io::vtu_read::{VtuArray, VtuGrid, VtuValues};
use mstz::stress::aqs::{AqsError, AqsPath, run_aqs};
use mstz::stress::{ExactService, PointState, ServiceSettings, StressError};

use crate::cell::{Cell, settings};
use crate::{array, array33, to_py};

/// The AQS curve of `cell` along `path`: a dict of numpy columns (those of `mstz aqs`).
#[pyfunction]
#[pyo3(signature = (cell, path="shear-xz", max=0.25, step=1e-3, minimiser="newton", ftol=1e-10, max_iterations=20_000, progress=None))]
#[allow(clippy::too_many_arguments)]
pub fn aqs<'py>(
    py: Python<'py>,
    cell: PyRef<'py, Cell>,
    path: &str,
    max: f64,
    step: f64,
    minimiser: &str,
    ftol: f64,
    max_iterations: usize,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let path = AqsPath::parse(path).map_err(to_py)?;
    let program = path.program(max, step).map_err(to_py)?;
    let (minimiser, minimise) = settings(minimiser, ftol, max_iterations)?;
    let service = ExactService::new(
        cell.potential().clone(),
        ServiceSettings {
            minimiser,
            minimise,
            // the caller's step is the path: no substeps
            max_increment: 0.0,
            ..Default::default()
        },
    );
    let mut state = PointState::from_system(0, 0, cell.system());
    drop(cell);
    let steps = program.len();
    let mut interrupt: Option<PyErr> = None;
    let result = py.detach(|| {
        run_aqs(&service, &mut state, path, &program, |row| {
            Python::attach(|py| {
                let answer = py.check_signals().and_then(|()| match &progress {
                    Some(callback) => callback
                        .call1(py, (row.step + 1, steps, row.strain))
                        .map(drop),
                    None => Ok(()),
                });
                match answer {
                    Ok(()) => ControlFlow::Continue(()),
                    Err(e) => {
                        interrupt = Some(e);
                        ControlFlow::Break(())
                    }
                }
            })
        })
    });
    let rows = match result {
        Ok(rows) => rows,
        Err(AqsError::Stopped { .. }) if interrupt.is_some() => {
            return Err(interrupt.expect("the callback's error"));
        }
        Err(
            e @ AqsError::Step {
                source: StressError::NotConverged { .. } | StressError::NonFinite { .. },
                ..
            },
        ) => return Err(PyRuntimeError::new_err(e.to_string())),
        Err(e) => return Err(PyValueError::new_err(e.to_string())),
    };
    let d = PyDict::new(py);
    let floats =
        |f: fn(&mstz::stress::aqs::AqsRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    d.set_item(
        "step",
        PyArray1::from_vec(py, rows.iter().map(|r| r.step as i64).collect()),
    )?;
    d.set_item("strain", PyArray1::from_vec(py, floats(|r| r.strain)))?;
    d.set_item(
        "energy_per_atom",
        PyArray1::from_vec(py, floats(|r| r.energy_per_atom)),
    )?;
    for (k, name) in ["sxx", "syy", "szz", "syz", "sxz", "sxy"]
        .iter()
        .enumerate()
    {
        let column: Vec<f64> = rows.iter().map(|r| r.stress[k]).collect();
        d.set_item(*name, PyArray1::from_vec(py, column))?;
    }
    let evals: Vec<i64> = rows.iter().map(|r| r.force_evals as i64).collect();
    d.set_item("force_evals", PyArray1::from_vec(py, evals))?;
    let events: Vec<bool> = rows.iter().map(|r| r.plastic_event).collect();
    d.set_item("plastic_event", PyArray1::from_vec(py, events))?;
    d.set_item(
        "dissipation_per_atom",
        PyArray1::from_vec(py, floats(|r| r.dissipation_per_atom)),
    )?;
    let flags = |f: fn(&mstz::stress::EventSignals) -> bool| {
        rows.iter().map(|r| f(&r.events)).collect::<Vec<bool>>()
    };
    d.set_item(
        "displacement_event",
        PyArray1::from_vec(py, flags(|e| e.displacement)),
    )?;
    d.set_item(
        "dissipation_event",
        PyArray1::from_vec(py, flags(|e| e.dissipation)),
    )?;
    d.set_item(
        "stress_drop_event",
        PyArray1::from_vec(py, flags(|e| e.stress_drop)),
    )?;
    Ok(d)
}

fn table<'py>(py: Python<'py>, t: &Table) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, values) in t.columns.iter().zip(&t.values) {
        d.set_item(name, PyArray1::from_vec(py, values.clone()))?;
    }
    Ok(d)
}

/// A run folder's tables, its summary (as JSON text), its field frames (not their arrays:
/// `read_fields` reads those) and its followed cells' snapshots.
#[pyfunction]
pub fn read_run<'py>(py: Python<'py>, dir: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let (run, snapshots) = py
        .detach(|| {
            let run = RunFolder::read(&dir)?;
            let snapshots = run.read_snapshots()?;
            Ok::<_, mstz::analysis::run_folder::RunFolderError>((run, snapshots))
        })
        .map_err(to_py)?;
    let d = PyDict::new(py);
    d.set_item("dir", &run.dir)?;
    d.set_item("stress_strain", table(py, &run.stress_strain)?)?;
    d.set_item("summary_json", &run.summary)?;
    match &run.final_stress {
        Some(t) => d.set_item("final_stress", table(py, t)?)?,
        None => d.set_item("final_stress", py.None())?,
    }
    let frames = PyList::empty(py);
    for f in &run.fields {
        let frame = PyDict::new(py);
        frame.set_item("step", f.step)?;
        frame.set_item("time_s", f.time_s)?;
        frame.set_item("nominal_strain", f.nominal_strain)?;
        frame.set_item("file", &f.file)?;
        frames.append(frame)?;
    }
    d.set_item("field_frames", frames)?;
    match snapshots {
        Some(s) => d.set_item("clusters", clusters(py, &s)?)?,
        None => d.set_item("clusters", py.None())?,
    }
    Ok(d)
}

fn clusters<'py>(
    py: Python<'py>,
    s: &mstz::diagnostics::snapshots::Snapshots,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("title", &s.title)?;
    d.set_item("sigma_angstrom", s.sigma_angstrom)?;
    d.set_item("shear", s.shear)?;
    let cells = PyList::empty(py);
    for c in &s.cells {
        let cell = PyDict::new(py);
        cell.set_item("element", c.element)?;
        cell.set_item("cell_id", c.cell_id)?;
        cell.set_item("plastic_events", c.plastic_events)?;
        cell.set_item("h0", array33(py, &c.h0)?)?;
        let types: Vec<i64> = c.types.iter().map(|&t| i64::from(t)).collect();
        cell.set_item("types", PyArray1::from_vec(py, types))?;
        let frames = PyList::empty(py);
        for f in &c.frames {
            let frame = PyDict::new(py);
            frame.set_item("step", f.step)?;
            frame.set_item("nominal_strain", f.nominal_strain)?;
            frame.set_item("F", array33(py, &f.f)?)?;
            let n = f.scaled.len();
            frame.set_item(
                "scaled",
                array(py, f.scaled.as_flattened().to_vec(), &[n, 3])?,
            )?;
            frames.append(frame)?;
        }
        cell.set_item("frames", frames)?;
        cells.append(cell)?;
    }
    d.set_item("cells", cells)?;
    Ok(d)
}

/// The arrays of one kind (point or cell) over all frames, stacked: `(frames, count)`,
/// `(frames, count, 3)` or `(frames, count, 3, 3)`.
fn stacked<'py>(
    py: Python<'py>,
    grids: &[VtuGrid],
    pick: fn(&VtuGrid) -> &[VtuArray],
    count: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let Some(first) = grids.first() else {
        return Ok(d);
    };
    for (k, a) in pick(first).iter().enumerate() {
        let mut values = Vec::with_capacity(grids.len() * a.values.len());
        for g in grids {
            let b = pick(g)
                .get(k)
                .filter(|b| b.name == a.name && b.values.len() == a.values.len());
            let b = b.ok_or_else(|| {
                PyValueError::new_err(format!("the field '{}' changes between frames", a.name))
            })?;
            values.extend(b.values.to_f64());
        }
        let mut shape = vec![grids.len(), count];
        match a.components {
            1 => {}
            9 => shape.extend([3, 3]),
            c => shape.push(c),
        }
        let arr = array(py, values, &shape)?;
        let arr = match a.values {
            VtuValues::Float64(_) => arr,
            _ => arr.call_method1("astype", ("int64",))?,
        };
        d.set_item(&a.name, arr)?;
    }
    Ok(d)
}

/// The field files of a run, read and stacked: the mesh (`points`, `tets`, from the first
/// file) and `cell_data` / `point_data` arrays with the frame as their first axis.
#[pyfunction]
pub fn read_fields<'py>(py: Python<'py>, files: Vec<PathBuf>) -> PyResult<Bound<'py, PyDict>> {
    let grids: Vec<VtuGrid> = py
        .detach(|| {
            files
                .iter()
                .map(|f| mstz::io::vtu_read::read_vtu(f))
                .collect::<Result<_, _>>()
        })
        .map_err(to_py)?;
    let d = PyDict::new(py);
    let (points, tets) = match grids.first() {
        Some(g) => (g.points.clone(), g.tets.clone()),
        None => (Vec::new(), Vec::new()),
    };
    if let Some((k, _)) = grids
        .iter()
        .enumerate()
        .find(|(_, g)| g.tets.len() != tets.len() || g.points.len() != points.len())
    {
        return Err(PyValueError::new_err(format!(
            "{}: another mesh than {}",
            files[k].display(),
            files[0].display()
        )));
    }
    d.set_item(
        "points",
        array(py, points.as_flattened().to_vec(), &[points.len(), 3])?,
    )?;
    let t: Vec<f64> = tets.as_flattened().iter().map(|&n| f64::from(n)).collect();
    d.set_item(
        "tets",
        array(py, t, &[tets.len(), 4])?.call_method1("astype", ("int64",))?,
    )?;
    d.set_item(
        "cell_data",
        stacked(py, &grids, |g| &g.cell_data, tets.len())?,
    )?;
    d.set_item(
        "point_data",
        stacked(py, &grids, |g| &g.point_data, points.len())?,
    )?;
    Ok(d)
}
