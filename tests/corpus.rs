//! The hostile-input corpus (tests/corpus/, described in its README): every malformed scene,
//! LAMMPS data file, Gmsh mesh, library, cache, checkpoint and snapshot file must give a
//! non-zero exit — never a panic — and a message that names the file and the field or line.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use serde::Deserialize;

fn corpus() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus")
}

#[derive(Debug, Deserialize)]
struct Expectations {
    case: Vec<Case>,
}

#[derive(Debug, Deserialize)]
struct Case {
    /// Path under tests/corpus/.
    file: String,
    /// Fragments the error message must contain (besides the file's name).
    expect: Vec<String>,
}

/// The command that reads a corpus file of each kind (its folder).
fn command_for(file: &Path, scratch: &Path) -> Vec<String> {
    let kind = file
        .parent()
        .unwrap()
        .file_name()
        .unwrap()
        .to_str()
        .unwrap();
    let f = file.to_str().unwrap().to_string();
    let out = scratch.join("out").to_str().unwrap().to_string();
    match kind {
        "scenes" => vec!["run".into(), f, "--out".into(), out, "--quiet".into()],
        "lammps" => vec!["point".into(), "--cell".into(), f],
        "mixture" => vec![
            "point".into(),
            "--cell".into(),
            "tests/data/ka250_glass.data".into(),
            "--mixture".into(),
            f,
        ],
        "gmsh" => vec!["mesh".into(), "info".into(), f],
        "library" => vec!["library".into(), "list".into(), "--library".into(), f],
        "cache" => vec!["cache".into(), "info".into(), f],
        "checkpoint" => {
            // A run folder holding the file as its checkpoint.
            let dir = scratch.join(file.file_stem().unwrap());
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::copy(file, dir.join("checkpoint.mstzckpt")).unwrap();
            vec![
                "run".into(),
                "--resume".into(),
                dir.to_str().unwrap().into(),
            ]
        }
        "snapshots" => {
            let dir = scratch.join(file.file_stem().unwrap());
            std::fs::create_dir_all(dir.join("clusters")).unwrap();
            std::fs::copy(file, dir.join("clusters/snapshots.mstzsnap")).unwrap();
            vec![
                "report".into(),
                "clusters".into(),
                dir.to_str().unwrap().into(),
            ]
        }
        other => panic!("unknown corpus folder {other}"),
    }
}

