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
    /// Current trust radius (0: not yet set).
    pub radius: f64,
    /// Last exact result: E' and S' (cell frame, Mandel), its tangent, and whether set.
    pub has_last: bool,
    pub last_e: [f64; 6],
    pub last_s: [f64; 6],
    pub last_c: Vec<f64>,
    /// Last observed prediction error and the distance it was predicted over.
    pub last_error: f64,
    pub last_error_distance: f64,
    /// The exact state before the last one on the same branch (for the path's curvature).
    #[serde(default)]
    pub has_prev: bool,
    #[serde(default)]
    pub prev_e: [f64; 6],
    #[serde(default)]
    pub prev_s: [f64; 6],
    /// Lowest eigenvalue at the last estimate on the branch (0: unknown) and how far from
    /// that estimate's strain `mode_e` the point may be served before the extrapolated
    /// instability (none: no limit); `mode_estimates` counts the branch's estimates.
    #[serde(default)]
    pub last_lambda: f64,
    #[serde(default)]
    pub lookahead_limit: Option<f64>,
    #[serde(default)]
    pub mode_e: [f64; 6],
    #[serde(default)]
    pub mode_estimates: u32,
}
