//! The history-aware stress cache: pass-through when off, exact answers for stored keys,
//! no serving across a plastic event, thread-count determinism, persistence.
//!
//! Run with `cargo test --release --test cache`.

mod common;

use nalgebra::Matrix3;
use rand::SeedableRng;

use mstz::atomistic::minimise::MinimiserKind;
use mstz::rs_cell::Library;
use mstz::stress::cache::{CacheFileError, Predictor};
use mstz::stress::{
    CacheSettings, CacheStats, CachedService, ExactService, PointState, Provenance,
    ServiceSettings, StressResult, StressService, random_rotation,
};

fn exact(lib: &Library) -> ExactService {
    ExactService::new(
        lib.potential(),
        ServiceSettings {
            minimiser: MinimiserKind::Lbfgs,
            ..Default::default()
        },
    )
}

fn cached(lib: &Library, enabled: bool) -> CachedService {
    CachedService::new(
        exact(lib),
        lib,
        CacheSettings {
            enabled,
            recheck_fraction: 0.0,
            ..Default::default()
        },
    )
}

fn shear(g: f64) -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, g, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
}

fn points(lib: &Library, n: usize, seed: u64) -> Vec<PointState> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|p| PointState::new(p, &lib.cells[0], random_rotation(&mut rng)))
        .collect()
}

#[test]
fn disabled_cache_is_bitwise_the_exact_service() {
    let lib = common::reference_library();
    let ex = exact(&lib);
    let off = cached(&lib, false);
    let mut a = points(&lib, 8, 1);
    let mut b = a.clone();
    for step in 1..=4 {
        let fs: Vec<_> = (0..8)
            .map(|p| shear(1e-3 * step as f64 * (1.0 + 0.1 * p as f64)))
            .collect();
        let ra = ex.evaluate_batch(&mut a, &fs);
        let rb = off.evaluate_batch(&mut b, &fs);
        // The pass-through leaves the states exactly as the exact service does.
        for (x, y) in b.iter().zip(a.iter()) {
            assert_eq!(x.slots.cache.queries, 0);
            assert_eq!(x.scaled, y.scaled);
        }
        assert_eq!(ra, rb, "step {step}");
    }
    assert_eq!(off.stats().exact_disabled, 32);
}

#[test]
fn a_stored_key_returns_the_stored_exact_result() {
    let lib = common::reference_library();
    let svc = cached(&lib, true);
    let q = random_rotation(&mut rand_chacha::ChaCha8Rng::seed_from_u64(5));
    let f = Matrix3::new(1.002, 0.001, 0.0015, 0.0, 0.999, 0.0005, 0.0, 0.0, 1.001);
    let mut first = PointState::new(0, &lib.cells[0], q);
    let exact_result = svc.evaluate(&mut first, &f).unwrap();
    assert_eq!(
        exact_result.provenance,
        Provenance::Relaxed {
            fallback: Some(mstz::stress::Fallback::NoEntry)
        }
    );
    // Another point sampling the same cell in the same orientation, at the same F.
    let mut second = PointState::new(1, &lib.cells[0], q);
    let hit = svc.evaluate(&mut second, &f).unwrap();
    assert_eq!(
        hit.provenance,
        Provenance::Served {
            distance: 0.0,
            predictor: mstz::stress::Predictor::PathQuadratic
        },
        "the same key, served from zero distance"
    );
    let rel = (hit.p - exact_result.p).norm() / exact_result.p.norm();
    assert!(rel < 1e-12, "stored answer differs by {rel:e}");
    // The same key reached through a rigid rotation after the deformation is a hit too, and
    // its stress is the rotated one.
    let r = nalgebra::Rotation3::from_euler_angles(0.2, 0.4, -0.3).into_inner();
    let mut third = PointState::new(2, &lib.cells[0], q);
    let rotated = svc.evaluate(&mut third, &(r * f)).unwrap();
    assert!(rotated.provenance.is_served(), "{:?}", rotated.provenance);
    assert!((rotated.p - r * exact_result.p).norm() < 1e-12 * exact_result.p.norm());
    let st = svc.stats();
    assert_eq!((st.hits, st.exact_no_entry), (2, 1));
}

