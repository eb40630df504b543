//! The quasi-static solver as a user runs it (`[solver] kind = "quasi-static"`): every load
//! step converged within the tolerance and logged; the elastic response independent of the
//! load step; a step that does not converge cut in halves, and one that cannot stops the run
//! naming the step; bad `[solver]` keys refused by name; with the cache, steps converged at a
//! tight tolerance. The solver's own identities (the
//! patch test, quadratic convergence, step cutting against an uncut run) are the unit tests
//! of src/fe/implicit/tests.rs; resume and MPI are in tests/checkpoint.rs and tests/mpi.rs.

mod common;

use std::path::{Path, PathBuf};

use common::{mstz, save_library, scratch};

/// The test scene: the shared two-element box (tests/common/mod.rs) and this file's tables.
fn scene_text() -> String {
    common::two_element_box("quasi-static test", "seed = 5\n")
        + r#"[relaxation]
minimiser = "newton"
[loading]
axis = "z"
component = "COMPONENT"
ends = "one"
grips = "GRIPS"
rate = 1e8
program = [{ strain = MAX }]
[output]
progress = false
[solver]
kind = "quasi-static"
"#
}

fn scene(dir: &Path, name: &str, component: &str, grips: &str, max: f64) -> PathBuf {
    let lib = save_library(&common::reference_library(), dir);
    let text = scene_text()
        .replace("LIB", &lib.display().to_string())
        .replace("COMPONENT", component)
        .replace("GRIPS", grips)
        .replace("MAX", &max.to_string());
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

fn run(scene: &Path, out: &Path, sets: &[&str]) -> (bool, String) {
    let mut args = vec![
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--overwrite",
    ];
    for s in sets {
        args.extend(["--set", s]);
    }
    let (ok, so, se) = mstz(&args);
    (ok, format!("{so}\n{se}"))
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
}

/// `solver.csv` as (strain, stress, cuts, residual) rows.
fn solver_log(dir: &Path) -> Vec<(f64, f64, usize, f64)> {
    let text = std::fs::read_to_string(dir.join("solver.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (e, s, c, r) = (
        col("strain"),
        col("stress_mpa"),
        col("cuts"),
        col("residual"),
    );
    lines
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            (
                v[e].parse().unwrap(),
                v[s].parse().unwrap(),
                v[c].parse().unwrap(),
                v[r].parse().unwrap(),
            )
        })
        .collect()
}

#[test]
fn every_load_step_converges_and_the_elastic_response_does_not_depend_on_the_step() {
    let dir = scratch("qs-elastic");
    let path = scene(&dir, "uniaxial", "z", "free", 0.004);
    let coarse = dir.join("coarse");
    let fine = dir.join("fine");
    let (ok, msg) = run(&path, &coarse, &["solver.strain_step=2e-3"]);
    assert!(ok, "{msg}");
    let (ok, msg) = run(&path, &fine, &["solver.strain_step=1e-3"]);
    assert!(ok, "{msg}");
    let s = summary(&coarse);
    assert_eq!(s["status"], "completed");
    // free grips leave the body free to slide across them and spin about z: three holds
    assert_eq!(s["solver"]["rigid_motions_held"], 3);
    assert_eq!(s["solver"]["load_steps"], 2);
    assert!(s["solver"]["max_residual"].as_f64().unwrap() <= 1e-4);
    assert!(
        s["outputs"]
            .as_array()
            .unwrap()
            .iter()
            .any(|o| o == "solver.csv")
    );
    let a = solver_log(&coarse);
    let b = solver_log(&fine);
    assert_eq!((a.len(), b.len()), (2, 4));
    for (k, row) in a.iter().enumerate() {
        assert!(row.3 <= 1e-4, "{row:?}");
        let other = b[2 * k + 1];
        assert!((row.0 - other.0).abs() < 1e-12, "{row:?} vs {other:?}");
        // at a relaxation tolerance of 1e-8 the stresses agree to a few parts in 10^5
        let rel = (row.1 - other.1).abs() / other.1.abs();
        assert!(rel < 1e-3, "{row:?} vs {other:?}: {rel}");
        assert!(row.1 > 0.0, "tension gives positive stress: {row:?}");
    }
    // the stress–strain table holds the same steps (and step 0)
    let table = std::fs::read_to_string(coarse.join("stress_strain.csv")).unwrap();
    assert_eq!(table.lines().count(), 1 + 1 + 2);
}

