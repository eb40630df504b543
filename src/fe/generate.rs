//! Built-in mesh generators: a box and the single-notched bar of paper section 3.4.
//!
//! Both are structured grids of hexahedra, each split into six tetrahedra around its main
//! diagonal (Kuhn/Freudenthal split). Every hexahedron is split the same way, so the face
//! diagonals of neighbours match and the mesh is conforming, also after the notched bar's
//! columns are mapped onto the notch curve.

use std::collections::BTreeMap;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::mesh::{Mesh, MeshError};

/// The six tetrahedra of a unit hexahedron, as corner indices `dx + 2·dy + 4·dz`.
fn kuhn_tets() -> [[usize; 4]; 6] {
    const PERMS: [[usize; 3]; 6] = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    PERMS.map(|p| {
        let a = 0;
        let b = a | (1 << p[0]);
        let c = b | (1 << p[1]);
        [a, b, c, 7]
    })
}

/// Tetrahedra from a structured grid of hexahedra whose corners are given by `corner`
/// (cell index, corner index `dx + 2·dy + 4·dz`) → node id.
fn split_hexes(
    counts: [usize; 3],
    mut corner: impl FnMut([usize; 3], usize) -> u32,
) -> Vec<[u32; 4]> {
    let [nx, ny, nz] = counts;
    let pattern = kuhn_tets();
    let mut tets = Vec::with_capacity(6 * nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let ids: [u32; 8] = std::array::from_fn(|c| corner([i, j, k], c));
                for t in pattern {
                    tets.push(t.map(|c| ids[c]));
                }
            }
        }
    }
    tets
}

/// A box `[0, L]` of `n` hexahedra per axis (6·nx·ny·nz tetrahedra), with node sets for the
/// six faces (`xmin` … `zmax`) and the corner `origin`.
pub fn box_mesh(lengths: [f64; 3], counts: [usize; 3]) -> Result<Mesh, MeshError> {
    if counts.contains(&0) || lengths.iter().any(|&l| !(l > 0.0) || !l.is_finite()) {
        return Err(MeshError::Invalid(format!(
            "box mesh: lengths must be finite and > 0 and counts >= 1 (found {lengths:?}, {counts:?})"
        )));
    }
    let [nx, ny, nz] = counts;
    let id = |i: usize, j: usize, k: usize| (i + (nx + 1) * (j + (ny + 1) * k)) as u32;
    let mut nodes = Vec::with_capacity((nx + 1) * (ny + 1) * (nz + 1));
    for k in 0..=nz {
        for j in 0..=ny {
            for i in 0..=nx {
                nodes.push(Vector3::new(
                    lengths[0] * i as f64 / nx as f64,
                    lengths[1] * j as f64 / ny as f64,
                    lengths[2] * k as f64 / nz as f64,
                ));
            }
        }
    }
    let tets = split_hexes(counts, |[i, j, k], c| {
        id(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1))
    });
    let mut sets = BTreeMap::new();
    sets.insert("origin".to_string(), vec![0]);
    let mut mesh = Mesh::new("box mesh", nodes, tets, sets)?;
    mesh.add_box_face_sets();
    Ok(mesh)
}

/// The single-notched bar: `lx × ly × lz`, with a notch cut into the face `Z = 0`, centred at
/// `X0 = lx/2`, of mouth width `width` and depth `depth` (paper: 0.8·lz and 0.6·lz).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NotchedBar {
    /// Length along X, thickness along Y, height along Z (m).
    pub lx: f64,
    pub ly: f64,
    pub lz: f64,
    /// Notch mouth width at `Z = 0` and depth (m).
    pub notch_width: f64,
    pub notch_depth: f64,
    /// Hexahedra along X (even: half on each side of the notch), Y and Z.
    pub nx: usize,
    pub ny: usize,
    pub nz: usize,
}

impl NotchedBar {
    /// The paper's specimen, 3 mm × 0.1 mm × 1 mm, with the given grid.
    pub fn paper(nx: usize, ny: usize, nz: usize) -> Self {
        Self {
            lx: 3e-3,
            ly: 1e-4,
            lz: 1e-3,
            notch_width: 0.8e-3,
            notch_depth: 0.6e-3,
            nx,
            ny,
            nz,
        }
    }

    /// The notch half-width at height `z`: `(Lw / 2π)·arccos(2z/Lh − 1)` for `0 ≤ z ≤ Lh`,
    /// zero above. Material at `(x, z)` is removed where `|x − X0| < half_width(z)`
    /// (the paper's printed cos form describes no notch; docs/model.md, "Meshes").
    pub fn half_width(&self, z: f64) -> f64 {
        notch_half_width(z, self.notch_width, self.notch_depth)
    }

