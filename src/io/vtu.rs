//! ParaView output: VTK XML unstructured grids (`.vtu`) of linear tetrahedra and `.pvd`
//! collections that make a time series of them.
//!
//! Written by hand. Three encodings ([`VtuEncoding`]): `zlib` (the default) and `binary`
//! put every array in one `<AppendedData encoding="base64">` block after the XML (the
//! arrays' raw little-endian bytes, zlib-compressed in 32 KiB blocks or not, with VTK's
//! UInt64 headers); `ascii` writes every `f64` in shortest round-trip `{:e}` form. All three
//! keep values exact. Fields are `Float64` or `Int32` with 1 (scalar), 3 (vector) or 9
//! (tensor, row-major) components; ParaView shows 9-component arrays as tensors. Non-finite
//! floats are kept (`NaN`/`inf` in ASCII). ParaView, VTK and meshio read every encoding.
//! Every file is written atomically.

use std::fmt::Write as _;
use std::io::{self, Write as _};
use std::path::{Path, PathBuf};

use base64::Engine as _;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::write_atomically;

/// VTK cell type of a linear tetrahedron.
const VTK_TETRA: u8 = 10;

/// Uncompressed size of one zlib block (VTK's default).
const ZLIB_BLOCK: usize = 1 << 15;

/// How the arrays of a `.vtu` file are stored.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VtuEncoding {
    /// Appended binary data, base64, zlib-compressed (smallest; VTK's `vtkZLibDataCompressor`).
    #[default]
    Zlib,
    /// Appended binary data, base64, uncompressed.
    Binary,
    /// Inline ASCII text (largest; readable by eye).
    Ascii,
}

/// The values of one data array, by VTK's name of their type.
#[derive(Debug, Clone, Copy)]
pub enum VtuData<'a> {
    Float64(&'a [f64]),
    Int64(&'a [i64]),
    Int32(&'a [i32]),
    UInt8(&'a [u8]),
}

impl VtuData<'_> {
    fn len(&self) -> usize {
        match self {
            Self::Float64(v) => v.len(),
            Self::Int64(v) => v.len(),
            Self::Int32(v) => v.len(),
            Self::UInt8(v) => v.len(),
        }
    }

    fn type_name(&self) -> &'static str {
        match self {
            Self::Float64(_) => "Float64",
            Self::Int64(_) => "Int64",
            Self::Int32(_) => "Int32",
            Self::UInt8(_) => "UInt8",
        }
    }

    /// The values' little-endian bytes.
    fn bytes(&self) -> Vec<u8> {
        match self {
            Self::Float64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Self::Int64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Self::Int32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Self::UInt8(v) => v.to_vec(),
        }
    }

    /// The values as ASCII text, `per_line` to a line (floats in round-trip `{:e}` form).
    fn push_text(&self, s: &mut String, per_line: usize) {
        fn lines<T>(s: &mut String, v: &[T], per_line: usize, word: impl Fn(&mut String, &T)) {
            for line in v.chunks(per_line.max(1)) {
                s.push_str("         ");
                for x in line {
                    s.push(' ');
                    word(s, x);
                }
                s.push('\n');
            }
        }
        match self {
            Self::Float64(v) => lines(s, v, per_line, |s, x| {
                let _ = write!(s, "{x:e}");
            }),
            Self::Int64(v) => lines(s, v, per_line, |s, x| {
                let _ = write!(s, "{x}");
            }),
            Self::Int32(v) => lines(s, v, per_line, |s, x| {
                let _ = write!(s, "{x}");
            }),
            Self::UInt8(v) => lines(s, v, per_line, |s, x| {
                let _ = write!(s, "{x}");
            }),
        }
    }
}

/// One named data array: its length must be the point or cell count × `components`.
#[derive(Debug, Clone, Copy)]
pub struct VtuField<'a> {
    pub name: &'a str,
    /// 1, 3 or 9.
    pub components: usize,
    pub data: VtuData<'a>,
}

impl<'a> VtuField<'a> {
    /// A `Float64` array.
    pub fn float(name: &'a str, components: usize, data: &'a [f64]) -> Self {
        Self {
            name,
            components,
            data: VtuData::Float64(data),
        }
    }

