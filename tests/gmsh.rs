//! Gmsh import of the committed notched-bar meshes (configs/meshes): element counts against
//! the paper's, node sets, volumes against the analytic value and the built-in generator,
//! renumbered node tags, and errors for malformed files.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use mstz::fe::{Mesh, NotchedBar};
use mstz::io::gmsh::{parse_msh, read_msh};

const LX: f64 = 3e-3;
const LY: f64 = 1e-4;
const LZ: f64 = 1e-3;
const LW: f64 = 0.8e-3;
const LH: f64 = 0.6e-3;

/// (Lx·Lz − Lw·Lh/2)·Ly: the arccos notch removes exactly Lw·Lh/2 of the X–Z section.
fn analytic_volume() -> f64 {
    (LX * LZ - LW * LH / 2.0) * LY
}

fn mesh_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs/meshes")
        .join(name)
}

fn load(name: &str) -> Mesh {
    read_msh(&mesh_path(name), 1e-3).unwrap_or_else(|e| panic!("{e}"))
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Checks one committed mesh against the specimen's geometry.
fn check_bar(mesh: &Mesh, paper_elements: usize) {
    let n = mesh.element_count();
    assert!(
        rel(n as f64, paper_elements as f64) <= 0.05,
        "{n} tetrahedra, paper {paper_elements}"
    );
    for set in [
        "xmin", "xmax", "ymin", "ymax", "zmin", "zmax", "notch", "bar",
    ] {
        assert!(
            !mesh.set(set).unwrap_or_else(|e| panic!("{e}")).is_empty(),
            "{set}"
        );
    }
    assert_eq!(mesh.set("bar").expect("bar").len(), mesh.node_count());
    let volume = mesh.total_volume();
    assert!(
        rel(volume, analytic_volume()) < 0.01,
        "volume {volume:e} vs {:e}",
        analytic_volume()
    );
    assert!(
        mesh.tets
            .iter()
            .enumerate()
            .all(|(e, _)| mesh.volume(e) > 0.0)
    );
    let x = |set: &str| -> Vec<f64> {
        mesh.set(set)
            .expect("set")
            .iter()
            .map(|&i| mesh.nodes[i as usize].x)
            .collect()
    };
    assert!(x("xmin").iter().all(|x| x.abs() < 1e-12));
    assert!(x("xmax").iter().all(|x| (x - LX).abs() < 1e-12));
    let area = |set: &str| mesh.set_area(mesh.set(set).expect("set"));
    assert!(rel(area("xmin"), LY * LZ) < 1e-6, "xmin {:e}", area("xmin"));
    assert!(rel(area("xmax"), LY * LZ) < 1e-6);
    assert!(rel(area("zmax"), LX * LY) < 1e-6);
    assert!(rel(area("zmin"), (LX - LW) * LY) < 1e-6);
    assert!(rel(area("ymin"), analytic_volume() / LY) < 0.01);
    // Notch nodes lie on z = (Lh/2)(1 + cos(2π|x − X0|/Lw)) (well conditioned in x).
    for &i in mesh.set("notch").expect("notch") {
        let p = mesh.nodes[i as usize];
        let t = 2.0 * std::f64::consts::PI * (p.x - LX / 2.0).abs() / LW;
        let z = LH / 2.0 * (1.0 + t.cos());
        assert!((p.z - z).abs() < 2e-6, "notch node {p:?}: curve z {z:e}");
    }
    let (lo, hi) = mesh.bounds();
    assert!((lo.norm()) < 1e-12 && (hi - nalgebra::Vector3::new(LX, LY, LZ)).norm() < 1e-12);
}

#[test]
fn coarse_mesh_matches_the_specimen() {
    let mesh = load("notched-bar-coarse.msh");
    check_bar(&mesh, 3396);
    println!(
        "coarse: {} tets, {} nodes, volume {:e} m^3 (analytic {:e})",
        mesh.element_count(),
        mesh.node_count(),
        mesh.total_volume(),
        analytic_volume()
    );
}

#[test]
fn fine_mesh_matches_the_specimen() {
    let mesh = load("notched-bar-fine.msh");
    check_bar(&mesh, 9344);
    println!(
        "fine: {} tets, {} nodes, volume {:e} m^3 (analytic {:e})",
        mesh.element_count(),
        mesh.node_count(),
        mesh.total_volume(),
        analytic_volume()
    );
}

#[test]
fn built_in_generator_has_the_same_volume() {
    let mesh = NotchedBar::paper(40, 1, 14).mesh().expect("mesh");
    let volume = mesh.total_volume();
    assert!(rel(volume, analytic_volume()) < 0.01, "{volume:e}");
    let gmsh = load("notched-bar-coarse.msh").total_volume();
    assert!(rel(volume, gmsh) < 0.01, "{volume:e} vs {gmsh:e}");
    println!(
        "built-in NotchedBar::paper(40, 1, 14): volume {volume:e} m^3, gmsh coarse {gmsh:e} m^3"
    );
}

/// Rewrites every node tag of an ASCII MSH 4.1 file with `map` (tags in `$Nodes`, the
/// section's min/max, and element node lists).
fn renumber(text: &str, map: impl Fn(u64) -> u64) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let mut out: Vec<String> = Vec::with_capacity(lines.len());
    let mut i = 0;
    let ints = |l: &str| -> Vec<u64> {
        l.split_whitespace()
            .map(|t| t.parse().expect("int"))
            .collect()
    };
    while i < lines.len() {
        out.push(lines[i].to_string());
        if lines[i] == "$Nodes" {
            let h = ints(lines[i + 1]);
            let tags: Vec<u64> = (h[2]..=h[3]).map(&map).collect();
            let (lo, hi) = (
                tags.iter().min().expect("tags"),
                tags.iter().max().expect("tags"),
            );
            out.push(format!("{} {} {lo} {hi}", h[0], h[1]));
            i += 2;
            for _ in 0..h[0] {
                let b = ints(lines[i]);
                out.push(lines[i].to_string());
                i += 1;
                for k in 0..b[3] as usize {
                    out.push(map(ints(lines[i + k])[0]).to_string());
                }
                for k in b[3] as usize..2 * b[3] as usize {
                    out.push(lines[i + k].to_string());
                }
                i += 2 * b[3] as usize;
            }
            continue;
        }
        if lines[i] == "$Elements" {
            let h = ints(lines[i + 1]);
            out.push(lines[i + 1].to_string());
            i += 2;
            for _ in 0..h[0] {
                let b = ints(lines[i]);
                out.push(lines[i].to_string());
                i += 1;
                for _ in 0..b[3] {
                    let e = ints(lines[i]);
                    let nodes: Vec<String> = e[1..].iter().map(|&n| map(n).to_string()).collect();
                    out.push(format!("{} {}", e[0], nodes.join(" ")));
                    i += 1;
                }
            }
            continue;
        }
        i += 1;
    }
    out.join("\n") + "\n"
}