#[test]
fn asked_for_exact_answers_the_cache_relaxes_what_it_would_serve_and_learns_from_it() {
    // (what the quasi-static solver asks where served answers stall Newton, docs/solver.md)
    let lib = common::reference_library();
    let svc = cached(&lib, true);
    let q = random_rotation(&mut rand_chacha::ChaCha8Rng::seed_from_u64(5));
    let f = Matrix3::new(1.002, 0.001, 0.0015, 0.0, 0.999, 0.0005, 0.0, 0.0, 1.001);
    svc.evaluate(&mut PointState::new(0, &lib.cells[0], q), &f)
        .unwrap();
    let near = f + Matrix3::new(2e-4, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    // would be served without the request (below), and is relaxed with it
    svc.set_exact_only(true);
    let mut second = PointState::new(1, &lib.cells[0], q);
    let relaxed = svc.evaluate(&mut second, &near).unwrap();
    assert_eq!(
        relaxed.provenance,
        Provenance::Relaxed {
            fallback: Some(mstz::stress::Fallback::Requested)
        }
    );
    let st = svc.stats();
    assert_eq!((st.hits, st.exact_requested, st.entries), (0, 1, 2));
    // the prediction it replaced was checked, as a re-check's is
    assert_eq!(st.checked_predictions, 1);
    svc.set_exact_only(false);
    let hit = svc
        .evaluate(&mut PointState::new(2, &lib.cells[0], q), &near)
        .unwrap();
    assert!(hit.provenance.is_served(), "{:?}", hit.provenance);
    assert!((hit.p - relaxed.p).norm() < 1e-12 * relaxed.p.norm());
    assert_eq!(svc.stats().hits, 1);
}

#[test]
fn a_step_across_a_plastic_event_is_not_served() {
    let lib = common::reference_library();
    // Radii small enough that A is relaxed within about a step of its event, so that the
    // event A marks is where the exact path has it (with the default radii A itself may be
    // served a few steps past it: tests/cache_events.rs counts that).
    let svc = CachedService::new(
        exact(&lib),
        &lib,
        CacheSettings {
            enabled: true,
            tolerance: 0.005,
            trust_radius: 1e-3,
            max_radius: 4e-3,
            marker_radius: 1e-3,
            recheck_fraction: 0.0,
            ..Default::default()
        },
    );
    let q = Matrix3::identity();
    // Point A shears until its first plastic event (exact relaxations find it).
    let mut a = PointState::new(0, &lib.cells[0], q);
    let step = 1e-3;
    let mut event = None;
    for k in 1..=200 {
        let r = svc.evaluate(&mut a, &shear(step * k as f64)).unwrap();
        if r.plastic_event {
            assert!(r.provenance.is_relaxed(), "{:?}", r.provenance);
            event = Some(k);
            break;
        }
    }
    let k_event = event.expect("a plastic event within 20 % shear");
    // Point B follows the same path on the same (virgin) branch: it may be served before the
    // event, but the step that crosses it is relaxed exactly and finds the same event.
    let reference = exact(&lib);
    let mut b = PointState::new(1, &lib.cells[0], q);
    let mut b_exact = PointState::new(1, &lib.cells[0], q);
    // (B's relaxations start from its last exact state, which can be a few steps old, so it
    // may drop into the new basin a step early; it must never be served past the event.)
    let mut served = 0;
    let mut b_event = None;
    for k in 1..=k_event {
        let f = shear(step * k as f64);
        let r = svc.evaluate(&mut b, &f).unwrap();
        let e = reference.evaluate(&mut b_exact, &f).unwrap();
        eprintln!("step {k}: {:?}, plastic {}", r.provenance, r.plastic_event);
        if r.plastic_event {
            b_event = Some(k);
            break;
        }
        if r.provenance.is_served() {
            served += 1;
            let err = (r.sigma - e.sigma).norm();
            assert!(err < 0.02, "served answer at step {k} off by {err}");
        }
    }
    let b_event = b_event.expect("B finds the plastic event by the step where A found it");
    assert!(
        b_event >= k_event - 2,
        "B jumped at {b_event}, A at {k_event}"
    );
    assert!(served > 0, "nothing was served before the event");
    assert!(svc.stats().exact_near_instability >= 1);
    // After the event B is on a branch of its own, not A's.
    assert_ne!(b.slots.cache.branch, 0);
    assert_ne!(b.slots.cache.branch, a.slots.cache.branch);
}

/// A cache that relaxes every query and checks against it what it would have served (every
/// would-be hit within `radius` is a re-check; no error estimate or marker refuses one).
fn checking_settings(radius: f64) -> CacheSettings {
    CacheSettings {
        enabled: true,
        tolerance: 1.0,
        trust_radius: radius,
        max_radius: radius,
        marker_radius: 0.0,
        recheck_fraction: 1.0,
        ..Default::default()
    }
}

fn checking_cache(lib: &Library, predictor: Predictor, radius: f64) -> CachedService {
    let settings = CacheSettings {
        predictor,
        ..checking_settings(radius)
    };
    CachedService::new(exact(lib), lib, settings)
}

/// The predictions of a cache that checks every one of them by an exact relaxation (re-check
/// fraction 1) along a uniaxial path of the reference glass: their mean error.
fn checked_error(lib: &Library, predictor: Predictor) -> (f64, u64, Vec<Matrix3<f64>>) {
    let svc = checking_cache(lib, predictor, 4e-3);
    let mut point = PointState::new(0, &lib.cells[0], Matrix3::identity());
    let mut stresses = Vec::new();
    for k in 1..=10 {
        let e = 1e-3 * k as f64;
        let f = Matrix3::new(
            1.0 + e,
            0.0,
            0.0,
            0.0,
            1.0 - 0.35 * e,
            0.0,
            0.0,
            0.0,
            1.0 - 0.35 * e,
        );
        let r = svc.evaluate(&mut point, &f).unwrap();
        assert!(r.provenance.is_relaxed(), "{:?}", r.provenance);
        stresses.push(r.sigma);
    }
    let st = svc.stats();
    (st.check_error_mean, st.checked_predictions, stresses)
}

#[test]
fn path_quadratic_predictions_beat_linear_ones_along_a_softening_path() {
    // A glass softens along a loading path: a linear prediction from the last entry misses by
    // about twice the curvature times the step squared; the path-quadratic one only by the
    // third-order term. Every prediction here is checked by an exact relaxation, so both
    // runs relax the same path and differ only in what they predicted.
    let lib = common::reference_library();
    let (linear, n_lin, s_lin) = checked_error(&lib, Predictor::Linear);
    let (quad, n_quad, s_quad) = checked_error(&lib, Predictor::PathQuadratic);
    assert_eq!(
        s_lin, s_quad,
        "the exact path must not depend on the predictor"
    );
    assert_eq!((n_lin, n_quad), (9, 9));
    eprintln!("mean checked error: linear {linear:e}, path-quadratic {quad:e}");
    assert!(linear > 0.0);
    assert!(
        quad < 0.5 * linear,
        "linear {linear:e}, path-quadratic {quad:e}"
    );
}

#[test]
fn the_cache_is_thread_count_independent() {
    let lib = common::reference_library();
    let states = points(&lib, 24, 9);
    let run = |threads: usize| {
        let svc = cached(&lib, true);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut st = states.clone();
        let mut all = Vec::new();
        for k in 1..=6 {
            let fs: Vec<_> = (0..st.len())
                .map(|p| shear(4e-4 * k as f64 * (1.0 + 0.05 * (p % 4) as f64)))
                .collect();
            all.extend(pool.install(|| svc.evaluate_batch(&mut st, &fs)));
        }
        (all, st, svc.stats())
    };
    let (r1, s1, c1) = run(1);
    let (r2, s2, c2) = run(2);
    assert_eq!(r1, r2);
    assert_eq!(s1, s2);
    assert_eq!(c1, c2);
    assert!(c1.hits > 0 && c1.hits < c1.queries, "{c1:?}");
}

#[test]
fn save_load_round_trip_and_bad_files_are_refused() {
    let lib = common::reference_library();
    let dir = common::scratch("cache-file");
    let svc = cached(&lib, true);
    let mut st = points(&lib, 4, 2);
    for k in 1..=3 {
        let fs: Vec<_> = (0..4).map(|_| shear(5e-4 * k as f64)).collect();
        svc.evaluate_batch(&mut st, &fs);
    }
    let path = dir.join("c.mstzcache");
    svc.save(&path).unwrap();
    let loaded = cached(&lib, true);
    let n = loaded.load(&path).unwrap();
    assert_eq!(n, svc.stats().entries);
    assert_eq!(loaded.stats().entries, svc.stats().entries);
    // A fresh point at a stored key is served identically by both.
    let f = shear(1.5e-3);
    let mut p1 = PointState::new(9, &lib.cells[0], st[0].orientation);
    let mut p2 = p1.clone();
    let a = svc.evaluate(&mut p1, &f).unwrap();
    let b = loaded.evaluate(&mut p2, &f).unwrap();
    assert!(a.provenance.is_served(), "{:?}", a.provenance);
    assert_eq!(a.p, b.p);

    let good = std::fs::read(&path).unwrap();
    let mut flipped = good.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x10;
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("flipped", flipped, "checksum"),
        ("truncated", good[..good.len() - 7].to_vec(), "truncated"),
        ("magic", b"NOTACACHEFILE-at-all-xxxxxxxx".to_vec(), "magic"),
        (
            "version",
            {
                let mut v = good.clone();
                v[8] = 99;
                v
            },
            "version",
        ),
    ];
    for (name, bytes, needle) in cases {
        let p = dir.join(format!("{name}.mstzcache"));
        std::fs::write(&p, bytes).unwrap();
        let err = cached(&lib, true).load(&p).unwrap_err().to_string();
        assert!(err.contains(needle) && err.contains(name), "{name}: {err}");
    }
    // A cache made for another library is stale.
    let mut other = lib.clone();
    other.spec.seed += 1;
    let err = cached(&other, true).load(&path).unwrap_err();
    assert!(matches!(err, CacheFileError::Stale { .. }), "{err}");
}

