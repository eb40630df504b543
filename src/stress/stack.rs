//! What a run needs of a stress service besides evaluation ([`RunService`]): a typed report
//! for the summary ([`ServiceReport`]) and its own state for a checkpoint ([`ServiceState`]);
//! and the [`Service`] a scene builds, the exact service alone or the cache in front of it.

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use super::cache::{
    CacheCells, CacheCheckpoint, CacheReport, CacheSamples, CacheStats, CachedService, RestoreError,
};
use super::check::StressError;
use super::exact::ExactService;
use super::point::PointState;
use super::result::StressResult;
use super::service::StressService;

/// The stress service of a run (one value per run: the variants' sizes do not matter).
#[allow(clippy::large_enum_variant)]
pub enum Service {
    Exact(ExactService),
    Cached(CachedService),
}

/// What a service reports for a run's summary.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ServiceReport {
    /// The cache's counters (none without a cache).
    pub cache: Option<CacheReport>,
}

/// A service's own state in a run checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ServiceState {
    /// The service keeps nothing beyond the points' slots.
    Stateless,
    /// The cache's whole store.
    Cached(Box<CacheCheckpoint>),
}

impl Service {
    /// The cache, if there is one.
    pub fn cache(&self) -> Option<&CachedService> {
        match self {
            Self::Exact(_) => None,
            Self::Cached(c) => Some(c),
        }
    }

    /// The exact service (the one behind the cache, if any).
    pub fn exact(&self) -> &ExactService {
        match self {
            Self::Exact(e) => e,
            Self::Cached(c) => &c.exact,
        }
    }
}

/// A stress service as a run uses it: evaluation, and besides a report and the state a
/// checkpoint keeps. A stateless service with nothing to report implements it empty.
pub trait RunService: StressService {
    /// What the summary says of the service.
    fn report(&self) -> ServiceReport {
        ServiceReport::default()
    }

    /// The cache's counters and re-check errors, unreduced (none without a cache), for the
    /// report of several ranks' caches ([`CacheReport::merged`]).
    fn cache_parts(&self) -> Option<(CacheStats, CacheSamples)> {
        None
    }

    /// Lets at most `room` points without a `newton` factor keep a new one in the next
    /// batch ([`ExactService::set_factor_room`]).
    fn set_factor_room(&self, room: usize) {
        let _ = room;
    }

    /// While `on`, every point is relaxed exactly, none served
    /// ([`CachedService::set_exact_only`]; a service without a cache relaxes them anyway).
    fn set_exact_only(&self, on: bool) {
        let _ = on;
    }

    /// Takes what the service keeps of library cells `cells` (a cache's branches), for the
    /// rank their points move to (none: it keeps nothing per cell).
    fn take_cells(&self, _cells: &[usize]) -> Option<CacheCells> {
        None
    }

    /// Puts in place what another rank's service took of its cells.
    fn put_cells(&self, _cells: CacheCells) {}

    /// The relaxed tangent `dP/dF` (reduced units, row-major `iJ = 3i + J`) of a point just
    /// relaxed at `f`, from its kept `newton` factor where it has one (none: the service gives
    /// no tangents, or the cell is not at a stable minimum).
    fn point_tangent(&self, state: &PointState, f: &Matrix3<f64>) -> Option<[[f64; 9]; 9]> {
        let _ = (state, f);
        None
    }

    /// The service's own state, for a checkpoint.
    fn checkpoint(&self) -> ServiceState {
        ServiceState::Stateless
    }

    /// Restores the state [`RunService::checkpoint`] saved. The scene a checkpoint holds
    /// builds the same kind of service; a state of another kind restores nothing.
    fn restore(&self, _state: &ServiceState) -> Result<(), RestoreError> {
        Ok(())
    }
}

impl RunService for ExactService {
    fn set_factor_room(&self, room: usize) {
        ExactService::set_factor_room(self, room)
    }

    fn point_tangent(&self, state: &PointState, f: &Matrix3<f64>) -> Option<[[f64; 9]; 9]> {
        self.tangent(state, f)
    }
}

impl RunService for CachedService {
    fn report(&self) -> ServiceReport {
        ServiceReport {
            cache: Some(CachedService::report(self)),
        }
    }

    fn cache_parts(&self) -> Option<(CacheStats, CacheSamples)> {
        Some(self.report_parts())
    }

    fn set_factor_room(&self, room: usize) {
        self.exact.set_factor_room(room)
    }

    fn set_exact_only(&self, on: bool) {
        CachedService::set_exact_only(self, on)
    }

    fn point_tangent(&self, state: &PointState, f: &Matrix3<f64>) -> Option<[[f64; 9]; 9]> {
        self.exact.tangent(state, f)
    }

    fn take_cells(&self, cells: &[usize]) -> Option<CacheCells> {
        Some(CachedService::take_cells(self, cells))
    }

    fn put_cells(&self, cells: CacheCells) {
        CachedService::put_cells(self, cells)
    }

    fn checkpoint(&self) -> ServiceState {
        ServiceState::Cached(Box::new(CachedService::checkpoint(self)))
    }

    fn restore(&self, state: &ServiceState) -> Result<(), RestoreError> {
        match state {
            ServiceState::Cached(s) => CachedService::restore(self, s),
            ServiceState::Stateless => Ok(()),
        }
    }
}

impl RunService for Service {
    fn report(&self) -> ServiceReport {
        match self {
            Self::Exact(e) => e.report(),
            Self::Cached(c) => RunService::report(c),
        }
    }

    fn cache_parts(&self) -> Option<(CacheStats, CacheSamples)> {
        self.cache().map(CachedService::report_parts)
    }

    fn set_factor_room(&self, room: usize) {
        self.exact().set_factor_room(room)
    }

    fn set_exact_only(&self, on: bool) {
        if let Some(c) = self.cache() {
            c.set_exact_only(on)
        }
    }

    fn take_cells(&self, cells: &[usize]) -> Option<CacheCells> {
        self.cache().map(|c| c.take_cells(cells))
    }

    fn put_cells(&self, cells: CacheCells) {
        if let Some(c) = self.cache() {
            c.put_cells(cells)
        }
    }

    fn point_tangent(&self, state: &PointState, f: &Matrix3<f64>) -> Option<[[f64; 9]; 9]> {
        self.exact().tangent(state, f)
    }

    fn checkpoint(&self) -> ServiceState {
        match self {
            Self::Exact(e) => RunService::checkpoint(e),
            Self::Cached(c) => RunService::checkpoint(c),
        }
    }

    fn restore(&self, state: &ServiceState) -> Result<(), RestoreError> {
        match self {
            Self::Exact(e) => RunService::restore(e, state),
            Self::Cached(c) => RunService::restore(c, state),
        }
    }
}

impl StressService for Service {
    fn evaluate(
        &self,
        state: &mut PointState,
        f: &Matrix3<f64>,
    ) -> Result<StressResult, StressError> {
        match self {
            Self::Exact(e) => e.evaluate(state, f),
            Self::Cached(c) => c.evaluate(state, f),
        }
    }

    fn evaluate_batch(
        &self,
        states: &mut [PointState],
        fs: &[Matrix3<f64>],
    ) -> Vec<Result<StressResult, StressError>> {
        match self {
            Self::Exact(e) => e.evaluate_batch(states, fs),
            Self::Cached(c) => c.evaluate_batch(states, fs),
        }
    }
}
