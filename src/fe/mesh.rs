//! Meshes of linear tetrahedra with named node sets.
//!
//! Coordinates are in metres. Every tetrahedron is stored positively oriented
//! (`det[x1−x0, x2−x0, x3−x0] > 0`); [`Mesh::new`] reorders nodes of negative ones and refuses
//! degenerate ones. Node sets (faces, grips, a corner) are sorted lists of node indices, named
//! like Gmsh physical groups.

use std::collections::{BTreeMap, HashMap};

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Errors building or checking a mesh; each names the element or node.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MeshError {
    #[error("{source_name}: element {element} refers to node {node}, but there are {nodes} nodes")]
    BadNode {
        source_name: String,
        element: usize,
        node: usize,
        nodes: usize,
    },
    #[error("{source_name}: element {element} is degenerate (volume {volume:e} m^3)")]
    Degenerate {
        source_name: String,
        element: usize,
        volume: f64,
    },
    #[error("{source_name}: node {node} has a non-finite coordinate")]
    NonFinite { source_name: String, node: usize },
    #[error("{source_name}: the mesh has no tetrahedra")]
    Empty { source_name: String },
    #[error("{source_name}: node set '{set}' refers to node {node}, but there are {nodes} nodes")]
    BadSet {
        source_name: String,
        set: String,
        node: usize,
        nodes: usize,
    },
    #[error("{0}")]
    Invalid(String),
}

/// A tetrahedral mesh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mesh {
    /// Reference node coordinates (m).
    pub nodes: Vec<Vector3<f64>>,
    /// Node indices of each tetrahedron, positively oriented.
    pub tets: Vec<[u32; 4]>,
    /// Named node sets, each sorted and without duplicates.
    pub node_sets: BTreeMap<String, Vec<u32>>,
}

impl Mesh {
    /// Checks indices and coordinates, orients every tetrahedron positively, sorts the sets.
    /// `source_name` (a file name or generator) starts every error message.
    pub fn new(
        source_name: &str,
        nodes: Vec<Vector3<f64>>,
        mut tets: Vec<[u32; 4]>,
        mut node_sets: BTreeMap<String, Vec<u32>>,
    ) -> Result<Self, MeshError> {
        let source_name = source_name.to_string();
        if tets.is_empty() {
            return Err(MeshError::Empty { source_name });
        }
        if let Some(node) = nodes.iter().position(|x| !x.iter().all(|c| c.is_finite())) {
            return Err(MeshError::NonFinite { source_name, node });
        }
        // Degeneracy is judged against the mesh's own scale.
        let (lo, hi) = bounding_box(&nodes);
        let scale = (hi - lo).max().max(f64::MIN_POSITIVE);
        let tiny = 1e-12 * scale.powi(3);
        for (element, tet) in tets.iter_mut().enumerate() {
            for &n in tet.iter() {
                if n as usize >= nodes.len() {
                    return Err(MeshError::BadNode {
                        source_name,
                        element,
                        node: n as usize,
                        nodes: nodes.len(),
                    });
                }
            }
            let volume = signed_volume(&nodes, tet);
            if !(volume.abs() > tiny) {
                return Err(MeshError::Degenerate {
                    source_name,
                    element,
                    volume,
                });
            }
            if volume < 0.0 {
                tet.swap(2, 3);
            }
        }
        for (name, set) in node_sets.iter_mut() {
            set.sort_unstable();
            set.dedup();
            if let Some(&n) = set.iter().find(|&&n| n as usize >= nodes.len()) {
                return Err(MeshError::BadSet {
                    source_name,
                    set: name.clone(),
                    node: n as usize,
                    nodes: nodes.len(),
                });
            }
        }
        Ok(Self {
            nodes,
            tets,
            node_sets,
        })
    }

    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    pub fn element_count(&self) -> usize {
        self.tets.len()
    }

