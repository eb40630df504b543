//! VTU/PVD output of the committed coarse Gmsh mesh, checked with Python's XML parser (the
//! check is skipped, with a note, where `python3` is not available).

use std::path::Path;
use std::process::Command;

use mstz::io::gmsh::read_msh;
use mstz::io::vtu::{PvdWriter, VtuField, write_vtu};

/// Parses `vtu` and `pvd` with xml.dom.minidom and checks counts, attributes and array
/// lengths; prints "ok" on success.
const CHECK: &str = r#"
import sys, xml.dom.minidom as m
vtu, pvd, n_points, n_cells = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
doc = m.parse(vtu)
root = doc.documentElement
assert root.tagName == "VTKFile" and root.getAttribute("type") == "UnstructuredGrid"
piece = doc.getElementsByTagName("Piece")[0]
assert int(piece.getAttribute("NumberOfPoints")) == n_points
assert int(piece.getAttribute("NumberOfCells")) == n_cells
def values(a):
    return "".join(c.data for c in a.childNodes if c.nodeType == c.TEXT_NODE).split()
arrays = {a.getAttribute("Name"): a for a in doc.getElementsByTagName("DataArray")}
expect = {"u": 3 * n_points, "stress": 9 * n_cells, "volume": n_cells,
          "connectivity": 4 * n_cells, "offsets": n_cells, "types": n_cells}
for name, count in expect.items():
    got = len(values(arrays[name]))
    assert got == count, (name, got, count)
assert arrays["stress"].getAttribute("NumberOfComponents") == "9"
assert set(values(arrays["types"])) == {"10"}
pts = doc.getElementsByTagName("Points")[0].getElementsByTagName("DataArray")[0]
assert len(values(pts)) == 3 * n_points
assert max(int(v) for v in values(arrays["connectivity"])) == n_points - 1
vol = sum(float(v) for v in values(arrays["volume"]))
assert abs(vol - 2.76e-10) < 1e-12, vol
c = m.parse(pvd)
sets = c.getElementsByTagName("DataSet")
assert [s.getAttribute("file") for s in sets] == ["fields/step0.vtu", "fields/step1.vtu"]
assert float(sets[1].getAttribute("timestep")) == 1.5e-9
print("ok")
"#;

fn python_available() -> bool {
    Command::new("python3")
        .args(["-c", "import xml.dom.minidom"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

#[test]
fn vtu_and_pvd_parse_as_xml() {
    let mesh_path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/meshes/notched-bar-coarse.msh");
    let mesh = read_msh(&mesh_path, 1e-3).expect("mesh");
    let dir = tempfile::tempdir().expect("temp dir");
    let (np, nc) = (mesh.node_count(), mesh.element_count());
    let u: Vec<f64> = mesh
        .nodes
        .iter()
        .flat_map(|p| [p.x * 1e-3, 0.0, -p.z * 1e-4])
        .collect();
    let stress: Vec<f64> = (0..9 * nc).map(|i| (i % 9) as f64 * 1e6 + 0.125).collect();
    let volume: Vec<f64> = (0..nc).map(|e| mesh.volume(e)).collect();
    let mut pvd = PvdWriter::new(&dir.path().join("fields.pvd"));
    for (step, time) in [(0, 0.0), (1, 1.5e-9)] {
        let name = format!("fields/step{step}.vtu");
        write_vtu(
            &dir.path().join(&name),
            &mesh.nodes,
            &mesh.tets,
            &[VtuField {
                name: "u",
                components: 3,
                data: &u,
            }],
            &[
                VtuField {
                    name: "stress",
                    components: 9,
                    data: &stress,
                },
                VtuField {
                    name: "volume",
                    components: 1,
                    data: &volume,
                },
            ],
        )
        .expect("vtu");
        pvd.add(time, &name).expect("pvd");
    }
    if !python_available() {
        println!("note: python3 with xml.dom.minidom not found; XML parse check skipped");
        return;
    }
    let out = Command::new("python3")
        .arg("-c")
        .arg(CHECK)
        .arg(dir.path().join("fields/step1.vtu"))
        .arg(pvd.path())
        .arg(np.to_string())
        .arg(nc.to_string())
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success() && String::from_utf8_lossy(&out.stdout).trim() == "ok",
        "python check failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
