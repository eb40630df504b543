//! Every loop bounded: any scene value within its stated range, at the edges of the ranges
//! where the work is largest, makes `mstz run` finish or refuse within a time bound, and no
//! run that exits 0 has a non-finite number in its output (stdout, `summary.json`,
//! `stress_strain.csv`). Drawn by proptest, two values a case, on a 6-element box.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use proptest::prelude::*;

/// The time a run of at most a few steps of the 6-element box may take, refused or not.
const BOUND: Duration = Duration::from_secs(120);

/// Values at the edges of the stated ranges (docs/scenes.md), where a number drives a count.
const EDGES: &[(&str, &[&str])] = &[
    ("loading.rate", &["1e3", "1e12", "1e20"]),
    ("loading.repeat", &["1", "1000000000"]),
    ("relaxation.max_increment", &["1e-12", "1e-3", "0"]),
    ("relaxation.max_iterations", &["1", "1000000"]),
    ("relaxation.ftol", &["1e-300", "1e3"]),
    (
        "relaxation.minimiser",
        &["\"fire\"", "\"cg\"", "\"lbfgs\"", "\"newton\""],
    ),
    ("relaxation.on_nonconvergence", &["\"accept\"", "\"fail\""]),
    ("time.damping", &["0", "1e30"]),
    ("time.max_steps", &["1", "3"]),
    ("output.every", &["1", "1000000000000"]),
    ("mesh.divisions", &["[1, 1, 1]", "[3, 1, 1]"]),
    ("cells.seed", &["0", "18446744073709551615"]),
    ("cache.enabled", &["true", "false"]),
];

fn non_finite_word(text: &str) -> Option<&str> {
    text.split(|c: char| !(c.is_alphanumeric() || c == '.' || c == '-' || c == '+'))
        .find(|w| {
            let w = w.trim_start_matches(['-', '+']).to_ascii_lowercase();
            w == "nan" || w == "inf" || w == "infinity"
        })
}

/// Runs the box scene with `sets`; panics on a hang, a panic, or a non-finite success.
fn run_within_bound(sets: &[String]) {
    let dir = common::scratch("bounds");
    let lib = common::save_library(&common::reference_library(), &dir);
    let scene = common::small_box_scene(&dir, &lib, 0.004, 3);
    let out = dir.join("run");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_mstz"));
    cmd.args(["run", scene.to_str().unwrap(), "--out"])
        .arg(&out)
        .args(["--quiet", "--threads", "1", "--set", "time.max_steps=3"]);
    for s in sets {
        cmd.args(["--set", s]);
    }
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > BOUND {
            let _ = child.kill();
            panic!("{sets:?}: still running after {BOUND:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let output = child.wait_with_output().unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr),
    );
    assert!(!stderr.contains("panicked"), "{sets:?}: {stderr}");
    if output.status.success() {
        let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
        let curve = std::fs::read_to_string(out.join("stress_strain.csv")).unwrap();
        for (name, text) in [
            ("stdout", &*stdout),
            ("summary.json", &summary),
            ("csv", &curve),
        ] {
            assert!(
                non_finite_word(text).is_none(),
                "{sets:?}: exit 0 with a non-finite number in {name}:\n{text}"
            );
        }
    } else {
        assert!(
            stderr.contains("error:"),
            "{sets:?}: a failure without a message: {stderr}"
        );
    }
    let _ = std::fs::remove_dir_all(Path::new(&dir));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn any_value_in_range_finishes_or_is_refused_within_a_bound(
        a in 0..EDGES.len(), i in 0usize..8, b in 0..EDGES.len(), j in 0usize..8,
    ) {
        let pick = |k: usize, v: usize| format!("{}={}", EDGES[k].0, EDGES[k].1[v % EDGES[k].1.len()]);
        run_within_bound(&[pick(a, i), pick(b, j)]);
    }
}

#[test]
fn the_words_for_non_finite_numbers_are_found() {
    assert_eq!(non_finite_word("a,NaN,3"), Some("NaN"));
    assert_eq!(non_finite_word("stress -inf MPa"), Some("-inf"));
    assert_eq!(non_finite_word("\"x\": 1e-3, \"finite\": true"), None);
    assert_eq!(non_finite_word("information"), None);
}