#[test]
fn every_corpus_file_is_refused_with_a_message_naming_it() {
    let text = std::fs::read_to_string(corpus().join("expect.toml")).unwrap();
    let expectations: Expectations = toml::from_str(&text).unwrap();
    // Every file has an expectation and every expectation a file.
    let mut files = Vec::new();
    for dir in std::fs::read_dir(corpus()).unwrap() {
        let dir = dir.unwrap().path();
        if dir.is_dir() {
            for f in std::fs::read_dir(&dir).unwrap() {
                let f = f.unwrap().path();
                files.push(
                    f.strip_prefix(corpus())
                        .unwrap()
                        .to_string_lossy()
                        .into_owned(),
                );
            }
        }
    }
    files.sort();
    let mut listed: Vec<String> = expectations.case.iter().map(|c| c.file.clone()).collect();
    listed.sort();
    assert_eq!(
        files, listed,
        "tests/corpus/expect.toml must list exactly the corpus files"
    );
    assert!(files.len() >= 30, "{} corpus files", files.len());
    let scratch = common::scratch("corpus");
    let mut failures = Vec::new();
    for case in &expectations.case {
        let path = corpus().join(&case.file);
        let args = command_for(&path, &scratch);
        let mut child = Command::new(env!("CARGO_BIN_EXE_mstz"))
            .args(&args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // No corpus file may start real work: each is refused within seconds.
        let start = std::time::Instant::now();
        while child.try_wait().unwrap().is_none() {
            if start.elapsed() > Duration::from_secs(60) {
                let _ = child.kill();
                failures.push(format!("{}: still running after 60 s", case.file));
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        // The name the program sees: checkpoints and snapshots are read from a run folder.
        let name = match Path::new(&case.file).parent().unwrap().to_str().unwrap() {
            "checkpoint" => "checkpoint.mstzckpt".to_string(),
            "snapshots" => "snapshots.mstzsnap".to_string(),
            _ => Path::new(&case.file)
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned(),
        };
        let code = out.status.code();
        let mut problems = Vec::new();
        if out.status.success() {
            problems.push("exit status 0".to_string());
        }
        if code == Some(101) || code.is_none() || err.contains("panicked") {
            problems.push(format!("crashed (status {code:?})"));
        }
        if !err.contains(&name) {
            problems.push(format!("message does not name {name}"));
        }
        for fragment in &case.expect {
            if !err.contains(fragment.as_str()) {
                problems.push(format!("message lacks '{fragment}'"));
            }
        }
        if !problems.is_empty() {
            failures.push(format!(
                "{}: {}\n    stderr: {}",
                case.file,
                problems.join(", "),
                err.trim()
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} corpus cases:\n{}",
        failures.len(),
        files.len(),
        failures.join("\n")
    );
}

/// Writes the binary corpus files (library, cache, checkpoint, snapshots) from real files
/// made by mstz, then damaged. Run by hand after a format change:
/// `cargo test --release --test corpus -- --ignored regenerate`.
#[test]
#[ignore]
fn regenerate_binary_corpus() {
    // (outside the repository: a checkpoint records its scene file's absolute path)
    let dir = std::env::temp_dir().join("mstz-corpus");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let lib = common::reference_library();
    let lib_path = common::save_library(&lib, &dir);
    let library = std::fs::read(&lib_path).unwrap();
    let cache_path = dir.join("cache.mstzcach");
    {
        let settings = mstz::stress::CacheSettings {
            enabled: true,
            ..Default::default()
        };
        let exact = mstz::stress::ExactService::new(lib.potential(), Default::default());
        let cache = mstz::stress::CachedService::new(exact, &lib, settings);
        for i in 0..4 {
            let e = [1e-3 * i as f64, 0.0, 0.0, 0.0, 0.0, 0.0];
            cache.insert_synthetic(0, 0, e, [0.01 * i as f64, 0.0, 0.0, 0.0, 0.0, 0.0]);
        }
        cache.save(&cache_path).unwrap();
    }
    let cache = std::fs::read(&cache_path).unwrap();
    // A checkpoint and snapshots from a short run that is killed after its first checkpoint.
    let scene = dir.join("scene.toml");
    std::fs::write(
        &scene,
        format!(
            r#"library = "{}"
[mesh]
kind = "box"
size = [1e-7, 1e-7, 1e-7]
divisions = [1, 1, 1]
[cells]
assignment = "single"
[loading]
axis = "z"
component = "x"
ends = "one"
grips = "clamped"
rate = 2e7
program = [{{ strain = 0.01 }}]
[output]
progress = false
[checkpoint]
every_steps = 1
every_minutes = 0
[diagnostics]
elements = [0]
at = [0.005]
k = 2
"#,
            lib_path.file_name().unwrap().to_string_lossy()
        ),
    )
    .unwrap();
    // Both runs start in the scratch folder with relative paths, so the files record no
    // path of the machine that made them.
    let run = dir.join("run");
    let first = Command::new(env!("CARGO_BIN_EXE_mstz"))
        .args([
            "run",
            "scene.toml",
            "--out",
            "run",
            "--set",
            "time.max_steps=3",
            "--quiet",
        ])
        .current_dir(&dir)
        .output()
        .unwrap();
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let snapshots = std::fs::read(run.join("clusters/snapshots.mstzsnap")).unwrap();
    // A finished run deletes its checkpoint: interrupt a second run with max_steps instead.
    let run2 = dir.join("run2");
    let mut child = Command::new(env!("CARGO_BIN_EXE_mstz"))
        .args(["run", "scene.toml", "--out", "run2", "--quiet"])
        .current_dir(&dir)
        .spawn()
        .unwrap();
    let ck_path = run2.join("checkpoint.mstzckpt");
    let start = std::time::Instant::now();
    while !ck_path.exists() {
        assert!(start.elapsed() < Duration::from_secs(60), "no checkpoint");
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(Duration::from_millis(50));
    let _ = child.kill();
    let _ = child.wait();
    let checkpoint = std::fs::read(&ck_path).unwrap();
    for (name, bytes) in [("checkpoint", &checkpoint), ("snapshots", &snapshots)] {
        let root = env!("CARGO_MANIFEST_DIR").as_bytes();
        assert!(
            !bytes.windows(root.len()).any(|w| w == root),
            "the {name} file records the repository's path"
        );
    }

    let flip = |b: &[u8]| {
        let mut v = b.to_vec();
        let i = 24 + (v.len() - 24) / 2;
        v[i] ^= 0x20;
        v
    };
    let version = |b: &[u8]| {
        let mut v = b.to_vec();
        v[8] = 99;
        v
    };
    let half = |b: &[u8]| b[..b.len() / 2].to_vec();
    let c = corpus();
    let write = |name: &str, bytes: &[u8]| std::fs::write(c.join(name), bytes).unwrap();
    write("library/truncated.mstzlib", &half(&library));
    write("library/flipped-byte.mstzlib", &flip(&library));
    write("library/future-version.mstzlib", &version(&library));
    write("library/cache-file-as-library.mstzlib", &cache);
    write("library/empty.mstzlib", b"");
    write("cache/truncated.mstzcach", &half(&cache));
    write("cache/flipped-byte.mstzcach", &flip(&cache));
    write("cache/future-version.mstzcach", &version(&cache));
    write("cache/library-file-as-cache.mstzcach", &library);
    write("cache/empty.mstzcach", b"");
    write("checkpoint/flipped-byte.mstzckpt", &flip(&checkpoint));
    write("checkpoint/truncated.mstzckpt", &half(&checkpoint));
    write("checkpoint/future-version.mstzckpt", &version(&checkpoint));
    write("snapshots/flipped-byte.mstzsnap", &flip(&snapshots));
    write("snapshots/truncated.mstzsnap", &half(&snapshots));
}