/// Error of the prediction a fresh point gets at `f` from the only entry of the virgin branch
/// (made at F = I), checked by an exact relaxation.
fn first_prediction_error(lib: &Library, predictor: Predictor, f: &Matrix3<f64>) -> f64 {
    let svc = checking_cache(lib, predictor, 4e-2);
    let mut first = PointState::new(0, &lib.cells[0], Matrix3::identity());
    svc.evaluate(&mut first, &Matrix3::identity()).unwrap();
    let q = random_rotation(&mut rand_chacha::ChaCha8Rng::seed_from_u64(3));
    let mut second = PointState::new(1, &lib.cells[0], q);
    let r = svc.evaluate(&mut second, &(q * f * q.transpose())).unwrap();
    assert!(r.provenance.is_relaxed(), "{:?}", r.provenance);
    let st = svc.stats();
    assert_eq!(st.exact_recheck, 1);
    st.check_error_mean
}

#[test]
fn the_virgin_curvature_predicts_a_fresh_point_better_than_the_tangent() {
    // A point's first answers on the virgin branch come from an entry near zero strain: with
    // the cell's measured zero-strain curvature the error at 3e-3 strain is second-order
    // smaller than the tangent's, in any direction (here a mixed stretch and shear, in a
    // rotated frame).
    let lib = common::reference_library();
    let e = 3e-3;
    let f = Matrix3::new(
        1.0 + e,
        0.5 * e,
        0.0,
        0.0,
        1.0 - 0.35 * e,
        0.3 * e,
        0.0,
        0.0,
        1.0 - 0.2 * e,
    );
    let linear = first_prediction_error(&lib, Predictor::Linear, &f);
    let quad = first_prediction_error(&lib, Predictor::PathQuadratic, &f);
    eprintln!("first prediction at 3e-3: linear {linear:e}, with the cell's curvature {quad:e}");
    assert!(
        quad < 0.25 * linear,
        "linear {linear:e}, quadratic {quad:e}"
    );
}

