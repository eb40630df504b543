//! The checks every service makes of a request, and the errors of the stress service; each
//! error names the quadrature point.

use nalgebra::Matrix3;
use thiserror::Error;

use crate::atomistic::minimise::StopReason;

/// Below this det F a cell is too compressed to mean anything (atoms overlap): the request is
/// refused rather than relaxed into overflow.
pub const MIN_DET_F: f64 = 0.2;

/// Errors of the stress service.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum StressError {
    #[error("point {point}: det F = {det:e} <= 0 (element inverted or degenerate)")]
    Inverted { point: usize, det: f64 },
    #[error("point {point}: non-finite deformation gradient")]
    NonFiniteInput { point: usize },
    #[error(
        "point {point}: det F = {det:e} is below {min} (the cell would be crushed); reduce the time step or the loading rate",
        min = MIN_DET_F
    )]
    Degenerate { point: usize, det: f64 },
    #[error("point {point}: its stored state holds non-finite positions or F (corrupt history)")]
    CorruptState { point: usize },
    #[error(
        "point {point}: relaxation did not converge ({stop:?} after {evaluations} force evaluations, max force {max_force:e} > ftol {ftol:e})"
    )]
    NotConverged {
        point: usize,
        stop: StopReason,
        evaluations: usize,
        max_force: f64,
        ftol: f64,
    },
    #[error("point {point}: relaxation produced non-finite positions or stress")]
    NonFinite { point: usize },
}

/// The checks of a requested deformation gradient: finite, and not inverted. Returns det F.
pub(crate) fn checked_determinant(point: usize, f: &Matrix3<f64>) -> Result<f64, StressError> {
    if f.iter().any(|v| !v.is_finite()) {
        return Err(StressError::NonFiniteInput { point });
    }
    let det = f.determinant();
    if !(det > 0.0) {
        return Err(StressError::Inverted { point, det });
    }
    Ok(det)
}