    pub fn validate(&self) -> Result<(), MeshError> {
        let lengths = [
            self.lx,
            self.ly,
            self.lz,
            self.notch_width,
            self.notch_depth,
        ];
        if lengths.iter().any(|l| !(l.is_finite() && *l > 0.0)) {
            return Err(MeshError::Invalid(format!(
                "notched bar: every length must be finite and > 0 (found lx {}, ly {}, lz {}, notch_width {}, notch_depth {})",
                self.lx, self.ly, self.lz, self.notch_width, self.notch_depth
            )));
        }
        if !(self.notch_width < self.lx) || !(self.notch_depth < self.lz) {
            return Err(MeshError::Invalid(format!(
                "notched bar: the notch ({} wide, {} deep) must fit inside the bar ({} × {})",
                self.notch_width, self.notch_depth, self.lx, self.lz
            )));
        }
        if self.nx < 2 || !self.nx.is_multiple_of(2) || self.ny == 0 || self.nz < 2 {
            return Err(MeshError::Invalid(format!(
                "notched bar: nx must be even and >= 2, ny >= 1, nz >= 2 (found {}, {}, {})",
                self.nx, self.ny, self.nz
            )));
        }
        Ok(())
    }

    /// Rows below the notch tip: the tip height is a grid row.
    fn rows_below_tip(&self) -> usize {
        let k = (self.nz as f64 * self.notch_depth / self.lz).round() as usize;
        k.clamp(1, self.nz - 1)
    }

    /// Heights of the grid rows: uniform below and above the tip.
    fn row_heights(&self) -> Vec<f64> {
        let kt = self.rows_below_tip();
        (0..=self.nz)
            .map(|k| {
                if k <= kt {
                    self.notch_depth * k as f64 / kt as f64
                } else {
                    self.notch_depth
                        + (self.lz - self.notch_depth) * (k - kt) as f64 / (self.nz - kt) as f64
                }
            })
            .collect()
    }

    /// The mesh: each half's columns map linearly from the end face to the notch curve, so
    /// the notch faces are nodes on the curve; the halves share the centre line above the
    /// tip. Node sets: the six bounding faces (`zmin` is the outer part of the notched face),
    /// `notch` (the notch faces), and `origin`.
    pub fn mesh(&self) -> Result<Mesh, MeshError> {
        self.validate()?;
        let n = self.nx / 2;
        let (ny, nz) = (self.ny, self.nz);
        let x0 = 0.5 * self.lx;
        let kt = self.rows_below_tip();
        let z = self.row_heights();
        // Left half columns 0..=n, right half columns 0..=n; right column 0 is the left
        // column n at and above the tip.
        let per_half = (n + 1) * (ny + 1) * (nz + 1);
        let left = |i: usize, j: usize, k: usize| i + (n + 1) * (j + (ny + 1) * k);
        let mut nodes = vec![Vector3::zeros(); 2 * per_half];
        let mut used = vec![true; 2 * per_half];
        for k in 0..=nz {
            let w = if k < kt { self.half_width(z[k]) } else { 0.0 };
            for j in 0..=ny {
                let y = self.ly * j as f64 / ny as f64;
                for i in 0..=n {
                    let t = i as f64 / n as f64;
                    nodes[left(i, j, k)] = Vector3::new(t * (x0 - w), y, z[k]);
                    let xr = x0 + w + t * (self.lx - x0 - w);
                    nodes[per_half + left(i, j, k)] = Vector3::new(xr, y, z[k]);
                }
                if k >= kt {
                    used[per_half + left(0, j, k)] = false;
                }
            }
        }
        let raw_id = |half: usize, i: usize, j: usize, k: usize| -> usize {
            if half == 1 && i == 0 && k >= kt {
                left(n, j, k)
            } else {
                half * per_half + left(i, j, k)
            }
        };
        // Compact numbering without the shared duplicates.
        let mut new_id = vec![u32::MAX; 2 * per_half];
        let mut compact = Vec::with_capacity(nodes.len());
        for (old, x) in nodes.iter().enumerate() {
            if used[old] {
                new_id[old] = compact.len() as u32;
                compact.push(*x);
            }
        }
        let id = |half: usize, i: usize, j: usize, k: usize| new_id[raw_id(half, i, j, k)];
        let mut tets = Vec::with_capacity(6 * self.nx * ny * nz);
        for half in 0..2 {
            tets.extend(split_hexes([n, ny, nz], |[i, j, k], c| {
                id(half, i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1))
            }));
        }
        let mut notch = Vec::new();
        for k in 0..=kt {
            for j in 0..=ny {
                notch.push(id(0, n, j, k));
                notch.push(id(1, 0, j, k));
            }
        }
        let mut sets = BTreeMap::new();
        sets.insert("notch".to_string(), notch);
        sets.insert("origin".to_string(), vec![id(0, 0, 0, 0)]);
        let mut mesh = Mesh::new("notched bar", compact, tets, sets)?;
        mesh.add_box_face_sets();
        Ok(mesh)
    }
}

/// Notch half-width `(Lw / 2π)·arccos(2z/Lh − 1)` on `0 ≤ z ≤ Lh`, zero elsewhere: `Lw/2` at
/// the mouth, zero at the tip.
pub fn notch_half_width(z: f64, width: f64, depth: f64) -> f64 {
    if !(z >= 0.0 && z <= depth) {
        return 0.0;
    }
    let c = (2.0 * z / depth - 1.0).clamp(-1.0, 1.0);
    width / (2.0 * std::f64::consts::PI) * c.acos()
}