/// A cache around the `newton` service (the one that estimates the lowest eigenvalue).
fn newton_cache(lib: &Library, settings: CacheSettings) -> CachedService {
    let newton = ExactService::new(
        lib.potential(),
        ServiceSettings {
            minimiser: MinimiserKind::Newton,
            ..Default::default()
        },
    );
    CachedService::new(newton, lib, settings)
}

/// Walks the point along the shear path in steps of 2e-4 until its first plastic event, calling
/// `step(k, result, stats before, stats after)` at every step; returns the event's step.
fn walk_to_event(
    svc: &CachedService,
    point: &mut PointState,
    mut step: impl FnMut(usize, &StressResult, &CacheStats, &CacheStats),
) -> usize {
    for k in 1..=1000 {
        let before = svc.stats();
        let r = svc.evaluate(point, &shear(2e-4 * k as f64)).unwrap();
        step(k, &r, &before, &svc.stats());
        if r.plastic_event {
            return k;
        }
    }
    panic!("no event within 20 % shear");
}

/// The look-ahead flagged some steps before the plastic event at step `event`, none far from it.
fn assert_flagged_just_before(flagged: &[usize], event: usize) {
    assert!(
        !flagged.is_empty(),
        "nothing flagged before the event at {event}"
    );
    assert!(
        flagged.iter().all(|&k| k + 15 >= event),
        "flagged far from the event at {event}: {flagged:?}"
    );
}

