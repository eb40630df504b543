//! ParaView output: VTK XML unstructured grids (`.vtu`) of linear tetrahedra and `.pvd`
//! collections that make a time series of them.
//!
//! Written by hand (ASCII, every `f64` in shortest round-trip `{:e}` form, so values are
//! exact); ParaView and meshio read it. Fields have 1 (scalar), 3 (vector) or 9 (tensor,
//! row-major) components; ParaView shows 9-component arrays as tensors. Non-finite values
//! are written as `NaN`/`inf`/`-inf`. Every file is written atomically.

use std::fmt::Write as _;
use std::io;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::write_atomically;

/// VTK cell type of a linear tetrahedron.
const VTK_TETRA: u8 = 10;

/// One named data array: `data.len()` must be the point or cell count × `components`.
#[derive(Debug, Clone, Copy)]
pub struct VtuField<'a> {
    pub name: &'a str,
    /// 1, 3 or 9.
    pub components: usize,
    pub data: &'a [f64],
}

/// Writes an unstructured grid of tetrahedra with point and cell fields to `path`.
/// Fails with `InvalidInput` (before writing anything) if a field has an unsupported
/// component count or the wrong length, or a tetrahedron refers to a missing point.
pub fn write_vtu(
    path: &Path,
    points: &[Vector3<f64>],
    tets: &[[u32; 4]],
    point_fields: &[VtuField],
    cell_fields: &[VtuField],
) -> io::Result<()> {
    check_fields(point_fields, points.len(), "point")?;
    check_fields(cell_fields, tets.len(), "cell")?;
    if let Some((e, n)) = tets.iter().enumerate().find_map(|(e, t)| {
        t.iter()
            .find(|&&n| n as usize >= points.len())
            .map(|&n| (e, n))
    }) {
        return Err(invalid(format!(
            "tetrahedron {e} refers to point {n}, but there are {} points",
            points.len()
        )));
    }
    let xml = vtu_xml(points, tets, point_fields, cell_fields);
    write_atomically(path, xml.as_bytes())
}

/// Checks component counts and lengths of the fields of one kind (`what`: point or cell).
fn check_fields(fields: &[VtuField], count: usize, what: &str) -> io::Result<()> {
    for f in fields {
        if ![1, 3, 9].contains(&f.components) {
            return Err(invalid(format!(
                "{what} field '{}' has {} components (expected 1, 3 or 9)",
                f.name, f.components
            )));
        }
        if f.data.len() != count * f.components {
            return Err(invalid(format!(
                "{what} field '{}' has {} values, expected {count} × {} = {}",
                f.name,
                f.data.len(),
                f.components,
                count * f.components
            )));
        }
    }
    Ok(())
}

fn invalid(message: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, message)
}

/// The whole `.vtu` document.
fn vtu_xml(
    points: &[Vector3<f64>],
    tets: &[[u32; 4]],
    point_fields: &[VtuField],
    cell_fields: &[VtuField],
) -> String {
    let mut s = String::with_capacity(64 * (points.len() + tets.len() * (1 + cell_fields.len())));
    s.push_str("<?xml version=\"1.0\"?>\n");
    s.push_str("<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n");
    s.push_str("  <UnstructuredGrid>\n");
    let _ = writeln!(
        s,
        "    <Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">",
        points.len(),
        tets.len()
    );
    push_field_group(&mut s, "PointData", point_fields);
    push_field_group(&mut s, "CellData", cell_fields);
    s.push_str("      <Points>\n");
    let coords: Vec<f64> = points.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    push_floats(&mut s, None, 3, &coords);
    s.push_str("      </Points>\n      <Cells>\n");
    push_ints(
        &mut s,
        "connectivity",
        "Int64",
        tets.iter().flatten().map(|&n| n as u64),
    );
    push_ints(
        &mut s,
        "offsets",
        "Int64",
        (1..=tets.len() as u64).map(|k| 4 * k),
    );
    push_ints(
        &mut s,
        "types",
        "UInt8",
        std::iter::repeat_n(VTK_TETRA as u64, tets.len()),
    );
    s.push_str("      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n");
    s
}

/// `<PointData>` or `<CellData>` with its arrays; nothing when there are none.
fn push_field_group(s: &mut String, tag: &str, fields: &[VtuField]) {
    if fields.is_empty() {
        return;
    }
    let _ = writeln!(s, "      <{tag}>");
    for f in fields {
        push_floats(s, Some(f.name), f.components, f.data);
    }
    let _ = writeln!(s, "      </{tag}>");
}

/// A Float64 `DataArray`, one tuple per line.
fn push_floats(s: &mut String, name: Option<&str>, components: usize, data: &[f64]) {
    let name = name
        .map(|n| format!(" Name=\"{}\"", xml_escape(n)))
        .unwrap_or_default();
    let _ = writeln!(
        s,
        "        <DataArray type=\"Float64\"{name} NumberOfComponents=\"{components}\" format=\"ascii\">"
    );
    for tuple in data.chunks(components) {
        s.push_str("         ");
        for v in tuple {
            let _ = write!(s, " {v:e}");
        }
        s.push('\n');
    }
    s.push_str("        </DataArray>\n");
}

/// An integer `DataArray`, 16 values per line.
fn push_ints(s: &mut String, name: &str, ty: &str, values: impl Iterator<Item = u64>) {
    let _ = writeln!(
        s,
        "        <DataArray type=\"{ty}\" Name=\"{name}\" format=\"ascii\">"
    );
    let mut line = 0;
    for v in values {
        if line == 0 {
            s.push_str("         ");
        }
        let _ = write!(s, " {v}");
        line += 1;
        if line == 16 {
            s.push('\n');
            line = 0;
        }
    }
    if line != 0 {
        s.push('\n');
    }
    s.push_str("        </DataArray>\n");
}

