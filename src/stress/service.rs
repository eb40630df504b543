//! The boundary between the finite elements and the atoms: a [`StressService`] evaluates one
//! point, or a batch of points, and does nothing else.

use nalgebra::Matrix3;
use rayon::prelude::*;

use super::check::StressError;
use super::point::PointState;
use super::result::StressResult;

/// Most points one rayon job of a batch takes. Left to itself rayon splits a batch into a few
/// pieces per thread and cannot split a piece once it runs, so at the end of a step one
/// thread sat idle while the other finished a quarter of the points (9 % of the relaxation
/// time on two threads, fine notched bar); pieces of 8 points leave a tail of at most a few
/// relaxations, for a rayon job per 8 points (4 and 16 measured the same: docs/cache.md).
pub(crate) const BATCH_GRAIN: usize = 8;

/// A provider of quadrature-point stresses.
pub trait StressService: Send + Sync {
    /// Evaluate one point at deformation gradient `f`, updating its history.
    fn evaluate(
        &self,
        state: &mut PointState,
        f: &Matrix3<f64>,
    ) -> Result<StressResult, StressError>;

    /// Evaluate many points in parallel; results are independent of the thread count.
    fn evaluate_batch(
        &self,
        states: &mut [PointState],
        fs: &[Matrix3<f64>],
    ) -> Vec<Result<StressResult, StressError>> {
        each_point(self, states, fs)
    }
}

/// Evaluates each point with `service.evaluate`, in parallel pieces of [`BATCH_GRAIN`].
pub(crate) fn each_point<S: StressService + ?Sized>(
    service: &S,
    states: &mut [PointState],
    fs: &[Matrix3<f64>],
) -> Vec<Result<StressResult, StressError>> {
    assert_eq!(states.len(), fs.len(), "one F per point");
    states
        .par_iter_mut()
        .zip(fs.par_iter())
        .with_max_len(BATCH_GRAIN)
        .map(|(s, f)| service.evaluate(s, f))
        .collect()
}
