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
    /// Relaxed because the caller asked for exact answers ([`Fallback::Requested`]).
    #[serde(default)]
    pub exact_requested: u64,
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
            Fallback::Requested => &mut self.exact_requested,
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
            (&mut self.exact_requested, o.exact_requested),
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

/// The samples behind a report's distributions, kept unreduced so that the ranks' caches
/// merge exactly. Errors are |ΔS'| (cell frame, Mandel, reduced stress), strains |ΔE'|.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CacheSamples {
    /// Errors of the random re-checks that found the point still in its basin.
    pub recheck: Vec<f64>,
    /// Errors of the re-checks that found a plastic event (what serving would have given
    /// against the new basin's stress).
    #[serde(default)]
    pub recheck_event: Vec<f64>,
    /// One per exact relaxation that found a plastic event after the point had been served:
    /// the answers served since its last exact state, the strain from that state, and the
    /// error of the served prediction at the event's strain (NaN where none was made).
    #[serde(default)]
    pub crossings: Vec<[f64; 3]>,
}

impl CacheSamples {
    fn extend(&mut self, o: &Self) {
        self.recheck.extend_from_slice(&o.recheck);
        self.recheck_event.extend_from_slice(&o.recheck_event);
        self.crossings.extend_from_slice(&o.crossings);
    }
}

/// Answers served across plastic events: between a point's last exact state and the exact
/// relaxation that found its next event. The event lies somewhere in that strain gap, so
/// `answers` bounds from above the answers served past it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ServedAcross {
    /// Exact relaxations that found an event after served answers.
    pub events: usize,
    /// Answers served before them, since the points' last exact states.
    pub answers: u64,
    /// The strain gaps (|ΔE'|) from the last exact states to the events.
    pub strain_gap_median: f64,
    pub strain_gap_max: f64,
    /// Errors of the served prediction at the event's strain against the exact stress.
    pub stress_error_median: f64,
    pub stress_error_max: f64,
}

/// What a run's `summary.json` says of its cache: the counters, the hit rate, the
/// distribution of the random re-checks' errors (the error of what was served) over all of
/// them, those that met a plastic event apart, and the answers served across events.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CacheReport {
    #[serde(flatten)]
    pub stats: CacheStats,
    pub hit_rate: f64,
    /// Every re-check, those that found a plastic event included.
    pub rechecks: usize,
    pub recheck_error_median: f64,
    pub recheck_error_p95: f64,
    pub recheck_error_max: f64,
    /// The re-checks that found a plastic event, and their errors.
    #[serde(default)]
    pub rechecks_at_event: usize,
    #[serde(default)]
    pub recheck_event_error_median: f64,
    #[serde(default)]
    pub recheck_event_error_max: f64,
    #[serde(default)]
    pub served_across_events: ServedAcross,
}

/// The `p`-quantile of `values` (NaNs left out; 0 when none).
fn quantile(values: impl Iterator<Item = f64>, p: f64) -> f64 {
    let mut sorted: Vec<f64> = values.filter(|x| !x.is_nan()).collect();
    sorted.sort_by(f64::total_cmp);
    if sorted.is_empty() {
        0.0
    } else {
        sorted[((sorted.len() - 1) as f64 * p).round() as usize]
    }
}

impl CacheReport {
    /// The report of several caches (the ranks'): their counters and samples together. One
    /// cache's report is [`CacheReport::new`] of its own.
    pub fn merged(parts: &[(CacheStats, CacheSamples)]) -> Self {
        let mut stats = parts.first().map(|p| p.0.clone()).unwrap_or_default();
        for (other, _) in parts.iter().skip(1) {
            stats.merge(other);
        }
        let mut samples = CacheSamples::default();
        for (_, s) in parts {
            samples.extend(s);
        }
        Self::new(stats, &samples)
    }

    /// The report of `stats` with the samples `samples`.
    pub fn new(stats: CacheStats, samples: &CacheSamples) -> Self {
        let all = || {
            samples
                .recheck
                .iter()
                .chain(&samples.recheck_event)
                .copied()
        };
        let event = || samples.recheck_event.iter().copied();
        let c = &samples.crossings;
        Self {
            hit_rate: stats.hit_rate(),
            rechecks: samples.recheck.len() + samples.recheck_event.len(),
            recheck_error_median: quantile(all(), 0.5),
            recheck_error_p95: quantile(all(), 0.95),
            recheck_error_max: quantile(all(), 1.0),
            rechecks_at_event: samples.recheck_event.len(),
            recheck_event_error_median: quantile(event(), 0.5),
            recheck_event_error_max: quantile(event(), 1.0),
            served_across_events: ServedAcross {
                events: c.len(),
                answers: c.iter().map(|x| x[0] as u64).sum(),
                strain_gap_median: quantile(c.iter().map(|x| x[1]), 0.5),
                strain_gap_max: quantile(c.iter().map(|x| x[1]), 1.0),
                stress_error_median: quantile(c.iter().map(|x| x[2]), 0.5),
                stress_error_max: quantile(c.iter().map(|x| x[2]), 1.0),
            },
            stats,
        }
    }
}