#[test]
fn a_step_that_does_not_converge_is_cut_and_one_that_cannot_stops_naming_it() {
    let dir = scratch("qs-cut");
    let path = scene(&dir, "shear", "x", "clamped", 0.006);
    // One Newton iteration allowed: the tangent predictor's residual grows with the
    // increment, so the whole step misses the tolerance in it and its halves meet it.
    let out = dir.join("cut");
    let (ok, msg) = run(
        &path,
        &out,
        &[
            "solver.strain_step=6e-3",
            "solver.max_iterations=1",
            "solver.tolerance=3e-3",
            "solver.stabilization=none",
        ],
    );
    assert!(ok, "{msg}");
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    let cuts = s["solver"]["cuts"].as_u64().unwrap();
    assert!(cuts >= 1, "{}", s["solver"]);
    assert!(s["solver"]["increments"].as_u64().unwrap() >= 2);
    assert!((s["final_nominal_strain"].as_f64().unwrap() - 0.006).abs() < 1e-12);
    // and ends where the same step converged fully ends, within the looser tolerance
    let full = dir.join("full");
    let (ok, msg) = run(&path, &full, &["solver.strain_step=6e-3"]);
    assert!(ok, "{msg}");
    let (a, b) = (solver_log(&out), solver_log(&full));
    assert_eq!(b[0].2, 0, "the fully converged step needs no cut");
    let rel = (a[0].1 - b[0].1).abs() / b[0].1.abs();
    assert!(rel < 1e-2, "cut {:?} vs uncut {:?}", a[0], b[0]);
    // with continuation (the default) the step is continued instead of cut, to the same
    // equilibrium
    let no_cuts = [
        "solver.strain_step=6e-3",
        "solver.min_strain_step=6e-3",
        "solver.max_iterations=1",
        "solver.tolerance=3e-3",
    ];
    let out = dir.join("continued");
    let (ok, msg) = run(&path, &out, &no_cuts);
    assert!(ok, "{msg}");
    let s = summary(&out);
    assert_eq!(s["solver"]["stabilized_increments"], 1, "{}", s["solver"]);
    assert_eq!(s["solver"]["cuts"], 0, "{}", s["solver"]);
    assert!(s["solver"]["pseudo_steps"].as_u64().unwrap() >= 2);
    let c = solver_log(&out);
    let rel = (c[0].1 - b[0].1).abs() / b[0].1.abs();
    assert!(rel < 1e-2, "continued {:?} vs uncut {:?}", c[0], b[0]);
    // and with neither cuts nor continuation, the run stops at step 1
    let out = dir.join("stopped");
    let mut keys = no_cuts.to_vec();
    keys.push("solver.stabilization=none");
    let (ok, msg) = run(&path, &out, &keys);
    assert!(!ok);
    assert!(msg.contains("step 1: no equilibrium"), "{msg}");
    assert!(msg.contains("solver.strain_step"), "{msg}");
    let s = summary(&out);
    assert_eq!(s["status"], "failed");
    assert_eq!(s["steps"], 1);
}

#[test]
fn bad_solver_keys_are_refused_by_name() {
    let dir = scratch("qs-keys");
    let path = scene(&dir, "keys", "z", "free", 0.004);
    for (set, named) in [
        ("solver.strain_step=0", "solver.strain_step"),
        ("solver.strain_step=0.5", "solver.strain_step"),
        ("solver.min_strain_step=1", "solver.min_strain_step"),
        ("solver.tolerance=2", "solver.tolerance"),
        ("solver.max_iterations=0", "solver.max_iterations"),
        ("solver.tangent_drift=-1", "solver.tangent_drift"),
        ("solver.max_pseudo_steps=0", "solver.max_pseudo_steps"),
        ("solver.stabilization=riks", "solver.stabilization"),
        ("solver.kind=implicit", "solver.kind"),
        ("solver.step=1e-3", "step"),
    ] {
        let (ok, msg) = run(&path, &dir.join("out"), &[set]);
        assert!(!ok, "{set} was accepted");
        assert!(msg.contains(named), "{set}: {msg}");
    }
}

