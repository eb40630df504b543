//! Full disks and read-only run folders: a clear error naming the file, the last good
//! checkpoint intact, and a resume (after space is freed or the folder is writable again)
//! that ends exactly as an uninterrupted run.
//!
//! Uses small tmpfs mounts, so it needs root (as CI and this project's machines run); where
//! mounting is not permitted the test says so and checks nothing.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use common::{mstz, save_library, scratch};

/// The test scene: the shared two-element box (tests/common/mod.rs) and this file's tables.
fn scene_text() -> String {
    common::two_element_box("disk test", "")
        + r#"[loading]
axis = "z"
component = "x"
ends = "one"
grips = "clamped"
rate = 3e8
program = [{ strain = 0.04 }, { stress_mpa = 0.0 }]
[output]
progress = false
fields_at = [0.01, 0.02, 0.03]
[checkpoint]
every_steps = 2
every_minutes = 0
"#
}

/// A tmpfs mounted for the test, unmounted when dropped.
struct Mount(PathBuf);

impl Mount {
    fn new(dir: &Path, size_kb: usize) -> Option<Self> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size_kb}k"), "tmpfs"])
            .arg(dir)
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Mount(dir.to_path_buf()))
    }

    fn remount(&self, mode: &str) {
        let s = Command::new("mount")
            .args(["-o", &format!("remount,{mode}")])
            .arg(&self.0)
            .status()
            .unwrap();
        assert!(s.success(), "remount {mode}");
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

fn write_scene(dir: &Path) -> PathBuf {
    write_scene_with(dir, "")
}

/// The scene with `extra` TOML appended.
fn write_scene_with(dir: &Path, extra: &str) -> PathBuf {
    let lib = save_library(&common::reference_library(), dir);
    let path = dir.join("scene.toml");
    let text = scene_text().replace("LIB", &lib.display().to_string()) + extra;
    std::fs::write(&path, text).unwrap();
    path
}

fn run(scene: &Path, out: &Path) -> (bool, String) {
    let (ok, so, se) = mstz(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    (ok, format!("{so}{se}"))
}

fn same_outputs(a: &Path, b: &Path) {
    for f in ["stress_strain.csv", "final_stress.csv", "fields.pvd"] {
        assert!(
            std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "{f} differs after resuming"
        );
    }
}

#[test]
fn a_full_disk_is_a_clear_error_and_the_last_checkpoint_resumes() {
    let dir = scratch("disk-full");
    let scene = write_scene(&dir);
    let reference = dir.join("reference");
    let (ok, log) = run(&scene, &reference);
    assert!(ok, "{log}");
    let Some(mount) = Mount::new(&dir.join("mnt"), 2048) else {
        eprintln!("skipped: cannot mount a tmpfs here (needs root)");
        return;
    };
    let mut hit = 0;
    for free_kb in [96usize, 160, 256, 400] {
        let out = mount.0.join(format!("run-{free_kb}"));
        let filler = mount.0.join("filler");
        // Leave `free_kb` free: fill the rest (tmpfs reports its usage exactly).
        let used_kb: usize = fs_used_kb(&mount.0);
        let fill = 2048usize.saturating_sub(used_kb + free_kb);
        std::fs::write(&filler, vec![0u8; fill * 1024]).unwrap();
        let (ok, log) = run(&scene, &out);
        eprintln!(
            "{free_kb} KB free: {}",
            if ok {
                "completed".to_string()
            } else {
                log.lines()
                    .filter(|l| l.contains("No space"))
                    .collect::<Vec<_>>()
                    .join(" | ")
            }
        );
        if !ok {
            hit += 1;
            assert!(log.contains("No space left on device"), "{log}");
            // The message promises a summary.json only where there is one.
            let recorded = out.join("summary.json").exists();
            assert_eq!(
                log.contains("summary.json says where it stopped"),
                recorded,
                "summary.json there: {recorded}; {log}"
            );
            assert!(
                log.contains(&mount.0.display().to_string()),
                "the message names no path: {log}"
            );
            assert!(!log.contains("panicked"), "{log}");
            let ck = mstz::scene::checkpoint::Checkpoint::load(&out);
            std::fs::remove_file(&filler).unwrap();
            match ck {
                Ok(c) => {
                    eprintln!("  resumed from the checkpoint at step {}", c.state.step);
                    assert!(c.state.step >= 2);
                    let (ok, so, se) = mstz(&["run", "--resume", out.to_str().unwrap(), "--quiet"]);
                    assert!(ok, "{so}{se}");
                    same_outputs(&reference, &out);
                }
                // Out of space before the first checkpoint: nothing to resume, and no
                // half-written checkpoint either.
                Err(_) => assert!(!out.join("checkpoint.mstzckpt").exists() || free_kb < 200),
            }
        } else {
            std::fs::remove_file(&filler).unwrap();
            same_outputs(&reference, &out);
        }
        let _ = std::fs::remove_dir_all(&out);
    }
    assert!(
        hit > 0,
        "no free-space level made the run fail: the test checked nothing"
    );
}

fn fs_used_kb(path: &Path) -> usize {
    let out = Command::new("df")
        .args(["-k", "--output=used"])
        .arg(path)
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .nth(1)
        .and_then(|l| l.trim().parse().ok())
        .unwrap()
}

#[test]
fn a_read_only_run_folder_is_a_clear_error_and_keeps_the_checkpoint() {
    let dir = scratch("disk-ro");
    let scene = write_scene(&dir);
    let reference = dir.join("reference");
    let (ok, log) = run(&scene, &reference);
    assert!(ok, "{log}");
    let Some(mount) = Mount::new(&dir.join("mnt"), 8192) else {
        eprintln!("skipped: cannot mount a tmpfs here (needs root)");
        return;
    };
    // A run interrupted with Ctrl-C after its first checkpoint.
    let out = mount.0.join("run");
    interrupted_run(&scene, &out);
    let before = std::fs::read(out.join("checkpoint.mstzckpt")).unwrap();
    mount.remount("ro");
    let (ok, so, se) = mstz(&["run", "--resume", out.to_str().unwrap(), "--quiet"]);
    let log = format!("{so}{se}");
    // (the first file a run writes in its folder is its lock, `.mstz.lock`)
    assert!(
        !ok && log.contains("Read-only file system")
            && log.contains(&format!("{}/", out.display())),
        "{log}"
    );
    let fresh = mount.0.join("fresh");
    let (ok, log) = run(&scene, &fresh);
    assert!(
        !ok && log.contains("Read-only file system") && log.contains("fresh"),
        "{log}"
    );
    assert!(!log.contains("panicked"), "{log}");
    assert_eq!(
        std::fs::read(out.join("checkpoint.mstzckpt")).unwrap(),
        before
    );
    mount.remount("rw");
    let (ok, so, se) = mstz(&["run", "--resume", out.to_str().unwrap(), "--quiet"]);
    assert!(ok, "{so}{se}");
    same_outputs(&reference, &out);
}

/// A run interrupted after its first checkpoint in `out`, exiting with 130.
fn interrupted_run(scene: &Path, out: &Path) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_mstz"))
        .args([
            "run",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !out.join("checkpoint.mstzckpt").exists() {
        assert!(start.elapsed() < Duration::from_secs(60));
        assert!(child.try_wait().unwrap().is_none(), "the run ended first");
        std::thread::sleep(Duration::from_millis(2));
    }
    // SAFETY: signalling our own child process.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    assert_eq!(child.wait().unwrap().code(), Some(130));
}

#[test]
fn a_resume_on_a_disk_with_room_for_one_checkpoint_rewrites_it_in_place() {
    let dir = scratch("disk-one-checkpoint");
    // (newton's kept factors make the checkpoint large beside the other outputs)
    let scene = write_scene_with(&dir, "[relaxation]\nminimiser = \"newton\"\n");
    let reference = dir.join("reference");
    let (ok, log) = run(&scene, &reference);
    assert!(ok, "{log}");
    let Some(mount) = Mount::new(&dir.join("mnt"), 65536) else {
        eprintln!("skipped: cannot mount a tmpfs here (needs root)");
        return;
    };
    let out = mount.0.join("run");
    interrupted_run(&scene, &out);
    let size_kb = std::fs::metadata(out.join("checkpoint.mstzckpt"))
        .unwrap()
        .len() as usize
        / 1024;
    // Room for the rest of the outputs (a few tens of kB) but not for a second checkpoint.
    let free_kb = (size_kb / 2).max(128);
    assert!(
        free_kb < size_kb,
        "a checkpoint of {size_kb} kB is too small to test"
    );
    let fill = 65536usize.saturating_sub(fs_used_kb(&mount.0) + free_kb);
    std::fs::write(mount.0.join("filler"), vec![0u8; fill * 1024]).unwrap();
    let (ok, so, se) = mstz(&["run", "--resume", out.to_str().unwrap(), "--quiet"]);
    let log = format!("{so}{se}");
    assert!(
        ok,
        "the resume failed with {free_kb} kB free beside a {size_kb} kB checkpoint: {log}"
    );
    assert!(log.contains("replaced in place"), "no word of it: {log}");
    same_outputs(&reference, &out);
}
