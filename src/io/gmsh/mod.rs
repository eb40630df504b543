//! Gmsh `.msh` import (format 4.1, ASCII or binary).
//!
//! Sections `$Entities`, `$Nodes` and `$Elements` are parsed by `mshio`; the header and
//! `$PhysicalNames` (which `mshio` skips) are read here from the text. Linear tetrahedra
//! (element type 4) in volume entities become the mesh; any other volume element type is an
//! error. Elements of lower dimension only feed the node sets: each physical group, of any
//! dimension, gives the set of the nodes of all elements in the entities tagged with it,
//! named as in `$PhysicalNames` (or `physical_<dim>_<tag>` if unnamed; groups of one name
//! in several dimensions are merged). Node tags may be sparse or unordered: the nodes that
//! some tetrahedron uses are renumbered `0..n` in increasing tag order, the others dropped
//! (also from the sets). Coordinates are multiplied by `scale` (metres per mesh unit).
//!
//! Malformed input gives a [`GmshError`] whose message starts with the file name; it never
//! panics (a panic inside `mshio` is caught and reported as a parse error).

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use mshio::{ElementType, MshFile, MshParserError};
use nalgebra::Vector3;
use thiserror::Error;

use crate::fe::mesh::{Mesh, MeshError, signed_volume};

/// Errors reading a Gmsh file; each message starts with the file name.
#[derive(Debug, Error)]
pub enum GmshError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{name}: MSH format version {found} is not supported (mstz reads version 4.1)")]
    Version { name: String, found: String },
    #[error("{name}: cannot parse the MSH file: {message}")]
    Parse { name: String, message: String },
    #[error(
        "{name}: volume {entity} has elements of type {element_type} ({type_name}); only linear tetrahedra (type 4) are supported"
    )]
    UnsupportedElement {
        name: String,
        entity: i32,
        element_type: i32,
        type_name: String,
    },
    #[error("{name}: {message}")]
    Invalid { name: String, message: String },
    #[error(transparent)]
    Mesh(#[from] MeshError),
}

/// Reads the Gmsh 4.1 file at `path`; `scale` is metres per mesh unit (1e-3 for millimetres).
pub fn read_msh(path: &Path, scale: f64) -> Result<Mesh, GmshError> {
    let name = path.display().to_string();
    let input = super::Input {
        limit: 1 << 34,
        magic: b"$MeshFormat",
        text: false,
        kind: "a Gmsh mesh",
    };
    let bytes = super::read_input(path, input).map_err(|source| GmshError::Io {
        path: name.clone(),
        source,
    })?;
    parse_msh(&bytes, &name, scale)
}

/// Parses the bytes of a Gmsh 4.1 file; `name` (the file name) starts every error message,
/// `scale` is metres per mesh unit.
pub fn parse_msh(bytes: &[u8], name: &str, scale: f64) -> Result<Mesh, GmshError> {
    let invalid = |message: String| GmshError::Invalid {
        name: name.to_string(),
        message,
    };
    if !(scale.is_finite() && scale > 0.0) {
        return Err(invalid(format!(
            "the scale (metres per mesh unit) must be finite and > 0, found {scale}"
        )));
    }
    let binary = check_header(bytes, name)?;
    let names = physical_names(bytes).map_err(|m| invalid(m.0))?;
    let msh = run_mshio(bytes, name, binary)?;
    let ascii_tags = if binary {
        None
    } else {
        Some(ascii_node_tags(bytes).map_err(|m| invalid(m.0))?)
    };
    let coords = node_table(&msh, ascii_tags.as_deref(), scale).map_err(|m| invalid(m.0))?;
    let elements = collect_elements(&msh, &coords, name)?;
    build_mesh(name, &coords, elements, &names)
}

