//! The settings of the cache (a scene's `[cache]` table) and their checks.

use serde::{Deserialize, Serialize};

use super::policy::PolicyKind;
use crate::error::base::ConfigError;
use crate::stress::exact::LowestMode;
use crate::stress::result::Predictor;

/// Settings of the cache (a scene's `[cache]` table).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CacheSettings {
    /// Off: every point is relaxed exactly (bitwise the exact service).
    pub enabled: bool,
    /// Largest accepted error of a predicted `S'` (Frobenius norm, reduced stress units;
    /// 0.01 ≈ 1 MPa, about 0.6 % of the flow stress).
    pub tolerance: f64,
    /// Initial trust radius: the largest strain distance ‖ΔE'‖ (Frobenius) from the nearest
    /// entry that may be served.
    pub trust_radius: f64,
    /// Bounds of the adaptive trust radius.
    pub min_radius: f64,
    pub max_radius: f64,
    /// Queries this close (strain distance) to a point where the branch was seen to become
    /// unstable (a plastic event) are always relaxed exactly.
    pub marker_radius: f64,
    /// Trust radius a point restarts with after a plastic event (its new basin is unknown).
    pub event_radius: f64,
    /// Fraction of would-be hits relaxed exactly anyway, to measure the served error.
    pub recheck_fraction: f64,
    /// Seed of the re-check draw.
    pub recheck_seed: u64,
    /// Most entries kept (about 400 bytes each); the oldest are evicted first.
    pub capacity: usize,
    /// Cache file to load before the run (if it exists) and save after it; relative to the
    /// working directory. A corrupt file is refused; one made for another library is
    /// ignored with a warning.
    pub file: Option<String>,
    /// Load `file` before the run.
    pub load: bool,
    /// Save to `file` after the run (also after a failed one).
    pub save: bool,
    /// How a stored entry predicts: `linear` (its tangent) or `path-quadratic` (its tangent
    /// plus the curvature of the stress along the path that made it). Default
    /// `path-quadratic`.
    pub predictor: Predictor,
    /// Instability look-ahead: with the `newton` minimiser every exact relaxation also
    /// estimates the cell's lowest vibrational eigenvalue λ; where λ² falls along the point's
    /// path, its linear extrapolation to zero says how far the basin reaches, and a query
    /// farther than this fraction of that distance from the point's last exact state is
    /// relaxed exactly; before a point has two exact states, its cell's zero-strain λ and the
    /// gradient of λ² (measured with the cell's curvature) stand in. 0: off (default; 0.5
    /// tried: docs/cache.md).
    pub lookahead: f64,
    /// With `lookahead`: an exact relaxation closer than this (strain distance) to the
    /// point's last eigenvalue estimate on its branch, and closer than half the distance
    /// that estimate allows to be served, leaves the estimate out and keeps the last one's
    /// extrapolated limit, unless the look-ahead itself asked for the relaxation (the limit
    /// is reached) or it finds a plastic event (a new basin's first estimate).
    /// 0: estimate at every exact relaxation (default).
    pub lookahead_spacing: f64,
    /// With `lookahead`: most force evaluations of an estimate warm-started from the point's
    /// last mode, each followed by one update of the mode (so the iteration continues at
    /// the next estimate); 0: iterate each estimate to convergence, at most 4 evaluations
    /// (default). A point's first estimate always iterates up to 30 times.
    pub lookahead_evaluations: usize,
    /// The serve-or-relax rule: `guarded` (default) or `nearest-only` (serve the nearest
    /// entry within the trust radius with no other guard; for ablations).
    pub policy: PolicyKind,
}

impl Default for CacheSettings {
    fn default() -> Self {
        Self {
            enabled: false,
            // the best measured against a sampled noise floor (docs/ablation/notched-bar-floor.md)
            tolerance: 0.01,
            trust_radius: 8e-3,
            min_radius: 1e-4,
            max_radius: 3.2e-2,
            marker_radius: 2e-3,
            event_radius: 1e-3,
            recheck_fraction: 0.002,
            recheck_seed: 7,
            capacity: 500_000,
            file: None,
            load: true,
            save: true,
            predictor: Predictor::default(),
            lookahead: 0.0,
            lookahead_spacing: 0.0,
            lookahead_evaluations: 0,
            policy: PolicyKind::default(),
        }
    }
}

impl CacheSettings {
    /// Checks the values, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |name: &str, message: String| ConfigError::Value {
            field: format!("cache.{name}"),
            message,
        };
        for (name, v) in [
            ("tolerance", self.tolerance),
            ("trust_radius", self.trust_radius),
            ("min_radius", self.min_radius),
            ("max_radius", self.max_radius),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(name, format!("must be finite and > 0, found {v}")));
            }
        }
        for (name, r) in [
            ("trust_radius", self.trust_radius),
            ("event_radius", self.event_radius),
        ] {
            if !(self.min_radius <= r && r <= self.max_radius) {
                return Err(bad(
                    name,
                    format!(
                        "must lie between min_radius and max_radius, found {} <= {r} <= {}",
                        self.min_radius, self.max_radius
                    ),
                ));
            }
        }
        if !(0.0..=1.0).contains(&self.recheck_fraction) {
            return Err(bad(
                "recheck_fraction",
                format!("must be in [0, 1], found {}", self.recheck_fraction),
            ));
        }
        for (name, v) in [
            ("marker_radius", self.marker_radius),
            ("lookahead", self.lookahead),
            ("lookahead_spacing", self.lookahead_spacing),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(name, format!("must be finite and >= 0, found {v}")));
            }
        }
        if self.capacity == 0 {
            return Err(bad("capacity", "must be >= 1".into()));
        }
        Ok(())
    }

    /// What the exact relaxations behind the cache estimate of the lowest mode.
    pub(super) fn lowest_mode(&self) -> LowestMode {
        if self.enabled && self.lookahead > 0.0 {
            LowestMode::Estimate {
                evaluations: self.lookahead_evaluations,
            }
        } else {
            LowestMode::Off
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn negative_or_non_finite_lookahead_settings_are_refused_by_name() {
        let cases = [
            (
                CacheSettings {
                    lookahead: -0.5,
                    ..Default::default()
                },
                "cache.lookahead: must",
            ),
            (
                CacheSettings {
                    lookahead_spacing: f64::NAN,
                    ..Default::default()
                },
                "cache.lookahead_spacing: must",
            ),
            (
                CacheSettings {
                    lookahead_spacing: -1e-3,
                    ..Default::default()
                },
                "cache.lookahead_spacing: must",
            ),
        ];
        for (settings, name) in cases {
            let err = settings.validate().unwrap_err().to_string();
            assert!(err.contains(name), "{err}");
        }
        let fine = CacheSettings {
            lookahead: 0.75,
            lookahead_spacing: 4e-3,
            lookahead_evaluations: 1,
            ..Default::default()
        };
        assert!(fine.validate().is_ok());
    }
}