#[test]
fn the_lookahead_flags_queries_only_as_the_basin_ends() {
    // Along a shear path relaxed at every step (re-check fraction 1: every query is relaxed,
    // and counted as a look-ahead relaxation when the limit, not the draw, decided it), the
    // extrapolated lowest eigenvalue must flag the steps just before the first plastic event,
    // and no step far from it.
    let lib = common::reference_library();
    let svc = newton_cache(
        &lib,
        CacheSettings {
            lookahead: 0.5,
            ..checking_settings(4e-2)
        },
    );
    let mut point = PointState::new(0, &lib.cells[0], Matrix3::identity());
    let mut flagged = Vec::new();
    let event = walk_to_event(&svc, &mut point, |k, r, before, after| {
        assert!(r.provenance.is_relaxed(), "{:?}", r.provenance);
        if after.exact_lookahead > before.exact_lookahead {
            flagged.push(k);
        }
    });
    eprintln!("event at step {event}, look-ahead flagged {flagged:?}");
    assert_flagged_just_before(&flagged, event);
}

#[test]
fn a_lookahead_spacing_leaves_out_recent_estimates_but_not_the_ones_that_decide() {
    // The same path with `lookahead_spacing` = 2e-3 (ten steps): an exact relaxation within
    // 2e-3 of the point's last estimate leaves the estimate out, except where the look-ahead
    // itself asked for the relaxation and at the plastic event (its new basin's first
    // estimate). The instability is still flagged just before the event.
    let lib = common::reference_library();
    let svc = newton_cache(
        &lib,
        CacheSettings {
            lookahead: 0.5,
            lookahead_spacing: 2e-3,
            ..checking_settings(4e-2)
        },
    );
    let mut point = PointState::new(0, &lib.cells[0], Matrix3::identity());
    let (mut flagged, mut estimated) = (Vec::new(), Vec::new());
    let event = walk_to_event(&svc, &mut point, |k, r, before, after| {
        assert!(r.provenance.is_relaxed(), "{:?}", r.provenance);
        assert_eq!(
            after.lowest_mode_estimates + after.lowest_mode_skipped,
            before.lowest_mode_estimates + before.lowest_mode_skipped + 1,
            "step {k}: every exact relaxation either estimates or leaves it out"
        );
        assert_eq!(
            r.lowest_eigenvalue.is_some(),
            after.lowest_mode_estimates > before.lowest_mode_estimates
        );
        if r.lowest_eigenvalue.is_some() {
            estimated.push(k);
        }
        if after.exact_lookahead > before.exact_lookahead {
            flagged.push(k);
            assert!(
                r.lowest_eigenvalue.is_some(),
                "step {k} was flagged but not estimated"
            );
        }
        if r.plastic_event {
            assert!(
                r.lowest_eigenvalue.is_some(),
                "the event at {k} was not estimated"
            );
        }
    });
    eprintln!("event at step {event}, flagged {flagged:?}, estimated {estimated:?}");
    // Away from the end of the basin, one estimate in ten steps.
    let early: Vec<_> = estimated.iter().filter(|&&k| k + 30 < event).collect();
    assert!(
        early.windows(2).all(|w| w[1] - w[0] >= 10),
        "estimated closer than the spacing: {early:?}"
    );
    assert!(
        estimated.len() < event / 3,
        "{} estimates in {event} steps",
        estimated.len()
    );
    assert_flagged_just_before(&flagged, event);
}

