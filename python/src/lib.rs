//! `mstz._mstz`: the compiled half of the Python package `mstz` (python/mstz/ is the other
//! half, which gives it its Python signatures and docstrings). Everything here calls the
//! mstz library; nothing is computed anew. Matrices cross the boundary as nine row-major
//! floats; arrays come back as numpy arrays.

mod cell;
mod launch;
mod run;

use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyValueError};
use pyo3::prelude::*;

use nalgebra::Matrix3;

/// A Rust error as a Python exception with its whole message: `FileNotFoundError` or
/// `OSError` when an I/O error caused it, `ValueError` otherwise (also for a file that is not
/// of the kind asked for).
pub(crate) fn py_error(e: &(dyn std::error::Error + 'static)) -> PyErr {
    let mut message = e.to_string();
    let mut cause = e.source();
    let mut io = None;
    if let Some(err) = e.downcast_ref::<std::io::Error>() {
        io = Some(err.kind());
    }
    while let Some(c) = cause {
        let text = c.to_string();
        if !message.contains(&text) {
            message = format!("{message}: {text}");
        }
        if let Some(err) = c.downcast_ref::<std::io::Error>() {
            io = Some(err.kind());
        }
        cause = c.source();
    }
    match io {
        Some(std::io::ErrorKind::NotFound) => PyFileNotFoundError::new_err(message),
        // (a file read but not of its kind: its content is wrong, not the I/O)
        Some(std::io::ErrorKind::InvalidData | std::io::ErrorKind::FileTooLarge) => {
            PyValueError::new_err(message)
        }
        Some(_) => PyOSError::new_err(message),
        None => PyValueError::new_err(message),
    }
}

/// `py_error` for any error type.
pub(crate) fn to_py<E: std::error::Error + 'static>(e: E) -> PyErr {
    py_error(&e)
}

/// Nine row-major numbers as a matrix (the Python side has shaped and checked them).
pub(crate) fn matrix(values: &[f64], what: &str) -> PyResult<Matrix3<f64>> {
    if values.len() != 9 {
        return Err(PyValueError::new_err(format!(
            "{what}: expected a 3×3 matrix, found {} values",
            values.len()
        )));
    }
    if let Some(x) = values.iter().find(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!("{what}: {x} is not finite")));
    }
    Ok(Matrix3::from_row_slice(values))
}

/// A matrix's entries in row-major order.
pub(crate) fn row_major(m: &Matrix3<f64>) -> Vec<f64> {
    (0..3)
        .flat_map(|i| (0..3).map(move |j| m[(i, j)]))
        .collect()
}

/// `data` as a numpy array of `shape`.
pub(crate) fn array<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, data)
        .reshape(shape.to_vec())?
        .into_any())
}

/// A 3×3 matrix as a numpy array.
pub(crate) fn array33<'py>(py: Python<'py>, m: &Matrix3<f64>) -> PyResult<Bound<'py, PyAny>> {
    array(py, row_major(m), &[3, 3])
}

#[pymodule]
fn _mstz(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<cell::Library>()?;
    m.add_class::<cell::Cell>()?;
    m.add_function(wrap_pyfunction!(run::aqs, m)?)?;
    m.add_function(wrap_pyfunction!(launch::run, m)?)?;
    m.add_function(wrap_pyfunction!(run::read_run, m)?)?;
    m.add_function(wrap_pyfunction!(run::read_fields, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("AQS_COLUMNS", mstz::stress::aqs::AQS_COLUMNS.to_vec())?;
    Ok(())
}