/// Checks `$MeshFormat`: version 4.1, file type 0 or 1, a size_t of 4 or 8 bytes. Returns
/// whether the file is binary.
fn check_header(bytes: &[u8], name: &str) -> Result<bool, GmshError> {
    let invalid = |message: String| GmshError::Invalid {
        name: name.to_string(),
        message,
    };
    let mut lines = bytes
        .split(|&b| b == b'\n')
        .map(|l| String::from_utf8_lossy(l).trim().to_string())
        .enumerate()
        .filter(|(_, l)| !l.is_empty());
    match lines.next() {
        Some((_, l)) if l == "$MeshFormat" => {}
        Some((i, l)) => {
            return Err(invalid(format!(
                "line {}: expected '$MeshFormat', found '{}'",
                i + 1,
                truncate(&l, 40)
            )));
        }
        None => return Err(invalid("the file is empty".into())),
    }
    let Some((i, line)) = lines.next() else {
        return Err(invalid("the file ends inside $MeshFormat".into()));
    };
    let fields: Vec<&str> = line.split_whitespace().collect();
    let version = fields.first().copied().unwrap_or("");
    if version.parse::<f64>() != Ok(4.1) {
        return Err(GmshError::Version {
            name: name.to_string(),
            found: truncate(version, 20),
        });
    }
    let file_type = fields.get(1).copied().unwrap_or("");
    let binary = match file_type {
        "0" => false,
        "1" => true,
        _ => {
            return Err(invalid(format!(
                "line {}: file type must be 0 (ASCII) or 1 (binary), found '{}'",
                i + 1,
                truncate(file_type, 20)
            )));
        }
    };
    let data_size = fields.get(2).copied().unwrap_or("");
    if data_size != "4" && data_size != "8" {
        return Err(invalid(format!(
            "line {}: data size must be 4 or 8, found '{}'",
            i + 1,
            truncate(data_size, 20)
        )));
    }
    Ok(binary)
}

/// What is wrong where in a mesh file (the caller names the file).
struct Malformed(String);

impl From<String> for Malformed {
    fn from(message: String) -> Self {
        Self(message)
    }
}

impl From<&str> for Malformed {
    fn from(message: &str) -> Self {
        Self(message.into())
    }
}

/// The `$PhysicalNames` section, `(dim, tag) → name`; empty if there is none.
fn physical_names(bytes: &[u8]) -> Result<HashMap<(i32, i32), String>, Malformed> {
    let mut names = HashMap::new();
    let Some((start, text)) = section_text(bytes, "PhysicalNames")? else {
        return Ok(names);
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (start + i, l.trim()))
        .filter(|(_, l)| !l.is_empty());
    let Some((line, count)) = lines.next() else {
        return Err(Malformed(format!("line {start}: $PhysicalNames is empty")));
    };
    let count: usize = count.parse().map_err(|_| {
        format!(
            "line {line}: expected the number of physical names, found '{}'",
            truncate(count, 40)
        )
    })?;
    for _ in 0..count {
        let Some((line, entry)) = lines.next() else {
            return Err(Malformed(format!(
                "line {line}: $PhysicalNames ends before its {count} names"
            )));
        };
        let bad = || {
            format!(
                "line {line}: expected 'dim tag \"name\"', found '{}'",
                truncate(entry, 60)
            )
        };
        let mut fields = entry.splitn(3, char::is_whitespace);
        let dim: i32 = fields.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
        let tag: i32 = fields.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
        let quoted = fields.next().map(str::trim).unwrap_or("");
        let name = quoted
            .strip_prefix('"')
            .and_then(|s| s.strip_suffix('"'))
            .ok_or_else(bad)?;
        names.insert((dim, tag), name.to_string());
    }
    if let Some((line, extra)) = lines.next() {
        return Err(Malformed(format!(
            "line {line}: $PhysicalNames has more than {count} names ('{}')",
            truncate(extra, 40)
        )));
    }
    Ok(names)
}

/// The text between `$<section>` and `$End<section>` and the line number of its first line,
/// or `None` if the file has no such section.
fn section_text(bytes: &[u8], section: &str) -> Result<Option<(usize, String)>, Malformed> {
    let (begin, end) = (format!("${section}"), format!("$End{section}"));
    let mut found: Option<(usize, Vec<&[u8]>)> = None;
    for (i, raw) in bytes.split(|&b| b == b'\n').enumerate() {
        let trimmed = raw.trim_ascii();
        match &mut found {
            None if trimmed == begin.as_bytes() => found = Some((i + 2, Vec::new())),
            None => {}
            Some((start, body)) if trimmed == end.as_bytes() => {
                let text = body
                    .iter()
                    .map(|l| String::from_utf8_lossy(l))
                    .collect::<Vec<_>>()
                    .join("\n");
                return Ok(Some((*start, text)));
            }
            Some((_, body)) => body.push(raw),
        }
    }
    match found {
        Some((start, _)) => Err(Malformed(format!(
            "line {}: ${section} has no matching {end}",
            start - 1
        ))),
        None => Ok(None),
    }
}