#[test]
fn a_one_evaluation_estimate_tracks_the_converged_one_and_still_flags_the_basin_end() {
    // With `lookahead_evaluations` = 1 each warm estimate is the Rayleigh quotient of the
    // mode one update old: an upper bound on λ that, updated at every relaxation, must stay
    // close to the converged estimate along the path and flag the same end of the basin, for
    // fewer force evaluations (one per warm estimate instead of 2 to 4).
    let lib = common::reference_library();
    let run = |evaluations: usize| {
        let svc = newton_cache(
            &lib,
            CacheSettings {
                lookahead: 0.5,
                lookahead_evaluations: evaluations,
                ..checking_settings(4e-2)
            },
        );
        let mut point = PointState::new(0, &lib.cells[0], Matrix3::identity());
        let (mut lambdas, mut flagged) = (Vec::new(), Vec::new());
        for k in 1..=1000 {
            let before = svc.stats().exact_lookahead;
            let r = svc.evaluate(&mut point, &shear(2e-4 * k as f64)).unwrap();
            if svc.stats().exact_lookahead > before {
                flagged.push(k);
            }
            if r.plastic_event {
                break;
            }
            lambdas.push(r.lowest_eigenvalue.expect("newton estimates"));
        }
        (lambdas, flagged, point.counters.force_evaluations)
    };
    let (converged, flagged_converged, work_converged) = run(0);
    let (single, flagged_single, work_single) = run(1);
    let event = converged.len() + 1;
    eprintln!(
        "event at step {event}: flagged {flagged_converged:?} converged, {flagged_single:?} one \
         evaluation; force evaluations {work_converged} against {work_single}"
    );
    assert_eq!(
        single.len(),
        converged.len(),
        "the estimate moved the event"
    );
    // (λ ≈ 2.3 on most of the path, falling to ≈ 0.1 at its end, where the upper bound
    // is off by most)
    let worst = single
        .iter()
        .zip(&converged)
        .map(|(a, b)| (a - b).abs() / (0.03 * b + 0.05))
        .fold(0.0f64, f64::max);
    eprintln!("largest difference of λ, in units of 3 % + 0.05: {worst:.3}");
    assert!(worst < 1.0, "one-evaluation λ off by {worst:.3} units");
    assert_flagged_just_before(&flagged_single, event);
    assert!(
        work_single < work_converged,
        "{work_single} ≥ {work_converged}"
    );
}

/// The serve-or-relax rule is swapped from the scene's settings alone: two entries that
/// disagree by far more than the tolerance make the default (guarded) policy relax, naming
/// the reason, while `nearest-only` serves the nearer one; the store is the same.
#[test]
fn the_serve_policy_is_swapped_by_the_settings_alone() {
    use mstz::stress::Fallback;
    use mstz::stress::cache::PolicyKind;
    let lib = common::reference_library();
    let with = |policy: PolicyKind| {
        let svc = CachedService::new(
            exact(&lib),
            &lib,
            CacheSettings {
                enabled: true,
                recheck_fraction: 0.0,
                predictor: Predictor::Linear,
                policy,
                ..Default::default()
            },
        );
        // S' differs by 1 (200 × the tolerance) between entries 2e-4 apart in E'.
        svc.insert_synthetic(0, 0, [1e-4, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0; 6]);
        svc.insert_synthetic(
            0,
            0,
            [-1e-4, 0.0, 0.0, 0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        let mut p = PointState::new(0, &lib.cells[0], Matrix3::identity());
        let f = Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0 + 0.5e-4, 1.0, 1.0));
        (svc.evaluate(&mut p, &f).unwrap().provenance, svc.stats())
    };
    let (guarded, g) = with(PolicyKind::Guarded);
    assert_eq!(
        guarded,
        Provenance::Relaxed {
            fallback: Some(Fallback::ErrorEstimate)
        }
    );
    assert_eq!((g.hits, g.exact_error_estimate), (0, 1));
    let (nearest, n) = with(PolicyKind::NearestOnly);
    match nearest {
        Provenance::Served { distance, .. } => {
            assert!(
                (distance - 0.5e-4).abs() < 1e-8,
                "nearest entry at {distance:e}"
            )
        }
        other => panic!("nearest-only relaxed: {other:?}"),
    }
    assert_eq!((n.hits, n.exact_error_estimate), (1, 0));
}
