//! STZ diagnostics from the physics: affine maps give D²_min = 0 and per-atom F = F, a real
//! plastic event gives large D²_min on the atoms that moved, periodic k-means keeps a cluster
//! that straddles a box face whole and is deterministic, and a run's HTML report renders in
//! a headless browser with all its images.

mod common;

use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use mstz::diagnostics::clusters::{periodic_kmeans, unwrap_clusters};
use mstz::diagnostics::local::{Pair, d2min, reference_neighbours, window_cutoff, windowed_f};
use mstz::stress::{ExactService, PointState, ServiceSettings, StressService};

use common::{mat, mstz, reference_glass, save_library, scratch};

/// The paper's window, h = 5 Å in σ_AA = 3.385 Å.
const H: f64 = 5.0 / 3.385;

#[test]
fn affine_map_gives_zero_d2min_and_the_macroscopic_f() {
    let glass = reference_glass();
    let h0 = *glass.cell.matrix();
    let s0 = glass.scaled_positions();
    let f = mat([1.03, 0.02, 0.21, -0.01, 0.97, 0.05, 0.0, 0.04, 1.01]);
    let pair = Pair::new(h0, f * h0, &s0, &s0);
    let d2_list = reference_neighbours(&h0, &s0, 2.5);
    let window_list = reference_neighbours(&h0, &s0, window_cutoff(H));
    // The window reaches past half the box: atoms see two images of the same neighbour,
    // which a minimum-image search would miss.
    let repeated = window_list
        .iter()
        .filter(|list| {
            let mut js: Vec<u32> = list.iter().map(|n| n.j).collect();
            js.sort_unstable();
            js.windows(2).any(|w| w[0] == w[1])
        })
        .count();
    assert!(
        repeated > s0.len() / 2,
        "{repeated} atoms see a neighbour twice"
    );
    let d2 = d2min(&pair, &d2_list);
    let window = windowed_f(&pair, &window_list, H);
    let mut worst_d2 = 0.0f64;
    let mut worst_f = 0.0f64;
    for (a, b) in d2.iter().zip(&window) {
        let (a, b) = (a.expect("valid atom"), b.expect("valid atom"));
        worst_d2 = worst_d2.max(a.residual);
        worst_f = worst_f
            .max((a.f - f).abs().max())
            .max((b.f - f).abs().max());
    }
    assert!(worst_d2 < 1e-24, "D2min under an affine map: {worst_d2:e}");
    assert!(
        worst_f < 1e-12,
        "per-atom F off the macroscopic F by {worst_f:e}"
    );
}