    /// An `Int32` array.
    pub fn int(name: &'a str, components: usize, data: &'a [i32]) -> Self {
        Self {
            name,
            components,
            data: VtuData::Int32(data),
        }
    }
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
    encoding: VtuEncoding,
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
    let xml = vtu_xml(points, tets, point_fields, cell_fields, encoding)?;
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

/// The document being built: XML, and the appended base64 block of binary encodings.
struct Document {
    xml: String,
    appended: String,
    encoding: VtuEncoding,
}

impl Document {
    /// One `DataArray` (`name` none for the points' coordinates).
    fn array(&mut self, name: Option<&str>, components: usize, values: VtuData) -> io::Result<()> {
        let mut tag = format!("        <DataArray type=\"{}\"", values.type_name());
        if let Some(name) = name {
            let _ = write!(tag, " Name=\"{}\"", xml_escape(name));
        }
        if components > 1 {
            let _ = write!(tag, " NumberOfComponents=\"{components}\"");
        }
        match self.encoding {
            VtuEncoding::Ascii => {
                let _ = writeln!(self.xml, "{tag} format=\"ascii\">");
                let per_line = if components > 1 { components } else { 16 };
                values.push_text(&mut self.xml, per_line);
                self.xml.push_str("        </DataArray>\n");
            }
            VtuEncoding::Binary | VtuEncoding::Zlib => {
                let _ = writeln!(
                    self.xml,
                    "{tag} format=\"appended\" offset=\"{}\"/>",
                    self.appended.len()
                );
                let bytes = values.bytes();
                if self.encoding == VtuEncoding::Zlib {
                    self.push_compressed(&bytes)?;
                } else {
                    // One UInt64 byte count, then the data, encoded together.
                    let mut block = (bytes.len() as u64).to_le_bytes().to_vec();
                    block.extend_from_slice(&bytes);
                    self.push_base64(&block);
                }
            }
        }
        Ok(())
    }

    /// VTK's compressed layout: a header [blocks, block size, last block's size, each
    /// block's compressed size] (UInt64), encoded on its own, then the compressed blocks.
    fn push_compressed(&mut self, bytes: &[u8]) -> io::Result<()> {
        let mut compressed = Vec::new();
        let mut header = vec![0u64; 3];
        for block in bytes.chunks(ZLIB_BLOCK) {
            let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
            z.write_all(block)?;
            let out = z.finish()?;
            header.push(out.len() as u64);
            compressed.extend_from_slice(&out);
        }
        header[0] = (header.len() - 3) as u64;
        header[1] = ZLIB_BLOCK as u64;
        header[2] = match bytes.len() % ZLIB_BLOCK {
            0 if !bytes.is_empty() => ZLIB_BLOCK as u64,
            r => r as u64,
        };
        let header: Vec<u8> = header.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.push_base64(&header);
        self.push_base64(&compressed);
        Ok(())
    }

