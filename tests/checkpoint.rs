//! Checkpoint and resume as a user meets them: a run killed with SIGKILL at an arbitrary
//! moment and resumed with `mstz run --resume DIR` ends bitwise identical to an
//! uninterrupted run; Ctrl-C (SIGINT) writes a checkpoint and exits with 130; a corrupt
//! checkpoint is refused with a message naming it.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{mstz, save_library, scratch};

/// The test scene: the shared two-element box (tests/common/mod.rs) and this file's tables.
fn scene_text() -> String {
    common::two_element_box("checkpoint test", "")
        + r#"[relaxation]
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
"#
}

fn scene(dir: &Path, minimiser: &str, cache: bool) -> PathBuf {
    scene_with(dir, minimiser, cache, "")
}

/// The scene with `extra` TOML tables appended.
fn scene_with(dir: &Path, minimiser: &str, cache: bool, extra: &str) -> PathBuf {
    let lib = save_library(&common::reference_library(), dir);
    let text = scene_text()
        .replace("LIB", &lib.display().to_string())
        .replace("MINIMISER", minimiser)
        .replace("CACHE", if cache { "true" } else { "false" })
        + extra;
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
fn a_quasi_static_run_killed_and_resumed_is_bitwise_identical() {
    let dir = scratch("checkpoint-kill-quasi-static");
    let solver = "[solver]\nkind = \"quasi-static\"\nstrain_step = 2e-3\n";
    let scene = scene_with(&dir, "newton", true, solver);
    let reference = reference_run(&scene, &dir);
    let steps = summary(&reference)["steps"].as_u64().unwrap();
    assert!(steps > 10, "{steps} load steps");
    let out = dir.join("killed");
    let mut child = spawn(&scene, &out);
    wait_for_checkpoint(&mut child, &out);
    std::thread::sleep(Duration::from_millis(200));
    child.kill().unwrap(); // SIGKILL
    assert!(
        !child.wait().unwrap().success(),
        "the run finished before it was killed"
    );
    let s = resume(&out);
    assert!(s["resumed_from_step"].as_u64().unwrap() >= 2);
    assert_eq!(s["status"], "completed");
    assert_same(&reference, &out);
    let log = |d: &Path| std::fs::read(d.join("solver.csv")).unwrap();
    let (a, b) = (summary(&reference), s);
    assert_eq!(
        a["solver"]["newton_iterations"],
        b["solver"]["newton_iterations"]
    );
    assert_eq!(a["solver"]["evaluations"], b["solver"]["evaluations"]);
    // (the log's last column is wall time: compare the rest)
    let strip = |bytes: Vec<u8>| -> Vec<String> {
        String::from_utf8(bytes)
            .unwrap()
            .lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect()
    };
    assert_eq!(strip(log(&reference)), strip(log(&out)));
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

/// Holds run folder `out`'s lock as another run with process id `pid` would; released when
/// the file is dropped.
fn hold_folder(out: &Path, pid: u32) -> std::fs::File {
    let lock = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .open(out.join(".mstz.lock"))
        .unwrap();
    lock.lock().unwrap();
    std::fs::write(out.join(".mstz.lock"), pid.to_string()).unwrap();
    lock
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
    let lock = hold_folder(&out, 4242);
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

/// `mstz run SCENE --out OUT --quiet EXTRA...`: (success, stderr).
fn run_into(scene: &Path, out: &Path, extra: &[&str]) -> (bool, String) {
    let mut args = vec![
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let (ok, _, err) = mstz(&args);
    (ok, err)
}

/// Nothing of an earlier run is mixed into a new one: a folder with an earlier run's outputs
/// is refused, untouched, unless `--overwrite` deletes them first.
#[test]
fn a_folder_with_an_earlier_run_is_refused_unless_overwritten() {
    let dir = scratch("checkpoint-earlier");
    let scene = scene(&dir, "lbfgs", false);
    let out = dir.join("run");
    let (ok, err) = run_into(&scene, &out, &["--set", "time.max_steps=4"]);
    assert!(ok, "{err}");
    assert!(out.join("fields").is_dir() && out.join("fields.pvd").is_file());
    let csv = std::fs::read(out.join("stress_strain.csv")).unwrap();
    let (ok, err) = run_into(&scene, &out, &["--set", "loading.rate=1e8"]);
    assert!(!ok, "a folder with an earlier run was written into");
    for want in [
        "earlier run's outputs",
        "stress_strain.csv",
        "fields.pvd",
        "--overwrite",
        "--resume",
    ] {
        assert!(err.contains(want), "{want:?}: {err}");
    }
    assert_eq!(std::fs::read(out.join("stress_strain.csv")).unwrap(), csv);
    // --overwrite: the earlier series goes, and none of it is listed by the new run.
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let (ok, err) = run_into(
        &scene,
        &out,
        &[
            "--overwrite",
            "--set",
            "time.max_steps=3",
            "--set",
            "output.final_fields=false",
            "--set",
            "output.fields_at=[]",
        ],
    );
    assert!(ok, "{err}");
    assert!(err.contains("deleted the earlier run's"), "{err}");
    assert!(!out.join("fields").exists() && !out.join("fields.pvd").exists());
    assert_eq!(summary(&out)["steps"], 3);
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine",
        "a file that is not an output of a run was deleted"
    );
}

/// A run killed after its first checkpoint, in folder `out`.
fn killed_run(scene: &Path, out: &Path) {
    let mut child = spawn(scene, out);
    wait_for_checkpoint(&mut child, out);
    std::thread::sleep(Duration::from_millis(20));
    child.kill().unwrap();
    child.wait().unwrap();
}

/// `mstz run --resume OUT`: (success, stderr).
fn try_resume(out: &Path) -> (bool, String) {
    let (ok, _, err) = mstz(&["run", "--resume", out.to_str().unwrap(), "--quiet"]);
    (ok, err)
}

/// Resume continues only the files its checkpoint describes: rows written after the
/// checkpoint are dropped (the run ends bitwise as an uninterrupted one), a CSV cut shorter
/// or changed is refused by name, and so is another run's checkpoint.
#[test]
fn resume_checks_the_files_it_continues() {
    let dir = scratch("checkpoint-integrity");
    let scene = scene(&dir, "newton", false);
    let reference = reference_run(&scene, &dir);
    let runs: Vec<PathBuf> = (0..4).map(|i| dir.join(format!("killed-{i}"))).collect();
    for out in &runs {
        killed_run(&scene, out);
    }
    let csv = |out: &Path| out.join("stress_strain.csv");
    // Longer: rows after the checkpoint (and a torn line) are dropped.
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(csv(&runs[0]))
        .unwrap();
    std::io::Write::write_all(&mut f, b"999999,1e0,torn").unwrap();
    drop(f);
    let (ok, err) = try_resume(&runs[0]);
    assert!(ok, "{err}");
    assert_same(&reference, &runs[0]);
    // Shorter: refused, the file named, nothing changed.
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(csv(&runs[1]))
        .unwrap();
    f.set_len(50).unwrap();
    let (ok, err) = try_resume(&runs[1]);
    assert!(
        !ok && err.contains("shorter than") && err.contains("stress_strain.csv"),
        "{err}"
    );
    assert_eq!(std::fs::metadata(csv(&runs[1])).unwrap().len(), 50);
    // Changed within the checkpointed bytes: refused.
    let mut bytes = std::fs::read(csv(&runs[2])).unwrap();
    bytes[0] = b'S';
    std::fs::write(csv(&runs[2]), &bytes).unwrap();
    let (ok, err) = try_resume(&runs[2]);
    assert!(
        !ok && err.contains("differ from those the checkpoint recorded"),
        "{err}"
    );
    // Another run's checkpoint: refused, naming both runs.
    std::fs::copy(
        runs[2].join("checkpoint.mstzckpt"),
        runs[3].join("checkpoint.mstzckpt"),
    )
    .unwrap();
    let (ok, err) = try_resume(&runs[3]);
    assert!(
        !ok && err.contains("the checkpoint belongs to run"),
        "{err}"
    );
    // A refused resume leaves the interrupted run's own summary and checkpoint.
    assert!(runs[3].join("checkpoint.mstzckpt").is_file());
}

/// A checkpoint resumes from another working directory and with its library file written
/// again (another build, the same glasses): the run started from a scene given by a path
/// relative to its folder, with a mesh file beside it, and still ends bitwise as an
/// uninterrupted run. A library with other glasses is refused, and so is a scene whose mesh
/// file has gone, by name.
#[test]
fn a_run_resumes_from_another_folder_and_with_its_library_rebuilt() {
    let dir = scratch("checkpoint-moved");
    // (a cube of six tetrahedra with the node sets `zmin` and `zmax`)
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cube-grips.msh");
    std::fs::copy(data, dir.join("cube.msh")).unwrap();
    let box_mesh = "kind = \"box\"\nsize = [1e-7, 1e-7, 1e-7]\ndivisions = [1, 1, 2]";
    assert!(scene_text().contains(box_mesh));
    let text = std::fs::read_to_string(scene(&dir, "newton", true))
        .unwrap()
        .replace(
            box_mesh,
            "kind = \"gmsh\"\nfile = \"cube.msh\"\nscale = 1e-7",
        );
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, text).unwrap();
    let reference = reference_run(&scene, &dir);
    let runs: Vec<PathBuf> = (0..3).map(|i| dir.join(format!("killed-{i}"))).collect();
    for out in &runs {
        let mut child = Command::new(env!("CARGO_BIN_EXE_mstz"))
            .args(["run", "scene.toml", "--out"])
            .arg(out.file_name().unwrap())
            .arg("--quiet")
            .current_dir(&dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        wait_for_checkpoint(&mut child, out);
        child.kill().unwrap();
        child.wait().unwrap();
    }
    // The library file written again: the same glasses, another build time and version.
    let path = dir.join("test.mstzlib");
    let mut library = mstz::rs_cell::Library::load(&path).unwrap();
    library.build_seconds += 12.5;
    library.built_by = "another build".into();
    library.save(&path).unwrap();
    // (`try_resume` runs in the crate's folder, not the one the runs started in)
    let (ok, err) = try_resume(&runs[0]);
    assert!(ok, "{err}");
    assert_same(&reference, &runs[0]);
    // Other glasses: refused.
    library.cells[0].positions[3][1] += 1e-9;
    library.save(&path).unwrap();
    let (ok, err) = try_resume(&runs[1]);
    assert!(!ok && err.contains("different RS-cell library"), "{err}");
    // The mesh file gone: refused, naming it.
    std::fs::remove_file(dir.join("cube.msh")).unwrap();
    let (ok, err) = try_resume(&runs[2]);
    assert!(
        !ok && err.contains("mesh") && err.contains("cube.msh") && err.contains("not there"),
        "{err}"
    );
    assert!(runs[2].join("checkpoint.mstzckpt").is_file());
}

/// A run that cannot start says why in its folder: summary.json with status `failed`, the
/// message and the stage.
#[test]
fn a_run_that_cannot_start_leaves_a_summary_with_its_stage() {
    let dir = scratch("checkpoint-setup");
    let scene = scene(&dir, "lbfgs", false);
    let text = std::fs::read_to_string(&scene).unwrap().replace(
        "kind = \"box\"\nsize = [1e-7, 1e-7, 1e-7]\ndivisions = [1, 1, 2]",
        "kind = \"gmsh\"\nfile = \"missing.msh\"\nscale = 1e-3",
    );
    assert!(text.contains("missing.msh"));
    std::fs::write(&scene, text).unwrap();
    std::fs::write(dir.join("missing.msh"), "not a mesh\n").unwrap();
    let out = dir.join("run");
    let (ok, err) = run_into(&scene, &out, &[]);
    assert!(!ok);
    let s = summary(&out);
    assert_eq!(s["status"], "failed", "{s}");
    assert_eq!(s["stage"], "mesh", "{s}");
    assert!(
        s["message"].as_str().unwrap().contains("missing.msh"),
        "{s} {err}"
    );
}

/// A second resume of a folder that another one holds is refused without touching the
/// folder, and its message points at no record of its own; the holder's resume goes on.
#[test]
fn a_resume_of_a_held_folder_leaves_the_folder_and_claims_no_record() {
    let dir = scratch("checkpoint-resume-held");
    let scene = scene(&dir, "lbfgs", false);
    let reference = reference_run(&scene, &dir);
    let out = dir.join("run");
    let mut child = spawn(&scene, &out);
    wait_for_checkpoint(&mut child, &out);
    // SAFETY: signalling our own child process.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    assert_eq!(child.wait().unwrap().code(), Some(130));
    let before: Vec<Vec<u8>> = ["summary.json", "checkpoint.mstzckpt"]
        .iter()
        .map(|f| std::fs::read(out.join(f)).unwrap())
        .collect();
    let lock = hold_folder(&out, 4243);
    let (ok, err) = try_resume(&out);
    assert!(!ok, "a held folder was resumed into");
    assert!(err.contains("another mstz run (pid 4243)"), "{err}");
    assert!(
        !err.contains("summary.json says") && err.contains("wrote nothing"),
        "{err}"
    );
    for (f, b) in ["summary.json", "checkpoint.mstzckpt"].iter().zip(&before) {
        assert_eq!(&std::fs::read(out.join(f)).unwrap(), b, "{f} was touched");
    }
    drop(lock);
    resume(&out);
    assert_same(&reference, &out);
}

/// SIGTERM during a step that outlasts the grace (`MSTZ_STOP_GRACE_S`, here 0) ends the run
/// within seconds: the step is abandoned, the last checkpoint kept and named, and the
/// resume from it ends bitwise as the uninterrupted run.
#[test]
fn sigterm_inside_a_long_step_abandons_it_for_the_last_checkpoint() {
    let dir = scratch("checkpoint-abandon");
    let scene = scene(&dir, "lbfgs", false);
    // (some 70 substeps a point make each step last a few seconds)
    let extra = [
        "--set",
        "relaxation.max_increment=3e-5",
        "--set",
        "time.max_steps=3",
    ];
    let run = |out: &Path| {
        Command::new(env!("CARGO_BIN_EXE_mstz"))
            .args(["run", scene.to_str().unwrap(), "--out"])
            .arg(out)
            .arg("--quiet")
            .args(extra)
            .env("MSTZ_STOP_GRACE_S", "0")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let reference = dir.join("reference");
    let output = run(&reference).wait_with_output().unwrap();
    assert!(output.status.success(), "{output:?}");
    let out = dir.join("run");
    let mut child = run(&out);
    wait_for_checkpoint(&mut child, &out);
    std::thread::sleep(Duration::from_millis(100));
    let signalled = Instant::now();
    // SAFETY: signalling our own child process.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let output = child.wait_with_output().unwrap();
    let took = signalled.elapsed();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(130), "{stderr}");
    assert!(took < Duration::from_secs(5), "stopped after {took:?}");
    let s = summary(&out);
    assert_eq!(s["status"], "interrupted", "{s}");
    let message = s["message"].as_str().unwrap();
    assert!(
        message.contains("abandoned") && message.contains("the checkpoint of step 2"),
        "{message}"
    );
    let (ok, so, se) = mstz(&["run", "--resume", out.to_str().unwrap(), "--quiet"]);
    assert!(ok, "{so}{se}");
    for f in ["stress_strain.csv", "final_stress.csv"] {
        assert!(
            std::fs::read(reference.join(f)).unwrap() == std::fs::read(out.join(f)).unwrap(),
            "{f} differs between the uninterrupted and the resumed run"
        );
    }
    let (a, b) = (summary(&reference), summary(&out));
    for key in [
        "steps",
        "exact_relaxations",
        "force_evaluations",
        "substeps",
    ] {
        assert_eq!(a[key], b[key], "{key}");
    }
}

#[test]
fn a_stop_grace_that_is_not_a_number_of_seconds_is_refused_by_name() {
    let dir = scratch("checkpoint-grace");
    let scene = scene(&dir, "lbfgs", false);
    for bad in ["abc", "-1", "nan", "", "1e9"] {
        let output = Command::new(env!("CARGO_BIN_EXE_mstz"))
            .args(["run", scene.to_str().unwrap(), "--out"])
            .arg(dir.join("run"))
            .args(["--quiet", "--overwrite"])
            .env("MSTZ_STOP_GRACE_S", bad)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{bad:?} accepted");
        assert!(
            err.contains("MSTZ_STOP_GRACE_S") && err.contains(&format!("'{bad}'")),
            "{bad:?}: {err}"
        );
    }
}
