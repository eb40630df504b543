//! The Gmsh reader's tests: meshes written by hand, each a case the reader must accept or
//! refuse by name.

use super::*;

/// Two tetrahedra sharing a face, with sparse, unordered node tags, an unused node, a
/// named and an unnamed physical group.
const TWO_TETS: &str = "$MeshFormat
4.1 0 8
$EndMeshFormat
$PhysicalNames
1
2 1 \"bottom\"
$EndPhysicalNames
$Entities
0 0 1 1
1 0 0 0 1 1 0 1 1 0
1 0 0 0 1 1 1 1 5 0
$EndEntities
$Nodes
1 6 7 50
3 1 0 6
10
20
30
40
50
7
0 0 0
1 0 0
0 1 0
0 0 1
1 1 1
9 9 9
$EndNodes
$Elements
2 3 1 3
2 1 2 1
1 10 20 30
3 1 4 2
2 10 20 30 40
3 30 20 40 50
$EndElements
";

#[test]
fn reads_sparse_tags_and_groups() {
    let mesh = parse_msh(TWO_TETS.as_bytes(), "two.msh", 1e-3).expect("parses");
    assert_eq!(mesh.element_count(), 2);
    // Node 7 (tag order: 7 < 10) is unused and dropped.
    assert_eq!(mesh.node_count(), 5);
    assert_eq!(mesh.set("bottom").expect("bottom"), &[0, 1, 2]);
    assert_eq!(mesh.set("physical_3_5").expect("volume").len(), 5);
    assert!((mesh.nodes[4] - Vector3::new(1e-3, 1e-3, 1e-3)).norm() < 1e-15);
    let expected = (1.0 / 6.0 + 1.0 / 3.0) * 1e-9;
    assert!((mesh.total_volume() - expected).abs() < 1e-20);
}

#[test]
fn errors_name_the_file() {
    let cases = [
        TWO_TETS.replace("4.1 0 8", "2.2 0 8"),
        TWO_TETS.replace("3 30 20 40 50", "3 30 20 40 60"),
        TWO_TETS[..TWO_TETS.len() / 2].to_string(),
        TWO_TETS.replace("3 1 4 2", "3 1 4 3"),
        String::new(),
        TWO_TETS.replace("2 1 \"bottom\"", "2 1 bottom"),
    ];
    for (i, text) in cases.iter().enumerate() {
        let err = parse_msh(text.as_bytes(), "bad.msh", 1.0).expect_err("must fail");
        let msg = err.to_string();
        assert!(msg.starts_with("bad.msh"), "case {i}: {msg}");
    }
    let hexahedra = TWO_TETS
        .replace("3 1 4 2", "3 1 5 1")
        .replace("2 10 20 30 40\n3 30 20 40 50", "2 10 20 30 40 50 7 10 20")
        .replace("2 3 1 3", "2 2 1 2");
    let err = parse_msh(hexahedra.as_bytes(), "hex.msh", 1.0).expect_err("hexahedra");
    assert!(
        matches!(
            err,
            GmshError::UnsupportedElement {
                element_type: 5,
                ..
            }
        ),
        "{err}"
    );
    let version = parse_msh(cases[0].as_bytes(), "bad.msh", 1.0).expect_err("fails");
    assert!(version.to_string().contains("2.2"), "{version}");
}
