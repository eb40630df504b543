//! Every numerical-stability case ends in its defined outcome (substepping, a retry, or a
//! clear error) and never in a NaN; `mstz stress-test` prints the table.

mod common;

use mstz::stability::{CASES, run_cases};

#[test]
fn every_stress_case_ends_in_its_defined_outcome() {
    let dir = common::scratch("stability");
    let results = run_cases(&common::reference_library(), &dir, "");
    assert_eq!(results.len(), CASES.len());
    let failed: Vec<String> = results
        .iter()
        .filter(|r| !r.passed)
        .map(|r| format!("{}: {}", r.case, r.outcome))
        .collect();
    assert!(failed.is_empty(), "{failed:#?}");
    for r in &results {
        assert!(!r.outcome.to_lowercase().contains("panic"), "{}", r.outcome);
        if let Some(e) = r.worst_error {
            assert!(e.is_finite() && e < 1e-5, "{}: {e}", r.case);
        }
    }
}

#[test]
fn the_command_prints_a_table_and_fails_on_an_unknown_case() {
    let dir = common::scratch("stability-cli");
    let lib = common::save_library(&common::reference_library(), &dir);
    let (ok, out, err) = common::mstz(&[
        "stress-test",
        "--library",
        lib.to_str().unwrap(),
        "--case=nan-",
    ]);
    assert!(ok, "{out}\n{err}");
    assert!(
        out.starts_with("| case |") && out.contains("| nan-state |"),
        "{out}"
    );
    assert_eq!(
        out.lines().filter(|l| l.ends_with("| ok |")).count(),
        2,
        "{out}"
    );
    let (ok, _, err) = common::mstz(&["stress-test", "--case", "no-such-case"]);
    assert!(!ok && err.contains("no such case"), "{err}");
}
