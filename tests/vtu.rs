//! VTU/PVD output read back by a real reader: meshio (from PyPI), in every encoding, on the
//! committed coarse Gmsh mesh and on a run's snapshots. `scripts/test.sh` installs meshio into
//! a virtual environment and names its interpreter in `MSTZ_TEST_PYTHON`; there a missing
//! reader fails the test. Run alone without it, the test looks for meshio in `python3` and
//! skips, with a note, where there is none.

mod common;

use std::path::Path;
use std::process::Command;

use mstz::io::gmsh::read_msh;
use mstz::io::vtu::{PvdWriter, VtuEncoding, VtuField, write_vtu};

/// Reads `vtu` with meshio and compares every array with `expected` (JSON: points, tets,
/// point and cell arrays by name, with their dtype kind); checks the `.pvd` with ElementTree.
/// Prints "ok" on success.
const CHECK: &str = r#"
import sys, json, meshio, numpy as np, xml.etree.ElementTree as ET
vtu, expected_path, pvd = sys.argv[1], sys.argv[2], sys.argv[3]
want = json.load(open(expected_path))
m = meshio.read(vtu)
assert np.array_equal(m.points, np.array(want["points"])), "points"
assert [b.type for b in m.cells] == ["tetra"], [b.type for b in m.cells]
assert np.array_equal(m.cells[0].data, np.array(want["tets"])), "connectivity"
for name, (kind, values) in want["point_data"].items():
    got = m.point_data[name]
    assert got.dtype.kind == kind, (name, got.dtype)
    assert np.array_equal(got.reshape(len(got), -1), np.array(values, dtype=float if kind == "f" else int).reshape(len(got), -1), equal_nan=(kind == "f")), name
for name, (kind, values) in want["cell_data"].items():
    got = m.cell_data[name][0]
    assert got.dtype.kind == kind, (name, got.dtype)
    assert np.array_equal(got.reshape(len(got), -1), np.array(values, dtype=float if kind == "f" else int).reshape(len(got), -1), equal_nan=(kind == "f")), name
if pvd != "-":
    sets = ET.parse(pvd).getroot().find("Collection").findall("DataSet")
    assert [s.get("file") for s in sets] == want["pvd_files"], [s.get("file") for s in sets]
print("ok")
"#;

