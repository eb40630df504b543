//! The cache's statistics around plastic events: answers served across an event are
//! counted, and re-checks that meet an event are reported apart, not left out.
//!
//! Run with `cargo test --release --test cache_events`.

mod common;

use nalgebra::Matrix3;

use mstz::atomistic::minimise::MinimiserKind;
use mstz::rs_cell::Library;
use mstz::stress::cache::PolicyKind;
use mstz::stress::{
    CacheSettings, CachedService, ExactService, PointState, ServiceSettings, StressService,
};

fn shear(g: f64) -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, g, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
}

fn service(lib: &Library, settings: CacheSettings) -> CachedService {
    let exact = ExactService::new(
        lib.potential(),
        ServiceSettings {
            minimiser: MinimiserKind::Lbfgs,
            ..Default::default()
        },
    );
    CachedService::new(exact, lib, settings)
}

/// Shears one point of the reference glass in steps of 1e-3 up to 15 %, returning each
/// answer's (served, plastic event).
fn walk(svc: &CachedService) -> Vec<(bool, bool)> {
    let mut point = PointState::new(
        0,
        &common::reference_library().cells[0],
        Matrix3::identity(),
    );
    (1..=150)
        .map(|k| {
            let r = svc.evaluate(&mut point, &shear(1e-3 * k as f64)).unwrap();
            (r.provenance.is_served(), r.plastic_event)
        })
        .collect()
}

#[test]
fn answers_served_across_a_plastic_event_are_counted() {
    let lib = common::reference_library();
    // Serves the nearest entry within 5e-3 (about seven steps) with no guard, so the point
    // is served across its events and relaxed only every few steps.
    let radius = 5e-3;
    let svc = service(
        &lib,
        CacheSettings {
            enabled: true,
            trust_radius: radius,
            min_radius: radius,
            max_radius: radius,
            event_radius: radius,
            recheck_fraction: 0.0,
            policy: PolicyKind::NearestOnly,
            ..Default::default()
        },
    );
    let answers = walk(&svc);
    // what the report must say, counted here from the answers
    let (mut events, mut served_across, mut since) = (0, 0, 0);
    for &(served, plastic) in &answers {
        if served {
            since += 1;
            continue;
        }
        if plastic && since > 0 {
            events += 1;
            served_across += since;
        }
        since = 0;
    }
    assert!(
        events >= 1,
        "no event was crossed by served answers: {answers:?}"
    );
    let across = svc.report().served_across_events;
    assert_eq!(across.events, events, "{across:?}");
    assert_eq!(across.answers, served_across, "{across:?}");
    // each gap spans the served steps and the relaxed one (E'13 = γ/2, Mandel √2·E'13)
    let step = 1e-3 / 2f64.sqrt();
    assert!(
        across.strain_gap_max > 0.9 * step && across.strain_gap_max < radius + 2.0 * step,
        "{across:?}"
    );
    assert!(
        across.stress_error_max.is_finite() && across.stress_error_max > 0.0,
        "{across:?}"
    );
}

#[test]
fn rechecks_that_meet_an_event_are_reported_apart_and_among_all() {
    let lib = common::reference_library();
    // every would-be hit is re-checked: the steps across events are re-checks too
    let svc = service(
        &lib,
        CacheSettings {
            enabled: true,
            tolerance: 1.0,
            trust_radius: 4e-3,
            max_radius: 4e-3,
            marker_radius: 0.0,
            recheck_fraction: 1.0,
            ..Default::default()
        },
    );
    let answers = walk(&svc);
    assert!(
        answers.iter().all(|a| !a.0),
        "a re-checking cache serves nothing"
    );
    let report = svc.report();
    let events_found = answers.iter().filter(|a| a.1).count();
    assert!(events_found >= 1);
    assert!(report.rechecks_at_event >= 1, "{report:?}");
    assert!(report.rechecks_at_event <= events_found);
    assert_eq!(
        report.rechecks as u64, report.stats.exact_recheck,
        "every re-check is in the distribution: {report:?}"
    );
    // an event's re-check error is the served answer's miss of the new basin: larger than
    // the typical in-basin one
    assert!(report.recheck_event_error_max > report.recheck_error_median);
    assert!(report.recheck_error_max >= report.recheck_event_error_max);
}
