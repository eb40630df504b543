//! Checkpoint and resume as a user meets them: a run killed with SIGKILL at an arbitrary
//! moment and resumed with `mstz run --resume DIR` ends bitwise identical to an
//! uninterrupted run; Ctrl-C (SIGINT) writes a checkpoint and exits with 130; a corrupt
//! checkpoint is refused with a message naming it.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{mstz, save_library, scratch};

const SCENE: &str = r#"
title = "checkpoint test"
library = "LIB"
[mesh]
kind = "box"
size = [1e-7, 1e-7, 1e-7]
divisions = [1, 1, 2]
[cells]
assignment = "single"
orientation = "random"
[relaxation]
minimiser = "MINIMISER"
[loading]
axis = "z"
component = "x"
ends = "one"
grips = "clamped"
rate = 3e8
program = [{ strain = 0.06 }, { stress_mpa = 0.0 }]
[output]
progress = false
fields_at = [0.02, 0.05]
[checkpoint]
every_steps = 2
every_minutes = 0
[diagnostics]
elements = [1]
at = [0.03]
k = 3
[cache]
enabled = CACHE
"#;

fn scene(dir: &Path, minimiser: &str, cache: bool) -> PathBuf {
    let lib = save_library(&common::reference_library(), dir);
    let text = SCENE
        .replace("LIB", &lib.display().to_string())
        .replace("MINIMISER", minimiser)
        .replace("CACHE", if cache { "true" } else { "false" });
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn spawn(scene: &Path, out: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_mstz"))
        .args([
            "run",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits until the run in `out` has written a checkpoint at or after `min_step`.
fn wait_for_checkpoint(child: &mut Child, out: &Path) {
    let path = out.join("checkpoint.mstzckpt");
    let start = Instant::now();
    while !path.exists() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before any checkpoint"
        );
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no checkpoint after 2 minutes"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Every output that must match: CSV, final stresses, ParaView files, diagnostics.
fn outputs(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files = vec![
        "stress_strain.csv".to_string(),
        "final_stress.csv".into(),
        "fields.pvd".into(),
        "clusters.csv".into(),
    ];
    let mut vtu: Vec<String> = std::fs::read_dir(dir.join("fields"))
        .unwrap()
        .map(|e| format!("fields/{}", e.unwrap().file_name().to_string_lossy()))
        .collect();
    vtu.sort();
    assert!(vtu.len() >= 3, "{vtu:?}");
    files.extend(vtu);
    files
        .into_iter()
        .map(|f| {
            let bytes = std::fs::read(dir.join(&f)).unwrap_or_else(|e| panic!("{f}: {e}"));
            (f, bytes)
        })
        .collect()
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
}

fn reference_run(scene: &Path, dir: &Path) -> PathBuf {
    let out = dir.join("reference");
    let (ok, so, se) = mstz(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(ok, "{so}\n{se}");
    out
}

fn resume(out: &Path) -> serde_json::Value {
    let (ok, so, se) = mstz(&["run", "--resume", out.to_str().unwrap(), "--quiet"]);
    assert!(ok, "{so}\n{se}");
    summary(out)
}

fn assert_same(reference: &Path, resumed: &Path) {
    let (a, b) = (outputs(reference), outputs(resumed));
    assert_eq!(a.len(), b.len());
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(
            x == y,
            "{name} differs between the uninterrupted and the resumed run"
        );
    }
    let (sa, sb) = (summary(reference), summary(resumed));
    for key in [
        "steps",
        "exact_relaxations",
        "force_evaluations",
        "plastic_events",
        "cached_answers",
    ] {
        assert_eq!(sa[key], sb[key], "{key}");
    }
    assert_eq!(sa["final_nominal_strain"], sb["final_nominal_strain"]);
    assert_eq!(sa["cache"]["hits"], sb["cache"]["hits"]);
}

#[test]
fn sigkill_at_an_arbitrary_moment_then_resume_is_bitwise_identical() {
    let dir = scratch("checkpoint-kill");
    let scene = scene(&dir, "newton", false);
    let reference = reference_run(&scene, &dir);
    let steps = summary(&reference)["steps"].as_u64().unwrap();
    assert!(steps > 20, "{steps} steps");
    // Two kills at different moments: a few ms after the first checkpoint, and later on.
    for (i, delay_ms) in [3u64, 170].into_iter().enumerate() {
        let out = dir.join(format!("killed-{i}"));
        let mut child = spawn(&scene, &out);
        wait_for_checkpoint(&mut child, &out);
        std::thread::sleep(Duration::from_millis(delay_ms));
        child.kill().unwrap(); // SIGKILL
        let status = child.wait().unwrap();
        assert!(!status.success(), "the run finished before it was killed");
        let s = resume(&out);
        assert!(s["resumed_from_step"].as_u64().unwrap() >= 2);
        assert_eq!(s["status"], "completed");
        assert_same(&reference, &out);
    }
}

#[test]
fn ctrl_c_and_sigterm_checkpoint_and_exit_with_130_and_the_cache_resumes_exactly() {
    let dir = scratch("checkpoint-int");
    let scene = scene(&dir, "lbfgs", true);
    let reference = reference_run(&scene, &dir);
    assert!(
        summary(&reference)["cache"]["hits"].as_u64().unwrap() > 0,
        "cache unused"
    );
    // SIGTERM is what `timeout`, Slurm and PBS send before they kill: the same as Ctrl-C.
    for (name, signal) in [("sigint", libc::SIGINT), ("sigterm", libc::SIGTERM)] {
        let out = dir.join(name);
        let mut child = spawn(&scene, &out);
        wait_for_checkpoint(&mut child, &out);
        std::thread::sleep(Duration::from_millis(40));
        // SAFETY: signalling our own child process.
        unsafe {
            libc::kill(child.id() as i32, signal);
        }
        let output = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(130), "{name}: {stderr}");
        assert!(stderr.contains("--resume"), "{name}: {stderr}");
        let s = summary(&out);
        assert_eq!(s["status"], "interrupted", "{name}: {s}");
        assert!(
            s["message"]
                .as_str()
                .unwrap()
                .starts_with("interrupted at step"),
            "{name}: {s}"
        );
        resume(&out);
        assert_same(&reference, &out);
    }
}

/// One run per folder: a folder another live run holds is refused, naming it and the
/// holder; once it is free the run goes ahead, and the temporary file a killed writer left
/// behind is removed.
#[test]
fn a_folder_another_run_holds_is_refused_and_stale_temporaries_are_removed() {
    let dir = scratch("checkpoint-lock");
    let scene = scene(&dir, "lbfgs", false);
    let out = dir.join("run");
    std::fs::create_dir_all(&out).unwrap();
    let lock = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(out.join(".mstz.lock"))
        .unwrap();
    lock.lock().unwrap();
    std::fs::write(out.join(".mstz.lock"), "4242").unwrap();
    let args = |out: &Path| {
        vec![
            "run".to_string(),
            scene.display().to_string(),
            "--out".into(),
            out.display().to_string(),
            "--quiet".into(),
            "--set".into(),
            "time.max_steps=3".into(),
        ]
    };
    let a = args(&out);
    let (ok, _, err) = mstz(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(!ok, "a held folder was written into");
    assert!(
        err.contains("another mstz run (pid 4242)") && err.contains(&*out.display().to_string()),
        "{err}"
    );
    assert!(
        !out.join("stress_strain.csv").exists(),
        "the held folder was touched"
    );
    drop(lock);
    // a checkpoint write killed midway (no process has this id: it exceeds pid_max)
    let stale = out.join(".checkpoint.mstzckpt.99999999.tmp");
    std::fs::write(&stale, b"half a checkpoint").unwrap();
    let (ok, _, err) = mstz(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(ok, "{err}");
    assert!(!stale.exists(), "the stale temporary file is still there");
    assert!(err.contains("left by an interrupted write"), "{err}");
}

#[test]
fn a_corrupt_or_missing_checkpoint_is_refused_by_name() {
    let dir = scratch("checkpoint-bad");
    let (ok, _, err) = mstz(&["run", "--resume", dir.to_str().unwrap()]);
    assert!(!ok && err.contains("checkpoint.mstzckpt"), "{err}");
    let path = dir.join("checkpoint.mstzckpt");
    std::fs::write(&path, b"MSTZCKPT\x01\x00\x00\x00garbage").unwrap();
    let (ok, _, err) = mstz(&["run", "--resume", dir.to_str().unwrap()]);
    assert!(
        !ok && err.contains("checkpoint.mstzckpt") && err.contains("truncated"),
        "{err}"
    );
}