/// Runs `mshio`, turning its errors (and any panic) into [`GmshError::Parse`].
fn run_mshio(bytes: &[u8], name: &str, binary: bool) -> Result<MshFile<u64, i32, f64>, GmshError> {
    let result = catch_unwind(AssertUnwindSafe(|| {
        mshio::parse_msh_bytes(bytes).map_err(|e| mshio_message(bytes, &e, binary))
    }));
    let message = match result {
        Ok(Ok(msh)) => return Ok(msh),
        Ok(Err(message)) => message,
        Err(_) => "mshio panicked on this input (malformed file)".to_string(),
    };
    Err(GmshError::Parse {
        name: name.to_string(),
        message,
    })
}

/// What `mshio` said, without its hex dump: the innermost error, where it happened, and the
/// chain of sections and items being parsed.
fn mshio_message(bytes: &[u8], error: &MshParserError<&[u8]>, binary: bool) -> String {
    let trace = error.filtered_backtrace();
    let Some((rest, kind)) = trace.first() else {
        return "mshio reported an unknown error".to_string();
    };
    // nom hands back the unparsed tail of the input: its offset locates the error.
    let offset = bytes.len().saturating_sub(rest.len());
    let place = if binary {
        format!("byte {offset}")
    } else {
        let line = bytes[..offset].iter().filter(|&&b| b == b'\n').count() + 1;
        format!("line {line}")
    };
    let chain: Vec<String> = trace[1..]
        .iter()
        .rev()
        .map(|(_, k)| k.context().map_or_else(|| k.to_string(), str::to_string))
        .collect();
    if chain.is_empty() {
        format!("{place}: {kind}")
    } else {
        format!("{place}: {kind} (in {})", chain.join(" > "))
    }
}

/// The node tags of each `$Nodes` block of an ASCII file, read from the text: `mshio` keeps
/// tags only when they are sparse, and dense tags need not be in order.
fn ascii_node_tags(bytes: &[u8]) -> Result<Vec<Vec<u64>>, Malformed> {
    let Some((start, text)) = section_text(bytes, "Nodes")? else {
        return Ok(Vec::new());
    };
    let mut tokens = text.split_ascii_whitespace();
    let mut next = |what: &str, integer: bool| -> Result<u64, Malformed> {
        let token = tokens.next();
        let value = if integer {
            token.and_then(|t| t.parse::<u64>().ok())
        } else {
            token.map(|_| 0)
        };
        value.ok_or_else(|| Malformed(format!("$Nodes (from line {start}): expected {what}")))
    };
    let blocks = next("the number of blocks", true)?;
    for what in [
        "the number of nodes",
        "the min node tag",
        "the max node tag",
    ] {
        next(what, true)?;
    }
    let mut all = Vec::new();
    for _ in 0..blocks {
        for what in [
            "an entity dimension",
            "an entity tag",
            "the parametric flag",
        ] {
            next(what, true)?;
        }
        let count = next("the node count of a block", true)?;
        let tags = (0..count)
            .map(|_| next("a node tag", true))
            .collect::<Result<Vec<_>, _>>()?;
        // Skip the coordinates: 3 per node (mshio refuses parametric blocks).
        for _ in 0..count.saturating_mul(3) {
            next("a node coordinate", false)?;
        }
        all.push(tags);
    }
    Ok(all)
}

