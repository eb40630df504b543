//! The serve-or-relax decision: a [`ServePolicy`] looks at what the lookup found for one
//! query (a [`Query`]) and says whether the nearest entry's prediction is served or the
//! point is relaxed, and why. The store, the predictors and the bookkeeping do not change
//! with the policy, so an ablation swaps the policy alone (`cache.policy`).
//!
//! To add a policy: implement [`ServePolicy`], add a [`PolicyKind`] variant and its arm in
//! [`PolicyKind::build`].

use serde::{Deserialize, Serialize};

use crate::stress::result::Fallback;

/// What the lookup found for one query.
pub struct Query<'a> {
    /// Strain distance ‖ΔE'‖ to the nearest entry of the point's branch (none: the branch
    /// holds no entry).
    pub nearest: Option<f64>,
    /// The point's trust radius.
    pub radius: f64,
    /// Largest accepted error of a served stress (`cache.tolerance`).
    pub tolerance: f64,
    /// An instability marker of the branch lies within `cache.marker_radius`.
    pub near_marker: bool,
    /// The look-ahead asks for a relaxation (docs/cache.md).
    pub beyond_lookahead: bool,
    /// The point's last observed prediction error, scaled to this query's distance
    /// quadratically (0: none observed).
    pub own_error: f64,
    /// Drawn for a random re-check (`cache.recheck_fraction`).
    pub recheck: bool,
    /// How far the second-nearest entry's prediction, if within the radius, differs from the
    /// nearest's (0 without one); computed when asked.
    pub spread: &'a dyn Fn() -> f64,
}

/// What a policy decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Serve the nearest entry's prediction.
    Serve,
    /// Relax exactly, for this reason.
    Relax(Fallback),
}

/// A serve-or-relax rule.
pub trait ServePolicy: Send + Sync {
    fn decide(&self, query: &Query) -> Decision;
}

/// The default rule: relax near an instability marker, where the look-ahead says the basin
/// ends, beyond the trust radius, or where the second-nearest entry or the point's own error
/// record expects a miss of the tolerance; otherwise serve, but for the random re-checks.
#[derive(Debug, Clone, Copy, Default)]
pub struct Guarded;

impl ServePolicy for Guarded {
    fn decide(&self, q: &Query) -> Decision {
        let Some(distance) = q.nearest else {
            return Decision::Relax(Fallback::NoEntry);
        };
        let why = if q.near_marker {
            Fallback::NearInstability
        } else if q.beyond_lookahead {
            Fallback::Lookahead
        } else if distance > q.radius {
            Fallback::OutsideRadius
        } else if (q.spread)().max(q.own_error) > q.tolerance {
            Fallback::ErrorEstimate
        } else if q.recheck {
            Fallback::Recheck
        } else {
            return Decision::Serve;
        };
        Decision::Relax(why)
    }
}

/// The nearest entry within the trust radius is served, with no other guard (the re-checks
/// still measure what it serves): the baseline that shows what the guards buy.
#[derive(Debug, Clone, Copy, Default)]
pub struct NearestOnly;

impl ServePolicy for NearestOnly {
    fn decide(&self, q: &Query) -> Decision {
        match q.nearest {
            None => Decision::Relax(Fallback::NoEntry),
            Some(d) if d > q.radius => Decision::Relax(Fallback::OutsideRadius),
            Some(_) if q.recheck => Decision::Relax(Fallback::Recheck),
            Some(_) => Decision::Serve,
        }
    }
}

/// The policies a scene can name (`cache.policy`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PolicyKind {
    /// [`Guarded`] (default).
    #[default]
    Guarded,
    /// [`NearestOnly`].
    NearestOnly,
}

impl PolicyKind {
    pub fn build(self) -> Box<dyn ServePolicy> {
        match self {
            Self::Guarded => Box::new(Guarded),
            Self::NearestOnly => Box::new(NearestOnly),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn query(spread: &dyn Fn() -> f64) -> Query<'_> {
        Query {
            nearest: Some(1e-3),
            radius: 2e-3,
            tolerance: 0.01,
            near_marker: false,
            beyond_lookahead: false,
            own_error: 0.0,
            recheck: false,
            spread,
        }
    }

    #[test]
    fn the_guarded_policy_names_the_first_guard_that_fails() {
        let calm = || 0.0;
        let wild = || 0.5;
        assert_eq!(Guarded.decide(&query(&calm)), Decision::Serve);
        let cases = [
            (
                Query {
                    nearest: None,
                    ..query(&calm)
                },
                Fallback::NoEntry,
            ),
            (
                Query {
                    near_marker: true,
                    ..query(&calm)
                },
                Fallback::NearInstability,
            ),
            (
                Query {
                    beyond_lookahead: true,
                    ..query(&calm)
                },
                Fallback::Lookahead,
            ),
            (
                Query {
                    nearest: Some(3e-3),
                    ..query(&calm)
                },
                Fallback::OutsideRadius,
            ),
            (query(&wild), Fallback::ErrorEstimate),
            (
                Query {
                    own_error: 0.02,
                    ..query(&calm)
                },
                Fallback::ErrorEstimate,
            ),
            (
                Query {
                    recheck: true,
                    ..query(&calm)
                },
                Fallback::Recheck,
            ),
        ];
        for (q, why) in cases {
            assert_eq!(Guarded.decide(&q), Decision::Relax(why));
        }
    }

    #[test]
    fn nearest_only_ignores_the_guards_but_not_the_radius() {
        let wild = || 0.5;
        let guarded = Query {
            near_marker: true,
            beyond_lookahead: true,
            own_error: 1.0,
            ..query(&wild)
        };
        assert_eq!(NearestOnly.decide(&guarded), Decision::Serve);
        let far = Query {
            nearest: Some(3e-3),
            ..query(&wild)
        };
        assert_eq!(
            NearestOnly.decide(&far),
            Decision::Relax(Fallback::OutsideRadius)
        );
        let drawn = Query {
            recheck: true,
            ..query(&wild)
        };
        assert_eq!(
            NearestOnly.decide(&drawn),
            Decision::Relax(Fallback::Recheck)
        );
    }
}
