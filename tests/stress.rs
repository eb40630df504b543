//! The exact stress service: tangents against finite differences, AQS against LAMMPS,
//! plastic-event detection, thread-count determinism, bad input.
#![allow(clippy::needless_range_loop)]

mod common;

use common::{mat, reference_glass, scratch};
use nalgebra::Matrix3;
use rand::SeedableRng;

use mstz::atomistic::elastic::{isotropic_moduli, relaxed_tangent};
use mstz::atomistic::minimise::MinimiseSettings;
use mstz::atomistic::system::{DEFAULT_SKIN, first_piola_kirchhoff};
use mstz::atomistic::{LennardJones, PairPotential, Request, Workspace};
use mstz::stress::{
    ExactService, PointState, ServiceSettings, StressError, StressService, random_rotation,
};

fn service(ftol: f64) -> ExactService {
    ExactService::new(
        LennardJones::kob_andersen_smooth(),
        ServiceSettings {
            minimise: MinimiseSettings {
                ftol,
                ..Default::default()
            },
            ..Default::default()
        },
    )
}

fn shear(g: f64) -> Matrix3<f64> {
    mat([1.0, 0.0, g, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
}

#[test]
fn relaxed_tangent_matches_finite_differences_of_relaxed_stress() {
    let glass = reference_glass();
    let svc = service(1e-12);
    // relax the reference state tightly first
    let mut base = PointState::from_system(0, 0, &glass);
    svc.evaluate(&mut base, &Matrix3::identity()).unwrap();
    let relaxed = base.system_at(&Matrix3::identity()).unwrap();
    let tangent = relaxed_tangent(&svc.potential, &relaxed, &Matrix3::identity()).unwrap();
    // Every cutoff treatment is only C1 at r_c (V'' jumps there), so the relaxed stress has
    // kinks where a pair crosses the cutoff and a finite difference spanning one is off by
    // ~1e-5. Choose the step so that no pair (or its relaxation) can reach r_c.
    let gap = min_cutoff_gap(&svc.potential, &relaxed);
    let h = (0.01 * gap / svc.potential.cutoff()).min(1e-4);
    assert!(h > 1e-8, "a pair sits on the cutoff (gap {gap})");
    let scale = tangent
        .relaxed
        .iter()
        .flatten()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    for k in 0..3 {
        for l in 0..3 {
            let mut e = Matrix3::zeros();
            e[(k, l)] = h;
            let mut sp = base.clone();
            let mut sm = base.clone();
            let pp = svc.evaluate(&mut sp, &(Matrix3::identity() + e)).unwrap();
            let pm = svc.evaluate(&mut sm, &(Matrix3::identity() - e)).unwrap();
            assert!(!pp.plastic_event && !pm.plastic_event);
            for i in 0..3 {
                for j in 0..3 {
                    let fd = (pp.p[(i, j)] - pm.p[(i, j)]) / (2.0 * h);
                    let an = tangent.relaxed[3 * i + j][3 * k + l];
                    assert!(
                        (fd - an).abs() < 1e-5 * scale,
                        "dP{i}{j}/dF{k}{l}: fd {fd} vs tangent {an}"
                    );
                }
            }
        }
    }
    // Born tangent: finite differences of the affine (unrelaxed) stress
    let p_affine = |f: &Matrix3<f64>| {
        let mut s = relaxed.clone();
        s.deform(f).unwrap();
        let mut ws = Workspace::new(svc.potential.cutoff(), DEFAULT_SKIN);
        let mut forces = vec![[0.0; 3]; s.len()];
        let ev = ws.evaluate_system(&svc.potential, &s, &mut forces, Request::ALL);
        first_piola_kirchhoff(&ev.cauchy_stress(&s.cell), f).unwrap()
    };
    for k in 0..3 {
        for l in 0..3 {
            let mut e = Matrix3::zeros();
            e[(k, l)] = 1e-6;
            let dp = (p_affine(&(Matrix3::identity() + e)) - p_affine(&(Matrix3::identity() - e)))
                / 2e-6;
            for i in 0..3 {
                for j in 0..3 {
                    let an = tangent.born[3 * i + j][3 * k + l];
                    assert!((dp[(i, j)] - an).abs() < 1e-6 * scale, "Born {i}{j}{k}{l}");
                }
            }
        }
    }
    // moduli of a glass: positive, relaxation softens
    let born = isotropic_moduli(&tangent.born, relaxed.density());
    let m = isotropic_moduli(&tangent.relaxed, relaxed.density());
    assert!(
        m.shear > 5.0 && m.shear < born.shear,
        "{m:?} vs Born {born:?}"
    );
    assert!(m.bulk > 20.0, "{m:?}");
}

/// Smallest |r − r_c| over all pairs (with images).
fn min_cutoff_gap(pot: &LennardJones, sys: &mstz::atomistic::System) -> f64 {
    let mut list = mstz::atomistic::neighbour::NeighbourList::new(pot.cutoff(), 0.2);
    list.build(&sys.cell, &sys.positions);
    let mut shifts = Vec::new();
    list.populate_shifts(&sys.cell, &mut shifts);
    let mut gap = f64::INFINITY;
    for i in 0..sys.len() {
        let (js, imgs) = list.neighbours_of(i);
        for (&j, &img) in js.iter().zip(imgs) {
            let d = nalgebra::Vector3::from(sys.positions[j as usize])
                - nalgebra::Vector3::from(sys.positions[i])
                + nalgebra::Vector3::from(shifts[img as usize]);
            gap = gap.min((d.norm() - pot.cutoff()).abs());
        }
    }
    gap
}

/// LAMMPS runs the same path (tests/common/mod.rs): energy, then Cauchy stress in Voigt
/// order, at each step.
fn lammps_shear(steps: usize, dgamma: f64) -> Vec<[f64; 7]> {
    let strains: Vec<f64> = (1..=steps).map(|k| k as f64 * dgamma).collect();
    let pot = LennardJones::kob_andersen_smooth();
    let path = mstz::stress::aqs::AqsPath::ShearXz;
    common::lammps_aqs(
        &reference_glass(),
        &pot,
        path,
        &strains,
        &scratch("aqs-lammps"),
    )
    .into_iter()
    .map(|(e, sigma)| {
        let s = mstz::atomistic::voigt::voigt(&sigma);
        [e, s[0], s[1], s[2], s[3], s[4], s[5]]
    })
    .collect()
}

#[test]
fn aqs_curve_matches_lammps_before_the_first_plastic_event() {
    let steps = 15;
    let dgamma = 1e-3;
    let lmp = lammps_shear(steps, dgamma);
    assert_eq!(lmp.len(), steps);
    let svc = service(1e-10);
    let mut state = PointState::from_system(0, 0, &reference_glass());
    let mut ours = Vec::new();
    for k in 1..=steps {
        let r = svc.evaluate(&mut state, &shear(k as f64 * dgamma)).unwrap();
        assert!(
            !r.plastic_event,
            "a plastic event at step {k}: shorten the compared path"
        );
        let s = mstz::atomistic::voigt::voigt(&r.sigma);
        ours.push([r.energy_per_atom, s[0], s[1], s[2], s[3], s[4], s[5]]);
    }
    let scale = ours.iter().map(|r| r[5].abs()).fold(0.0, f64::max);
    for (k, (a, b)) in ours.iter().zip(&lmp).enumerate() {
        assert!(
            (a[0] - b[0]).abs() < 1e-9 * a[0].abs(),
            "step {}: energy {} vs {}",
            k + 1,
            a[0],
            b[0]
        );
        for c in 1..7 {
            assert!(
                (a[c] - b[c]).abs() < 1e-6 * scale,
                "step {} component {c}: {} vs LAMMPS {}",
                k + 1,
                a[c],
                b[c]
            );
        }
    }
    let g_ours = ours[0][5] / dgamma;
    let g_lmp = lmp[0][5] / dgamma;
    assert!(
        (g_ours - g_lmp).abs() < 1e-6 * g_ours.abs(),
        "G {g_ours} vs {g_lmp}"
    );
}

#[test]
fn plastic_events_are_the_stress_drops() {
    let svc = service(1e-10);
    let mut state = PointState::from_system(0, 0, &reference_glass());
    let mut last = 0.0;
    let mut events = 0;
    for k in 1..=40 {
        let r = svc.evaluate(&mut state, &shear(k as f64 * 1e-3)).unwrap();
        let sxz = r.sigma[(0, 2)];
        if r.plastic_event {
            events += 1;
            assert!(sxz < last, "step {k}: plastic event without a stress drop");
            assert!(r.relaxation_energy_per_atom > 1e-5, "step {k}: {r:?}");
        } else {
            assert!(
                sxz > last,
                "step {k}: stress dropped with no event flagged ({last} -> {sxz})"
            );
        }
        last = sxz;
    }
    assert!(events >= 1, "no plastic event up to 4% shear");
    assert_eq!(state.counters.plastic_events, events);
}

#[test]
fn batches_are_bitwise_identical_on_one_and_two_threads() {
    let glass = reference_glass();
    let svc = service(1e-10);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut states = Vec::new();
    let mut fs = Vec::new();
    for p in 0..64 {
        let mut s = PointState::from_system(p, 0, &glass);
        let q = random_rotation(&mut rng);
        s.orientation = q;
        s.h0 = q * s.h0;
        states.push(s);
        let g = 0.002 * (p % 8) as f64;
        fs.push(mat([
            1.0 + 1e-3,
            0.0,
            g,
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
            1.0 - 1e-3,
        ]));
    }
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut st = states.clone();
        let res = pool.install(|| svc.evaluate_batch(&mut st, &fs));
        (st, res)
    };
    let (s1, r1) = run(1);
    let (s2, r2) = run(2);
    assert_eq!(r1, r2);
    assert_eq!(s1, s2);
    assert!(r1.iter().all(|r| r.is_ok()));
    // a rotated cell under the same F has a different stress: orientation matters
    let a = r1[0].as_ref().unwrap().p;
    let b = r1[8].as_ref().unwrap().p;
    assert!((a - b).norm() > 1e-6);
}

#[test]
fn bad_deformations_are_errors_naming_the_point() {
    let svc = service(1e-10);
    let mut state = PointState::from_system(42, 0, &reference_glass());
    let e = svc
        .evaluate(
            &mut state,
            &mat([1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0]),
        )
        .unwrap_err();
    assert!(matches!(e, StressError::Inverted { point: 42, .. }));
    assert!(e.to_string().contains("point 42"));
    let e = svc
        .evaluate(
            &mut state,
            &mat([f64::NAN, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
        )
        .unwrap_err();
    assert!(matches!(e, StressError::NonFiniteInput { point: 42 }));
    // a jump of F that would take more than MAX_SUBSTEPS substeps (a grip speed of 1e9 m/s)
    // is refused at once, not relaxed in millions of substeps; det F = 1 here
    let started = std::time::Instant::now();
    let e = svc.evaluate(&mut state, &shear(1e5)).unwrap_err();
    assert!(
        matches!(e, StressError::IncrementTooLarge { point: 42, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("max_increment"), "{e}");
    assert!(
        started.elapsed().as_secs_f64() < 5.0,
        "refused only after relaxing"
    );
    // state untouched by the failures
    assert_eq!(state.counters.evaluations, 0);
}

#[test]
fn large_shear_and_compression_still_relax_correctly() {
    // gamma = 1 and 30 % compression: neighbour images matter; the relaxed state must be
    // a true minimum (zero net force) with finite stress.
    let svc = service(1e-8);
    for f in [
        shear(1.0),
        mat([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.7]),
    ] {
        let mut state = PointState::from_system(0, 0, &reference_glass());
        let r = svc.evaluate(&mut state, &f).unwrap();
        assert!(r.relax.stop.is_converged(), "{:?}", r.relax);
        assert!(r.p.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn nonconvergence_follows_the_policy() {
    use mstz::stress::NonConvergencePolicy;
    let mut settings = ServiceSettings {
        minimise: MinimiseSettings {
            ftol: 1e-10,
            max_iterations: 3,
            max_evaluations: 10,
            ..Default::default()
        },
        on_nonconvergence: NonConvergencePolicy::Fail,
        ..Default::default()
    };
    let pot = LennardJones::kob_andersen_smooth();
    let mut state = PointState::from_system(7, 0, &reference_glass());
    let e = ExactService::new(pot.clone(), settings)
        .evaluate(&mut state, &shear(0.01))
        .unwrap_err();
    assert!(
        matches!(e, StressError::NotConverged { point: 7, .. }),
        "{e}"
    );
    settings.on_nonconvergence = NonConvergencePolicy::Accept;
    let r = ExactService::new(pot.clone(), settings)
        .evaluate(&mut state, &shear(0.01))
        .unwrap();
    assert!(!r.relax.stop.is_converged());
    assert_eq!(state.counters.unconverged, 1);
    // retry: FIRE with four times the budget still cannot converge in 12 iterations
    settings.on_nonconvergence = NonConvergencePolicy::RetryThenFail;
    let e = ExactService::new(pot, settings)
        .evaluate(&mut state, &shear(0.01))
        .unwrap_err();
    assert!(matches!(e, StressError::NotConverged { .. }));
    assert_eq!(state.counters.retries, 1);
}

/// A point's state keeps continuous (unwrapped) coordinates, so elastic steps reuse the
/// neighbour list of the first relaxation: an atom wrapped back into the box after crossing a
/// face would jump by a box vector and force a rebuild.
#[test]
fn elastic_steps_reuse_the_kept_neighbour_list() {
    let svc = service(1e-10);
    let mut state = PointState::from_system(0, 0, &reference_glass());
    let mut crossed = 0;
    for k in 1..=15 {
        let r = svc.evaluate(&mut state, &shear(k as f64 * 1e-3)).unwrap();
        assert!(!r.plastic_event, "step {k}: a plastic event");
        crossed += state
            .scaled
            .iter()
            .filter(|s| s.iter().any(|x| !(0.0..1.0).contains(x)))
            .count();
    }
    let builds = state.slots.relax.list.0.as_ref().map(|w| w.list.builds());
    assert_eq!(
        builds,
        Some(1),
        "the list was rebuilt along an elastic path"
    );
    assert!(
        crossed > 0,
        "no atom ever left the box: the test shows nothing"
    );
}

#[test]
fn newton_keeps_its_factor_across_elastic_steps_and_counts_factorisations() {
    let mut svc = service(1e-10);
    svc.settings.minimiser = mstz::atomistic::minimise::MinimiserKind::Newton;
    let mut state = PointState::from_system(0, 0, &reference_glass());
    let mut events = 0;
    for k in 1..=40 {
        let r = svc.evaluate(&mut state, &shear(k as f64 * 1e-3)).unwrap();
        events += usize::from(r.plastic_event);
    }
    let c = &state.counters;
    assert!(events >= 1, "no plastic event up to 4 % shear");
    assert!(c.factorisations >= 1, "{c:?}");
    // The factor is kept: far fewer factorisations than relaxations along a mostly elastic
    // path.
    assert!(c.factorisations < c.evaluations / 2, "{c:?}");
    // Crossing an instability, the Hessian is indefinite: a factorisation fails there.
    assert!(
        c.failed_factorisations >= 1 && c.failed_factorisations < c.factorisations,
        "{c:?}"
    );
}

/// The refactorisation threshold only decides how stale a preconditioner may get: the same
/// elastic path (steps of 2e-3, the size of a cached run's served gaps) reaches the same
/// minima at either threshold, with fewer factorisations at the laxer one.
#[test]
fn a_laxer_refactor_threshold_keeps_the_minima_and_factorises_less() {
    let run = |contraction: f64| {
        let mut svc = service(1e-10);
        svc.settings.minimiser = mstz::atomistic::minimise::MinimiserKind::Newton;
        svc.settings.refactor_contraction = contraction;
        let mut state = PointState::from_system(0, 0, &reference_glass());
        let (mut stresses, mut factorisations) = (Vec::new(), 0);
        // up to the first plastic event (after it the two may end in different basins)
        for k in 1..=20 {
            let r = svc.evaluate(&mut state, &shear(k as f64 * 2e-3)).unwrap();
            if r.plastic_event {
                break;
            }
            stresses.push(r.sigma);
            factorisations = state.counters.factorisations;
        }
        (stresses, factorisations)
    };
    let (strict, n_strict) = run(0.7);
    let (lax, n_lax) = run(0.95);
    assert!(strict.len() >= 4, "only {} elastic steps", strict.len());
    assert_eq!(strict.len(), lax.len(), "the first plastic event moved");
    for (k, (a, b)) in strict.iter().zip(&lax).enumerate() {
        assert!(
            (a - b).abs().max() < 1e-7,
            "step {}: {a} against {b}",
            k + 1
        );
    }
    assert!(
        n_lax < n_strict,
        "factorisations: {n_lax} at 0.95, {n_strict} at 0.7"
    );
}

#[test]
fn lowest_mode_matches_the_dense_hessian_and_falls_before_a_plastic_event() {
    // With `newton`, the service can estimate the relaxed cell's lowest vibrational
    // eigenvalue from its kept factor. Along a shear path it must agree with a dense
    // eigen-decomposition of the Hessian, and fall towards zero as the path nears the
    // saddle-node instability of its first plastic event (λ ∝ √(γc − γ)).
    use mstz::atomistic::elastic::lifted_hessian;
    use mstz::atomistic::minimise::MinimiserKind;
    let glass = reference_glass();
    let svc = ExactService::new(
        LennardJones::kob_andersen_smooth(),
        ServiceSettings {
            minimiser: MinimiserKind::Newton,
            minimise: MinimiseSettings {
                ftol: 1e-8,
                ..Default::default()
            },
            ..Default::default()
        },
    );
    let estimate = mstz::stress::LowestMode::Estimate { evaluations: 0 };
    let mut state = PointState::from_system(0, 0, &glass);
    let mut lambdas = Vec::new();
    let mut checked = 0;
    let step = 2e-4;
    for k in 1..=1000 {
        let f = shear(step * k as f64);
        let r = svc.evaluate_with(&mut state, &f, estimate).unwrap();
        if r.plastic_event {
            break;
        }
        let lambda = r.lowest_eigenvalue.expect("newton keeps a factor");
        // (the factor is refreshed only now and then: step 41 checks a stale one)
        if k % 40 == 1 {
            // translations are lifted in the dense Hessian: its lowest eigenvalues are the
            // vibrational ones
            let sys = state.system_at(&f).unwrap();
            let h = lifted_hessian(&svc.potential, &sys.cell, &sys.types, &sys.positions);
            let dense = h.symmetric_eigenvalues().min();
            assert!(
                (lambda - dense).abs() < 1e-3 * dense + 1e-4,
                "step {k}: estimate {lambda}, dense {dense}"
            );
            checked += 1;
        }
        lambdas.push(lambda);
    }
    assert!(checked >= 2, "too few checks before the event");
    let n = lambdas.len();
    assert!(n >= 30, "the event came after only {n} steps");
    let (before, last) = (lambdas[n - 30], lambdas[n - 1]);
    eprintln!("λ 30 steps before the event {before}, last before it {last}");
    assert!(last < 0.5 * before, "λ did not fall: {before} → {last}");
}

/// The look-ahead's eigenvalue estimate is work like any other: its force evaluations are in
/// the point's count and in the result's report, and it does not move the minimum the
/// relaxation found.
#[test]
fn the_lowest_mode_estimate_is_counted_and_leaves_the_minimum_alone() {
    let run = |lowest_mode: bool| {
        let mut svc = service(1e-10);
        svc.settings.minimiser = mstz::atomistic::minimise::MinimiserKind::Newton;
        let mode = if lowest_mode {
            mstz::stress::LowestMode::Estimate { evaluations: 0 }
        } else {
            mstz::stress::LowestMode::Off
        };
        let mut state = PointState::from_system(0, 0, &reference_glass());
        let (mut out, mut reported) = (Vec::new(), 0);
        for k in 1..=5 {
            let r = svc
                .evaluate_with(&mut state, &shear(k as f64 * 1e-3), mode)
                .unwrap();
            assert_eq!(r.lowest_eigenvalue.is_some(), lowest_mode, "step {k}");
            out.push(r.sigma);
            reported += r.relax.evaluations as u64;
        }
        // what a run's summary adds up is what the point counted
        assert_eq!(reported, state.counters.force_evaluations);
        (out, state.counters)
    };
    let (plain, c_plain) = run(false);
    let (with, c_with) = run(true);
    assert_eq!(plain, with, "the estimate changed the relaxed stresses");
    assert_eq!(c_plain.evaluations, c_with.evaluations);
    eprintln!(
        "force evaluations of 5 relaxations: {} without the estimate, {} with it",
        c_plain.force_evaluations, c_with.force_evaluations
    );
    // at least one Hessian product per iteration, a few iterations per relaxation
    assert!(
        c_with.force_evaluations >= c_plain.force_evaluations + 2 * 5,
        "{c_plain:?} against {c_with:?}"
    );
}

#[test]
fn tangent_from_the_kept_newton_factor_is_the_factorised_one() {
    use mstz::atomistic::elastic::{TangentSolve, relaxed_tangent_kept};
    use mstz::atomistic::minimise::MinimiserKind;
    let glass = reference_glass();
    let svc = ExactService::new(
        LennardJones::kob_andersen_smooth(),
        ServiceSettings {
            minimiser: MinimiserKind::Newton,
            ..Default::default()
        },
    );
    let mut point = PointState::from_system(0, 0, &glass);
    svc.evaluate(&mut point, &Matrix3::identity()).unwrap();
    // two elastic steps on: the kept factor is of an earlier configuration
    for g in [0.002, 0.004] {
        svc.evaluate(&mut point, &shear(g)).unwrap();
    }
    let f = shear(0.004);
    let system = point.system_at(&f).unwrap();
    let reference = relaxed_tangent(&svc.potential, &system, &f).unwrap();
    let factor = point
        .slots
        .relax
        .factor
        .as_ref()
        .expect("newton keeps a factor");
    let t0 = std::time::Instant::now();
    let (kept, how) = relaxed_tangent_kept(&svc.potential, &system, &f, Some(&factor.0)).unwrap();
    let t_kept = t0.elapsed();
    let t0 = std::time::Instant::now();
    let (fresh, how_fresh) = relaxed_tangent_kept(&svc.potential, &system, &f, None).unwrap();
    let t_fresh = t0.elapsed();
    eprintln!("kept factor: {how:?} in {t_kept:?}; factorised: {t_fresh:?}");
    assert!(
        matches!(how, TangentSolve::Preconditioned(i) if i < 60),
        "{how:?}"
    );
    assert_eq!(how_fresh, TangentSolve::Factorised);
    let scale = reference
        .relaxed
        .iter()
        .flatten()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    for p in 0..9 {
        for q in 0..9 {
            let r = reference.relaxed[p][q];
            assert!(
                (kept.relaxed[p][q] - r).abs() < 1e-7 * scale,
                "{p}{q}: {} vs {r}",
                kept.relaxed[p][q]
            );
            assert!(
                (fresh.relaxed[p][q] - r).abs() < 1e-9 * scale,
                "{p}{q}: {} vs {r}",
                fresh.relaxed[p][q]
            );
            assert_eq!(kept.born[p][q], reference.born[p][q]);
        }
    }
}
