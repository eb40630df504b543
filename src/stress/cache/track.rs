//! The cache's slot of a point: its branch, trust radius and last exact states.

use serde::{Deserialize, Serialize};

/// A point's record for the cache.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct CacheTrack {
    /// Queries answered for this point (served and relaxed).
    #[serde(default)]
    pub queries: u64,
    /// Answers served since the point's last exact relaxation.
    #[serde(default)]
    pub served_since_exact: u32,
    /// Branch id: 0 is the cell's virgin branch; others are `(point << 32) | counter`.
    pub branch: u64,
    pub branch_counter: u32,
    /// The point's own trust radius (none: the settings' initial one).
    #[serde(default)]
    pub radius: Option<f64>,
    /// The last exact state (none before the point's first exact relaxation).
    #[serde(default)]
    pub last: Option<ExactState>,
    /// The exact state before the last one on the same branch (for the path's curvature).
    #[serde(default)]
    pub prev: Option<PathPoint>,
    /// The last observed prediction error on the branch (none since it opened).
    #[serde(default)]
    pub last_error: Option<PredictionError>,
    /// The branch's last lowest-eigenvalue estimate (none: not estimated on it).
    #[serde(default)]
    pub mode: Option<ModeEstimate>,
    /// Estimates made on the branch.
    #[serde(default)]
    pub mode_estimates: u32,
    /// How far from the last estimate's strain the point may be served before the
    /// extrapolated instability (none: no limit).
    #[serde(default)]
    pub lookahead_limit: Option<f64>,
}

/// A point on a branch's path: E' and S' (cell frame, Mandel).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PathPoint {
    pub e: [f64; 6],
    pub s: [f64; 6],
}

/// A point's last exact state: where it was on its path, and the tangent there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExactState {
    pub at: PathPoint,
    /// The tangent dS'/dE' (6×6, column-major).
    pub c: Vec<f64>,
}

/// A prediction checked against the exact answer: its error and the strain distance it was
/// predicted over (> 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PredictionError {
    pub error: f64,
    pub distance: f64,
}

/// A lowest-eigenvalue estimate and the strain E' where it was made.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ModeEstimate {
    pub lambda: f64,
    pub e: [f64; 6],
}