#[test]
fn sparse_and_unordered_node_tags_give_the_same_mesh() {
    let path = mesh_path("notched-bar-coarse.msh");
    let text = std::fs::read_to_string(&path).expect("reads");
    let reference = parse_msh(text.as_bytes(), "coarse", 1e-3).expect("parses");
    let max = text
        .lines()
        .skip_while(|l| *l != "$Nodes")
        .nth(1)
        .and_then(|l| l.split_whitespace().nth(3))
        .and_then(|t| t.parse::<u64>().ok())
        .expect("max node tag");
    for (label, renumbered) in [
        ("sparse", renumber(&text, |t| 3 * t + 100)),
        ("reversed", renumber(&text, |t| max + 1 - t)),
    ] {
        let mesh = parse_msh(renumbered.as_bytes(), label, 1e-3).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(mesh.element_count(), reference.element_count(), "{label}");
        assert_eq!(mesh.node_count(), reference.node_count(), "{label}");
        assert!(
            rel(mesh.total_volume(), reference.total_volume()) < 1e-12,
            "{label}"
        );
        // Same node positions (possibly permuted), and same set geometry.
        let key = |p: &nalgebra::Vector3<f64>| [p.x, p.y, p.z].map(|c| (c * 1e12).round() as i64);
        let mut a: Vec<_> = mesh.nodes.iter().map(key).collect();
        let mut b: Vec<_> = reference.nodes.iter().map(key).collect();
        a.sort_unstable();
        b.sort_unstable();
        assert_eq!(a, b, "{label}");
        for set in ["xmin", "notch"] {
            let area = |m: &Mesh| m.set_area(m.set(set).expect("set"));
            assert!(rel(area(&mesh), area(&reference)) < 1e-12, "{label} {set}");
        }
    }
}

