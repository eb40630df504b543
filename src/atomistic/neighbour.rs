//! Verlet neighbour lists for a general periodic cell, periodic images included.
//!
//! A 250-atom glass at density 1.2 has an edge of about 5.93 sigma, so cutoff plus skin is
//! close to half the box and, once the cell is sheared or compressed, the perpendicular
//! widths drop below twice the cutoff. Minimum image is then wrong: an atom interacts with
//! several images of the same neighbour, and with images of itself. The list therefore stores
//! every (i, j, lattice shift n) with `|r_j − r_i + h·n| < r_c + skin`.
//!
//! Positions are never wrapped by the list: shifts are computed relative to the positions
//! it was built from, so minimisers may work on unwrapped coordinates. The list stays valid
//! while the atoms' non-affine displacement and the cell's deformation since the build are
//! small compared with the skin (see [`NeighbourList::is_valid_for`]).

use nalgebra::{Matrix3, Vector3};

use super::cell::Cell;

/// `x.round()` (half away from zero) without the library call it is on baseline x86-64;
/// scaled separations are far below 2⁶³.
#[inline(always)]
fn round_away(x: f64) -> f64 {
    (x + 0.5f64.copysign(x)) as i64 as f64
}

/// `x.floor()` as an integer, for |x| well inside i32 (no library call).
#[inline(always)]
fn floor_i32(x: f64) -> i32 {
    let t = x as i32;
    t - i32::from(x < t as f64)
}

/// `x.ceil()` as an integer, for |x| well inside i32.
#[inline(always)]
fn ceil_i32(x: f64) -> i32 {
    let t = x as i32;
    t + i32::from(x > t as f64)
}

/// A half neighbour list in compressed-row form: pairs (i, j, image) with i ≤ j.
#[derive(Debug, Clone)]
pub struct NeighbourList {
    cutoff: f64,
    skin: f64,
    /// `start[i]..start[i+1]` indexes the neighbours of atom i.
    start: Vec<u32>,
    neighbours: Vec<u32>,
    image_index: Vec<u16>,
    /// Integer lattice shifts n; the pair vector is `r_j − r_i + h·n`.
    images: Vec<[i32; 3]>,
    ref_positions: Vec<[f64; 3]>,
    ref_h_inv: Matrix3<f64>,
    builds: u64,
    built: bool,
}

impl NeighbourList {
    /// An empty list for interaction range `cutoff` and Verlet skin `skin` (reduced length).
    pub fn new(cutoff: f64, skin: f64) -> Self {
        Self {
            cutoff,
            skin,
            start: Vec::new(),
            neighbours: Vec::new(),
            image_index: Vec::new(),
            images: Vec::new(),
            ref_positions: Vec::new(),
            ref_h_inv: Matrix3::identity(),
            builds: 0,
            built: false,
        }
    }

    /// Interaction cutoff the list was made for.
    pub fn cutoff(&self) -> f64 {
        self.cutoff
    }

    /// Verlet skin.
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// How many times the list has been built.
    pub fn builds(&self) -> u64 {
        self.builds
    }

    /// Number of stored pairs (including pairs beyond the cutoff but within the skin).
    pub fn len(&self) -> usize {
        self.neighbours.len()
    }

    pub fn is_empty(&self) -> bool {
        self.neighbours.is_empty()
    }

    /// The distinct lattice shifts.
    pub fn images(&self) -> &[[i32; 3]] {
        &self.images
    }

    /// Neighbours of atom `i`: `(j, image index)` pairs.
    #[inline]
    pub fn neighbours_of(&self, i: usize) -> (&[u32], &[u16]) {
        let a = self.start[i] as usize;
        let b = self.start[i + 1] as usize;
        (&self.neighbours[a..b], &self.image_index[a..b])
    }

