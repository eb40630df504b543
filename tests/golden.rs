//! Golden outputs: the physics of three runs, pinned bitwise. Each run's `stress_strain.csv`
//! (CRC-32 and length) and its summary's counts of exact relaxations and force evaluations
//! are compared with tests/golden/outputs.toml. When a change moves results on purpose,
//! regenerate the file and say why in the commit that changes it:
//!
//! ```sh
//! MSTZ_UPDATE_GOLDEN=1 cargo test --release --test golden
//! ```
//!
//! The runs use the default library (`LibrarySpec::default()`, bitwise the same on any
//! thread count): cache/library.mstzlib when it is that library, else one built once under
//! target/. The `newton` solves use the CPU's AVX2/FMA kernels where it
//! has them, so the pinned bits are those of an x86_64 CPU with AVX2 and FMA.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mstz::rs_cell::{Library, LibrarySpec};

use serde::{Deserialize, Serialize};

const GOLDEN: &str = "tests/golden/outputs.toml";

/// One pinned run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Golden {
    /// The `mstz run` arguments after `--out DIR` (for the reader; the test uses `args`).
    command: String,
    stress_strain_crc32: String,
    stress_strain_bytes: u64,
    exact_relaxations: u64,
    force_evaluations: u64,
}

/// The pinned runs: name and `mstz run` arguments (the output folder is added).
fn runs() -> Vec<(&'static str, Vec<&'static str>)> {
    let quiet = [
        "--set",
        "output.fields_at=[]",
        "--set",
        "output.maps_at=[]",
        "--set",
        "output.final_fields=false",
    ];
    let cached = [
        "--set",
        "relaxation.guess=\"extrapolate\"",
        "--set",
        "cache.enabled=true",
        "--set",
        "cache.tolerance=0.04",
        "--set",
        "cache.trust_radius=8e-3",
        "--set",
        "cache.max_radius=3.2e-2",
        "--set",
        "cache.marker_radius=2e-3",
    ];
    let mut default_job = vec!["configs/default.toml"];
    default_job.extend_from_slice(&quiet);
    let mut cube = vec![
        "configs/cube-cyclic-shear.toml",
        "--set",
        "mesh.divisions=[2,2,2]",
        "--set",
        "loading.repeat=1",
        "--set",
        "cache.event_radius=8e-3",
        "--set",
        "relaxation.ftol=1e-4",
    ];
    cube.extend_from_slice(&quiet);
    cube.extend_from_slice(&cached);
    let mut bar = vec![
        "configs/notched-bar-generated.toml",
        "--set",
        "mesh.nx=20",
        "--set",
        "mesh.nz=6",
        "--set",
        "relaxation.minimiser=\"newton\"",
        "--set",
        "loading.program=[{strain=0.02}]",
    ];
    bar.extend_from_slice(&quiet);
    bar.extend_from_slice(&cached);
    vec![
        ("default-job", default_job),
        ("cube-cyclic-shear-cached", cube),
        ("notched-bar-720-cached-2pct", bar),
    ]
}

/// The default library: cache/library.mstzlib if it is one (another `library build` may
/// have replaced it), else target/golden-library.mstzlib, built here when it is missing.
fn default_library() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let is_default = |p: &Path| Library::load(p).is_ok_and(|l| l.spec == LibrarySpec::default());
    for path in [
        root.join("cache/library.mstzlib"),
        root.join("target/golden-library.mstzlib"),
    ] {
        if is_default(&path) {
            return path;
        }
    }
    let path = root.join("target/golden-library.mstzlib");
    let lib = Library::build(&LibrarySpec::default(), false).expect("the default library builds");
    lib.save(&path).expect("the library is saved");
    path
}

/// Runs one pinned scene and reads what is pinned of it.
fn measure(name: &str, args: &[&str], library: &Path) -> Golden {
    let dir = common::scratch(&format!("golden-{name}"));
    let out = dir.join("run");
    let library = format!("library=\"{}\"", library.display());
    let mut all = vec!["run", "--quiet", "--out", out.to_str().expect("utf-8")];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--set", &library]);
    let (ok, _, err) = common::mstz(&all);
    assert!(ok, "{name}: {err}");
    let csv = std::fs::read(out.join("stress_strain.csv")).expect("stress_strain.csv");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).expect("summary"))
            .expect("summary.json parses");
    let count = |key: &str| {
        summary[key]
            .as_u64()
            .unwrap_or_else(|| panic!("{name}: {key}"))
    };
    Golden {
        command: format!("mstz run --out DIR {}", args.join(" ")),
        stress_strain_crc32: format!("{:08x}", crc32fast::hash(&csv)),
        stress_strain_bytes: csv.len() as u64,
        exact_relaxations: count("exact_relaxations"),
        force_evaluations: count("force_evaluations"),
    }
}

/// Whether this CPU takes the code paths the pins were made with.
fn pinned_cpu() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[test]
fn pinned_runs_give_the_pinned_physics() {
    let update = std::env::var_os("MSTZ_UPDATE_GOLDEN").is_some();
    if !pinned_cpu() {
        assert!(
            !update,
            "pin the golden outputs on x86_64 with AVX2 and FMA only"
        );
        println!("note: the golden outputs are pinned on x86_64 with AVX2 and FMA; skipped");
        return;
    }
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(GOLDEN);
    let library = default_library();
    let measured: BTreeMap<String, Golden> = runs()
        .iter()
        .map(|(name, args)| (name.to_string(), measure(name, args, &library)))
        .collect();
    if update {
        let text = format!(
            "# Golden outputs of tests/golden.rs; regenerate with\n\
             # MSTZ_UPDATE_GOLDEN=1 cargo test --release --test golden\n\n{}",
            toml::to_string(&measured).expect("serialises")
        );
        std::fs::write(&path, text).expect("writes the golden file");
        println!("wrote {}", path.display());
        return;
    }
    let text = std::fs::read_to_string(&path).expect("tests/golden/outputs.toml");
    let pinned: BTreeMap<String, Golden> = toml::from_str(&text).expect("golden file parses");
    let mut moved = Vec::new();
    for (name, m) in &measured {
        let p = pinned
            .get(name)
            .unwrap_or_else(|| panic!("{name} is not in {GOLDEN}"));
        if p != m {
            moved.push(format!("{name}:\n  pinned   {p:?}\n  measured {m:?}"));
        }
    }
    assert!(
        moved.is_empty(),
        "results moved (if on purpose: MSTZ_UPDATE_GOLDEN=1 cargo test --release --test \
         golden, and say why in the commit):\n{}",
        moved.join("\n")
    );
}