#[test]
fn wrapping_and_rigid_drift_do_not_change_the_result() {
    // The same affine state written with atoms wrapped back into the box and all shifted
    // by a rigid translation: D2min still zero, F still F.
    let glass = reference_glass();
    let h0 = *glass.cell.matrix();
    let s0 = glass.scaled_positions();
    let shifted: Vec<[f64; 3]> = s0
        .iter()
        .map(|s| {
            let v = Vector3::new(s[0] + 0.37, s[1] - 0.21, s[2] + 0.05);
            [v.x - v.x.floor(), v.y - v.y.floor(), v.z - v.z.floor()]
        })
        .collect();
    let f = mat([1.0, 0.0, 0.6, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    let pair = Pair::new(h0, f * h0, &s0, &shifted);
    let list = reference_neighbours(&h0, &s0, 2.5);
    for fit in d2min(&pair, &list) {
        let fit = fit.unwrap();
        assert!(fit.residual < 1e-20 && (fit.f - f).abs().max() < 1e-10);
    }
}

/// Shears the reference glass quasi-statically until a relaxation reports a plastic event;
/// returns (states before and after the event, their F, and the F of the step before).
fn first_plastic_event() -> (PointState, PointState, Matrix3<f64>, Matrix3<f64>) {
    let glass = reference_glass();
    let service = ExactService::new(
        common::reference_library().potential(),
        ServiceSettings::default(),
    );
    let mut state = PointState::from_system(0, 0, &glass);
    let mut f = Matrix3::identity();
    for _ in 0..300 {
        let before = state.clone();
        let f_before = f;
        f[(0, 2)] += 5e-4;
        let r = service.evaluate(&mut state, &f).unwrap();
        if r.plastic_event {
            return (before, state, f_before, f);
        }
    }
    panic!("no plastic event below 15 % shear");
}

#[test]
fn a_plastic_event_gives_d2min_well_above_an_elastic_step() {
    let (before, after, f0, f1) = first_plastic_event();
    let h_before = f0 * before.h0;
    let h_after = f1 * after.h0;
    let list = reference_neighbours(&h_before, &before.scaled, 2.5);
    let event = d2min(
        &Pair::new(h_before, h_after, &before.scaled, &after.scaled),
        &list,
    );
    // An elastic step of the same size from the same state, for comparison.
    let service = ExactService::new(
        common::reference_library().potential(),
        ServiceSettings::default(),
    );
    let mut elastic = before.clone();
    let mut f_small = f0;
    f_small[(0, 2)] -= 5e-4;
    let r = service.evaluate(&mut elastic, &f_small).unwrap();
    assert!(!r.plastic_event);
    let quiet = d2min(
        &Pair::new(
            h_before,
            f_small * before.h0,
            &before.scaled,
            &elastic.scaled,
        ),
        &list,
    );
    let values = |v: &[Option<mstz::diagnostics::local::LocalFit>]| -> Vec<f64> {
        let mut x: Vec<f64> = v.iter().map(|f| f.unwrap().residual).collect();
        x.sort_by(f64::total_cmp);
        x
    };
    let (ev, qu) = (values(&event), values(&quiet));
    let max_event = *ev.last().unwrap();
    let max_quiet = *qu.last().unwrap();
    assert!(
        max_event > 0.05,
        "largest D2min across the event: {max_event:e} σ²"
    );
    assert!(
        max_event > 100.0 * max_quiet,
        "event {max_event:e} vs elastic step {max_quiet:e}"
    );
    // The atoms with the largest D2min are the ones the event moved most.
    let h = h_after;
    let moved: Vec<f64> = before
        .scaled
        .iter()
        .zip(&after.scaled)
        .map(|(a, b)| {
            let d = (Vector3::from(*b) - Vector3::from(*a)).map(|x| x - x.round());
            (h * d).norm()
        })
        .collect();
    let top = event
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.unwrap().residual.total_cmp(&b.1.unwrap().residual))
        .unwrap()
        .0;
    let mut sorted = moved.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    assert!(
        moved[top] > 5.0 * median,
        "the top-D2min atom moved {:.3e} σ, median {median:.3e}",
        moved[top]
    );
}

/// Eight tight blobs in a cubic box; blob 0 is centred on the x = 0 face.
fn blobs() -> (Matrix3<f64>, Vec<[f64; 3]>, Vec<usize>) {
    let l = 6.0;
    let h = Matrix3::from_diagonal_element(l);
    let centres = [
        [0.0, 0.5, 0.5],
        [0.25, 0.25, 0.25],
        [0.5, 0.75, 0.25],
        [0.75, 0.25, 0.75],
        [0.25, 0.75, 0.75],
        [0.5, 0.2, 0.6],
        [0.75, 0.7, 0.15],
        [0.3, 0.45, 0.0],
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut s = Vec::new();
    let mut truth = Vec::new();
    for (b, c) in centres.iter().enumerate() {
        for _ in 0..25 {
            let p: [f64; 3] = std::array::from_fn(|d| {
                let v: f64 = c[d] + rng.gen_range(-0.04..0.04);
                v - v.floor()
            });
            s.push(p);
            truth.push(b);
        }
    }
    (h, s, truth)
}

#[test]
fn a_cluster_across_a_box_face_stays_one_cluster() {
    let (h, s, truth) = blobs();
    // blob 0 really is cut by the face in wrapped coordinates
    let sides: Vec<bool> = (0..25).map(|i| s[i][0] > 0.5).collect();
    assert!(sides.contains(&true) && sides.contains(&false));
    let labels = periodic_kmeans(&h, &s, 8, 3).unwrap();
    for b in 0..8 {
        let ids: Vec<usize> = (0..s.len()).filter(|&i| truth[i] == b).collect();
        let first = labels[ids[0]];
        assert!(
            ids.iter().all(|&i| labels[i] == first),
            "blob {b} was split"
        );
        for other in 0..8 {
            if other != b {
                let j = (0..s.len()).find(|&i| truth[i] == other).unwrap();
                assert_ne!(labels[j], first, "blobs {b} and {other} merged");
            }
        }
    }
    // Unwrapped about their cluster centre, the blob's atoms are within its small radius.
    let s0: Vec<Vector3<f64>> = s.iter().map(|a| Vector3::from(*a)).collect();
    let un = unwrap_clusters(&s0, &labels, 8);
    let c = (0..25).fold(Vector3::zeros(), |a, i| a + un[i]) / 25.0;
    assert!(
        (0..25).all(|i| (h * (un[i] - c)).norm() < 0.5),
        "blob 0 unwrapped whole"
    );
}

#[test]
fn seeded_kmeans_is_deterministic() {
    let glass = reference_glass();
    let h = *glass.cell.matrix();
    let s = glass.scaled_positions();
    let a = periodic_kmeans(&h, &s, 8, 42).unwrap();
    let b = periodic_kmeans(&h, &s, 8, 42).unwrap();
    assert_eq!(a, b);
    let sizes: Vec<usize> = (0..8)
        .map(|c| a.iter().filter(|&&l| l == c).count())
        .collect();
    assert!(sizes.iter().all(|&n| n >= 10), "cluster sizes {sizes:?}");
    // Labels are numbered by first appearance.
    assert_eq!(a[0], 0);
    assert!(periodic_kmeans(&h, &s, 0, 1).is_err());
    assert!(periodic_kmeans(&h, &s, 251, 1).is_err());
}

const SCENE: &str = r#"
title = "diagnostics test: simple shear of a tiny cube"
library = "LIB"
[mesh]
kind = "box"
size = [1e-7, 1e-7, 1e-7]
divisions = [1, 1, 1]
[cells]
assignment = "single"
orientation = "identity"
[relaxation]
minimiser = "newton"
[loading]
axis = "z"
component = "x"
ends = "one"
grips = "clamped"
rate = 1e9
program = [{ strain = 0.12 }]
[output]
progress = false
final_fields = false
[diagnostics]
elements = [2]
most_plastic = 1
at = [0.04, 0.08, 0.12]
k = 4
"#;

/// Headless Chromium, if present (scripts/test.sh installs Debian's `chromium`).
fn chromium() -> Option<String> {
    ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|c| {
            std::process::Command::new(c)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .map(String::from)
}

#[test]
fn a_run_writes_the_report_and_it_renders_with_all_images() {
    let dir = scratch("diagnostics-run");
    let lib = save_library(&common::reference_library(), &dir);
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, SCENE.replace("LIB", &lib.display().to_string())).unwrap();
    let out = dir.join("run");
    let (ok, stdout, stderr) = mstz(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(ok, "{stdout}\n{stderr}");
    for f in [
        "clusters/index.html",
        "clusters.csv",
        "clusters/snapshots.mstzsnap",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert!(summary["phases_seconds"]["diagnostics"].as_f64().unwrap() > 0.0);
    // element 2 plus the most plastic other cell, each at reference + 3 strains, k = 4
    let csv = std::fs::read_to_string(out.join("clusters.csv")).unwrap();
    let rows = csv.lines().count() - 1;
    assert_eq!(rows, 2 * 4 * 4, "{csv}");
    let dumps: Vec<_> = std::fs::read_dir(out.join("clusters/dumps"))
        .unwrap()
        .collect();
    assert_eq!(dumps.len(), 8);
    // The reference dump: D2min zero, F the identity.
    let first =
        std::fs::read_to_string(out.join("clusters/dumps/element_2_step_0000000.dump")).unwrap();
    let header: Vec<&str> = first.lines().nth(8).unwrap().split_whitespace().collect();
    let d2 = header.iter().position(|c| *c == "d2min").unwrap() - 2;
    let row: Vec<f64> = first
        .lines()
        .nth(9)
        .unwrap()
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(row[d2].abs() < 1e-20, "reference D2min {}", row[d2]);
    // Rebuilding from the snapshots gives the same CSV.
    std::fs::remove_file(out.join("clusters.csv")).unwrap();
    let (ok, stdout, stderr) = mstz(&["report", "clusters", out.to_str().unwrap()]);
    assert!(ok, "{stdout}\n{stderr}");
    assert_eq!(
        std::fs::read_to_string(out.join("clusters.csv")).unwrap(),
        csv
    );
    // The page renders with every image decoded.
    let Some(browser) = chromium() else {
        panic!("headless chromium is needed for this test (scripts/test.sh installs it)");
    };
    let page = out.join("clusters/index.html").canonicalize().unwrap();
    let profile = dir.join("chromium-profile");
    let dom = std::process::Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--virtual-time-budget=10000",
            &format!("--user-data-dir={}", profile.display()),
            "--dump-dom",
            &format!("file://{}", page.display()),
        ])
        .output()
        .unwrap();
    let dom = String::from_utf8_lossy(&dom.stdout);
    let attr = |name: &str| -> usize {
        let key = format!("{name}=\"");
        let at = dom
            .find(&key)
            .unwrap_or_else(|| panic!("{name} not set: {dom:.300}"));
        dom[at + key.len()..]
            .split('"')
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    let total = attr("data-images-total");
    // per cell: 4 projections, 4 time series, 1 histogram; and the pooled histogram
    assert_eq!(total, 2 * 9 + 1);
    assert_eq!(attr("data-images-loaded"), total);
}

#[test]
fn without_a_diagnostics_table_nothing_is_computed() {
    let dir = scratch("diagnostics-none");
    let lib = save_library(&common::reference_library(), &dir);
    let scene = dir.join("scene.toml");
    let text = SCENE.split("[diagnostics]").next().unwrap();
    let text = text
        .replace("LIB", &lib.display().to_string())
        .replace("0.12", "0.01");
    std::fs::write(&scene, text).unwrap();
    let out = dir.join("run");
    let (ok, stdout, stderr) = mstz(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(ok, "{stdout}\n{stderr}");
    assert!(!out.join("clusters").exists() && !out.join("clusters.csv").exists());
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["phases_seconds"]["diagnostics"].as_f64(), Some(0.0));
    let (ok, _, stderr) = mstz(&["report", "clusters", out.to_str().unwrap()]);
    assert!(!ok && stderr.contains("[diagnostics]"), "{stderr}");
}