    /// Cartesian shift vectors `h·n` for the current cell, written into `out`.
    pub fn populate_shifts(&self, cell: &Cell, out: &mut Vec<[f64; 3]>) {
        out.clear();
        let h = cell.matrix();
        out.extend(self.images.iter().map(|n| {
            let v = h * Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64);
            [v.x, v.y, v.z]
        }));
    }

    /// Rebuild from scratch for `positions` in `cell`.
    pub fn build(&mut self, cell: &Cell, positions: &[[f64; 3]]) {
        let n = positions.len();
        let range = self.cutoff + self.skin;
        let range_sq = range * range;
        let h = *cell.matrix();
        let h_inv = *cell.inverse();
        let widths = cell.perpendicular_widths();
        let m: [i32; 3] = std::array::from_fn(|k| (range / widths[k] + 0.5).floor() as i32);

        let scaled: Vec<Vector3<f64>> = positions
            .iter()
            .map(|r| h_inv * Vector3::new(r[0], r[1], r[2]))
            .collect();

        self.images.clear();
        self.images.push([0, 0, 0]);

        // Offsets to scan, as Cartesian vectors h·k, in a fixed (lexicographic) order.
        let side: [usize; 3] = std::array::from_fn(|k| 2 * m[k] as usize + 1);
        let mut offsets: Vec<([i32; 3], Vector3<f64>)> = Vec::new();
        for a in -m[0]..=m[0] {
            for b in -m[1]..=m[1] {
                for c in -m[2]..=m[2] {
                    let k = Vector3::new(a as f64, b as f64, c as f64);
                    offsets.push(([a, b, c], h * k));
                }
            }
        }
        // A pair at scaled separation s + k is at least |s_a + k_a|·w_a away (the spacing of
        // the lattice planes normal to axis a), so offsets with |s_a + k_a| ≥ range/w_a are
        // skipped without computing them; the margin keeps that exact under round-off.
        let reach: [f64; 3] = std::array::from_fn(|k| range * (1.0 + 1e-9) / widths[k]);
        let axis_range = |s: f64, k: usize| -> (i32, i32) {
            let lo = ceil_i32(-reach[k] - s).max(-m[k]);
            let hi = floor_i32(reach[k] - s).min(m[k]);
            (lo, hi)
        };

        self.start.clear();
        self.neighbours.clear();
        self.image_index.clear();
        self.start.push(0);
        // Few distinct shifts exist (one for most pairs): a linear search beats hashing.
        let image_id = |shift: [i32; 3], images: &mut Vec<[i32; 3]>| -> u16 {
            if shift == [0, 0, 0] {
                return 0;
            }
            match images.iter().position(|s| *s == shift) {
                Some(k) => k as u16,
                None => {
                    images.push(shift);
                    (images.len() - 1) as u16
                }
            }
        };
        for i in 0..n {
            // Self images: half of them (lexicographically positive shifts).
            for (k, dk) in &offsets {
                if *k > [0, 0, 0] && dk.norm_squared() < range_sq {
                    let id = image_id(*k, &mut self.images);
                    self.neighbours.push(i as u32);
                    self.image_index.push(id);
                }
            }
            for j in (i + 1)..n {
                let ds = scaled[j] - scaled[i];
                let wrap = ds.map(round_away);
                let sw = ds - wrap;
                let base = h * sw;
                let (a0, a1) = axis_range(sw.x, 0);
                let (b0, b1) = axis_range(sw.y, 1);
                let (c0, c1) = axis_range(sw.z, 2);
                for a in a0..=a1 {
                    for b in b0..=b1 {
                        let row = ((a + m[0]) as usize * side[1] + (b + m[1]) as usize) * side[2];
                        for c in c0..=c1 {
                            let (k, dk) = &offsets[row + (c + m[2]) as usize];
                            let d = base + dk;
                            if d.norm_squared() < range_sq {
                                let shift = [
                                    k[0] - wrap.x as i32,
                                    k[1] - wrap.y as i32,
                                    k[2] - wrap.z as i32,
                                ];
                                let id = image_id(shift, &mut self.images);
                                self.neighbours.push(j as u32);
                                self.image_index.push(id);
                            }
                        }
                    }
                }
            }
            self.start.push(self.neighbours.len() as u32);
        }
        self.ref_positions.clear();
        self.ref_positions.extend_from_slice(positions);
        self.ref_h_inv = h_inv;
        self.builds += 1;
        self.built = true;
    }

    /// Whether every pair closer than the cutoff is still in the list.
    ///
    /// With `A = h·h_ref⁻¹` the cell's deformation since the build and `δ` the largest
    /// non-affine displacement `|r_i − A·r_i,ref|`, a pair absent from the list had
    /// `|d_ref| ≥ r_c + skin`, so now `|d| ≥ σ_min(A)·(r_c + skin) − 2δ`. The list is valid
    /// while that bound is at least `r_c`.
    pub fn is_valid_for(&self, cell: &Cell, positions: &[[f64; 3]]) -> bool {
        if !self.built || positions.len() != self.ref_positions.len() {
            return false;
        }
        let a = cell.matrix() * self.ref_h_inv;
        let identity = a == Matrix3::identity();
        let sigma_min = if identity {
            1.0
        } else {
            let ata = a.transpose() * a;
            ata.symmetric_eigenvalues().min().max(0.0).sqrt()
        };
        let mut delta_sq: f64 = 0.0;
        for (r, r0) in positions.iter().zip(&self.ref_positions) {
            let d = if identity {
                [r[0] - r0[0], r[1] - r0[1], r[2] - r0[2]]
            } else {
                let ar0 = a * Vector3::new(r0[0], r0[1], r0[2]);
                [r[0] - ar0.x, r[1] - ar0.y, r[2] - ar0.z]
            };
            delta_sq = delta_sq.max(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        }
        sigma_min * (self.cutoff + self.skin) - 2.0 * delta_sq.sqrt() >= self.cutoff
    }

    /// Rebuild if the list is no longer valid; returns whether it rebuilt.
    pub fn ensure(&mut self, cell: &Cell, positions: &[[f64; 3]]) -> bool {
        if self.is_valid_for(cell, positions) {
            false
        } else {
            self.build(cell, positions);
            true
        }
    }

    /// Force a rebuild at the next [`Self::ensure`].
    pub fn invalidate(&mut self) {
        self.built = false;
    }
}
