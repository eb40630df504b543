//! Runs on several MPI ranks, as a cluster user starts them (`mpirun -np N mstz run …`):
//! bitwise the same on 1, 2 and 3 ranks with the cache off and on, on the 48-element cube
//! and the 720-element bar, with points (and their cache branches) moving between the ranks
//! every 5 steps; a checkpoint of 2 ranks resumes bitwise on 2 and is refused on 3;
//! a point failing on one rank stops every rank naming it; too many ranks, and a rank that
//! dies, end in a clear error rather than a hang.
//!
//! Built only with the `mpi` feature (`cargo test --release --features mpi --test mpi`),
//! with Open MPI's `mpirun` on the PATH (scripts/test.sh installs it).
#![cfg(feature = "mpi")]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::scratch;

/// The default library, built once for these tests (ranks would otherwise race to build it).
fn library() -> PathBuf {
    static BUILDING: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one_at_a_time = BUILDING.lock().unwrap_or_else(|e| e.into_inner());
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/mpi-test-library.mstzlib");
    if mstz::rs_cell::Library::load(&path).is_err() {
        let spec = mstz::rs_cell::LibrarySpec::default();
        let lib = mstz::rs_cell::Library::build(&spec, false).expect("the library builds");
        lib.save(&path).expect("the library is saved");
    }
    path
}

