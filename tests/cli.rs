//! The `mstz` binary as a user runs it: outputs, and clear errors for bad input.

mod common;

use std::path::Path;

use common::mstz;

const GLASS: &str = "tests/data/ka250_glass.data";

#[test]
fn point_prints_the_documented_json() {
    let (ok, out, err) = mstz(&["point", "--cell", GLASS, "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["natoms"], 250);
    assert_eq!(v["stress"].as_array().unwrap().len(), 6);
    assert!(v["energy_per_atom"].as_f64().unwrap() < -6.0);
    assert!(v["max_force"].as_f64().unwrap() < 1e-9);
    assert!(v.get("force_evals").is_none());

    let (ok, out, err) = mstz(&[
        "point",
        "--cell",
        GLASS,
        "--json",
        "--deform",
        "1,0,0.01,0,1,0,0,0,1",
        "--relax",
        "--minimizer",
        "fire",
        "--ftol",
        "1e-9",
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert!(v["force_evals"].as_u64().unwrap() > 0);
    assert!(v["max_force"].as_f64().unwrap() <= 1e-9);
    // simple shear xz gives a positive xz stress (Voigt index 4)
    assert!(v["stress"][4].as_f64().unwrap() > 0.05);
}

#[test]
fn bad_inputs_fail_cleanly_naming_file_and_line() {
    let dir = common::scratch("cli-bad");
    let good = std::fs::read_to_string(GLASS).unwrap();
    let lines: Vec<&str> = good.lines().collect();
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "truncated.data",
            lines[..40].join("\n"),
            "Atoms section has",
        ),
        (
            "badtype.data",
            good.replacen("\n1 1 ", "\n1 7 ", 1),
            "unknown atom type 7",
        ),
        (
            "count.data",
            good.replacen("250 atoms", "251 atoms", 1),
            "header says 251",
        ),
        (
            "volume.data",
            good.replacen("0 5.916258139895241e0 xlo xhi", "0 0 xlo xhi", 1),
            "zero or negative box length",
        ),
        ("garbage.data", "title\n\nfoo bar baz\n".to_string(), ":3:"),
        (
            "number.data",
            good.replacen("\n3 1 ", "\n3 1 nan", 1),
            "not",
        ),
    ];
    for (name, text, needle) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let (ok, _, err) = mstz(&["point", "--cell", path.to_str().unwrap(), "--json"]);
        assert!(!ok, "{name} was accepted");
        assert!(
            err.contains(name),
            "{name}: message does not name the file: {err}"
        );
        assert!(
            err.contains(needle),
            "{name}: expected '{needle}' in: {err}"
        );
        assert!(!err.contains("panicked"), "{name}: panic: {err}");
    }
    // inverted deformation
    let (ok, _, err) = mstz(&["point", "--cell", GLASS, "--deform", "1,0,0,0,1,0,0,0,-1"]);
    assert!(!ok && err.contains("det F"), "{err}");
    // corrupt library
    let lib = dir.join("bad.mstzlib");
    std::fs::write(&lib, b"MSTZLIB\0\x01\0\0\0garbage").unwrap();
    let (ok, _, err) = mstz(&["library", "list", "--library", lib.to_str().unwrap()]);
    assert!(!ok && err.contains("bad.mstzlib"), "{err}");
    // missing file
    let (ok, _, err) = mstz(&["point", "--cell", "no/such/file.data"]);
    assert!(!ok && err.contains("no/such/file.data"), "{err}");
}

#[test]
fn export_then_read_gives_the_same_cell() {
    let dir = common::scratch("cli-export");
    let lib = dir.join("lib.mstzlib");
    let (ok, _, err) = mstz(&[
        "library",
        "build",
        "--cells",
        "1",
        "--quench-rate",
        "0.5",
        "--out",
        lib.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let (ok, listing, err) = mstz(&[
        "library",
        "list",
        "--library",
        lib.to_str().unwrap(),
        "--json",
    ]);
    assert!(ok, "{err}");
    let listing: serde_json::Value = serde_json::from_str(listing.trim()).unwrap();
    let data = dir.join("cell0.data");
    let (ok, _, err) = mstz(&[
        "library",
        "export",
        "--id",
        "0",
        "--library",
        lib.to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let from_lib = mstz(&[
        "point",
        "--cell",
        "library:0",
        "--library",
        lib.to_str().unwrap(),
        "--json",
    ]);
    let from_file = mstz(&["point", "--cell", data.to_str().unwrap(), "--json"]);
    let a: serde_json::Value = serde_json::from_str(from_lib.1.trim()).unwrap();
    let b: serde_json::Value = serde_json::from_str(from_file.1.trim()).unwrap();
    let ea = a["energy_per_atom"].as_f64().unwrap();
    assert!((ea - b["energy_per_atom"].as_f64().unwrap()).abs() < 1e-12);
    assert!((ea - listing["cells"][0]["energy_per_atom"].as_f64().unwrap()).abs() < 1e-12);
    // library id out of range
    let (ok, _, err) = mstz(&[
        "point",
        "--cell",
        "library:5",
        "--library",
        lib.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("no cell 5"), "{err}");
}

#[test]
fn mixture_from_a_config_file_and_aqs_csv() {
    let dir = common::scratch("cli-mixture");
    let toml = dir.join("mix.toml");
    // the Kob–Andersen values written out: must reproduce the preset exactly
    std::fs::write(
        &toml,
        "name = \"ka-file\"\neps_aa = 1.0\neps_ab = 1.5\neps_bb = 0.5\nsigma_aa = 1.0\nsigma_ab = 0.8\nsigma_bb = 0.88\n",
    )
    .unwrap();
    let (ok, a, err) = mstz(&[
        "point",
        "--cell",
        GLASS,
        "--json",
        "--mixture",
        toml.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let (_, b, _) = mstz(&["point", "--cell", GLASS, "--json"]);
    assert_eq!(a, b);
    let (ok, c, _) = mstz(&[
        "point",
        "--cell",
        GLASS,
        "--json",
        "--mixture",
        "paper-literal",
    ]);
    assert!(ok);
    assert_ne!(a, c);
    // a mistyped key is named
    std::fs::write(&toml, "eps_aa = 1.0\nepsilon_ab = 1.5\n").unwrap();
    let (ok, _, err) = mstz(&[
        "point",
        "--cell",
        GLASS,
        "--mixture",
        toml.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("epsilon_ab") && err.contains("mix.toml"),
        "{err}"
    );

    let csv = dir.join("aqs.csv");
    let (ok, _, err) = mstz(&[
        "aqs",
        "--cell",
        GLASS,
        "--path",
        "cyclic-xz",
        "--max",
        "0.003",
        "--step",
        "1e-3",
        "--out",
        csv.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "step,strain,energy_per_atom,sxx,syy,szz,syz,sxz,sxy,force_evals,plastic_event,\
         dissipation_per_atom,displacement_event,dissipation_event,stress_drop_event"
    );
    let strains: Vec<f64> = lines
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    let expect = [
        0.0, 1e-3, 2e-3, 3e-3, 2e-3, 1e-3, 0.0, -1e-3, -2e-3, -3e-3, -2e-3, -1e-3, 0.0,
    ];
    assert_eq!(strains.len(), expect.len(), "{strains:?}");
    for (s, e) in strains.iter().zip(expect) {
        assert!((s - e).abs() < 1e-12, "{strains:?}");
    }
}

/// `aqs` and `point --relax` default to `newton`: the same minima as L-BFGS (stresses to
/// 1e-8 along a short shear path) with fewer force evaluations; `--minimiser` and its alias
/// `--minimizer` are both accepted.
#[test]
fn relaxing_commands_default_to_newton_and_reach_lbfgs_minima() {
    let dir = common::scratch("cli-newton");
    let run = |extra: &[&str]| {
        let csv = dir.join(format!("aqs{}.csv", extra.len()));
        let mut args = vec![
            "aqs", "--cell", GLASS, "--path", "shear-xz", "--max", "0.02", "--step", "2e-3",
            "--out",
        ];
        args.push(csv.to_str().unwrap());
        args.extend_from_slice(extra);
        let (ok, _, err) = mstz(&args);
        assert!(ok, "{err}");
        let text = std::fs::read_to_string(&csv).unwrap();
        let rows: Vec<Vec<f64>> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        (rows, text)
    };
    let (default, default_text) = run(&[]);
    let (lbfgs, _) = run(&["--minimiser", "lbfgs"]);
    let (_, newton_text) = run(&["--minimizer", "newton"]);
    assert_eq!(default_text, newton_text, "the default is not newton");
    assert_eq!(default.len(), lbfgs.len());
    for (a, b) in default.iter().zip(&lbfgs) {
        for c in 3..9 {
            assert!(
                (a[c] - b[c]).abs() < 1e-8,
                "step {}: {} vs {}",
                a[0],
                a[c],
                b[c]
            );
        }
    }
    let evals = |rows: &[Vec<f64>]| rows.iter().map(|r| r[9]).sum::<f64>();
    assert!(evals(&default) < 0.5 * evals(&lbfgs));

    let point = |extra: &[&str]| {
        let mut args = vec!["point", "--cell", GLASS, "--json", "--relax"];
        args.extend_from_slice(&["--deform", "1,0,0.01,0,1,0,0,0,1"]);
        args.extend_from_slice(extra);
        let (ok, out, err) = mstz(&args);
        assert!(ok, "{err}");
        serde_json::from_str::<serde_json::Value>(out.trim()).unwrap()
    };
    let (a, b) = (point(&[]), point(&["--minimiser", "lbfgs"]));
    assert!(a["force_evals"].as_u64().unwrap() < b["force_evals"].as_u64().unwrap());
    assert!((a["stress"][4].as_f64().unwrap() - b["stress"][4].as_f64().unwrap()).abs() < 1e-8);
}

/// Help texts: every minimiser listed, defaults as written, the default job described.
#[test]
fn help_texts_list_choices_and_defaults_as_written() {
    let (ok, out, _) = mstz(&["--help"]);
    assert!(ok);
    assert!(out.contains("With no command"), "{out}");
    for cmd in ["aqs", "point"] {
        let (ok, out, _) = mstz(&[cmd, "--help"]);
        assert!(ok);
        for name in ["newton", "lbfgs", "cg", "fire"] {
            assert!(out.contains(name), "{cmd} --help lacks {name}:\n{out}");
        }
        assert!(out.contains("[default: newton]"), "{out}");
        assert!(out.contains("[default: 1e-10]"), "{out}");
        assert!(!out.contains("0.0000000001"), "{out}");
    }
    let (ok, out, _) = mstz(&["library", "import", "--help"]);
    assert!(ok && out.contains("--relax-to-zero-stress"), "{out}");
}

/// `mesh info` states the unit it assumes, and `--scale` changes it; a bad `--set` key is
/// named with the override that holds it.
#[test]
fn mesh_units_and_override_errors_are_stated() {
    let mesh = "configs/meshes/notched-bar-coarse.msh";
    let (ok, out, err) = mstz(&["mesh", "info", mesh]);
    assert!(ok, "{err}");
    assert!(
        out.contains("one mesh unit = 1e0 m") && out.contains("3.0000e0 x"),
        "{out}"
    );
    let (ok, out, err) = mstz(&["mesh", "info", mesh, "--scale", "1e-3"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("one mesh unit = 1e-3 m") && out.contains("3.0000e-3 x"),
        "{out}"
    );
    assert!(out.contains("2.7600e-10 m³"), "{out}");

    let dir = common::scratch("cli-set");
    let (ok, _, err) = mstz(&[
        "run",
        "configs/cube-shear.toml",
        "--out",
        dir.to_str().unwrap(),
        "--set",
        "loading.rate=1e8",
        "--set",
        "output.fieldz_at=[0.01]",
        "--set",
        "time.safety=0.5",
    ]);
    assert!(!ok);
    assert!(
        err.contains("--set output.fieldz_at=[0.01]") && err.contains("fieldz_at"),
        "{err}"
    );
    assert!(!err.contains("(in ["), "{err}");
}

/// `mstz analyse compare` and `mstz analyse summary` read runs typed: a run compared with
/// itself has no error, one at another rate has one, and a summary key comes back bare.
#[test]
fn analyse_compare_measures_two_runs_and_summary_reads_one() {
    let dir = common::scratch("analyse-compare");
    let lib = common::save_library(&common::reference_library(), &dir);
    let scene = common::small_box_scene(&dir, &lib, 0.02, 12);
    let run = |name: &str, sets: &[&str]| {
        let out = dir.join(name);
        let mut args = vec![
            "run",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        for s in sets {
            args.extend(["--set", s]);
        }
        args.push("--quiet");
        let (ok, _, err) = common::mstz(&args);
        assert!(ok, "{err}");
        out
    };
    let a = run("a", &[]);
    let b = run("b", &["loading.rate=4e8"]);
    let compare = |x: &Path, y: &Path, extra: &[&str]| -> serde_json::Value {
        let mut args = vec![
            "analyse",
            "compare",
            x.to_str().unwrap(),
            y.to_str().unwrap(),
        ];
        args.extend(extra);
        args.push("--json");
        let (ok, out, err) = common::mstz(&args);
        assert!(ok, "{err}");
        serde_json::from_str(&out).unwrap()
    };
    let same = compare(&a, &a, &[]);
    assert_eq!(same["curve_error"], 0.0, "{same}");
    assert_eq!(same["field_error"], 0.0, "{same}");
    let status = same["reference"]["status"].as_str().unwrap().to_string();
    assert!(
        ["completed", "stopped-at-max-steps"].contains(&status.as_str()),
        "{same}"
    );
    let other = compare(&a, &b, &[]);
    let e = other["curve_error"].as_f64().unwrap();
    assert!(e > 1e-3, "a run at twice the rate differs: {other}");
    // up to a strain the reference reaches early, the error covers less of the runs
    let half = format!(
        "{}",
        0.5 * same["reference"]["final_nominal_strain"].as_f64().unwrap()
    );
    let early = compare(&a, &a, &["--until-strain", &half]);
    let until = |v: &serde_json::Value| v["until_time_s"].as_f64().unwrap();
    assert!(until(&early) < until(&same), "{early}");
    let peak = compare(&a, &b, &["--until-peak"]);
    assert!(peak["curve_error"].as_f64().unwrap() <= e, "{peak}");
    let (ok, text, err) = common::mstz(&[
        "analyse",
        "compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(
        text.contains("curve error") && text.contains("| wall time (s) |"),
        "{text}"
    );

    let get = |key: &str| common::mstz(&["analyse", "summary", a.to_str().unwrap(), "--get", key]);
    assert_eq!(get("status").1.trim(), status);
    assert_eq!(
        get("steps").1.trim(),
        same["reference"]["steps"].to_string()
    );
    let (ok, _, err) = get("cache.hit_rate");
    assert!(!ok && err.contains("no key 'cache.hit_rate'"), "{err}");
    // a folder without a run is refused, naming the file
    let (ok, _, err) = common::mstz(&[
        "analyse",
        "compare",
        a.to_str().unwrap(),
        dir.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("summary.json"), "{err}");
}

/// A thread count that would exhaust the process table is refused before anything starts.
#[test]
fn an_absurd_thread_count_is_refused() {
    let (ok, _, err) = mstz(&[
        "run",
        "configs/default.toml",
        "--threads",
        "100000",
        "--out",
        "target/test-scratch/threads",
    ]);
    assert!(!ok && err.contains("--threads 100000: at most"), "{err}");
    let (ok, _, err) = mstz(&[
        "run",
        "configs/default.toml",
        "--threads",
        "0",
        "--out",
        "target/test-scratch/threads",
    ]);
    assert!(!ok && err.contains("--threads must be >= 1"), "{err}");
}

/// No command overwrites one of its own inputs: an output path that is an input (by another
/// spelling or a hard link too) is refused before anything is written, and the input is left
/// as it was. `point` and `aqs` refuse what `run` refuses.
#[test]
fn an_output_that_is_an_input_is_refused_and_the_input_kept() {
    let dir = common::scratch("cli-input-as-output");
    let data = dir.join("glass.data");
    std::fs::copy(GLASS, &data).unwrap();
    let before = std::fs::read(&data).unwrap();
    let link = dir.join("linked.data");
    std::fs::hard_link(&data, &link).unwrap();
    let other = dir.join("sub/../glass.data");
    std::fs::create_dir_all(dir.join("sub")).unwrap();
    let p = |x: &Path| x.to_str().unwrap().to_string();
    for out in [&data, &link, &other] {
        let (ok, _, err) = mstz(&["library", "import", &p(&data), "--out", &p(out)]);
        assert!(!ok, "import over its input was accepted");
        assert!(
            err.contains("is also an input") && err.contains("glass.data"),
            "{err}"
        );
        assert_eq!(
            std::fs::read(&data).unwrap(),
            before,
            "the input was changed"
        );
    }
    // one of several inputs
    let (ok, _, err) = mstz(&["library", "import", GLASS, &p(&data), "--out", &p(&link)]);
    assert!(!ok && err.contains("is also an input"), "{err}");
    // export over the library it reads, aqs over its cell file
    let lib = common::save_library(&common::reference_library(), &dir);
    let (ok, _, err) = mstz(&[
        "library",
        "export",
        "--id",
        "0",
        "--library",
        &p(&lib),
        "--out",
        &p(&lib),
    ]);
    assert!(!ok && err.contains("is also an input"), "{err}");
    assert!(
        mstz::rs_cell::Library::load(&lib).is_ok(),
        "the library was damaged"
    );
    let (ok, _, err) = mstz(&[
        "aqs",
        "--cell",
        &p(&data),
        "--path",
        "shear-xz",
        "--max",
        "0.01",
        "--step",
        "0.005",
        "--out",
        &p(&data),
    ]);
    assert!(!ok && err.contains("is also an input"), "{err}");
    assert_eq!(std::fs::read(&data).unwrap(), before);
    // a step larger than the whole program, a crushed cell
    let csv = dir.join("aqs.csv");
    let (ok, _, err) = mstz(&[
        "aqs",
        "--cell",
        GLASS,
        "--path",
        "shear-xz",
        "--max",
        "0.1",
        "--step",
        "0.5",
        "--out",
        &p(&csv),
    ]);
    assert!(
        !ok && err.contains("--step") && err.contains("no step"),
        "{err}"
    );
    assert!(!csv.exists());
    let (ok, _, err) = mstz(&[
        "point",
        "--cell",
        GLASS,
        "--relax",
        "--deform",
        "0.1,0,0,0,0.1,0,0,0,0.1",
    ]);
    assert!(
        !ok && err.contains("det F = 1.0") && err.contains("below 0.2"),
        "{err}"
    );
}

/// `analyse curve` and `analyse compare` refuse a damaged stress_strain.csv, naming the file
/// and line: a NaN or a number beyond f64 (read as infinite), time going backwards, fewer
/// than two rows. None of them reports a table or a curve error with exit 0.
#[test]
fn analysis_refuses_damaged_curves_by_file_and_line() {
    let dir = common::scratch("analyse-damaged");
    let lib = common::save_library(&common::reference_library(), &dir);
    let scene = common::small_box_scene(&dir, &lib, 0.02, 6);
    let good = dir.join("good");
    let (ok, _, err) = mstz(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        good.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(ok, "{err}");
    let text = std::fs::read_to_string(good.join("stress_strain.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines.len() >= 5, "{text}");
    // a damaged copy of the run: its summary and the CSV made by `damage`
    let damaged = |name: &str, damage: &dyn Fn(&mut Vec<String>)| {
        let d = dir.join(name);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::copy(good.join("summary.json"), d.join("summary.json")).unwrap();
        let mut rows: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
        damage(&mut rows);
        std::fs::write(d.join("stress_strain.csv"), rows.join("\n") + "\n").unwrap();
        d
    };
    let set_column = |rows: &mut Vec<String>, row: usize, col: usize, v: &str| {
        let mut c: Vec<String> = rows[row].split(',').map(str::to_string).collect();
        c[col] = v.to_string();
        rows[row] = c.join(",");
    };
    let cases: Vec<(&str, std::path::PathBuf, &str)> = vec![
        (
            "nan",
            damaged("nan", &|r| set_column(r, 3, 3, "NaN")),
            ":4: column 4 is NaN",
        ),
        (
            "huge",
            damaged("huge", &|r| set_column(r, 2, 3, "1e400")),
            ":3: column 4 is inf",
        ),
        ("order", damaged("order", &|r| r.swap(2, 3)), ":4: time"),
        ("one", damaged("one", &|r| r.truncate(2)), "1 data rows"),
        ("none", damaged("none", &|r| r.truncate(1)), "0 data rows"),
    ];
    for (name, d, says) in &cases {
        let p = d.to_str().unwrap();
        for args in [
            vec!["analyse", "curve", p],
            vec!["analyse", "compare", good.to_str().unwrap(), p],
            vec!["analyse", "compare", p, good.to_str().unwrap()],
        ] {
            let (ok, out, err) = mstz(&args);
            assert!(!ok, "{name}: {args:?} accepted: {out}");
            assert!(
                err.contains("stress_strain.csv") && err.contains(says),
                "{name}: {args:?}: {err}"
            );
        }
    }
    // the undamaged run still reads
    let (ok, _, err) = mstz(&["analyse", "curve", good.to_str().unwrap()]);
    assert!(ok, "{err}");
}

/// A device or a stream given as an input is refused after its first bytes, not read until
/// the memory runs out: /dev/zero as a data file, a scene, a mesh and a library.
#[test]
fn an_endless_input_is_refused_at_its_first_bytes() {
    let dir = common::scratch("cli-dev-zero");
    let out = dir.join("x.mstzlib");
    let o = out.to_str().unwrap();
    let cases: [&[&str]; 5] = [
        &["library", "import", "/dev/zero", "--out", o],
        &["point", "--cell", "/dev/zero"],
        &["run", "/dev/zero"],
        &["mesh", "info", "/dev/zero"],
        &["library", "list", "--library", "/dev/zero"],
    ];
    for args in cases {
        let start = std::time::Instant::now();
        let (ok, _, err) = mstz(args);
        assert!(!ok, "{args:?} accepted /dev/zero");
        assert!(
            err.contains("/dev/zero") && (err.contains("NUL byte") || err.contains("bad magic")),
            "{args:?}: {err}"
        );
        assert!(
            start.elapsed() < std::time::Duration::from_secs(10),
            "{args:?}: slow"
        );
    }
    assert!(!out.exists(), "an output was written");
}

/// The long flags a `--help` text lists (its option lines), less `--help` and `--version`.
fn flags_of(help: &str) -> Vec<String> {
    help.lines()
        .filter(|l| l.trim_start().starts_with('-'))
        .flat_map(|l| l.split_whitespace().take(3))
        .filter(|w| w.starts_with("--"))
        .map(|w| w.trim_end_matches(',').to_string())
        .filter(|w| w != "--help" && w != "--version")
        .collect()
}

/// docs/cli.md describes every flag of every command, in that command's section (the shared
/// potential and minimiser options in theirs): the page is checked against the binary's own
/// help, so neither can drift from the other.
#[test]
fn docs_cli_describes_every_flag_of_every_command() {
    let page = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/cli.md"))
        .expect("docs/cli.md");
    // the page's sections, each from its heading to the next
    let mut sections: Vec<(String, String)> = Vec::new();
    for line in page.lines() {
        if line.starts_with('#') {
            sections.push((line.to_string(), String::new()));
        } else if let Some((_, body)) = sections.last_mut() {
            body.push_str(line);
            body.push('\n');
        }
    }
    let section = |heading: &str| -> String {
        sections
            .iter()
            .filter(|(h, _)| h.contains(heading))
            .map(|(h, b)| format!("{h}\n{b}"))
            .collect()
    };
    let shared = section("Potential options") + &section("Conventions");
    let commands: &[(&[&str], &str)] = &[
        (&["library", "build"], "`library build`"),
        (&["library", "import"], "`library import`"),
        (&["library", "list"], "`library list`"),
        (&["library", "export"], "`library export`"),
        (&["point"], "`mstz point`"),
        (&["aqs"], "`mstz aqs`"),
        (&["run"], "`mstz run`"),
        (&["ablate"], "`mstz ablate`"),
        (&["reproduce"], "`mstz reproduce`"),
        (&["report", "clusters"], "`mstz report clusters`"),
        (&["analyse", "curve"], "`mstz analyse`"),
        (&["analyse", "bands"], "`mstz analyse`"),
        (&["analyse", "compare"], "`mstz analyse`"),
        (&["analyse", "summary"], "`mstz analyse`"),
        (&["analyse", "curves"], "`mstz analyse`"),
        (&["stress-test"], "`mstz stress-test`"),
        (&["mesh", "info"], "`mstz mesh info`"),
        (&["cache", "info"], "`mstz mesh info`"),
    ];
    let mut missing = Vec::new();
    for (args, heading) in commands {
        let text = section(heading);
        assert!(!text.is_empty(), "docs/cli.md has no section {heading}");
        let mut call = args.to_vec();
        call.push("--help");
        let (ok, help, err) = mstz(&call);
        assert!(ok, "mstz {}: {err}", call.join(" "));
        let flags = flags_of(&help);
        assert!(
            !flags.is_empty() || args[0] == "cache",
            "no flags read from {help}"
        );
        for flag in flags {
            if !text.contains(&flag) && !shared.contains(&flag) {
                missing.push(format!("mstz {} {flag}", args.join(" ")));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "flags the binary has and docs/cli.md does not describe:\n{}",
        missing.join("\n")
    );
}

/// README stays a front page: at most 200 lines, with the two set-up commands, and the CI
/// entry point runs the same test command it gives; `mstz --version` names the commit.
#[test]
fn readme_gives_the_two_commands_ci_runs() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let lines = readme.lines().count();
    assert!(lines <= 200, "README.md has {lines} lines");
    for command in ["cargo run --release", "scripts/test.sh"] {
        assert!(
            readme.lines().any(|l| l.starts_with(command)),
            "README.md gives no line starting with `{command}`"
        );
    }
    let ci = std::fs::read_to_string(root.join(".ci/run")).unwrap();
    assert!(ci.contains("scripts/test.sh"), "{ci}");
    let (ok, out, err) = mstz(&["--version"]);
    assert!(ok, "{err}");
    assert_eq!(
        out.trim(),
        format!("mstz {}", mstz::version::VERSION),
        "{out}"
    );
    assert!(!mstz::version::COMMIT.is_empty());
}
