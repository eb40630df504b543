//! The stress service: a quadrature point's RS-cell mapped by F, relaxed, returning P.
//!
//! - [`point`]: a [`PointState`] is one point's physics and history, with a typed slot for
//!   what each service keeps of it;
//! - [`service`]: the [`StressService`] trait, evaluation of one point or a batch and
//!   nothing else;
//! - [`result`]: what an evaluation returns, with its [`Provenance`] (relaxed, and why a
//!   cache fell back; or served, from how far);
//! - [`exact`]: the exact CG-PR service — guess by the Cauchy–Born rule from the point's
//!   history (paper eq. 7), relax at fixed cell (eq. 8–9), return the first Piola–Kirchhoff
//!   stress (eq. 11);
//! - [`cache`]: the history-aware cache in front of it (docs/cache.md);
//! - [`stack`]: the [`Service`] a run builds from its scene, with its report and its
//!   checkpoint state;
//! - [`check`]: the checks of a request and the errors;
//! - [`cost`]: what exact answers cost, by why they were made;
//! - [`aqs`]: athermal quasi-static deformation of one cell through a service.
//!
//! To add a service, implement [`StressService`] (a batch runs with rayon over points by
//! default) and, for a run to build it, add a [`Service`] variant.
//!
//! Batches run with rayon over points; each point is computed on one thread with no shared
//! mutable state, so the results are bitwise identical for any thread count.

pub mod aqs;
pub mod cache;
pub mod check;
pub mod cost;
pub mod exact;
pub mod point;
pub mod result;
pub mod service;
pub mod stack;

pub use cache::{CacheReport, CacheSettings, CacheStats, CachedService};
pub use check::{MAX_DET_F, MIN_DET_F, StressError};
pub use cost::ExactCosts;
pub use exact::{ExactService, Guess, LowestMode, NonConvergencePolicy, ServiceSettings};
pub use point::{PointCounters, PointState, Slots, random_rotation};
pub use result::{EventSignals, Fallback, Predictor, Provenance, RelaxWork, StressResult};
pub use service::StressService;
pub use stack::{RunService, Service, ServiceReport, ServiceState};