/// Escapes the characters XML attribute values cannot hold literally.
fn xml_escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// A `.pvd` collection: the time series of `.vtu` files ParaView opens as one data set.
/// Each [`add`](Self::add) rewrites the whole file atomically, so it is complete after
/// every step, also if the run stops.
#[derive(Debug, Clone)]
pub struct PvdWriter {
    path: PathBuf,
    entries: Vec<(f64, String)>,
}

impl PvdWriter {
    /// A collection to be written at `path`; nothing is written until the first `add`.
    pub fn new(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            entries: Vec::new(),
        }
    }

    /// A collection that already lists `entries` (a resumed run); nothing is written until
    /// the next `add`.
    pub fn resume(path: &Path, entries: Vec<(f64, String)>) -> Self {
        Self {
            path: path.to_path_buf(),
            entries,
        }
    }

    /// The collection file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The (time, file) entries so far, in the order added.
    pub fn entries(&self) -> &[(f64, String)] {
        &self.entries
    }

    /// Adds the data set `vtu_name` (a path relative to the `.pvd` file's directory) at
    /// `time` and rewrites the collection. The entry is kept even if the write fails, so the
    /// next successful write includes it.
    pub fn add(&mut self, time: f64, vtu_name: &str) -> io::Result<()> {
        self.entries.push((time, vtu_name.to_string()));
        write_atomically(&self.path, self.xml().as_bytes())
    }

    fn xml(&self) -> String {
        let mut s = String::from("<?xml version=\"1.0\"?>\n");
        s.push_str("<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n");
        s.push_str("  <Collection>\n");
        for (time, file) in &self.entries {
            let _ = writeln!(
                s,
                "    <DataSet timestep=\"{time:e}\" group=\"\" part=\"0\" file=\"{}\"/>",
                xml_escape(file)
            );
        }
        s.push_str("  </Collection>\n</VTKFile>\n");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_tets() -> (Vec<Vector3<f64>>, Vec<[u32; 4]>) {
        let points = vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(1.0, 1.0, 1.0),
        ];
        (points, vec![[0, 1, 2, 3], [1, 2, 3, 4]])
    }

    #[test]
    fn writes_a_two_tet_grid() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("grid.vtu");
        let (points, tets) = two_tets();
        let u: Vec<f64> = (0..15).map(|i| i as f64 * 0.1).collect();
        let stress: Vec<f64> = (0..18).map(|i| 1.0 / (i as f64 + 1.0)).collect();
        let vm = [1.5e6, -2.25e-7];
        write_vtu(
            &path,
            &points,
            &tets,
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
                    name: "von <Mises>",
                    components: 1,
                    data: &vm,
                },
            ],
        )
        .expect("writes");
        let xml = std::fs::read_to_string(&path).expect("reads");
        assert!(xml.contains("NumberOfPoints=\"5\" NumberOfCells=\"2\""));
        assert!(xml.contains("Name=\"stress\" NumberOfComponents=\"9\""));
        assert!(xml.contains("Name=\"von &lt;Mises&gt;\""));
        assert!(xml.contains(" 1.5e6 ") || xml.contains(" 1.5e6\n"));
        for tag in [
            "DataArray",
            "Piece",
            "Cells",
            "Points",
            "CellData",
            "PointData",
        ] {
            let open = xml.matches(&format!("<{tag}")).count();
            let close = xml.matches(&format!("</{tag}>")).count();
            assert_eq!(open, close, "{tag}");
        }
        assert_eq!(xml.matches("<DataArray").count(), 7);
        // Values are exact: parse the stress array back.
        let start = xml.find("Name=\"stress\"").expect("stress");
        let body = &xml[start..];
        let body =
            &body[body.find('>').expect("tag end") + 1..body.find("</DataArray>").expect("end")];
        let back: Vec<f64> = body
            .split_whitespace()
            .map(|t| t.parse().expect("number"))
            .collect();
        assert_eq!(back, stress);
        assert!(xml.contains("Name=\"offsets\" format=\"ascii\">\n          4 8\n"));
    }

    #[test]
    fn refuses_bad_fields() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("bad.vtu");
        let (points, tets) = two_tets();
        let short = [1.0; 3];
        let f = [VtuField {
            name: "s",
            components: 1,
            data: &short,
        }];
        assert!(write_vtu(&path, &points, &tets, &[], &f).is_err());
        let two = [[0, 1, 2, 9]];
        assert!(write_vtu(&path, &points, &two, &[], &[]).is_err());
        assert!(!path.exists());
    }

    #[test]
    fn pvd_lists_every_step() {
        let dir = tempfile::tempdir().expect("temp dir");
        let mut pvd = PvdWriter::new(&dir.path().join("run.pvd"));
        pvd.add(0.0, "fields/a.vtu").expect("add");
        pvd.add(2.5e-9, "fields/b.vtu").expect("add");
        let xml = std::fs::read_to_string(pvd.path()).expect("reads");
        assert_eq!(xml.matches("<DataSet ").count(), 2);
        assert!(xml.contains("timestep=\"2.5e-9\""));
        assert!(xml.contains("file=\"fields/b.vtu\""));
        assert_eq!(pvd.entries().len(), 2);
    }
}