/// Node tag → scaled coordinates, with every tag checked for duplicates.
fn node_table(
    msh: &MshFile<u64, i32, f64>,
    ascii_tags: Option<&[Vec<u64>]>,
    scale: f64,
) -> Result<HashMap<u64, Vector3<f64>>, Malformed> {
    let Some(nodes) = &msh.data.nodes else {
        return Err("the file has no $Nodes section".into());
    };
    if let Some(tags) = ascii_tags
        && (tags.len() != nodes.node_blocks.len()
            || tags
                .iter()
                .zip(&nodes.node_blocks)
                .any(|(t, b)| t.len() != b.nodes.len()))
    {
        return Err("$Nodes: the node blocks do not match their declared sizes".into());
    }
    let mut table = HashMap::new();
    let mut next_dense = nodes.min_node_tag;
    for (b, block) in nodes.node_blocks.iter().enumerate() {
        let tags: Vec<u64> = match (&block.node_tags, ascii_tags) {
            (Some(map), _) => {
                let mut tags = vec![None; block.nodes.len()];
                for (&tag, &i) in map {
                    if let Some(slot) = tags.get_mut(i) {
                        *slot = Some(tag);
                    }
                }
                tags.into_iter()
                    .collect::<Option<Vec<u64>>>()
                    .ok_or_else(|| {
                        format!(
                            "$Nodes: block {} (entity {} of dimension {}) repeats a node tag",
                            b + 1,
                            block.entity_tag,
                            block.entity_dim
                        )
                    })?
            }
            (None, Some(ascii)) => ascii[b].clone(),
            // Binary with dense tags: Gmsh writes them in increasing order.
            (None, None) => (0..block.nodes.len() as u64)
                .map(|i| next_dense + i)
                .collect(),
        };
        next_dense += block.nodes.len() as u64;
        for (tag, x) in tags.into_iter().zip(&block.nodes) {
            let position = Vector3::new(x.x, x.y, x.z) * scale;
            if table.insert(tag, position).is_some() {
                return Err(Malformed(format!("$Nodes: node tag {tag} appears twice")));
            }
        }
    }
    Ok(table)
}

/// What the elements give: tetrahedra (as node tags) and, per physical group
/// `(dim, tag)`, the node tags of its elements.
struct ElementData {
    tets: Vec<[u64; 4]>,
    /// Each tetrahedron's element tag, for messages in the file's own numbering.
    tags: Vec<u64>,
    groups: BTreeMap<(i32, i32), BTreeSet<u64>>,
}

/// Walks the element blocks: collects tetrahedra from volumes and the nodes of every
/// physical group; checks that each element's nodes exist.
fn collect_elements(
    msh: &MshFile<u64, i32, f64>,
    coords: &HashMap<u64, Vector3<f64>>,
    name: &str,
) -> Result<ElementData, GmshError> {
    let invalid = |message: String| GmshError::Invalid {
        name: name.to_string(),
        message,
    };
    let Some(elements) = &msh.data.elements else {
        return Err(invalid("the file has no $Elements section".into()));
    };
    let physical = entity_physical_tags(msh);
    let mut data = ElementData {
        tets: Vec::new(),
        tags: Vec::new(),
        groups: BTreeMap::new(),
    };
    for block in &elements.element_blocks {
        let (dim, entity) = (block.entity_dim, block.entity_tag);
        if dim == 3 && block.element_type != ElementType::Tet4 {
            return Err(GmshError::UnsupportedElement {
                name: name.to_string(),
                entity,
                element_type: block.element_type as i32,
                type_name: format!("{:?}", block.element_type),
            });
        }
        for element in &block.elements {
            if let Some(&n) = element.nodes.iter().find(|n| !coords.contains_key(n)) {
                return Err(invalid(format!(
                    "element {} (in entity {entity} of dimension {dim}) refers to node {n}, which is not in $Nodes",
                    element.element_tag
                )));
            }
            if dim == 3 {
                let tet: [u64; 4] = element.nodes.as_slice().try_into().map_err(|_| {
                    invalid(format!(
                        "tetrahedron {} has {} nodes, expected 4",
                        element.element_tag,
                        element.nodes.len()
                    ))
                })?;
                data.tets.push(tet);
                data.tags.push(element.element_tag);
            }
        }
        for &group in physical.get(&(dim, entity)).into_iter().flatten() {
            let set = data.groups.entry((dim, group)).or_default();
            for element in &block.elements {
                set.extend(element.nodes.iter().copied());
            }
        }
    }
    Ok(data)
}

/// `(dim, entity tag) → physical group tags`, from `$Entities` (signs dropped: Gmsh uses
/// them for orientation only).
fn entity_physical_tags(msh: &MshFile<u64, i32, f64>) -> HashMap<(i32, i32), Vec<i32>> {
    let mut map = HashMap::new();
    let Some(entities) = &msh.data.entities else {
        return map;
    };
    let mut add = |dim: i32, tag: i32, physical: &[i32]| {
        if !physical.is_empty() {
            map.insert((dim, tag), physical.iter().map(|p| p.abs()).collect());
        }
    };
    for p in &entities.points {
        add(0, p.tag, &p.physical_tags);
    }
    for c in &entities.curves {
        add(1, c.tag, &c.physical_tags);
    }
    for s in &entities.surfaces {
        add(2, s.tag, &s.physical_tags);
    }
    for v in &entities.volumes {
        add(3, v.tag, &v.physical_tags);
    }
    map
}