/// The interpreter with meshio, or None (the check is skipped) outside scripts/test.sh.
fn reader() -> Option<String> {
    if let Ok(python) = std::env::var("MSTZ_TEST_PYTHON") {
        return Some(python);
    }
    let found = Command::new("python3")
        .args(["-c", "import meshio, numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if found {
        Some("python3".into())
    } else {
        println!("note: python3 with meshio not found (scripts/test.sh installs it); skipped");
        None
    }
}

fn check(python: &str, vtu: &Path, expected: &serde_json::Value, pvd: Option<&Path>) {
    let json_path = vtu.with_extension("expected.json");
    std::fs::write(&json_path, expected.to_string()).expect("expected values");
    let out = Command::new(python)
        .arg("-c")
        .arg(CHECK)
        .arg(vtu)
        .arg(&json_path)
        .arg(pvd.map_or("-".into(), |p| p.display().to_string()))
        .output()
        .expect("the reader runs");
    assert!(
        out.status.success() && String::from_utf8_lossy(&out.stdout).trim() == "ok",
        "meshio check of {} failed:\n{}\n{}",
        vtu.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn meshio_reads_every_encoding_exactly() {
    let Some(python) = reader() else { return };
    let mesh_path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/meshes/notched-bar-coarse.msh");
    let mesh = read_msh(&mesh_path, 1e-3).expect("mesh");
    let dir = tempfile::tempdir().expect("temp dir");
    let nc = mesh.element_count();
    let u: Vec<f64> = mesh
        .nodes
        .iter()
        .flat_map(|p| [p.x * 1e-3 / 3.0, 0.0, -p.z * 1e-4])
        .collect();
    let mut stress: Vec<f64> = (0..9 * nc).map(|i| (i % 9) as f64 * 1e6 + 0.1).collect();
    stress[4] = f64::NAN;
    let volume: Vec<f64> = (0..nc).map(|e| mesh.volume(e)).collect();
    let events: Vec<i32> = (0..nc as i32).map(|e| (e * 7919) % 13 - 2).collect();
    let expected = serde_json::json!({
        "points": mesh.nodes.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>(),
        "tets": mesh.tets,
        "point_data": { "u": ["f", u] },
        // JSON has no NaN: the reader's NaN is compared as null → NaN by numpy
        "cell_data": {
            "stress": ["f", stress.iter().map(|v| if v.is_nan() { None } else { Some(*v) }).collect::<Vec<_>>()],
            "volume": ["f", volume],
            "plastic_events": ["i", events],
        },
        "pvd_files": ["fields/zlib.vtu", "fields/binary.vtu", "fields/ascii.vtu"],
    });
    let mut pvd = PvdWriter::new(&dir.path().join("fields.pvd"));
    for (k, (encoding, name)) in [
        (VtuEncoding::Zlib, "zlib"),
        (VtuEncoding::Binary, "binary"),
        (VtuEncoding::Ascii, "ascii"),
    ]
    .into_iter()
    .enumerate()
    {
        let file = format!("fields/{name}.vtu");
        write_vtu(
            &dir.path().join(&file),
            &mesh.nodes,
            &mesh.tets,
            &[VtuField::float("u", 3, &u)],
            &[
                VtuField::float("stress", 9, &stress),
                VtuField::float("volume", 1, &volume),
                VtuField::int("plastic_events", 1, &events),
            ],
            encoding,
        )
        .expect("vtu");
        pvd.add(k as f64 * 1.5e-9, &file).expect("pvd");
    }
    for name in ["zlib", "binary", "ascii"] {
        let vtu = dir.path().join(format!("fields/{name}.vtu"));
        check(&python, &vtu, &expected, Some(pvd.path()));
    }
    let size = |name: &str| {
        std::fs::metadata(dir.path().join(format!("fields/{name}.vtu")))
            .expect("written")
            .len()
    };
    assert!(
        size("zlib") < size("binary") && size("binary") < size("ascii"),
        "sizes zlib {} binary {} ascii {}",
        size("zlib"),
        size("binary"),
        size("ascii")
    );
}

/// A short run of `steps` steps with `output.fields_every = 3` into a scratch folder.
fn series_run(steps: usize) -> std::path::PathBuf {
    let dir = common::scratch(&format!("vtu-series-{steps}"));
    let lib = common::save_library(&common::reference_library(), &dir);
    let scene = common::small_box_scene(&dir, &lib, 0.05, steps);
    let out = dir.join("run");
    let (ok, _, err) = common::mstz(&[
        "run",
        scene.to_str().expect("utf-8"),
        "--quiet",
        "--out",
        out.to_str().expect("utf-8"),
        "--set",
        "output.fields_every=3",
        "--set",
        "output.vtu_encoding=\"zlib\"",
    ]);
    assert!(ok, "{err}");
    out
}

/// The files a run's fields.pvd lists, in order.
fn pvd_files(run: &Path) -> Vec<String> {
    let pvd = std::fs::read_to_string(run.join("fields.pvd")).expect("fields.pvd");
    pvd.match_indices("file=\"")
        .map(|(i, m)| {
            let rest = &pvd[i + m.len()..];
            rest[..rest.find('"').expect("quote")].to_string()
        })
        .collect()
}

/// Runs with `output.fields_every`: the regular series is listed in fields.pvd, the final
/// snapshot once (also when it falls on a regular one), and each file holds the run's own
/// numbers (the last one against `final_stress.csv`), integer fields as integers.
#[test]
fn a_run_writes_a_regular_series_that_meshio_reads() {
    let Some(python) = reader() else { return };
    let dir = series_run(6);
    assert_eq!(
        pvd_files(&dir),
        ["fields/step_0000003.vtu", "fields/step_0000006.vtu"]
    );
    let dir = series_run(7);
    assert_eq!(
        pvd_files(&dir),
        [
            "fields/step_0000003.vtu",
            "fields/step_0000006.vtu",
            "fields/step_0000007.vtu"
        ]
    );
    let script = r#"
import sys, meshio, numpy as np
m = meshio.read(sys.argv[1])
ev = m.cell_data["plastic_events"][0]
cell = m.cell_data["rs_cell"][0]
assert ev.dtype.kind == "i" and cell.dtype.kind == "i", (ev.dtype, cell.dtype)
assert len(ev) == 6 and ev.min() >= 0 and cell.min() >= 0
s = m.cell_data["cauchy_stress_mpa"][0].reshape(-1, 9)
print(" ".join(repr(float(v)) for v in s[:, 8]))  # zz of the row-major tensor
"#;
    let out = Command::new(&python)
        .arg("-c")
        .arg(script)
        .arg(dir.join("fields/step_0000007.vtu"))
        .output()
        .expect("reader runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let szz: Vec<f64> = String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .map(|t| t.parse().expect("number"))
        .collect();
    let csv = std::fs::read_to_string(dir.join("final_stress.csv")).expect("final_stress.csv");
    let want: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(3).expect("szz").parse().expect("number"))
        .collect();
    assert_eq!(szz.len(), 6);
    assert!(szz.iter().any(|v| *v != 0.0));
    assert_eq!(szz, want, "the VTU's σzz against final_stress.csv");
}
