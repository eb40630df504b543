//! Reading back the `.vtu` and `.pvd` files that [`super::vtu`] writes, in any of its three
//! encodings (appended base64, zlib-compressed or not, and inline ASCII), so that tools built
//! on the library (the Python module's `read_run`, tests) get the arrays without VTK.
//!
//! Only what mstz writes is read: an `UnstructuredGrid` of one piece whose arrays are
//! `Float64`, `Int64`, `Int32` or `UInt8`, little-endian, with UInt64 headers. Anything else is
//! refused with the file and the array named.

use std::path::{Path, PathBuf};

use thiserror::Error;

mod decode;

pub use decode::VtuValues;
use decode::{DecodeError, decode_compressed, decode_raw, from_bytes, parse_ascii};

/// Why a `.vtu` or `.pvd` file could not be read.
#[derive(Debug, Error)]
pub enum VtuReadError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not well-formed XML: {message}")]
    Xml { path: String, message: String },
    #[error("{path}: {message}")]
    Format { path: String, message: String },
}

/// One named array of a grid: `values.len()` is the point or cell count × `components`.
#[derive(Debug, Clone, PartialEq)]
pub struct VtuArray {
    pub name: String,
    pub components: usize,
    pub values: VtuValues,
}

/// An unstructured grid of tetrahedra with its point and cell arrays, in file order.
#[derive(Debug, Clone, PartialEq)]
pub struct VtuGrid {
    pub points: Vec<[f64; 3]>,
    pub tets: Vec<[u32; 4]>,
    pub point_data: Vec<VtuArray>,
    pub cell_data: Vec<VtuArray>,
}

impl VtuGrid {
    /// The cell array called `name`.
    pub fn cell_array(&self, name: &str) -> Option<&VtuArray> {
        self.cell_data.iter().find(|a| a.name == name)
    }

    /// The point array called `name`.
    pub fn point_array(&self, name: &str) -> Option<&VtuArray> {
        self.point_data.iter().find(|a| a.name == name)
    }
}

/// One entry of a `.pvd` collection: its time and the `.vtu` file, resolved against the
/// collection's folder.
#[derive(Debug, Clone, PartialEq)]
pub struct PvdEntry {
    pub time: f64,
    pub file: PathBuf,
}

fn io_error(path: &Path, source: std::io::Error) -> VtuReadError {
    VtuReadError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn format_error(path: &Path, message: impl Into<String>) -> VtuReadError {
    VtuReadError::Format {
        path: path.display().to_string(),
        message: message.into(),
    }
}

fn parse_xml<'a>(path: &Path, text: &'a str) -> Result<roxmltree::Document<'a>, VtuReadError> {
    roxmltree::Document::parse(text).map_err(|e| VtuReadError::Xml {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// Reads a `.pvd` collection's entries in file order.
pub fn read_pvd(path: &Path) -> Result<Vec<PvdEntry>, VtuReadError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_error(path, e))?;
    let doc = parse_xml(path, &text)?;
    let root = doc.root_element();
    if root.attribute("type") != Some("Collection") {
        return Err(format_error(
            path,
            "not a VTK collection (type=\"Collection\")",
        ));
    }
    let folder = path.parent().unwrap_or(Path::new("."));
    doc.descendants()
        .filter(|n| n.has_tag_name("DataSet"))
        .enumerate()
        .map(|(k, n)| {
            let time = n
                .attribute("timestep")
                .and_then(|t| t.parse::<f64>().ok())
                .ok_or_else(|| format_error(path, format!("DataSet {k}: no numeric timestep")))?;
            let file = n
                .attribute("file")
                .ok_or_else(|| format_error(path, format!("DataSet {k}: no file")))?;
            Ok(PvdEntry {
                time,
                file: folder.join(file),
            })
        })
        .collect()
}

