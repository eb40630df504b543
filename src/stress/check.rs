//! The checks every service makes of a request, and the errors of the stress service; each
//! error names the quadrature point.

use nalgebra::Matrix3;
use thiserror::Error;

use crate::atomistic::minimise::StopReason;

/// Below this det F a cell is too compressed to mean anything (atoms overlap): the request is
/// refused rather than relaxed into overflow.
pub const MIN_DET_F: f64 = 0.2;

/// Above this det F a cell is torn apart (its volume eight times the glass's, the atoms
/// beyond one another's reach): the request is refused rather than relaxed into a gas.
pub const MAX_DET_F: f64 = 8.0;

/// The most substeps one request is split into (`relaxation.max_increment`); a larger jump of
/// F is refused before any relaxation: at the default 0.02 that is a change of 20 in a
/// component of F, thousands of times an explicit step's.
pub const MAX_SUBSTEPS: usize = 1000;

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
    #[error(
        "point {point}: det F = {det:e} is above {max} (the cell would be torn apart); reduce the time step or the loading rate",
        max = MAX_DET_F
    )]
    TornApart { point: usize, det: f64 },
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
    #[error(
        "point {point}: the minimiser ran away (an atom moved farther than the cell's longest edge); try another relaxation.minimiser"
    )]
    Runaway { point: usize },
    #[error(
        "point {point}: F changed by {jump:e} in one request, {substeps} substeps of relaxation.max_increment = {max} (at most {limit}); reduce the loading rate or the time step",
        limit = MAX_SUBSTEPS
    )]
    IncrementTooLarge {
        point: usize,
        jump: f64,
        max: f64,
        substeps: f64,
    },
    #[error(
        "point {point}: not relaxed, the step was abandoned (a stop was asked for and the step had not ended within {grace:?})",
        grace = crate::stop::grace()
    )]
    Interrupted { point: usize },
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