    /// The node set called `name`, or an error listing the sets there are.
    pub fn set(&self, name: &str) -> Result<&[u32], MeshError> {
        self.node_sets
            .get(name)
            .map(|v| v.as_slice())
            .ok_or_else(|| {
                MeshError::Invalid(format!(
                    "no node set '{name}' in the mesh (it has: {})",
                    self.node_sets
                        .keys()
                        .cloned()
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })
    }

    /// Reference volume of element `e` (m³).
    pub fn volume(&self, e: usize) -> f64 {
        signed_volume(&self.nodes, &self.tets[e])
    }

    /// Total reference volume (m³).
    pub fn total_volume(&self) -> f64 {
        (0..self.tets.len()).map(|e| self.volume(e)).sum()
    }

    /// Lower and upper corners of the bounding box.
    pub fn bounds(&self) -> (Vector3<f64>, Vector3<f64>) {
        bounding_box(&self.nodes)
    }

    /// Boundary triangles: faces that belong to exactly one tetrahedron, each with its nodes
    /// ordered so that the normal points out of the body.
    pub fn boundary_faces(&self) -> Vec<[u32; 3]> {
        // Faces opposite node k of a positive tet, ordered with the outward normal.
        const FACES: [[usize; 3]; 4] = [[1, 3, 2], [0, 2, 3], [0, 3, 1], [0, 1, 2]];
        let mut seen: HashMap<[u32; 3], (usize, [u32; 3])> = HashMap::new();
        for tet in &self.tets {
            for f in FACES {
                let face = [tet[f[0]], tet[f[1]], tet[f[2]]];
                let mut key = face;
                key.sort_unstable();
                seen.entry(key)
                    .and_modify(|e| e.0 += 1)
                    .or_insert((1, face));
            }
        }
        let mut faces: Vec<[u32; 3]> = seen
            .into_values()
            .filter(|(count, _)| *count == 1)
            .map(|(_, f)| f)
            .collect();
        faces.sort_unstable();
        faces
    }

    /// Reference area (m²) of the boundary faces whose three nodes all lie in `set`.
    pub fn set_area(&self, set: &[u32]) -> f64 {
        let inside = |n: u32| set.binary_search(&n).is_ok();
        self.boundary_faces()
            .iter()
            .filter(|f| f.iter().all(|&n| inside(n)))
            .map(|f| {
                let [a, b, c] = f.map(|n| self.nodes[n as usize]);
                0.5 * (b - a).cross(&(c - a)).norm()
            })
            .sum()
    }

    /// Adds a node set of the nodes whose coordinate `axis` lies within `tol` of `value`.
    pub fn add_plane_set(&mut self, name: &str, axis: usize, value: f64, tol: f64) {
        let set: Vec<u32> = (0..self.nodes.len() as u32)
            .filter(|&n| (self.nodes[n as usize][axis] - value).abs() <= tol)
            .collect();
        self.node_sets.insert(name.to_string(), set);
    }

    /// Adds the six bounding-box faces as node sets `xmin`, `xmax`, `ymin`, … (tolerance
    /// relative to the box size), keeping sets of those names that already exist.
    pub fn add_box_face_sets(&mut self) {
        let (lo, hi) = self.bounds();
        let tol = 1e-9 * (hi - lo).max();
        for (axis, name) in ["x", "y", "z"].iter().enumerate() {
            for (value, side) in [(lo[axis], "min"), (hi[axis], "max")] {
                let key = format!("{name}{side}");
                if !self.node_sets.contains_key(&key) {
                    self.add_plane_set(&key, axis, value, tol);
                }
            }
        }
    }

    /// Smallest altitude of any tetrahedron (m): the length that limits the stable step.
    pub fn min_altitude(&self) -> f64 {
        (0..self.tets.len())
            .map(|e| {
                let g = TetGeometry::new(&self.nodes, &self.tets[e]);
                g.min_altitude()
            })
            .fold(f64::INFINITY, f64::min)
    }
}

/// Signed volume of a tetrahedron.
pub fn signed_volume(nodes: &[Vector3<f64>], tet: &[u32; 4]) -> f64 {
    let [a, b, c, d] = tet.map(|n| nodes[n as usize]);
    (b - a).dot(&(c - a).cross(&(d - a))) / 6.0
}

fn bounding_box(nodes: &[Vector3<f64>]) -> (Vector3<f64>, Vector3<f64>) {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for x in nodes {
        lo = lo.inf(x);
        hi = hi.sup(x);
    }
    (lo, hi)
}

/// Reference geometry of one linear tetrahedron: volume and the constant shape-function
/// gradients `∂N_a/∂X` (rows a = 0..4), so that `F = I + Σ_a u_a ⊗ ∇N_a`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TetGeometry {
    pub volume: f64,
    pub grad: [Vector3<f64>; 4],
}

impl TetGeometry {
    pub fn new(nodes: &[Vector3<f64>], tet: &[u32; 4]) -> Self {
        let x = tet.map(|n| nodes[n as usize]);
        // Columns: edge vectors from node 0.
        let j = Matrix3::from_columns(&[x[1] - x[0], x[2] - x[0], x[3] - x[0]]);
        let volume = j.determinant() / 6.0;
        // ∇N_{1,2,3} are the rows of J^-1; ∇N_0 = −Σ.
        let jinv = j.try_inverse().unwrap_or_else(Matrix3::zeros);
        let g1 = jinv.row(0).transpose();
        let g2 = jinv.row(1).transpose();
        let g3 = jinv.row(2).transpose();
        Self {
            volume,
            grad: [-(g1 + g2 + g3), g1, g2, g3],
        }
    }

    /// `F = I + Σ_a u_a ⊗ ∇N_a` from the four nodal displacements.
    pub fn deformation_gradient(&self, u: &[Vector3<f64>; 4]) -> Matrix3<f64> {
        let mut f = Matrix3::identity();
        for (ua, ga) in u.iter().zip(&self.grad) {
            f += ua * ga.transpose();
        }
        f
    }

    /// Smallest altitude: `3V / A_max`, with `|∇N_a| = A_a / (3V)`.
    pub fn min_altitude(&self) -> f64 {
        let gmax = self.grad.iter().map(|g| g.norm()).fold(0.0, f64::max);
        1.0 / gmax
    }
}