/// Reads a `.vtu` file written by [`super::vtu::write_vtu`].
pub fn read_vtu(path: &Path) -> Result<VtuGrid, VtuReadError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_error(path, e))?;
    let doc = parse_xml(path, &text)?;
    let zlib = encoding(doc.root_element(), path)?;
    let appended = doc
        .descendants()
        .find(|n| n.has_tag_name("AppendedData"))
        .map(|n| {
            let text = n.text().unwrap_or("").trim_start();
            text.strip_prefix('_').unwrap_or(text).trim_end()
        });
    let piece = doc
        .descendants()
        .find(|n| n.has_tag_name("Piece"))
        .ok_or_else(|| format_error(path, "no Piece"))?;
    let count = |attr: &str| -> Result<usize, VtuReadError> {
        piece
            .attribute(attr)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| format_error(path, format!("Piece has no {attr}")))
    };
    let (n_points, n_cells) = (count("NumberOfPoints")?, count("NumberOfCells")?);
    let reader = ArrayReader {
        path,
        appended,
        zlib,
    };
    let section = |tag: &str| -> Result<Vec<VtuArray>, VtuReadError> {
        piece
            .children()
            .filter(|n| n.has_tag_name(tag))
            .flat_map(|s| s.children().filter(|n| n.has_tag_name("DataArray")))
            .map(|n| reader.array(n))
            .collect()
    };
    let point_data = section("PointData")?;
    let cell_data = section("CellData")?;
    let points = section("Points")?;
    let cells = section("Cells")?;
    for (what, arrays, n) in [
        ("point", &point_data, n_points),
        ("cell", &cell_data, n_cells),
    ] {
        check_lengths(what, arrays, n, path)?;
    }
    let (points, tets) = geometry(&points, &cells, (n_points, n_cells), path)?;
    Ok(VtuGrid {
        points,
        tets,
        point_data,
        cell_data,
    })
}

/// Whether the grid's arrays are zlib-compressed; refuses what this reader does not read
/// (another data set type, big-endian, 32-bit headers, another compressor).
fn encoding(root: roxmltree::Node, path: &Path) -> Result<bool, VtuReadError> {
    if root.attribute("type") != Some("UnstructuredGrid") {
        return Err(format_error(path, "not a VTK unstructured grid"));
    }
    if root
        .attribute("byte_order")
        .is_some_and(|b| b != "LittleEndian")
    {
        return Err(format_error(path, "only little-endian files are read"));
    }
    if root.attribute("header_type").is_some_and(|h| h != "UInt64") {
        return Err(format_error(path, "only UInt64 headers are read"));
    }
    match root.attribute("compressor") {
        None => Ok(false),
        Some("vtkZLibDataCompressor") => Ok(true),
        Some(other) => Err(format_error(
            path,
            format!("compressor {other} is not read"),
        )),
    }
}

/// Every array of `arrays` holds `n` tuples of its components (`what`: point or cell).
fn check_lengths(
    what: &str,
    arrays: &[VtuArray],
    n: usize,
    path: &Path,
) -> Result<(), VtuReadError> {
    for a in arrays {
        if a.values.len() != n * a.components {
            return Err(format_error(
                path,
                format!(
                    "{what} array '{}' has {} values for {n} {what}s × {}",
                    a.name,
                    a.values.len(),
                    a.components
                ),
            ));
        }
    }
    Ok(())
}

/// The points and tetrahedra of the `Points` and `Cells` sections.
type Geometry = (Vec<[f64; 3]>, Vec<[u32; 4]>);

