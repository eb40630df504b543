//! What a run needs of a stress service besides evaluation ([`RunService`]): its layers (the
//! exact relaxation with its factor pool, the cache), a typed report for the summary
//! ([`ServiceReport`]) and its own state for a checkpoint ([`ServiceState`]); and the
//! [`Service`] a scene builds, the exact service alone or the cache in front of it.

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use super::cache::{CacheCheckpoint, CacheSamples, CacheStats, CachedService, RestoreError};
use super::check::StressError;
use super::exact::{ExactService, FactorTotals};
use super::point::PointState;
use super::result::StressResult;
use super::service::StressService;

/// The stress service of a run (one value per run: the variants' sizes do not matter).
#[allow(clippy::large_enum_variant)]
pub enum Service {
    Exact(ExactService),
    Cached(CachedService),
}

/// What a service reports of one rank for a run's summary, unreduced: the summary merges
/// the ranks' parts ([`crate::stress::cache::CacheReport::merged`], [`FactorTotals::add`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ServiceReport {
    /// The factor pool's totals (zero without an exact service).
    pub factors: FactorTotals,
    /// The cache's counters and re-check errors (none without a cache).
    pub cache: Option<(CacheStats, CacheSamples)>,
}

/// A service's own state in a run checkpoint (what its points' slots do not hold).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ServiceState {
    /// The factor pool's totals.
    pub factors: FactorTotals,
    /// The cache's whole store (none without a cache).
    pub cache: Option<Box<CacheCheckpoint>>,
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

/// A stress service as a run uses it: evaluation, and its layers, each typed — the exact
/// relaxation with its factor pool, and the cache in front of it. What a run asks of a
/// service besides (its report, its checkpoint part) is built on the layers it has; a
/// service of neither, such as an analytical material, implements the trait empty.
pub trait RunService: StressService {
    /// The exact relaxation behind the service (none: the service relaxes no atoms).
    fn exact(&self) -> Option<&ExactService> {
        None
    }

    /// The cache in front of the exact relaxation (none without one).
    fn cache(&self) -> Option<&CachedService> {
        None
    }

    /// What the summary says of this rank's service.
    fn report(&self) -> ServiceReport {
        ServiceReport {
            factors: self.exact().map(|e| e.pool().totals()).unwrap_or_default(),
            cache: self.cache().map(CachedService::report_parts),
        }
    }

    /// The service's own state, for a checkpoint.
    fn checkpoint(&self) -> ServiceState {
        ServiceState {
            factors: self.exact().map(|e| e.pool().totals()).unwrap_or_default(),
            cache: self.cache().map(|c| Box::new(c.checkpoint())),
        }
    }

    /// Restores the state [`RunService::checkpoint`] saved. The scene a checkpoint holds
    /// builds the same kind of service; a part for a layer the service lacks restores nothing.
    fn restore(&self, state: &ServiceState) -> Result<(), RestoreError> {
        if let Some(e) = self.exact() {
            e.pool().restore(state.factors);
        }
        match (self.cache(), &state.cache) {
            (Some(c), Some(s)) => c.restore(s),
            _ => Ok(()),
        }
    }
}

impl RunService for ExactService {
    fn exact(&self) -> Option<&ExactService> {
        Some(self)
    }
}

impl RunService for CachedService {
    fn exact(&self) -> Option<&ExactService> {
        Some(&self.exact)
    }

    fn cache(&self) -> Option<&CachedService> {
        Some(self)
    }
}

impl RunService for Service {
    fn exact(&self) -> Option<&ExactService> {
        Some(Service::exact(self))
    }

    fn cache(&self) -> Option<&CachedService> {
        Service::cache(self)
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