/// `mpirun OPTIONS -np ranks mstz ARGS`, to be run in the repository.
fn command(options: &[&str], ranks: usize, args: &[&str]) -> Command {
    let mut c = Command::new("mpirun");
    c.args(["--allow-run-as-root", "--oversubscribe"])
        .args(options)
        .arg("-np")
        .arg(ranks.to_string())
        .arg(env!("CARGO_BIN_EXE_mstz"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// Runs `mpirun -np ranks mstz ARGS`: (success, stdout and stderr together).
fn mpirun(ranks: usize, args: &[&str]) -> (bool, String) {
    let out = command(&[], ranks, args)
        .output()
        .expect("mpirun runs (install openmpi-bin)");
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    (out.status.success(), text)
}

/// Starts `mpirun OPTIONS -np ranks mstz ARGS`, stdout dropped.
fn spawn(options: &[&str], ranks: usize, args: &[&str], stderr: Stdio) -> std::process::Child {
    command(options, ranks, args)
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .expect("mpirun starts")
}

/// `mstz run` of `scene` with `sets` into `out` on `ranks` ranks of one thread.
fn run(ranks: usize, scene: &str, out: &Path, sets: &[&str]) -> (bool, String) {
    let lib = format!("library=\"{}\"", library().display());
    let mut args = vec!["run", scene, "--quiet", "--threads", "1", "--overwrite"];
    args.extend(["--out", out.to_str().expect("utf-8"), "--set", &lib]);
    for s in sets {
        args.extend(["--set", s]);
    }
    mpirun(ranks, &args)
}

fn read(dir: &Path, file: &str) -> Vec<u8> {
    std::fs::read(dir.join(file)).unwrap_or_else(|e| panic!("{}/{file}: {e}", dir.display()))
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&read(dir, "summary.json")).expect("summary.json parses")
}

const CUBE: &str = "configs/cube-uniaxial.toml";
/// Balancing every 5 steps whenever it helps at all: points migrate often.
const CUBE_SETS: &[&str] = &[
    "mesh.divisions=[2,2,2]",
    "balance.every_steps=5",
    "balance.min_gain=0",
    "time.max_steps=80",
    "output.fields_at=[]",
    "output.final_fields=false",
];
const BAR: &str = "configs/notched-bar-generated.toml";
const BAR_SETS: &[&str] = &[
    "mesh.nx=20",
    "balance.every_steps=5",
    "balance.min_gain=0",
    "mesh.nz=6",
    "relaxation.minimiser=\"newton\"",
    "time.max_steps=30",
    "output.fields_at=[]",
    "output.maps_at=[]",
    "output.final_fields=false",
];

/// Runs `scene` on 1, 2 and 3 ranks, cache off and on, and checks the curves and final
/// stresses are the same bytes, and the counts the same numbers; with `migrating`, also that
/// the balancing moved points on several ranks.
fn bitwise_on_1_2_3_ranks(name: &str, scene: &str, sets: &[&str], elements: usize) {
    bitwise_on_ranks(name, scene, sets, elements, true)
}

fn bitwise_on_ranks(name: &str, scene: &str, sets: &[&str], elements: usize, migrating: bool) {
    let dir = scratch(name);
    for cache in ["false", "true"] {
        let cache_set = format!("cache.enabled={cache}");
        let mut all = sets.to_vec();
        all.push(&cache_set);
        let mut first: Option<(PathBuf, Vec<u8>, Vec<u8>)> = None;
        for ranks in [1, 2, 3] {
            let out = dir.join(format!("cache-{cache}-ranks-{ranks}"));
            let (ok, text) = run(ranks, scene, &out, &all);
            assert!(ok, "{name}, cache {cache}, {ranks} ranks: {text}");
            let s = summary(&out);
            assert_eq!(s["elements"], elements);
            assert_eq!(s["ranks"]["ranks"], ranks);
            let owned: u64 = s["ranks"]["points_owned"]
                .as_array()
                .expect("points_owned")
                .iter()
                .map(|v| v.as_u64().expect("a count"))
                .sum();
            assert_eq!(owned, elements as u64, "every point owned once");
            if ranks > 1 && migrating {
                let moved = s["ranks"]["migrations"].as_u64().expect("migrations");
                assert!(
                    moved > 0,
                    "{name}, cache {cache}, {ranks} ranks: no point moved"
                );
            }
            let csv = read(&out, "stress_strain.csv");
            let stress = read(&out, "final_stress.csv");
            match &first {
                None => first = Some((out, csv, stress)),
                Some((one, csv1, stress1)) => {
                    assert!(
                        &csv == csv1,
                        "{name}, cache {cache}: the curve on {ranks} ranks differs from 1 rank's"
                    );
                    assert!(&stress == stress1, "{name}, cache {cache}: final stresses");
                    let s1 = summary(one);
                    for key in ["exact_relaxations", "force_evaluations", "plastic_events"] {
                        assert_eq!(s[key], s1[key], "{name}, cache {cache}: {key}");
                    }
                    if cache == "true" {
                        assert_eq!(s["cache"]["hits"], s1["cache"]["hits"], "cache hits");
                    }
                }
            }
        }
    }
}

#[test]
fn the_cube_is_bitwise_the_same_on_1_2_and_3_ranks() {
    bitwise_on_1_2_3_ranks("mpi-cube", CUBE, CUBE_SETS, 48);
}

/// The quasi-static solver: every rank assembles and solves the same system from the same
/// gathered stresses and tangents.
const QUASI_STATIC_SETS: &[&str] = &[
    "mesh.divisions=[1,1,2]",
    "solver.kind=quasi-static",
    "solver.strain_step=2e-3",
    "balance.every_steps=2",
    "balance.min_gain=0",
    "time.max_steps=6",
    "output.fields_at=[]",
    "output.final_fields=false",
];

#[test]
fn the_quasi_static_cube_is_bitwise_the_same_on_1_2_and_3_ranks() {
    // (whether the balancing finds a move worth making depends on the measured times, which
    // on 12 points are noise: the curves must agree either way)
    bitwise_on_ranks("mpi-quasi-static", CUBE, QUASI_STATIC_SETS, 12, false);
}

#[test]
fn the_720_element_bar_is_bitwise_the_same_on_1_2_and_3_ranks() {
    bitwise_on_1_2_3_ranks("mpi-bar", BAR, BAR_SETS, 720);
}

/// Starts a 2-rank cube run that checkpoints every 10 steps, waits for its first
/// checkpoint, and stops it with SIGTERM to each rank, as a batch system's end-of-job signal
/// reaches every process of the job. (Open MPI 4.1.4's mpirun, signalled itself, was seen
/// not to pass the signal on while the ranks were migrating points; it kills the ranks a
/// second after they end unless told to wait, `odls_base_sigkill_timeout`, docs/scaling.md.)
/// Either way a whole checkpoint remains.
fn interrupted_two_rank_run(out: &Path) {
    let lib = format!("library=\"{}\"", library().display());
    let mut args = vec!["run", CUBE, "--quiet", "--threads", "1", "--overwrite"];
    args.extend(["--out", out.to_str().expect("utf-8"), "--set", &lib]);
    let long = ["time.max_steps=400", "checkpoint.every_steps=10"];
    for s in CUBE_SETS
        .iter()
        .filter(|s| !s.starts_with("time."))
        .chain(&long)
    {
        args.extend(["--set", s]);
    }
    let wait = ["--mca", "odls_base_sigkill_timeout", "60"];
    let mut child = spawn(&wait, 2, &args, Stdio::null());
    let start = Instant::now();
    while !out.join("checkpoint.mstzckpt").exists() {
        assert!(start.elapsed() < Duration::from_secs(120), "no checkpoint");
        std::thread::sleep(Duration::from_millis(50));
    }
    let ranks = children_of(child.id());
    assert_eq!(ranks.len(), 2, "mpirun's children: {ranks:?}");
    for rank in ranks {
        // SAFETY: signalling a process this test started (through mpirun).
        unsafe {
            libc::kill(rank, libc::SIGTERM);
        }
    }
    let status = child.wait().expect("mpirun ends");
    assert!(!status.success(), "the run finished before it was stopped");
}

/// The processes whose parent is `pid` (from /proc).
fn children_of(pid: u32) -> Vec<i32> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(child) = entry.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let status = std::fs::read_to_string(entry.path().join("status")).unwrap_or_default();
        let parent = status
            .lines()
            .find_map(|l| l.strip_prefix("PPid:"))
            .and_then(|v| v.trim().parse::<u32>().ok());
        if parent == Some(pid) {
            out.push(child);
        }
    }
    out.sort_unstable();
    out
}