/// The points and tetrahedra, every corner one of the points.
fn geometry(
    points: &[VtuArray],
    cells: &[VtuArray],
    (n_points, n_cells): (usize, usize),
    path: &Path,
) -> Result<Geometry, VtuReadError> {
    let coords = points
        .first()
        .filter(|a| a.components == 3 && a.values.len() == 3 * n_points)
        .ok_or_else(|| format_error(path, format!("Points: expected {n_points} × 3 values")))?
        .values
        .to_f64();
    let connectivity = cells
        .iter()
        .find(|a| a.name == "connectivity")
        .map(|a| a.values.to_f64())
        .filter(|c| c.len() == 4 * n_cells)
        .ok_or_else(|| {
            format_error(
                path,
                format!("Cells: expected {n_cells} tetrahedra of 4 points"),
            )
        })?;
    if let Some(bad) = connectivity
        .iter()
        .find(|&&c| !(c >= 0.0 && (c as usize) < n_points))
    {
        return Err(format_error(
            path,
            format!("Cells: point {bad} of {n_points} points"),
        ));
    }
    Ok((
        coords.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect(),
        connectivity
            .chunks_exact(4)
            .map(|t| [t[0] as u32, t[1] as u32, t[2] as u32, t[3] as u32])
            .collect(),
    ))
}

/// Decodes `DataArray` elements of one file.
struct ArrayReader<'a> {
    path: &'a Path,
    appended: Option<&'a str>,
    zlib: bool,
}

impl ArrayReader<'_> {
    fn array(&self, node: roxmltree::Node) -> Result<VtuArray, VtuReadError> {
        let name = node.attribute("Name").unwrap_or("").to_string();
        let label = if name.is_empty() { "Points" } else { &name };
        let fail = |message: String| format_error(self.path, format!("array '{label}': {message}"));
        let decode = |e: DecodeError| fail(e.to_string());
        let components = match node.attribute("NumberOfComponents") {
            None => 1,
            Some(c) => c
                .parse::<usize>()
                .ok()
                .filter(|&c| c >= 1)
                .ok_or_else(|| fail(format!("NumberOfComponents '{c}'")))?,
        };
        let kind = node.attribute("type").unwrap_or("");
        let values = match node.attribute("format") {
            Some("ascii") => parse_ascii(kind, node.text().unwrap_or("")).map_err(decode)?,
            Some("appended") => {
                let offset = node
                    .attribute("offset")
                    .and_then(|o| o.parse::<usize>().ok())
                    .ok_or_else(|| fail("no offset".into()))?;
                let block = self
                    .appended
                    .ok_or_else(|| fail("appended, but the file has no AppendedData".into()))?;
                let bytes = if self.zlib {
                    decode_compressed(block, offset)
                } else {
                    decode_raw(block, offset)
                }
                .map_err(decode)?;
                from_bytes(kind, &bytes).map_err(decode)?
            }
            other => return Err(fail(format!("format {other:?} is not read"))),
        };
        if values.len() % components != 0 {
            return Err(fail(format!(
                "{} values are not a whole number of {components}-component tuples",
                values.len()
            )));
        }
        Ok(VtuArray {
            name,
            components,
            values,
        })
    }
}

#[cfg(test)]
mod tests {
    use base64::Engine as _;
    use nalgebra::Vector3;

    use super::*;
    use crate::io::vtu::{PvdWriter, VtuEncoding, VtuField, write_vtu};

