//! The instability look-ahead (`cache.lookahead`): with the `newton` minimiser every exact
//! relaxation also estimates the cell's lowest vibrational eigenvalue λ. Near a saddle-node
//! instability λ falls to zero as √(γc − γ) (Maloney & Lemaître), so λ² extrapolated
//! linearly along a point's path says how far its basin reaches; a query farther than a
//! fraction of that distance from the point's last estimate is relaxed exactly. Before a
//! point has two estimates, its cell's zero-strain λ and the gradient of λ² (measured by the
//! curvature probe) stand in.

use super::predict::CellCurvature;
use super::settings::CacheSettings;
use super::track::{CacheTrack, ModeEstimate};
use crate::atomistic::voigt::V6;
use crate::stress::result::Fallback;

/// How far beyond the newest of two exact states on a path the basin reaches, from the
/// lowest eigenvalues there (`last` the older, 0 or none if unknown) and the strain distance
/// between them: λ² extrapolated linearly to zero, as near a saddle-node instability where
/// λ ∝ √(γc − γ). None when λ does not fall; zero when the cell is already (nearly) unstable.
pub(super) fn lookahead_limit(last: Option<f64>, lambda: f64, distance: f64) -> Option<f64> {
    if !(lambda > 0.0) {
        return Some(0.0);
    }
    let last = last.filter(|l| *l > 0.0)?;
    let (a, b) = (last * last, lambda * lambda);
    (distance > 0.0 && b < a).then(|| distance * b / (a - b))
}

/// Whether the look-ahead asks for an exact relaxation at `e`: beyond the point's own
/// extrapolated limit, or, before the point has two estimates on its virgin branch, beyond
/// the fraction `cache.lookahead` of its cell's virgin reach.
pub(super) fn beyond(
    settings: &CacheSettings,
    track: &CacheTrack,
    e: &V6,
    curvature: Option<&CellCurvature>,
) -> bool {
    let own = match (track.lookahead_limit, track.mode) {
        (Some(l), Some(m)) => (e - V6::from(m.e)).norm() > l,
        _ => false,
    };
    let virgin = settings.lookahead > 0.0
        && track.branch == 0
        && track.mode_estimates < 2
        && curvature
            .and_then(|k| k.virgin_reach(e))
            .is_some_and(|r| e.norm() > settings.lookahead * r);
    own || virgin
}

/// Whether the point's last eigenvalue estimate is close enough to this exact relaxation
/// at `e` to stand for it (`lookahead_spacing`, and half the distance the last estimate
/// allows to be served: λ² bends down towards an instability, so a limit extrapolated from
/// far off is too long and is refined as the point nears it); never when the look-ahead
/// asked for the relaxation.
pub(super) fn estimate_recent(
    settings: &CacheSettings,
    track: &CacheTrack,
    e: &V6,
    why: Fallback,
) -> bool {
    let near = settings
        .lookahead_spacing
        .min(track.lookahead_limit.map_or(f64::INFINITY, |l| 0.5 * l));
    settings.lookahead > 0.0
        && settings.lookahead_spacing > 0.0
        && why != Fallback::Lookahead
        && track
            .mode
            .is_some_and(|m| (e - V6::from(m.e)).norm() < near)
}

/// A new estimate λ at `e` on the point's branch: the limit extrapolated from the last one.
pub(super) fn update(settings: &CacheSettings, track: &mut CacheTrack, e: &V6, lambda: f64) {
    track.lookahead_limit = match track.mode {
        Some(m) => lookahead_limit(Some(m.lambda), lambda, (e - V6::from(m.e)).norm()),
        None => lookahead_limit(None, lambda, 0.0),
    }
    .map(|d| settings.lookahead * d);
    track.mode = Some(ModeEstimate {
        lambda,
        e: (*e).into(),
    });
    track.mode_estimates = track.mode_estimates.saturating_add(1);
}

/// A plastic event at `e` opened a new basin: its estimates start with `lambda` (if made).
pub(super) fn restart(track: &mut CacheTrack, e: &V6, lambda: Option<f64>) {
    track.mode = lambda.map(|lambda| ModeEstimate {
        lambda,
        e: (*e).into(),
    });
    track.lookahead_limit = None;
    track.mode_estimates = u32::from(lambda.is_some());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookahead_extrapolates_the_square_of_the_lowest_eigenvalue() {
        // λ² = 4·(γc − γ) with γc = 0.01: λ = 0.2 at γ = 0, √0.02 at 0.005
        let d = lookahead_limit(Some(0.2), 0.02f64.sqrt(), 0.005).unwrap();
        assert!((d - 0.005).abs() < 1e-12, "{d}");
        assert_eq!(
            lookahead_limit(Some(0.2), 0.3, 0.005),
            None,
            "a rising λ sets no limit"
        );
        assert_eq!(
            lookahead_limit(None, 0.3, 0.005),
            None,
            "one sample sets no limit"
        );
        assert_eq!(
            lookahead_limit(Some(0.2), -1e-3, 0.005),
            Some(0.0),
            "unstable: relax"
        );
    }
}
