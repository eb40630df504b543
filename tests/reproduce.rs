//! Reproductions as a user runs them: a tiny manifest is run and its page written from the
//! run folders, kept runs are not remade, `--only` keeps the other sections, and mistakes in
//! a manifest are named before anything runs.

mod common;

use std::path::{Path, PathBuf};

use mstz::reproduce::Manifest;

use common::mstz;

/// A scratch folder with a 6-tetrahedron scene on the reference glass and a manifest of three
/// runs of it in two examples; returns (folder, manifest).
fn tiny(name: &str) -> (PathBuf, PathBuf) {
    let dir = common::scratch(name);
    let lib = common::save_library(&common::reference_library(), &dir);
    let scene = common::small_box_scene(&dir, &lib, 0.03, 100_000);
    assert!(scene.ends_with("scene.toml"));
    // An ablation of the same runs: b the reference, a-slow (the same loading) a noise floor.
    std::fs::write(
        dir.join("ablation.toml"),
        "scene = \"scene.toml\"\n[[variant]]\nname = \"b\"\nrole = \"reference\"\n\
         [[variant]]\nname = \"a-slow\"\nrole = \"noise-floor\"\n[[variant]]\nname = \"a-fast\"\n",
    )
    .unwrap();
    let manifest = dir.join("tiny.toml");
    std::fs::write(&manifest, manifest_text(&dir)).unwrap();
    (dir, manifest)
}

fn manifest_text(dir: &Path) -> String {
    format!(
        r#"
title = "Tiny"
page = "page/tiny.md"
figures = "fig"
default_mode = "quick"
header = "Made on {{cores}} cores."

[mode.quick]
runs = "{runs}"
sets.short = ["output.fields_at=[]"]

[[run]]
name = "a-slow"
example = "A"
scene = "scene.toml"
use = ["short"]
set = ["loading.rate=2e8"]

[[run]]
name = "a-fast"
example = "A"
scene = "scene.toml"
use = ["short"]
set = ["loading.rate=4e8"]

[[run]]
name = "b"
example = "B"
scene = "scene.toml"
use = ["short"]

[[section]]
title = "Example A"
example = "A"
[[section.block]]
kind = "text"
text = "Two rates; the override group is `{{sets short}}`."
[[section.block]]
kind = "curves"
file = "a.png"
title = "two rates"
runs = ["a-slow", "a-fast"]
[[section.block]]
kind = "legs"
runs = ["a-slow", "a-fast"]
caption = "{{label}} at {{set loading.rate}} /s: {{summary steps:,}} steps, {{summary elements}} elements"

[[section]]
title = "Example B"
example = "B"
[[section.block]]
kind = "legs"
runs = ["b"]
caption = "{{name}}:"

[[section]]
title = "Headline"
example = "A"
[[section.block]]
kind = "headline"
runs = ["a-slow"]
marks = [0.01, "peak"]
ablation = {{ file = "ablation.toml", runs = "{runs}", variant = "a-fast" }}
[[section.block.exact]]
run = "a-slow"
exact = "b"
floor = "a-fast"
title = "tiny box"
cost = "seconds"
figure = "exact.png"

[[section]]
title = "Run times ({{runs}})"
[[section.block]]
kind = "run-times"
"#,
        runs = dir.join("runs").display()
    )
}

#[test]
fn a_tiny_reproduction_runs_and_writes_its_page() {
    let (dir, manifest) = tiny("reproduce-page");
    let m = manifest.to_str().unwrap();
    let (ok, out, err) = mstz(&["reproduce", m, "--threads", "1"]);
    assert!(ok, "{err}");
    let page = dir.join("page/tiny.md");
    assert!(out.trim().ends_with(&page.display().to_string()), "{out}");
    let text = std::fs::read_to_string(&page).unwrap();
    for want in [
        "# Tiny",
        "Made on ",
        "## Example A",
        "`--set output.fields_at=[]`",
        "![two rates](fig/a.png)",
        "a-fast at 4e8 /s:",
        "| leg | kind |",
        "## Example B",
        "b:",
    ] {
        assert!(text.contains(want), "page lacks {want:?}:\n{text}");
    }
    assert!(dir.join("page/fig/a.png").is_file());
    // The page's counts are the summaries'; the faster loading takes fewer steps.
    let steps = |run: &str| {
        let s = mstz::output::summary::Summary::read(&dir.join("runs").join(run)).unwrap();
        assert!(s.completed(), "{run}: {:?}", s.status);
        s.steps
    };
    let (slow, fast) = (steps("a-slow"), steps("a-fast"));
    assert!(slow > fast && fast > 1, "{slow} {fast}");
    for want in [
        format!(
            "a-slow at 2e8 /s: {} steps, 6 elements",
            common_thousands(slow)
        ),
        format!("| A | a-slow | 6 | {} |", common_thousands(slow)),
        format!("| A | a-fast | 6 | {} |", common_thousands(fast)),
    ] {
        assert!(text.contains(&want), "page lacks {want:?}:\n{text}");
    }

    // The headline: b is a-slow's loading again, so their curves agree exactly; a-fast's
    // error against b is `mstz analyse compare`'s, to the digit.
    let b = dir.join("runs/b");
    let fast = dir.join("runs/a-fast");
    let c =
        mstz::analysis::compare::compare(&b, &fast, mstz::analysis::compare::Until::Peak).unwrap();
    assert!(c.curve_error > 1e-3, "{}", c.curve_error);
    for want in [
        "| a-slow | 6 | 1,500 |".to_string(),
        "### The tiny box: cached against exact".into(),
        "Curve error: 0.00 % up to 1 % (".into(),
        "![tiny box: cached against exact](fig/exact.png)".into(),
        format!(
            "{:.2} % up to the exact run's peak stress (noise floor 0.00 %)",
            100.0 * c.curve_error
        ),
        "Noise floor (`".into(),
    ] {
        assert!(text.contains(&want), "page lacks {want:?}:\n{text}");
    }
    assert!(dir.join("page/fig/exact.png").is_file());
    // Each example's section says when and by which build it was made; the run times do not.
    assert_eq!(text.matches("\n*Generated on 20").count(), 3, "{text}");
    assert!(
        text.contains(&format!("mstz {}", mstz::version::VERSION)),
        "{text}"
    );

    // Again: every run is kept, none remade, and the page is the same but for nothing.
    let (ok, _, err) = mstz(&["reproduce", m]);
    assert!(ok, "{err}");
    assert_eq!(err.matches("completed earlier, kept").count(), 3, "{err}");
    assert_eq!(std::fs::read_to_string(&page).unwrap(), text);

    // --only B rewrites B's sections and those of no example; A's are kept as they were.
    let edited = text.replace("Two rates;", "Two rates (edited by hand);");
    std::fs::write(&page, &edited).unwrap();
    let (ok, _, err) = mstz(&["reproduce", m, "--only", "B", "--no-run"]);
    assert!(ok, "{err}");
    let spliced = std::fs::read_to_string(&page).unwrap();
    assert!(spliced.contains("Two rates (edited by hand);"), "{spliced}");
    assert!(
        spliced.contains("Example B was regenerated on"),
        "{spliced}"
    );
    assert!(spliced.contains("## Example B") && spliced.contains("## Run times"));

    // --list says what each folder holds.
    let (ok, out, err) = mstz(&["reproduce", m, "--list"]);
    assert!(ok, "{err}");
    assert_eq!(out.matches("completed (").count(), 3, "{out}");

    // An unknown example is named with the known ones.
    let (ok, _, err) = mstz(&["reproduce", m, "--only", "C"]);
    assert!(!ok);
    assert!(
        err.contains("no example 'C'") && err.contains("A, B"),
        "{err}"
    );
}