/// Renumbers the nodes the tetrahedra use to `0..n` (increasing tag order), maps the groups
/// onto them, names the sets and builds the [`Mesh`].
fn build_mesh(
    name: &str,
    coords: &HashMap<u64, Vector3<f64>>,
    data: ElementData,
    names: &HashMap<(i32, i32), String>,
) -> Result<Mesh, GmshError> {
    if data.tets.is_empty() {
        return Err(GmshError::Invalid {
            name: name.to_string(),
            message: "the file has no linear tetrahedra (element type 4) in a volume".into(),
        });
    }
    let used: BTreeSet<u64> = data.tets.iter().flatten().copied().collect();
    if used.len() > u32::MAX as usize {
        return Err(GmshError::Invalid {
            name: name.to_string(),
            message: format!("{} nodes are more than mstz can index", used.len()),
        });
    }
    let index: HashMap<u64, u32> = used
        .iter()
        .enumerate()
        .map(|(i, &t)| (t, i as u32))
        .collect();
    // Every tag in `used` is in `coords`: collect_elements checked it.
    let nodes: Vec<Vector3<f64>> = used.iter().map(|t| coords[t]).collect();
    let tets: Vec<[u32; 4]> = data.tets.iter().map(|t| t.map(|n| index[&n])).collect();
    let mut sets: BTreeMap<String, Vec<u32>> = BTreeMap::new();
    for ((dim, tag), members) in &data.groups {
        let set_name = names
            .get(&(*dim, *tag))
            .cloned()
            .unwrap_or_else(|| format!("physical_{dim}_{tag}"));
        sets.entry(set_name)
            .or_default()
            .extend(members.iter().filter_map(|n| index.get(n).copied()));
    }
    let invalid = |message: String| GmshError::Invalid {
        name: name.to_string(),
        message,
    };
    let mesh = Mesh::new(name, nodes, tets.clone(), sets).map_err(|e| match e {
        MeshError::Degenerate {
            element, volume, ..
        } => invalid(format!(
            "element {} (a tetrahedron) is degenerate (volume {volume:e} m^3)",
            data.tags[element]
        )),
        e => e.into(),
    })?;
    if let Some((a, b)) = overlapping_neighbours(&mesh.nodes, &tets) {
        return Err(invalid(format!(
            "elements {} and {} (tetrahedra) lie on the same side of the face they share: the mesh is tangled (a node moved across a face?)",
            data.tags[a], data.tags[b]
        )));
    }
    Ok(mesh)
}

/// Two tetrahedra (indices into `tets`) that share a face and lie on the same side of it, or
/// a face shared by more than two: a tangled mesh, whatever the orientation each is
/// written in (a mesh written with mixed orientations but no overlap is fine).
fn overlapping_neighbours(nodes: &[Vector3<f64>], tets: &[[u32; 4]]) -> Option<(usize, usize)> {
    // face → the first tetrahedron on it, its opposite node, and whether a second came
    let mut faces: HashMap<[u32; 3], (usize, u32, bool)> = HashMap::with_capacity(2 * tets.len());
    for (k, t) in tets.iter().enumerate() {
        for skip in 0..4 {
            let mut face = [t[(skip + 1) % 4], t[(skip + 2) % 4], t[(skip + 3) % 4]];
            face.sort_unstable();
            let opposite = t[skip];
            match faces.get_mut(&face) {
                None => {
                    faces.insert(face, (k, opposite, false));
                }
                // (a third tetrahedron on a face overlaps one of the two)
                Some((first, _, true)) => return Some((*first, k)),
                Some((first, opp, closed)) => {
                    let side = |v: u32| signed_volume(nodes, &[face[0], face[1], face[2], v]) > 0.0;
                    if side(*opp) == side(opposite) {
                        return Some((*first, k));
                    }
                    *closed = true;
                }
            }
        }
    }
    None
}

/// At most `max` characters of `s`, for quoting bad input in messages.
fn truncate(s: &str, max: usize) -> String {
    match s.char_indices().nth(max) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s.to_string(),
    }
}

#[cfg(test)]
mod tests;