#[test]
fn a_two_rank_checkpoint_resumes_bitwise_on_two_ranks_and_is_refused_on_three() {
    let dir = scratch("mpi-resume");
    let reference = dir.join("reference");
    let mut sets: Vec<&str> = CUBE_SETS
        .iter()
        .copied()
        .filter(|s| !s.starts_with("time."))
        .collect();
    sets.push("time.max_steps=400");
    let (ok, text) = run(1, CUBE, &reference, &sets);
    assert!(ok, "{text}");

    let out = dir.join("stopped");
    interrupted_two_rank_run(&out);
    let s = summary(&out);
    assert_eq!(s["status"], "interrupted", "{s}");
    let step = s["steps"].as_u64().expect("steps");
    assert!(
        std::fs::read_dir(out.join("checkpoint.ranks"))
            .expect("the other rank's part")
            .count()
            >= 1
    );
    let resume = ["run", "--resume", out.to_str().expect("utf-8"), "--quiet"];
    let (ok, text) = mpirun(3, &resume);
    assert!(!ok, "resumed on 3 ranks: {text}");
    assert!(
        text.contains("written by 2 ranks and this run has 3") && text.contains("mpirun -np 2"),
        "{text}"
    );
    let mut on_two = resume.to_vec();
    on_two.extend(["--threads", "1"]);
    let (ok, text) = mpirun(2, &on_two);
    assert!(ok, "resume on 2 ranks (stopped at step {step}): {text}");
    assert!(
        read(&out, "stress_strain.csv") == read(&reference, "stress_strain.csv"),
        "the resumed curve differs from the uninterrupted one"
    );
    assert!(read(&out, "final_stress.csv") == read(&reference, "final_stress.csv"));
    assert!(
        !out.join("checkpoint.mstzckpt").exists(),
        "a finished run keeps no checkpoint"
    );
}

#[test]
fn a_point_that_fails_on_any_rank_stops_every_rank_naming_it() {
    let dir = scratch("mpi-fail");
    let failing = [
        "relaxation.on_nonconvergence=\"fail\"",
        "relaxation.max_iterations=1",
        "relaxation.ftol=1e-12",
    ];
    let mut said = Vec::new();
    for ranks in [1, 2] {
        let out = dir.join(format!("ranks-{ranks}"));
        let mut sets = CUBE_SETS.to_vec();
        sets.extend(failing);
        library();
        let start = Instant::now();
        let (ok, text) = run(ranks, CUBE, &out, &sets);
        assert!(!ok, "{text}");
        assert!(start.elapsed() < Duration::from_secs(120), "took too long");
        let s = summary(&out);
        assert_eq!(s["status"], "failed", "{s}");
        let message = s["message"].as_str().expect("a message").to_string();
        assert!(
            message.contains("step 1: element ") && message.contains("did not converge"),
            "{message}"
        );
        // (on 2 ranks rank 0 reports the owner's error as "rank 1: …" when it is not its own)
        said.push(message.trim_start_matches("rank 1: ").to_string());
    }
    assert_eq!(said[0], said[1], "the same point named on 1 and 2 ranks");
}

