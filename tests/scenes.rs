//! Scenes as a user writes and runs them: shipped files parse, mistakes are named, runs are
//! thread-count independent, an inverted element stops the run with its id and step.

mod common;

use std::path::{Path, PathBuf};

use mstz::scene::Scene;

use common::mstz;

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs")
}

#[test]
fn every_shipped_scene_parses_and_builds_its_mesh() {
    let mut count = 0;
    for entry in std::fs::read_dir(configs()).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        // (libraries are not scenes; tests/reproduce.rs checks the reproduction's scenes)
        if path.extension().is_none_or(|e| e != "toml")
            || name.starts_with("library-")
            || name.starts_with("reproduce-")
        {
            continue;
        }
        if name.starts_with("ablation-") {
            // Every variant of a shipped ablation is a valid scene.
            let spec = mstz::analysis::ablation::AblationSpec::load(&path)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            let scene_path = Scene::resolve(&path, &spec.scene);
            for v in &spec.variants {
                let sets: Vec<String> = spec.set.iter().chain(&v.set).cloned().collect();
                Scene::load(&scene_path, &sets)
                    .unwrap_or_else(|e| panic!("{name}, variant {}: {e}", v.name));
            }
            continue;
        }
        // (the 100,000-element bar's mesh is made by scripts/make-bar-mesh.sh, not shipped:
        // without it the scene is refused, naming the file)
        let made = configs().join("meshes/notched-bar-100k.msh");
        if name == "notched-bar-100k.toml" && !made.exists() {
            let e = Scene::load(&path, &[]).expect_err("a scene whose mesh is missing");
            assert!(e.to_string().contains("notched-bar-100k.msh"), "{e}");
            continue;
        }
        let scene = Scene::load(&path, &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
        let mesh =
            mstz::scene::build::build_mesh(&scene, &path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(mesh.element_count() > 0);
        count += 1;
    }
    assert!(count >= 8, "found {count} scenes");
}

#[test]
#[ignore = "needs configs/meshes/notched-bar-100k.msh: make it with scripts/make-bar-mesh.sh (gmsh from PyPI)"]
fn the_large_notched_bar_has_about_100000_elements_and_the_bars_volume() {
    let path = configs().join("notched-bar-100k.toml");
    let scene = Scene::load(&path, &[]).unwrap();
    let mesh = mstz::scene::build::build_mesh(&scene, &path).unwrap();
    let n = mesh.element_count();
    assert!((95_000..=110_000).contains(&n), "{n} elements");
    // the bar less its notch: (3 x 1 - 0.8 x 0.6 / 2) x 0.1 mm³ (configs/meshes/README.md)
    let volume: f64 = (0..n).map(|e| mesh.volume(e)).sum();
    assert!(
        (volume / 0.276e-9 - 1.0).abs() < 1e-6,
        "volume {volume:e} m³"
    );
}

#[test]
fn shipped_notched_bars_have_the_papers_sizes() {
    for (file, paper) in [
        ("notched-bar-coarse.toml", 3396.0),
        ("notched-bar-fine.toml", 9344.0),
    ] {
        let path = configs().join(file);
        let scene = Scene::load(&path, &[]).unwrap();
        let mesh = mstz::scene::build::build_mesh(&scene, &path).unwrap();
        let n = mesh.element_count() as f64;
        assert!((n - paper).abs() < 0.05 * paper, "{file}: {n} elements");
    }
}

/// The test scene: the shared two-element box (tests/common/mod.rs) and these tables.
static BASE: std::sync::LazyLock<String> = std::sync::LazyLock::new(|| {
    common::two_element_box("tiny", "")
        + r#"[loading]
axis = "z"
component = "z"
rate = 2e8
program = [{ strain = 0.01 }, { stress_mpa = 0.0 }]
[output]
progress = false
fields_at = [0.005]
"#
});

fn parse_err(text: &str, overrides: &[&str]) -> String {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    match Scene::parse(text, Path::new("scene.toml"), &o) {
        Ok(_) => panic!("accepted:\n{text}\n{overrides:?}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn mistakes_are_named_with_their_line() {
    // A misspelt key: named, with its line.
    let e = parse_err(&BASE.replace("divisions", "divisons"), &[]);
    assert!(
        e.contains("divisons") && e.contains("scene.toml") && e.contains("is on line 7"),
        "{e}"
    );
    // A wrong type.
    let e = parse_err(&BASE.replace("rate = 2e8", "rate = \"fast\""), &[]);
    assert!(e.contains("rate") && e.contains("line"), "{e}");
    // A negative size, a NaN rate, an empty program, a leg with two keys.
    let e = parse_err(&BASE.replace("size = [1e-7,", "size = [-1e-7,"), &[]);
    assert!(e.contains("mesh.size[0]"), "{e}");
    let e = parse_err(&BASE.replace("rate = 2e8", "rate = nan"), &[]);
    assert!(e.contains("loading.rate"), "{e}");
    let e = parse_err(
        &BASE.replace("{ strain = 0.01 }", "{ strain = 0.01, stress_mpa = 1.0 }"),
        &[],
    );
    assert!(e.contains("loading.program[0]"), "{e}");
    // A title is a line, not a book (it goes into every plot and summary).
    let e = parse_err(&BASE, &[&format!("title=\"{}\"", "x".repeat(5000))]);
    assert!(e.contains("title") && e.contains("5000 characters"), "{e}");
    // Overrides are checked like the file.
    let e = parse_err(&BASE, &["loading.rat=1e8"]);
    assert!(e.contains("rat") && e.contains("--set"), "{e}");
    let e = parse_err(&BASE, &["time.safety=-1"]);
    assert!(e.contains("time.safety"), "{e}");
    // And a good override takes effect.
    let s = Scene::parse(&BASE, Path::new("scene.toml"), &["loading.rate=1e7".into()]).unwrap();
    assert_eq!(s.loading.rate, Some(1e7));
}

fn tiny_scene(dir: &Path) -> PathBuf {
    let lib = common::save_library(&common::reference_library(), dir);
    let text = BASE.replace("LIB", &lib.display().to_string());
    let path = dir.join("tiny.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// `mstz run SCENE --out OUT --quiet ARGS...`.
fn run_scene(scene: &Path, out: &Path, args: &[&str]) -> (bool, String, String) {
    let mut all = vec![
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    all.extend_from_slice(args);
    mstz(&all)
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap()
}

/// The summary's `relaxation_times` against the relaxation phase it was measured in: a
/// step's longest relaxation runs inside the step, and no thread relaxes longer than the
/// phase lasts, so the schedule bound can't exceed the phase's wall time.
fn relaxation_times_are_consistent(summary: &serde_json::Value) {
    let t = &summary["relaxation_times"];
    let get = |k: &str| {
        t[k].as_f64()
            .unwrap_or_else(|| panic!("relaxation_times.{k}: {t}"))
    };
    let (core, plastic) = (get("core_seconds"), get("plastic_event_seconds"));
    let (longest, bound) = (
        get("longest_per_step_seconds"),
        get("schedule_bound_seconds"),
    );
    let phase = summary["phases_seconds"]["relaxation"].as_f64().unwrap();
    let threads = summary["threads"].as_f64().unwrap();
    assert!(core > 0.0 && plastic >= 0.0 && plastic <= core, "{t}");
    assert!(longest > 0.0 && longest <= bound, "{t}");
    assert!(
        bound <= phase,
        "schedule bound {bound} s > relaxation phase {phase} s"
    );
    assert!(
        core <= threads * phase,
        "{core} core-s in {phase} s on {threads} threads"
    );
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let dir = common::scratch("scene-threads");
    let scene = tiny_scene(&dir);
    let mut csvs = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.join(format!("run{threads}"));
        let (ok, stdout, err) = run_scene(&scene, &out, &["--threads", threads]);
        assert!(ok, "{err}");
        assert!(stdout.contains("outputs in"), "{stdout}");
        for f in [
            "stress_strain.csv",
            "stress_strain.png",
            "summary.json",
            "fields.pvd",
        ] {
            assert!(out.join(f).exists(), "{f} missing");
        }
        let summary = summary(&out);
        assert_eq!(summary["status"], "completed");
        assert_eq!(summary["threads"].to_string(), threads);
        assert!(summary["steps"].as_u64().unwrap() > 3);
        // It says which build wrote it and when the run started (RFC 3339, UTC).
        assert_eq!(summary["written_by"], mstz::version::VERSION);
        let started = summary["started_utc"].as_str().unwrap();
        assert!(started.len() >= 20 && started.ends_with('Z'), "{started}");
        relaxation_times_are_consistent(&summary);
        csvs.push(std::fs::read_to_string(out.join("stress_strain.csv")).unwrap());
    }
    assert_eq!(csvs[0], csvs[1], "1 and 2 threads differ");
    // The loop unloaded to zero stress: the last stress is near zero, the peak was positive.
    let last: Vec<f64> = csvs[0]
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap_or(f64::NAN))
        .collect();
    assert!(last[3].abs() < 30.0, "final stress {} MPa", last[3]);
}

#[test]
fn an_inverted_element_stops_the_run_naming_it() {
    let dir = common::scratch("scene-invert");
    let scene = tiny_scene(&dir);
    let out = dir.join("run");
    let (ok, _, err) = run_scene(
        &scene,
        &out,
        &[
            "--set",
            "time.dt=1e-11",
            "--set",
            "loading.rate=2e11",
            "--set",
            "loading.program=[{strain=-0.9}]",
        ],
    );
    assert!(!ok, "an inverted element must fail the run");
    assert!(err.contains("step 1: element"), "{err}");
    assert!(err.contains("inverted"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    // Nothing lost: the summary says how it ended, the CSV holds the steps before.
    let summary = summary(&out);
    assert_eq!(summary["status"], "failed");
    assert!(
        summary["message"]
            .as_str()
            .unwrap()
            .starts_with("step 1: element"),
        "{summary}"
    );
    assert!(out.join("stress_strain.csv").exists());
}

#[test]
fn max_steps_stops_cleanly() {
    let dir = common::scratch("scene-max-steps");
    let scene = tiny_scene(&dir);
    let out = dir.join("run");
    let (ok, _, err) = run_scene(&scene, &out, &["--set", "time.max_steps=2"]);
    assert!(ok, "{err}");
    let summary = summary(&out);
    assert_eq!(summary["status"], "stopped-at-max-steps");
    assert!(
        summary["message"]
            .as_str()
            .unwrap()
            .contains("time.max_steps"),
        "{summary}"
    );
    assert_eq!(summary["steps"], 2);
}

#[test]
fn ablate_compares_variants_with_the_reference() {
    let dir = common::scratch("scene-ablate");
    let scene = tiny_scene(&dir);
    let file = dir.join("ablation.toml");
    std::fs::write(
        &file,
        format!(
            r#"
title = "tiny"
scene = "{}"
set = ["output.fields_at=[]"]
[[variant]]
name = "exact"
role = "reference"
[[variant]]
name = "noise"
role = "noise-floor"
set = ["relaxation.ftol=1e-9"]
[[variant]]
name = "noise2"
role = "noise-floor"
set = ["relaxation.guess=extrapolate"]
[[variant]]
name = "cached"
set = ["cache.enabled=true", "cache.recheck_fraction=0.0"]
"#,
            scene.file_name().unwrap().to_string_lossy()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let (ok, stdout, err) = mstz(&[
        "ablate",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(stdout.contains("| cached |"), "{stdout}");
    for f in ["ablation.csv", "ablation.md", "pareto.png", "curves.png"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let csv = std::fs::read_to_string(out.join("ablation.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 4);
    let by = |name: &str| rows.iter().find(|r| r[0] == name).unwrap().clone();
    let column = |name: &str, c: usize| by(name)[c].parse::<f64>().unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let at = |col: &str| header.iter().position(|h| *h == col).unwrap();
    // Three exact runs, three pairs: the floor is their largest pairwise difference, so at
    // least each noise run's error against the reference, and every exact run is within it.
    assert_eq!(column("cached", at("exact_runs")), 3.0, "{csv}");
    for (error, floor, own) in [
        ("curve_error", "noise_floor", "largest_from_exact"),
        (
            "curve_error_to_peak",
            "noise_floor_to_peak",
            "largest_from_exact_to_peak",
        ),
    ] {
        let largest = column("noise", at(error)).max(column("noise2", at(error)));
        let floor_value = column("cached", at(floor));
        assert!(floor_value >= largest, "{floor}: {csv}");
        for exact in ["exact", "noise", "noise2"] {
            assert!(
                column(exact, at(own)) <= floor_value,
                "{exact} {own}: {csv}"
            );
        }
    }
    assert!(column("cached", at("noise_floor_min")) <= column("cached", at("noise_floor")));
    // The reference against itself has zero error; the cached run served some answers.
    assert_eq!(by("exact")[5].parse::<f64>().unwrap(), 0.0);
    assert!(by("cached")[4].parse::<f64>().unwrap() > 0.0, "{csv}");
    let cached_error: f64 = by("cached")[5].parse().unwrap();
    assert!(cached_error.is_finite() && cached_error < 0.05, "{csv}");
    // The work of the relaxations: the cached run made fewer force evaluations.
    let evals = |name: &str| by(name)[13].parse::<u64>().unwrap();
    assert!(
        evals("exact") > 0 && evals("cached") < evals("exact"),
        "{csv}"
    );
    // Where the time went: the speed-up ceiling is the reference's wall time over the
    // variant's schedule bound, which no run beats (the bound is at most its own wall time).
    for name in ["exact", "cached"] {
        let (speedup, ceiling) = (
            column(name, at("speedup")),
            column(name, at("speedup_ceiling")),
        );
        assert!(column(name, at("schedule_bound_seconds")) > 0.0, "{csv}");
        assert!(
            speedup <= ceiling * 1.001,
            "{name}: {speedup} > {ceiling}\n{csv}"
        );
    }
    let md = std::fs::read_to_string(out.join("ablation.md")).unwrap();
    assert!(md.contains("### Where the relaxation time went"), "{md}");
    assert!(md.contains("### Plastic events and the cache"), "{md}");
    assert!(md.contains("sampled from 3 exact runs"), "{md}");
    // It says how, when and by which build it was made; every variant ran in this one.
    assert!(md.contains("Made with `mstz ablate "), "{md}");
    assert!(
        md.contains("Runs: every variant 20") && md.contains(mstz::version::VERSION),
        "{md}"
    );
    // A mistake in a variant's overrides is named before anything runs.
    std::fs::write(
        &file,
        std::fs::read_to_string(&file)
            .unwrap()
            .replace("cache.enabled", "cache.enable"),
    )
    .unwrap();
    let (ok, _, err) = mstz(&[
        "ablate",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(
        err.contains("variant 'cached'") && err.contains("enable"),
        "{err}"
    );
}

/// (time, nominal strain) of every row of a run's stress_strain.csv.
fn time_strain(out: &Path) -> Vec<(f64, f64)> {
    let csv = std::fs::read_to_string(out.join("stress_strain.csv")).unwrap();
    csv.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<f64> = l.split(',').take(3).map(|v| v.parse().unwrap()).collect();
            (f[1], f[2])
        })
        .collect()
}

/// d(strain)/dt between rows `a` and `b`.
fn rate_between(rows: &[(f64, f64)], a: usize, b: usize) -> f64 {
    (rows[b].1 - rows[a].1) / (rows[b].0 - rows[a].0)
}

#[test]
fn the_last_leg_ends_at_full_speed_and_inner_targets_are_approached_slowly() {
    let dir = common::scratch("scene-last-leg");
    let scene = tiny_scene(&dir);
    let run_program = |name: &str, program: &str| {
        let out = dir.join(name);
        let program = format!("loading.program={program}");
        let (ok, _, err) = run_scene(
            &scene,
            &out,
            &[
                "--set",
                &program,
                "--set",
                "loading.ramp_seconds=1e-10",
                "--set",
                "loading.rate=2e7",
                "--set",
                "output.every=1",
            ],
        );
        assert!(ok, "{err}");
        out
    };
    // One leg: the grips ramp up and keep full speed (rate 2e7 /s) onto the target.
    let one_dir = run_program("one", "[{strain=0.01}]");
    let one = time_strain(&one_dir);
    let n = one.len();
    let last = rate_between(&one, n - 3, n - 1);
    assert!((last - 2e7).abs() < 0.05 * 2e7, "last-leg rate {last:e}");
    // The same target followed by an unloading leg: the grips slow onto it and turn.
    let two_dir = run_program("two", "[{strain=0.01},{strain=0.0}]");
    let two = time_strain(&two_dir);
    let top = (0..two.len())
        .max_by(|&a, &b| two[a].1.total_cmp(&two[b].1))
        .unwrap();
    assert!((two[top].1 - 0.01).abs() < 2e-4, "turned at {}", two[top].1);
    let at_turn = rate_between(&two, top - 1, top);
    assert!(at_turn.abs() < 0.3 * 2e7, "rate at the turn {at_turn:e}");
    // Up to the slowing down the two runs are the same experiment (every column).
    let head = |dir: &Path| -> Vec<String> {
        let csv = std::fs::read_to_string(dir.join("stress_strain.csv")).unwrap();
        csv.lines().take(6).map(str::to_string).collect()
    };
    assert_eq!(head(&one_dir), head(&two_dir));
}

/// A run says what it will hold in memory, and one that would not fit in the memory
/// available (here `MSTZ_MEMORY_GB`, a batch job's allocation) is refused before it starts,
/// unless `--allow-memory`.
#[test]
fn a_run_too_big_for_the_memory_available_is_refused_unless_allowed() {
    let dir = common::scratch("scene-memory");
    let scene = tiny_scene(&dir);
    let run = |out: &str, memory: &str, extra: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_mstz"))
            .args(["run", scene.to_str().unwrap(), "--quiet", "--out"])
            .arg(dir.join(out))
            .args(["--set", "time.max_steps=2"])
            .args(extra)
            .env("MSTZ_MEMORY_GB", memory)
            .output()
            .unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    // 100 kB: less than the 12 points' states (about 14 kB each)
    let (ok, err) = run("refused", "1e-4", &[]);
    assert!(!ok, "{err}");
    assert!(
        err.contains("memory estimate: 0.00 GiB (12 points")
            && err.contains("MSTZ_MEMORY_GB")
            && err.contains("--allow-memory"),
        "{err}"
    );
    assert_eq!(summary(&dir.join("refused"))["stage"], "memory");
    let (ok, err) = run("allowed", "1e-4", &["--allow-memory"]);
    assert!(ok, "{err}");
    // A limit that does not parse, or is not > 0, is refused by name and value, never read
    // as "no limit": a batch job's allocation is not lost without a word.
    for (k, bad) in ["0.001G", "-1", "abc", "nan", "", "0"].iter().enumerate() {
        let (ok, err) = run(&format!("bad-{k}"), bad, &[]);
        assert!(!ok, "MSTZ_MEMORY_GB='{bad}' was accepted: {err}");
        assert!(
            err.contains(&format!(
                "MSTZ_MEMORY_GB = '{bad}' is not a number of GiB > 0"
            )),
            "{err}"
        );
    }
    let (ok, err) = run("unlimited", "inf", &[]);
    assert!(ok, "MSTZ_MEMORY_GB=inf means no limit: {err}");
}

/// `relaxation.factor_memory_mb` holds the kept `newton` factors within its budget at every
/// step, the first included: points the budget has no room for keep no new factor; the run
/// stays the same on any number of threads and close to the unlimited one (a point without
/// a factor makes one afresh, and the relaxation converges to the same tolerance).
#[test]
fn the_newton_factor_budget_drops_and_rebuilds_factors_deterministically() {
    let dir = common::scratch("scene-factor-budget");
    let scene = tiny_scene(&dir);
    let newton = ["--set", "relaxation.minimiser=\"newton\""];
    let run = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        let mut args = newton.to_vec();
        args.extend_from_slice(extra);
        let (ok, _, err) = run_scene(&scene, &out, &args);
        assert!(ok, "{name}: {err}");
        out
    };
    let unlimited = run("unlimited", &["--set", "relaxation.factor_memory_mb=inf"]);
    // about 1.1 MB a factor: room for two of the twelve points'
    let budget = ["--set", "relaxation.factor_memory_mb=2.5"];
    let one = run("budget-1", &[&budget[..], &["--threads", "1"]].concat());
    let two = run("budget-2", &[&budget[..], &["--threads", "2"]].concat());
    let (s, u) = (summary(&one), summary(&unlimited));
    assert_eq!(u["factors"]["dropped"], 0, "{u}");
    assert_eq!(u["factors"]["kept"], 12, "{u}");
    assert!(s["factors"]["kept"].as_u64().unwrap() <= 2, "{s}");
    // ten points without room, in each of the two steps
    assert!(s["factors"]["not_kept"].as_u64().unwrap() >= 20, "{s}");
    assert_eq!(u["factors"]["not_kept"], 0, "{u}");
    assert!(
        s["factorisations"].as_u64() > u["factorisations"].as_u64(),
        "a dropped factor is made again"
    );
    assert!(s["peak_rss_mb"].as_f64().unwrap() > 1.0, "{s}");
    let csv = |d: &Path| std::fs::read_to_string(d.join("stress_strain.csv")).unwrap();
    assert_eq!(
        csv(&one),
        csv(&two),
        "1 and 2 threads differ under the budget"
    );
    let c = mstz::analysis::compare::compare(&unlimited, &one, mstz::analysis::compare::Until::End)
        .unwrap();
    assert!(
        c.curve_error < 2e-2,
        "curve error {} against the unlimited run",
        c.curve_error
    );
}

/// `summary.json`'s `exact_costs`: every exact relaxation counted once, by why it was made and
/// whether it found a plastic event, adding up to the run's totals. With `newton` a served
/// point keeps its neighbour list (under the factor budget), so its next relaxation builds
/// none; without the budget (`lbfgs`) a served point drops it and builds it again.
#[test]
fn exact_answers_are_accounted_by_reason_and_served_points_keep_their_lists() {
    let dir = common::scratch("scene-exact-costs");
    let scene = tiny_scene(&dir);
    let cached = [
        "--set",
        "cache.enabled=true",
        "--set",
        "cache.tolerance=0.05",
        "--set",
        "cache.recheck_fraction=0.05",
    ];
    let run = |name: &str, minimiser: &str, cache: bool| {
        let out = dir.join(name);
        let set = format!("relaxation.minimiser=\"{minimiser}\"");
        let mut args = vec!["--set", set.as_str()];
        if cache {
            args.extend_from_slice(&cached);
        }
        let (ok, _, err) = run_scene(&scene, &out, &args);
        assert!(ok, "{name}: {err}");
        summary(&out)
    };
    let total = |s: &serde_json::Value, key: &str| -> u64 {
        let rows = s["exact_costs"].as_object().expect("a table of rows");
        rows.values().map(|r| r[key].as_u64().unwrap()).sum()
    };
    let row = |s: &serde_json::Value, key: &str, field: &str| -> u64 {
        s["exact_costs"][key][field].as_u64().unwrap_or(0)
    };
    for (name, minimiser, cache) in [
        ("exact", "newton", false),
        ("newton", "newton", true),
        ("lbfgs", "lbfgs", true),
    ] {
        let s = run(name, minimiser, cache);
        assert_eq!(total(&s, "count"), s["exact_relaxations"], "{name}: {s}");
        assert_eq!(
            total(&s, "force_evaluations"),
            s["force_evaluations"],
            "{name}"
        );
        assert_eq!(total(&s, "factorisations"), s["factorisations"], "{name}");
        // memory by kind: one sample a step; newton keeps factors, L-BFGS none; the cache is
        // counted where there is one; the kinds counted fit inside the resident memory
        let m = &s["memory"];
        let mib = |k: &str, f: &str| m[k][f].as_f64().unwrap();
        assert_eq!(m["samples"], s["steps"], "{name}: {m}");
        assert!(mib("largest", "resident_mib") > 1.0, "{name}: {m}");
        assert_eq!(
            mib("most", "factors_mib") > 0.0,
            minimiser == "newton",
            "{name}: {m}"
        );
        assert_eq!(mib("most", "cache_mib") > 0.0, cache, "{name}: {m}");
        assert!(mib("largest", "points_mib") > 0.0, "{name}: {m}");
        assert!(mib("largest", "rest_mib") > 0.0, "{name}: {m}");
        assert!(
            mib("largest", "resident_mib") <= s["peak_rss_mb"].as_f64().unwrap() + 1.0,
            "{name}: a sample above the peak: {s}"
        );
        let rows = s["exact_costs"].as_object().unwrap();
        match cache {
            false => assert!(rows.keys().all(|k| k.starts_with("exact/")), "{rows:?}"),
            true => {
                // every point's first answer: no entry yet, one list built each
                assert_eq!(row(&s, "no_entry/no_event", "count"), 12, "{name}");
                assert_eq!(row(&s, "no_entry/no_event", "list_builds"), 12, "{name}");
                let after_gaps: u64 = ["outside_radius", "error_estimate", "recheck"]
                    .iter()
                    .map(|r| row(&s, &format!("{r}/no_event"), "count"))
                    .sum();
                let builds: u64 = ["outside_radius", "error_estimate", "recheck"]
                    .iter()
                    .map(|r| row(&s, &format!("{r}/no_event"), "list_builds"))
                    .sum();
                assert!(
                    after_gaps >= 10,
                    "{name}: too few relaxations after a gap: {s}"
                );
                if minimiser == "newton" {
                    assert!(
                        builds * 10 <= after_gaps,
                        "{name}: {builds} of {after_gaps}"
                    );
                    assert!(total(&s, "solves") > 0, "{name}");
                } else {
                    // (those relaxed at the step before kept their list: not every one builds)
                    assert!(builds >= 1, "{name}: {builds} of {after_gaps}");
                    assert_eq!(total(&s, "solves"), 0, "{name}");
                }
            }
        }
    }
}

/// A seed takes every u64: in the file, and through `--set`, where one beyond TOML's
/// integers (2⁶³ − 1) arrives as digits; anything else is named as no seed.
#[test]
fn every_u64_is_a_seed_and_nothing_else_is() {
    let with_seed = BASE.replace(
        "orientation = \"random\"",
        "orientation = \"random\"\nseed = 18446744073709551615",
    );
    let s = Scene::parse(&with_seed, Path::new("scene.toml"), &[]).unwrap();
    assert_eq!(s.cells.seed, u64::MAX);
    let set = ["cells.seed=18446744073709551615".to_string()];
    let s = Scene::parse(&BASE, Path::new("scene.toml"), &set).unwrap();
    assert_eq!(s.cells.seed, u64::MAX);
    for bad in ["-1", "1.5", "18446744073709551616", "abc"] {
        let e = parse_err(&BASE, &[&format!("cells.seed={bad}")]);
        assert!(e.contains("is not a seed") && e.contains(bad), "{bad}: {e}");
    }
}
