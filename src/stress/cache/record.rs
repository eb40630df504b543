//! Phase 3 of a batch, in point order: each exact result is compared with its prediction
//! (adapting the point's trust radius), stored with a tangent that follows the point's path,
//! and, at a plastic event, opens the point's new branch.

use nalgebra::Matrix3;

use super::predict::{m6_from, path_curvature};
use super::store::{Entry, Store};
use super::{
    CacheTrack, CachedService, Decision, ExactState, Lookup, PathPoint, PredictionError, Predictor,
    cell_frame_pk2, lookahead,
};
use crate::atomistic::voigt::{M6, V6};
use crate::stress::point::PointState;
use crate::stress::result::{Fallback, StressResult};

impl CachedService {
    /// Phase 3 for one exact result: stores it and updates the point's record.
    pub(super) fn record(
        &self,
        store: &mut Store,
        state: &mut PointState,
        f: &Matrix3<f64>,
        lookup: &Lookup,
        result: &StressResult,
    ) {
        let s = &self.settings;
        let served = std::mem::take(&mut state.slots.cache.served_since_exact);
        self.count(store, lookup, result);
        if !result.relax.stop.is_converged() {
            store.stats.not_stored_unconverged += 1;
            return;
        }
        let Some(s_exact) = cell_frame_pk2(&result.p, f, &state.orientation) else {
            return;
        };
        let e = lookup.e;
        if result.plastic_event {
            sample_event(store, &state.slots.cache, lookup, &s_exact, served);
        }
        let tangent = match &state.slots.cache.last {
            Some(last) => m6_from(&last.c),
            None => self.cell_tangent(state.cell_id),
        };
        let (radius, tangent, direction, curvature) = if result.plastic_event {
            self.open_branch(store, state, &e, result);
            (s.event_radius, tangent, V6::zeros(), V6::zeros())
        } else {
            if s.lookahead > 0.0
                && let Some(lambda) = result.lowest_eigenvalue
            {
                lookahead::update(s, &mut state.slots.cache, &e, lambda);
            }
            let radius = self.check_prediction(store, state, lookup, &s_exact);
            let (tangent, direction, curvature) = self.follow_path(state, &e, &s_exact, tangent);
            (radius, tangent, direction, curvature)
        };
        let track = &mut state.slots.cache;
        track.radius = Some(radius);
        let c = tangent.as_slice().to_vec();
        track.last = Some(ExactState {
            at: PathPoint {
                e: e.into(),
                s: s_exact.into(),
            },
            c: c.clone(),
        });
        store.insert(
            Entry {
                branch: (state.cell_id, track.branch),
                e: e.into(),
                s: s_exact.into(),
                c,
                t: direction.into(),
                b: curvature.into(),
            },
            s.capacity,
        );
    }

    /// Counts an exact result by why it was asked for, and whether the lowest mode was
    /// estimated where the look-ahead is on.
    fn count(&self, store: &mut Store, lookup: &Lookup, result: &StressResult) {
        store
            .stats
            .count_fallback(lookup.fallback().unwrap_or(Fallback::NoEntry));
        if self.settings.lookahead > 0.0 {
            if result.lowest_eigenvalue.is_some() {
                store.stats.lowest_mode_estimates += 1;
            } else {
                store.stats.lowest_mode_skipped += 1;
            }
        }
    }

    /// A plastic event at `e`: marks the old branch unstable there and moves the point to a
    /// new branch of its own, whose path starts here.
    fn open_branch(
        &self,
        store: &mut Store,
        state: &mut PointState,
        e: &V6,
        result: &StressResult,
    ) {
        store.stats.plastic_events += 1;
        let track = &mut state.slots.cache;
        store.mark((state.cell_id, track.branch), (*e).into());
        track.branch_counter += 1;
        track.branch = ((state.point as u64) << 32) | track.branch_counter as u64;
        store.open_branch(
            (state.cell_id, track.branch),
            (*e).into(),
            result.energy_per_atom,
        );
        track.last_error = None;
        track.prev = None;
        lookahead::restart(track, e, result.lowest_eigenvalue);
    }

    /// Compares the exact stress with the prediction the lookup made, if any, and returns the
    /// point's trust radius grown or shrunk by how well it did.
    fn check_prediction(
        &self,
        store: &mut Store,
        state: &mut PointState,
        lookup: &Lookup,
        s_exact: &V6,
    ) -> f64 {
        let s = &self.settings;
        let mut radius = self.radius(state);
        let Some((pred, d)) = lookup.prediction else {
            return radius;
        };
        let err = (pred - s_exact).norm();
        store.stats.add_checked(err);
        if lookup.decision == Decision::Relax(Fallback::Recheck) {
            store.samples.recheck.push(err);
        }
        if d > 0.0 {
            state.slots.cache.last_error = Some(PredictionError {
                error: err,
                distance: d,
            });
            if err > s.tolerance {
                radius = (0.5 * radius.min(d)).max(s.min_radius);
            } else if err < 0.25 * s.tolerance && d >= 0.5 * radius {
                radius = (1.5 * radius).min(s.max_radius);
            }
        }
        radius
    }

    /// Broyden's update of the tangent along the point's own path on its branch: the secant
    /// of the last stretch, or with a curvature the tangent at its end. Returns the tangent,
    /// the path's direction into `e` and the curvature along it (zero when unknown).
    fn follow_path(
        &self,
        state: &mut PointState,
        e: &V6,
        s_exact: &V6,
        mut tangent: M6,
    ) -> (M6, V6, V6) {
        let (mut direction, mut curvature) = (V6::zeros(), V6::zeros());
        let track = &mut state.slots.cache;
        let Some(last) = track.last.as_ref().map(|l| l.at) else {
            return (tangent, direction, curvature);
        };
        let last_e = V6::from(last.e);
        let last_s = V6::from(last.s);
        let de = e - last_e;
        let ds = s_exact - last_s;
        let n2 = de.norm_squared();
        if n2 > 1e-14 {
            let h2 = n2.sqrt();
            direction = de / h2;
            let mut change = ds;
            if self.settings.predictor == Predictor::PathQuadratic
                && let Some(prev) = track.prev
                && let Some(b) = path_curvature(
                    (&V6::from(prev.e), &V6::from(prev.s)),
                    (&last_e, &last_s),
                    (e, s_exact),
                )
            {
                curvature = b;
                change += b * n2;
            } else if track.branch == 0
                && let Some(k) = self.cell_curvature(state.cell_id)
            {
                // The path has no curvature of its own here: the cell's zero-strain one.
                curvature = k.quadratic(&direction);
                change += curvature * n2;
            }
            tangent += (change - tangent * de) * de.transpose() / n2;
        }
        track.prev = Some(last);
        (tangent, direction, curvature)
    }
}

/// At a plastic event found after `served` answers: the error of the prediction there (of a
/// re-check apart), and the answers served across the event with the strain gap they spanned.
fn sample_event(store: &mut Store, track: &CacheTrack, lookup: &Lookup, s_exact: &V6, served: u32) {
    let err = lookup
        .prediction
        .map_or(f64::NAN, |(p, _)| (p - s_exact).norm());
    if lookup.decision == Decision::Relax(Fallback::Recheck) {
        store.samples.recheck_event.push(err);
    }
    if served > 0 {
        let gap =
            (track.last.as_ref()).map_or(f64::NAN, |last| (lookup.e - V6::from(last.at.e)).norm());
        store.samples.crossings.push([served as f64, gap, err]);
    }
}