    fn push_base64(&mut self, bytes: &[u8]) {
        base64::engine::general_purpose::STANDARD.encode_string(bytes, &mut self.appended);
    }
}

/// The whole `.vtu` document.
fn vtu_xml(
    points: &[Vector3<f64>],
    tets: &[[u32; 4]],
    point_fields: &[VtuField],
    cell_fields: &[VtuField],
    encoding: VtuEncoding,
) -> io::Result<String> {
    let mut doc = Document {
        xml: String::with_capacity(4096),
        appended: String::new(),
        encoding,
    };
    let compressor = if encoding == VtuEncoding::Zlib {
        " compressor=\"vtkZLibDataCompressor\""
    } else {
        ""
    };
    doc.xml.push_str("<?xml version=\"1.0\"?>\n");
    let _ = writeln!(
        doc.xml,
        "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\"{compressor}>"
    );
    doc.xml.push_str("  <UnstructuredGrid>\n");
    let _ = writeln!(
        doc.xml,
        "    <Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">",
        points.len(),
        tets.len()
    );
    for (tag, fields) in [("PointData", point_fields), ("CellData", cell_fields)] {
        if fields.is_empty() {
            continue;
        }
        let _ = writeln!(doc.xml, "      <{tag}>");
        for f in fields {
            doc.array(Some(f.name), f.components, f.data)?;
        }
        let _ = writeln!(doc.xml, "      </{tag}>");
    }
    doc.xml.push_str("      <Points>\n");
    let coords: Vec<f64> = points.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    doc.array(None, 3, VtuData::Float64(&coords))?;
    doc.xml.push_str("      </Points>\n      <Cells>\n");
    let connectivity: Vec<i64> = tets.iter().flatten().map(|&n| i64::from(n)).collect();
    doc.array(Some("connectivity"), 1, VtuData::Int64(&connectivity))?;
    let offsets: Vec<i64> = (1..=tets.len() as i64).map(|k| 4 * k).collect();
    doc.array(Some("offsets"), 1, VtuData::Int64(&offsets))?;
    let types = vec![VTK_TETRA; tets.len()];
    doc.array(Some("types"), 1, VtuData::UInt8(&types))?;
    doc.xml
        .push_str("      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n");
    if !doc.appended.is_empty() {
        doc.xml
            .push_str("  <AppendedData encoding=\"base64\">\n   _");
        doc.xml.push_str(&doc.appended);
        doc.xml.push_str("\n  </AppendedData>\n");
    }
    doc.xml.push_str("</VTKFile>\n");
    Ok(doc.xml)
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
            &[VtuField::float("u", 3, &u)],
            &[
                VtuField::float("stress", 9, &stress),
                VtuField::float("von <Mises>", 1, &vm),
            ],
            VtuEncoding::Ascii,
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

    /// The appended block of a binary document, and each array's offset into it.
    fn appended(xml: &str) -> (Vec<usize>, &str) {
        let offsets = xml
            .match_indices("offset=\"")
            .map(|(i, m)| {
                let rest = &xml[i + m.len()..];
                rest[..rest.find('"').expect("quote")]
                    .parse()
                    .expect("offset")
            })
            .collect();
        let block = xml.find("<AppendedData").expect("appended data");
        let start = block + xml[block..].find('_').expect("marker") + 1;
        let end = start + xml[start..].find('\n').expect("end of data");
        (offsets, &xml[start..end])
    }

    /// Decodes one array of a binary document as VTK does.
    fn decode(data: &str, offset: usize, zlib: bool) -> Vec<u8> {
        use std::io::Read as _;
        let b64 = base64::engine::general_purpose::STANDARD;
        let data = &data[offset..];
        // base64 of n bytes takes 4·ceil(n/3) characters
        let chars = |n: usize| 4 * n.div_ceil(3);
        let word = |bytes: &[u8], k: usize| {
            u64::from_le_bytes(bytes[8 * k..8 * k + 8].try_into().expect("8 bytes")) as usize
        };
        if !zlib {
            let first = b64.decode(&data[..chars(8)]).expect("header");
            let n = word(&first, 0);
            let all = b64.decode(&data[..chars(8 + n)]).expect("data");
            return all[8..].to_vec();
        }
        let first = b64.decode(&data[..chars(8)]).expect("header");
        let blocks = word(&first, 0);
        let header_chars = chars(8 * (3 + blocks));
        let header = b64.decode(&data[..header_chars]).expect("header");
        let sizes: Vec<usize> = (0..blocks).map(|k| word(&header, 3 + k)).collect();
        let total: usize = sizes.iter().sum();
        let body = b64
            .decode(&data[header_chars..header_chars + chars(total)])
            .expect("blocks");
        let mut out = Vec::new();
        let mut at = 0;
        for size in sizes {
            let mut z = flate2::read::ZlibDecoder::new(&body[at..at + size]);
            z.read_to_end(&mut out).expect("inflates");
            at += size;
        }
        assert_eq!(word(&header, 1), ZLIB_BLOCK);
        out
    }

    #[test]
    fn binary_encodings_round_trip_exactly() {
        let dir = tempfile::tempdir().expect("temp dir");
        let (points, tets) = two_tets();
        // more than one zlib block, with non-finite values
        let big = 5000;
        let mut points = points;
        points.extend((0..big).map(|k| Vector3::new(k as f64 * 1e-3, 1.0 / 3.0, -2.0)));
        let mut u: Vec<f64> = (0..3 * points.len()).map(|i| (i as f64).sin()).collect();
        u[7] = f64::NAN;
        u[8] = f64::NEG_INFINITY;
        let events = [3i32, -1];
        for (encoding, zlib) in [(VtuEncoding::Binary, false), (VtuEncoding::Zlib, true)] {
            let path = dir.path().join(format!("{encoding:?}.vtu"));
            write_vtu(
                &path,
                &points,
                &tets,
                &[VtuField::float("u", 3, &u)],
                &[VtuField::int("events", 1, &events)],
                encoding,
            )
            .expect("writes");
            let xml = std::fs::read_to_string(&path).expect("reads");
            assert_eq!(xml.contains("vtkZLibDataCompressor"), zlib);
            assert!(xml.contains("type=\"Int32\" Name=\"events\""));
            let (offsets, data) = appended(&xml);
            // u, events, points, connectivity, offsets, types
            assert_eq!(offsets.len(), 6);
            let back: Vec<f64> = decode(data, offsets[0], zlib)
                .chunks(8)
                .map(|b| f64::from_le_bytes(b.try_into().expect("8")))
                .collect();
            assert_eq!(back.len(), u.len());
            for (a, b) in back.iter().zip(&u) {
                assert_eq!(a.to_bits(), b.to_bits());
            }
            let ev: Vec<i32> = decode(data, offsets[1], zlib)
                .chunks(4)
                .map(|b| i32::from_le_bytes(b.try_into().expect("4")))
                .collect();
            assert_eq!(ev, events);
            let conn: Vec<i64> = decode(data, offsets[3], zlib)
                .chunks(8)
                .map(|b| i64::from_le_bytes(b.try_into().expect("8")))
                .collect();
            assert_eq!(conn, vec![0, 1, 2, 3, 1, 2, 3, 4]);
            assert_eq!(decode(data, offsets[5], zlib), vec![VTK_TETRA; 2]);
        }
    }

    #[test]
    fn refuses_bad_fields() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("bad.vtu");
        let (points, tets) = two_tets();
        let short = [1.0; 3];
        let f = [VtuField::float("s", 1, &short)];
        for encoding in [VtuEncoding::Ascii, VtuEncoding::Zlib] {
            assert!(write_vtu(&path, &points, &tets, &[], &f, encoding).is_err());
            let two = [[0, 1, 2, 9]];
            assert!(write_vtu(&path, &points, &two, &[], &[], encoding).is_err());
        }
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
