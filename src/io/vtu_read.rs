//! Reading back the `.vtu` and `.pvd` files that [`super::vtu`] writes, in any of its three
//! encodings (appended base64, zlib-compressed or not, and inline ASCII), so that tools built
//! on the library (the Python module's `read_run`, tests) get the arrays without VTK.
//!
//! Only what mstz writes is read: an `UnstructuredGrid` of one piece whose arrays are
//! `Float64`, `Int64`, `Int32` or `UInt8`, little-endian, with UInt64 headers. Anything else is
//! refused with the file and the array named.

use std::io::Read as _;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use thiserror::Error;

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

/// The values of one array.
#[derive(Debug, Clone, PartialEq)]
pub enum VtuValues {
    Float64(Vec<f64>),
    Int64(Vec<i64>),
    Int32(Vec<i32>),
    UInt8(Vec<u8>),
}

impl VtuValues {
    pub fn len(&self) -> usize {
        match self {
            Self::Float64(v) => v.len(),
            Self::Int64(v) => v.len(),
            Self::Int32(v) => v.len(),
            Self::UInt8(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every value as `f64` (exact for the integer types mstz writes).
    pub fn to_f64(&self) -> Vec<f64> {
        match self {
            Self::Float64(v) => v.clone(),
            Self::Int64(v) => v.iter().map(|&x| x as f64).collect(),
            Self::Int32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            Self::UInt8(v) => v.iter().map(|&x| f64::from(x)).collect(),
        }
    }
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
    let root = doc.root_element();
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
    let zlib = match root.attribute("compressor") {
        None => false,
        Some("vtkZLibDataCompressor") => true,
        Some(other) => {
            return Err(format_error(
                path,
                format!("compressor {other} is not read"),
            ));
        }
    };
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
    }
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
    Ok(VtuGrid {
        points: coords.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect(),
        tets: connectivity
            .chunks_exact(4)
            .map(|t| [t[0] as u32, t[1] as u32, t[2] as u32, t[3] as u32])
            .collect(),
        point_data,
        cell_data,
    })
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

/// What is wrong with one array's data.
#[derive(Debug, Error)]
enum DecodeError {
    #[error("'{0}' is not a number")]
    NotANumber(String),
    #[error("type '{0}' is not read")]
    Type(String),
    #[error("{bytes} bytes are not whole {size}-byte values")]
    Ragged { bytes: usize, size: usize },
    #[error("the appended data ends before {0} bytes from offset {1}")]
    Truncated(usize, usize),
    #[error("bad base64 at offset {at}: {message}")]
    Base64 { at: usize, message: String },
    #[error("a header gives {0} compressed blocks, more than the file holds")]
    Blocks(u64),
    #[error("compressed block {block}: {message}")]
    Inflate { block: usize, message: String },
}

fn parse_ascii(kind: &str, text: &str) -> Result<VtuValues, DecodeError> {
    fn all<T: std::str::FromStr>(text: &str) -> Result<Vec<T>, DecodeError> {
        text.split_whitespace()
            .map(|w| {
                w.parse::<T>()
                    .map_err(|_| DecodeError::NotANumber(w.into()))
            })
            .collect()
    }
    Ok(match kind {
        "Float64" => VtuValues::Float64(all(text)?),
        "Int64" => VtuValues::Int64(all(text)?),
        "Int32" => VtuValues::Int32(all(text)?),
        "UInt8" => VtuValues::UInt8(all(text)?),
        other => return Err(DecodeError::Type(other.into())),
    })
}

fn from_bytes(kind: &str, bytes: &[u8]) -> Result<VtuValues, DecodeError> {
    fn words<const N: usize, T>(bytes: &[u8], f: fn([u8; N]) -> T) -> Result<Vec<T>, DecodeError> {
        let (chunks, rest) = bytes.as_chunks::<N>();
        if !rest.is_empty() {
            return Err(DecodeError::Ragged {
                bytes: bytes.len(),
                size: N,
            });
        }
        Ok(chunks.iter().map(|c| f(*c)).collect())
    }
    Ok(match kind {
        "Float64" => VtuValues::Float64(words(bytes, f64::from_le_bytes)?),
        "Int64" => VtuValues::Int64(words(bytes, i64::from_le_bytes)?),
        "Int32" => VtuValues::Int32(words(bytes, i32::from_le_bytes)?),
        "UInt8" => VtuValues::UInt8(bytes.to_vec()),
        other => return Err(DecodeError::Type(other.into())),
    })
}

/// The base64 text of `bytes` bytes (a count read from the file, so any size) starting at
/// character `at` of `block`, decoded.
fn decode_at(block: &str, at: usize, bytes: u64) -> Result<Vec<u8>, DecodeError> {
    let truncated = || DecodeError::Truncated(bytes as usize, at);
    let chars = bytes
        .div_ceil(3)
        .checked_mul(4)
        .and_then(|c| usize::try_from(c).ok())
        .ok_or_else(truncated)?;
    let text = at
        .checked_add(chars)
        .and_then(|end| block.get(at..end))
        .ok_or_else(truncated)?;
    let mut out = base64::engine::general_purpose::STANDARD
        .decode(text)
        .map_err(|e| DecodeError::Base64 {
            at,
            message: e.to_string(),
        })?;
    let bytes = bytes as usize; // fits: `chars` did
    if out.len() < bytes {
        return Err(truncated());
    }
    out.truncate(bytes);
    Ok(out)
}

fn u64_at(bytes: &[u8], k: usize) -> u64 {
    u64::from_le_bytes(bytes[8 * k..8 * k + 8].try_into().expect("8 bytes"))
}

/// An uncompressed appended array: one UInt64 byte count and the data, encoded together.
fn decode_raw(block: &str, offset: usize) -> Result<Vec<u8>, DecodeError> {
    let head = decode_at(block, offset, 8)?;
    let n = u64_at(&head, 0).saturating_add(8);
    let mut all = decode_at(block, offset, n)?;
    Ok(all.split_off(8))
}

/// VTK's compressed layout: a header [blocks, block size, last block's size, each block's
/// compressed size] encoded on its own, then the compressed blocks encoded together.
fn decode_compressed(block: &str, offset: usize) -> Result<Vec<u8>, DecodeError> {
    let first = decode_at(block, offset, 24)?;
    let blocks = u64_at(&first, 0);
    if blocks > block.len() as u64 {
        return Err(DecodeError::Blocks(blocks));
    }
    let blocks = blocks as usize;
    let header_bytes = 8 * (3 + blocks);
    let header = decode_at(block, offset, header_bytes as u64)?;
    let sizes: Vec<u64> = (0..blocks).map(|k| u64_at(&header, 3 + k)).collect();
    let total = sizes.iter().fold(0u64, |a, &s| a.saturating_add(s));
    let data_at = offset + header_bytes.div_ceil(3) * 4;
    let data = decode_at(block, data_at, total)?;
    let mut out = Vec::new();
    let mut start = 0;
    for (k, &size) in sizes.iter().enumerate() {
        let size = size as usize; // their sum fits: `data` holds them
        let mut z = flate2::read::ZlibDecoder::new(&data[start..start + size]);
        z.read_to_end(&mut out).map_err(|e| DecodeError::Inflate {
            block: k,
            message: e.to_string(),
        })?;
        start += size;
    }
    Ok(out)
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