#[test]
fn more_ranks_than_points_or_cells_are_refused_by_name() {
    let dir = scratch("mpi-too-many");
    let one_box = ["mesh.divisions=[1,1,1]", "time.max_steps=5"];
    let (ok, text) = run(7, CUBE, &dir.join("points"), &one_box);
    assert!(!ok);
    assert!(text.contains("7 ranks for 6 quadrature points"), "{text}");
    let mut one_cell = one_box.to_vec();
    one_cell.extend(["cells.assignment=\"single\"", "cache.enabled=true"]);
    let (ok, text) = run(2, CUBE, &dir.join("cells"), &one_cell);
    assert!(!ok);
    assert!(
        text.contains("2 ranks for 1 library cells in use"),
        "{text}"
    );
    let s = summary(&dir.join("cells"));
    assert_eq!(s["stage"], "ranks");
}

#[test]
fn a_rank_that_dies_ends_the_run_with_an_error_not_a_hang() {
    let dir = scratch("mpi-dies");
    let out = dir.join("run");
    let lib = format!("library=\"{}\"", library().display());
    let out_arg = out.to_str().expect("utf-8");
    let mut args = vec!["run", CUBE, "--quiet", "--threads", "1", "--overwrite"];
    args.extend([
        "--out",
        out_arg,
        "--set",
        &lib,
        "--set",
        "mesh.divisions=[2,2,2]",
    ]);
    let mut child = spawn(&[], 2, &args, Stdio::piped());
    let start = Instant::now();
    while !out.join("stress_strain.csv").exists() {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the run never started"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    // kill rank 1: the mstz process whose parent is mpirun and whose rank is 1
    let ranks = Command::new("pgrep")
        .args(["-P", &child.id().to_string()])
        .output()
        .expect("pgrep runs");
    let pids: Vec<i32> = String::from_utf8_lossy(&ranks.stdout)
        .split_whitespace()
        .filter_map(|p| p.parse().ok())
        .collect();
    let victim = pids
        .iter()
        .copied()
        .find(|p| {
            std::fs::read(format!("/proc/{p}/environ"))
                .is_ok_and(|e| e.split(|&b| b == 0).any(|v| v == b"OMPI_COMM_WORLD_RANK=1"))
        })
        .expect("rank 1's process");
    // SAFETY: killing a process this test started.
    unsafe {
        libc::kill(victim, libc::SIGKILL);
    }
    let killed = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("mpirun waits") {
            assert!(!status.success(), "the run succeeded without its rank");
            break;
        }
        assert!(
            killed.elapsed() < Duration::from_secs(60),
            "the run hangs with a dead rank"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().expect("stderr"), &mut err).ok();
    assert!(err.contains("signal 9") || err.contains("Killed"), "{err}");
}

/// scripts/slurm-run.sh outside Slurm: the run line a batch job gives `srun`, through
/// `mpirun` on two ranks (no Slurm daemon runs here).
#[test]
fn the_batch_script_runs_a_scene_over_two_ranks() {
    let out = scratch("mpi-batch").join("run");
    let lib = format!("library=\"{}\"", library().display());
    let mut sets = vec!["--set".to_string(), lib];
    for s in [
        "mesh.divisions=[2,2,2]",
        "time.max_steps=20",
        "output.fields_at=[]",
    ] {
        sets.extend(["--set".to_string(), s.to_string()]);
    }
    let status = Command::new("bash")
        .arg("scripts/slurm-run.sh")
        .arg(CUBE)
        .arg(&out)
        .args(&sets)
        .arg("--quiet")
        .env("MSTZ", env!("CARGO_BIN_EXE_mstz"))
        .env("MSTZ_RANKS", "2")
        .env("MSTZ_MPIRUN_OPTIONS", "--allow-run-as-root --oversubscribe")
        .env("MSTZ_THREADS", "1")
        .env_remove("SLURM_JOB_ID")
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .status()
        .expect("bash runs the script");
    assert!(status.success(), "{status}");
    let s = summary(&out);
    assert_eq!(s["status"], "stopped-at-max-steps", "{s}");
    assert_eq!(s["ranks"]["ranks"], 2, "{s}");
}