fn common_thousands(n: usize) -> String {
    mstz::reproduce::page::thousands(n as u64)
}

/// Loads `manifest_text` with `from` replaced by `to`; returns the error.
fn refused(from: &str, to: &str) -> String {
    let dir = common::scratch("reproduce-bad");
    std::fs::write(dir.join("scene.toml"), "").unwrap();
    let text = manifest_text(&dir);
    assert!(text.contains(from), "{from:?} is not in the manifest");
    let path = dir.join("bad.toml");
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    match Manifest::load(&path) {
        Ok(_) => panic!("accepted a manifest with {to:?}"),
        Err(e) => {
            let e = e.to_string();
            assert!(e.contains("bad.toml"), "{e}");
            e
        }
    }
}

#[test]
fn mistakes_in_a_manifest_are_named() {
    let cases = [
        ("kind = \"legs\"", "kind = \"tables\"", "tables"),
        ("{label} at", "{lable} at", "unknown placeholder {lable}"),
        ("{runs}", "{summary steps}", "only a run's caption"),
        (
            "scene = \"scene.toml\"",
            "scene = \"missing.toml\"",
            "missing.toml not found",
        ),
        (
            "use = [\"short\"]",
            "use = [\"long\"]",
            "no override group 'long'",
        ),
        (
            "name = \"a-fast\"",
            "name = \"a-slow\"",
            "two runs are called 'a-slow'",
        ),
        ("runs = [\"b\"]", "runs = [\"c\"]", "no run 'c'"),
        (
            "default_mode = \"quick\"",
            "default_mode = \"full\"",
            "default_mode",
        ),
        ("name = \"b\"", "name = \"../b\"", "run '../b'"),
        ("caption = \"{name}:\"", "caption = \"{name:\"", "no '}'"),
        ("file = \"a.png\"", "file = \"a.png\"\ncolour = 3", "colour"),
        (
            "[mode.quick]\n",
            "[mode.full]\nruns = \"r\"\nfallback = \"quick\"\n[mode.quick]\nfallback = \"full\"\n",
            "a fallback is one level",
        ),
    ];
    for (from, to, want) in cases {
        let e = refused(from, to);
        assert!(e.contains(want), "{to:?}: {e}");
    }
}

#[test]
fn a_manifest_without_runs_is_refused() {
    let dir = common::scratch("reproduce-no-runs");
    std::fs::write(dir.join("scene.toml"), "").unwrap();
    let text = manifest_text(&dir);
    let (head, rest) = text.split_once("[[run]]").unwrap();
    let (_, sections) = rest.split_once("[[section]]").unwrap();
    let text = head.replace("[mode.quick]", "run = []\n[mode.quick]") + "[[section]]" + sections;
    let path = dir.join("empty.toml");
    std::fs::write(&path, text).unwrap();
    let e = Manifest::load(&path).map(|_| ()).unwrap_err().to_string();
    assert!(
        e.contains("empty.toml") && e.contains("names no run"),
        "{e}"
    );
}

#[test]
fn the_papers_manifest_runs_valid_scenes_in_every_mode() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/reproduce-paper.toml");
    let m = Manifest::load(&path).unwrap_or_else(|e| panic!("{e}"));
    for (name, mode) in &m.mode {
        let mut count = 0;
        for run in m.runs.iter().filter(|r| r.in_mode(name)) {
            let scene = mstz::scene::Scene::resolve(&path, &run.scene);
            mstz::scene::Scene::load(&scene, &run.overrides(mode))
                .unwrap_or_else(|e| panic!("mode {name}, run {}: {e}", run.name));
            count += 1;
        }
        assert!(count >= 11, "mode {name}: {count} runs");
    }
}