#[test]
fn shear_through_yield_and_back_leaves_a_residual_strain() {
    // Past yield the cells' plastic events are jumps in their stresses: each is kept once
    // found in a trial (docs/solver.md), and the load steps go on through them.
    let dir = scratch("qs-yield");
    let path = scene(&dir, "yield", "x", "clamped", 0.12);
    let out = dir.join("out");
    let (ok, msg) = run(
        &path,
        &out,
        &[
            "loading.program=[{strain=0.12},{stress_mpa=0.0}]",
            "solver.strain_step=2e-3",
        ],
    );
    assert!(ok, "{msg}");
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert!(
        s["plastic_events"].as_u64().unwrap() > 10,
        "{}",
        s["plastic_events"]
    );
    // unloaded to zero stress at a strain well above zero: plastic flow, no constitutive law
    let residual = s["final_nominal_strain"].as_f64().unwrap();
    assert!(
        residual > 0.01 && residual < 0.12,
        "residual strain {residual}"
    );
    let log = solver_log(&out);
    assert!(log.iter().all(|r| r.3 <= 1e-4), "every step converged");
    let peak = log.iter().map(|r| r.1).fold(f64::MIN, f64::max);
    let last = log.last().unwrap().1;
    assert!(
        last.abs() < 0.05 * peak,
        "unloaded to about zero: {last} of peak {peak}"
    );
}

#[test]
fn with_the_cache_load_steps_converge_at_a_tight_tolerance_with_answers_served() {
    // Many re-checks: points switch between served and relaxed from one iterate to the
    // next, by up to 1e-3 of their stress, against a tolerance below that. Where Newton
    // stalls on served answers it asks for exact ones (docs/solver.md, "The cache"; the
    // solver's side is a unit test of src/fe/implicit/tests.rs, the cache's in
    // tests/cache.rs).
    let dir = scratch("qs-cache");
    let path = scene(&dir, "cached", "x", "clamped", 0.05);
    let out = dir.join("out");
    let (ok, msg) = run(
        &path,
        &out,
        &[
            "solver.strain_step=2e-3",
            "solver.tolerance=1e-6",
            "cache.enabled=true",
            "cache.tolerance=0.04",
            "cache.trust_radius=8e-3",
            "cache.max_radius=3.2e-2",
            "cache.recheck_fraction=0.3",
        ],
    );
    assert!(ok, "{msg}");
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    let cache = &s["cache"];
    assert!(cache["hits"].as_u64().unwrap() > 0, "{cache}");
    assert!(cache["exact_recheck"].as_u64().unwrap() > 0, "{cache}");
    let log = solver_log(&out);
    assert_eq!(log.len(), 25);
    assert!(log.iter().all(|r| r.3 <= 1e-6), "every step converged");
}

#[test]
fn overwriting_a_quasi_static_run_leaves_none_of_its_solver_log() {
    // A run that replaces a quasi-static one, explicit here, must not leave the old run's
    // solver.csv beside its own outputs; without --overwrite that log alone protects it.
    let dir = scratch("qs-overwrite");
    let path = scene(&dir, "over", "z", "free", 0.002);
    let out = dir.join("out");
    let (ok, msg) = run(&path, &out, &[]);
    assert!(ok, "{msg}");
    assert!(out.join("solver.csv").is_file());
    for name in ["summary.json", "stress_strain.csv", "stress_strain.png"] {
        let _ = std::fs::remove_file(out.join(name));
    }
    let (ok, _, err) = mstz(&[
        "run",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("solver.csv"), "{err}");
    let (ok, msg) = run(
        &path,
        &out,
        &["solver.kind=\"explicit\"", "time.max_steps=3"],
    );
    assert!(ok, "{msg}");
    assert!(msg.contains("solver.csv"), "{msg}");
    assert!(
        !out.join("solver.csv").exists(),
        "the old solver.csv is left"
    );
}