    #[test]
    fn every_encoding_reads_back_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let points: Vec<Vector3<f64>> = (0..5)
            .map(|k| Vector3::new(k as f64 * 0.1, 1.0 / (k as f64 + 3.0), -2e-9))
            .collect();
        let tets = vec![[0u32, 1, 2, 3], [1, 2, 3, 4]];
        let big: Vec<f64> = (0..2 * 9).map(|k| (k as f64).sin() * 1e-7).collect();
        let ints = [7i32, -3];
        let vel: Vec<f64> = (0..15).map(|k| f64::from(k) / 7.0).collect();
        for encoding in [VtuEncoding::Zlib, VtuEncoding::Binary, VtuEncoding::Ascii] {
            let path = dir.path().join(format!("{encoding:?}.vtu"));
            write_vtu(
                &path,
                &points,
                &tets,
                &[VtuField::float("v", 3, &vel)],
                &[
                    VtuField::float("F", 9, &big),
                    VtuField::int("events", 1, &ints),
                ],
                encoding,
            )
            .unwrap();
            let grid = read_vtu(&path).unwrap();
            assert_eq!(grid.tets, tets);
            assert_eq!(grid.points[4], [0.4, 1.0 / 7.0, -2e-9]);
            let f = grid.cell_array("F").unwrap();
            assert_eq!(
                (f.components, &f.values),
                (9, &VtuValues::Float64(big.clone()))
            );
            assert_eq!(
                grid.cell_array("events").unwrap().values,
                VtuValues::Int32(ints.to_vec())
            );
            assert_eq!(
                grid.point_array("v").unwrap().values,
                VtuValues::Float64(vel.clone())
            );
        }
    }

    #[test]
    fn a_large_compressed_array_spans_blocks() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("big.vtu");
        let n = 3000; // 3000 × 9 × 8 bytes: seven 32 KiB blocks
        let points: Vec<Vector3<f64>> = (0..4).map(|k| Vector3::new(k as f64, 0.0, 0.0)).collect();
        let tets = vec![[0u32, 1, 2, 3]; n];
        let f: Vec<f64> = (0..9 * n).map(|k| k as f64 * 1.5).collect();
        write_vtu(
            &path,
            &points,
            &tets,
            &[],
            &[VtuField::float("F", 9, &f)],
            VtuEncoding::Zlib,
        )
        .unwrap();
        let grid = read_vtu(&path).unwrap();
        assert_eq!(grid.cell_array("F").unwrap().values, VtuValues::Float64(f));
    }

    /// One tetrahedron with a 9-component cell array `F`, written to `path`; the file's text.
    fn one_tetrahedron(path: &Path, encoding: VtuEncoding) -> String {
        let points: Vec<Vector3<f64>> = (0..4).map(|k| Vector3::new(k as f64, 0.0, 0.0)).collect();
        let f = vec![1.0; 9];
        let fields = [VtuField::float("F", 9, &f)];
        write_vtu(path, &points, &[[0, 1, 2, 3]], &[], &fields, encoding).unwrap();
        std::fs::read_to_string(path).unwrap()
    }

    #[test]
    fn damaged_files_are_refused_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cut.vtu");
        let text = one_tetrahedron(&path, VtuEncoding::Zlib);
        std::fs::write(&path, &text[..text.len() / 2]).unwrap();
        let err = read_vtu(&path).unwrap_err().to_string();
        assert!(err.contains("cut.vtu"), "{err}");
        std::fs::write(&path, text.replace("Float64", "Float16")).unwrap();
        let err = read_vtu(&path).unwrap_err().to_string();
        assert!(err.contains("Float16") && err.contains("'F'"), "{err}");
    }

    #[test]
    fn hostile_headers_are_refused_not_trusted() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("hostile.vtu");
        for encoding in [VtuEncoding::Zlib, VtuEncoding::Binary] {
            let text = one_tetrahedron(&path, encoding);
            let at = text.find("   _").unwrap() + 4;
            // a first header word of u64::MAX: a byte or block count no file can hold
            let huge = base64::engine::general_purpose::STANDARD.encode([0xffu8; 24]);
            let damaged = format!("{}{}{}", &text[..at], huge, &text[at + huge.len()..]);
            std::fs::write(&path, damaged).unwrap();
            let err = read_vtu(&path).unwrap_err().to_string();
            assert!(err.contains("hostile.vtu") && err.contains("'F'"), "{err}");
        }
    }

    #[test]
    fn a_collection_lists_its_files_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fields.pvd");
        let mut pvd = PvdWriter::new(&path);
        pvd.add(1e-9, "fields/step_0000001.vtu").unwrap();
        pvd.add(2.5e-9, "fields/step_0000002.vtu").unwrap();
        let entries = read_pvd(&path).unwrap();
        assert_eq!(entries.len(), 2);
        assert_eq!(entries[1].time, 2.5e-9);
        assert_eq!(entries[1].file, dir.path().join("fields/step_0000002.vtu"));
    }
}