#[test]
fn unnamed_physical_groups_get_default_names() {
    let path = mesh_path("notched-bar-coarse.msh");
    let text = std::fs::read_to_string(&path).expect("reads");
    let start = text.find("$PhysicalNames").expect("names");
    let end = text.find("$EndPhysicalNames\n").expect("end") + "$EndPhysicalNames\n".len();
    let stripped = format!("{}{}", &text[..start], &text[end..]);
    let mesh = parse_msh(stripped.as_bytes(), "unnamed", 1e-3).expect("parses");
    let names: Vec<&String> = mesh.node_sets.keys().collect();
    assert!(names.contains(&&"physical_3_8".to_string()), "{names:?}");
    assert!(names.contains(&&"physical_2_7".to_string()), "{names:?}");
}

/// Index of the header line of the first element block of dimension 3.
fn tet_block_header(lines: &[&str]) -> usize {
    let mut i = lines
        .iter()
        .position(|l| *l == "$Elements")
        .expect("$Elements")
        + 2;
    loop {
        let b: Vec<u64> = lines[i]
            .split_whitespace()
            .map(|t| t.parse().expect("int"))
            .collect();
        if b[0] == 3 {
            return i;
        }
        i += 1 + b[3] as usize;
    }
}

#[test]
fn malformed_files_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().expect("temp dir");
    let text = std::fs::read_to_string(mesh_path("notched-bar-coarse.msh")).expect("reads");
    let lines: Vec<&str> = text.lines().collect();
    let header = tet_block_header(&lines);
    let mut bad_node = lines.clone();
    let tet_line = {
        let tag = lines[header + 1].split_whitespace().next().expect("tag");
        format!("{tag} 1 2 3 99999999")
    };
    bad_node[header + 1] = &tet_line;
    let cases: HashMap<&str, (String, &str)> = HashMap::from([
        ("truncated.msh", (text[..text.len() / 2].to_string(), "")),
        (
            "version.msh",
            (text.replacen("4.1 0 8", "2.2 0 8", 1), "2.2"),
        ),
        ("bad-node.msh", (bad_node.join("\n") + "\n", "99999999")),
        (
            "element-type.msh",
            (
                text.replacen(
                    &lines[header].to_string(),
                    &lines[header].replacen("3 1 4", "3 1 5", 1),
                    1,
                ),
                "",
            ),
        ),
        ("empty.msh", (String::new(), "")),
    ]);
    for (name, (content, detail)) in &cases {
        let path = dir.path().join(name);
        std::fs::write(&path, content).expect("write");
        let err = read_msh(&path, 1e-3).expect_err(name);
        let msg = err.to_string();
        println!("{name}: {msg}");
        assert!(
            msg.starts_with(&path.display().to_string()),
            "{name}: {msg}"
        );
        assert!(msg.contains(detail), "{name}: {msg}");
    }
    let missing = dir.path().join("missing.msh");
    let err = read_msh(&missing, 1e-3).expect_err("missing");
    assert!(err.to_string().contains("missing.msh"));
    let err = parse_msh(text.as_bytes(), "scale.msh", 0.0).expect_err("scale");
    assert!(err.to_string().starts_with("scale.msh"));
}

/// Binary MSH 4.1 (written by Gmsh, where installed) gives the same mesh as the committed
/// ASCII file.
#[test]
fn binary_file_matches_ascii_when_gmsh_is_installed() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("coarse-bin.msh");
    let status = std::process::Command::new("gmsh")
        .args(["-3", "-bin", "-format", "msh41", "-setnumber", "h", "0.083"])
        .arg(mesh_path("notched-bar.geo"))
        .arg("-o")
        .arg(&out)
        .output();
    match status {
        Ok(o) if o.status.success() => {}
        _ => {
            println!("note: gmsh not available; binary MSH check skipped");
            return;
        }
    }
    let binary = read_msh(&out, 1e-3).unwrap_or_else(|e| panic!("{e}"));
    let ascii = load("notched-bar-coarse.msh");
    assert_eq!(binary.element_count(), ascii.element_count());
    assert_eq!(binary.node_count(), ascii.node_count());
    assert_eq!(
        binary.node_sets.keys().collect::<Vec<_>>(),
        ascii.node_sets.keys().collect::<Vec<_>>()
    );
    assert!(rel(binary.total_volume(), ascii.total_volume()) < 1e-12);
}
