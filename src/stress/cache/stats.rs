//! The cache's counters and the report a run's summary holds.

use serde::{Deserialize, Serialize};

use crate::stress::result::Fallback;

/// Counters of a cache.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CacheStats {
    pub queries: u64,
    pub hits: u64,
    /// Exact relaxations by reason.
    pub exact_no_entry: u64,
    pub exact_outside_radius: u64,
    pub exact_error_estimate: u64,
    pub exact_near_instability: u64,
    /// Relaxed because the point's extrapolated lowest eigenvalue said an instability is near.
    #[serde(default)]
    pub exact_lookahead: u64,
    /// Exact relaxations (with `lookahead`) that estimated the lowest eigenvalue, and those
    /// that left it out (`lookahead_spacing`, or no Hessian factor kept to estimate with).
    #[serde(default)]
    pub lowest_mode_estimates: u64,
    #[serde(default)]
    pub lowest_mode_skipped: u64,
    pub exact_recheck: u64,
    pub exact_disabled: u64,
    /// Exact results not stored because they missed the force tolerance.
    pub not_stored_unconverged: u64,
    pub plastic_events: u64,
    pub entries: usize,
    pub branches: usize,
    pub markers: usize,
    pub evicted: u64,
    /// Errors ‖S'_pred − S'_exact‖ of predictions checked by an exact relaxation (re-checks
    /// and radius-limited fallbacks), reduced stress units.
    pub checked_predictions: u64,
    pub check_error_mean: f64,
    pub check_error_max: f64,
}

impl CacheStats {
    pub fn hit_rate(&self) -> f64 {
        if self.queries == 0 {
            0.0
        } else {
            self.hits as f64 / self.queries as f64
        }
    }

    /// Counts one served answer.
    pub(super) fn count_hit(&mut self) {
        self.queries += 1;
        self.hits += 1;
    }

    /// Counts one exact relaxation and why it was made.
    pub(super) fn count_fallback(&mut self, why: Fallback) {
        self.queries += 1;
        let counter = match why {
            Fallback::Disabled => &mut self.exact_disabled,
            Fallback::NoEntry => &mut self.exact_no_entry,
            Fallback::OutsideRadius => &mut self.exact_outside_radius,
            Fallback::ErrorEstimate => &mut self.exact_error_estimate,
            Fallback::NearInstability => &mut self.exact_near_instability,
            Fallback::Lookahead => &mut self.exact_lookahead,
            Fallback::Recheck => &mut self.exact_recheck,
        };
        *counter += 1;
    }

    /// Adds the counters of another cache (another rank's) to these.
    pub fn merge(&mut self, o: &CacheStats) {
        let checked = self.checked_predictions + o.checked_predictions;
        if checked > 0 {
            self.check_error_mean = (self.check_error_mean * self.checked_predictions as f64
                + o.check_error_mean * o.checked_predictions as f64)
                / checked as f64;
        }
        self.checked_predictions = checked;
        self.check_error_max = self.check_error_max.max(o.check_error_max);
        for (a, b) in [
            (&mut self.queries, o.queries),
            (&mut self.hits, o.hits),
            (&mut self.exact_no_entry, o.exact_no_entry),
            (&mut self.exact_outside_radius, o.exact_outside_radius),
            (&mut self.exact_error_estimate, o.exact_error_estimate),
            (&mut self.exact_near_instability, o.exact_near_instability),
            (&mut self.exact_lookahead, o.exact_lookahead),
            (&mut self.lowest_mode_estimates, o.lowest_mode_estimates),
            (&mut self.lowest_mode_skipped, o.lowest_mode_skipped),
            (&mut self.exact_recheck, o.exact_recheck),
            (&mut self.exact_disabled, o.exact_disabled),
            (&mut self.not_stored_unconverged, o.not_stored_unconverged),
            (&mut self.plastic_events, o.plastic_events),
            (&mut self.evicted, o.evicted),
        ] {
            *a += b;
        }
        self.entries += o.entries;
        self.branches += o.branches;
        self.markers += o.markers;
    }

    /// Adds the error of one prediction checked by an exact relaxation.
    pub(super) fn add_checked(&mut self, err: f64) {
        self.checked_predictions += 1;
        let n = self.checked_predictions as f64;
        self.check_error_mean += (err - self.check_error_mean) / n;
        self.check_error_max = self.check_error_max.max(err);
    }
}

/// What a run's `summary.json` says of its cache: the counters, the hit rate, and the
/// distribution of the random re-checks' errors (the error of what was served).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CacheReport {
    #[serde(flatten)]
    pub stats: CacheStats,
    pub hit_rate: f64,
    pub rechecks: usize,
    pub recheck_error_median: f64,
    pub recheck_error_p95: f64,
    pub recheck_error_max: f64,
}

impl CacheReport {
    /// The report of several caches (the ranks'): their counters and re-check errors
    /// together. One cache's report is [`CacheReport::new`] of its own.
    pub fn merged(parts: &[(CacheStats, Vec<f64>)]) -> Self {
        let mut stats = parts.first().map(|p| p.0.clone()).unwrap_or_default();
        for (other, _) in parts.iter().skip(1) {
            stats.merge(other);
        }
        let errors: Vec<f64> = parts.iter().flat_map(|p| p.1.iter().copied()).collect();
        Self::new(stats, &errors)
    }

    /// The report of `stats` with the re-checks' errors `errors`.
    pub fn new(stats: CacheStats, errors: &[f64]) -> Self {
        let mut sorted = errors.to_vec();
        sorted.sort_by(f64::total_cmp);
        let q = |p: f64| {
            if sorted.is_empty() {
                0.0
            } else {
                sorted[((sorted.len() - 1) as f64 * p).round() as usize]
            }
        };
        Self {
            hit_rate: stats.hit_rate(),
            rechecks: errors.len(),
            recheck_error_median: q(0.5),
            recheck_error_p95: q(0.95),
            recheck_error_max: q(1.0),
            stats,
        }
    }
}
