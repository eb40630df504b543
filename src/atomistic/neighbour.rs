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

    /// Bytes the list holds on the heap.
    pub fn bytes(&self) -> usize {
        4 * self.start.capacity()
            + 4 * self.neighbours.capacity()
            + 2 * self.image_index.capacity()
            + 12 * self.images.capacity()
            + 24 * self.ref_positions.capacity()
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
        self.start.clear();
        self.neighbours.clear();
        self.image_index.clear();
        self.start.push(0);

        if m == [0, 0, 0] {
            self.build_nearest_image(&h, &scaled, range_sq);
        } else {
            self.build_general(&h, &scaled, m, widths, range, range_sq);
        }
        self.ref_positions.clear();
        self.ref_positions.extend_from_slice(positions);
        self.ref_h_inv = h_inv;
        self.builds += 1;
        self.built = true;
    }

    /// The common case: the range is below half of every perpendicular width, so a pair has
    /// at most one image in range, the one nearest in scaled coordinates (`|s_a + k_a| <
    /// range/w_a < ½` fixes k), and no atom sees itself. Same pairs in the same order as
    /// [`Self::build_general`] gives for `m = 0`, at a fraction of its cost: the distances of
    /// atom i to every j > i are computed in one branch-free (vectorisable) pass.
    fn build_nearest_image(&mut self, h: &Matrix3<f64>, scaled: &[Vector3<f64>], range_sq: f64) {
        // x + 1.5·2⁵² − 1.5·2⁵² rounds |x| < 2⁵¹ to the nearest integer without a library call.
        const ROUND: f64 = 6_755_399_441_055_744.0;
        let n = scaled.len();
        let sx: Vec<f64> = scaled.iter().map(|v| v.x).collect();
        let sy: Vec<f64> = scaled.iter().map(|v| v.y).collect();
        let sz: Vec<f64> = scaled.iter().map(|v| v.z).collect();
        let mut r_sq = vec![0.0f64; n];
        let mut wraps = vec![[0.0f64; 3]; n];
        // Shift → image id for shifts in [-3, 3]³ (u16::MAX: not seen yet); others searched.
        const SPAN: i32 = 3;
        const SIDE: usize = 2 * SPAN as usize + 1;
        let mut table = [u16::MAX; SIDE * SIDE * SIDE];
        table[(SPAN as usize * SIDE + SPAN as usize) * SIDE + SPAN as usize] = 0;
        let (h00, h01, h02) = (h[(0, 0)], h[(0, 1)], h[(0, 2)]);
        let (h10, h11, h12) = (h[(1, 0)], h[(1, 1)], h[(1, 2)]);
        let (h20, h21, h22) = (h[(2, 0)], h[(2, 1)], h[(2, 2)]);
        for i in 0..n {
            let (xi, yi, zi) = (sx[i], sy[i], sz[i]);
            let js = i + 1..n;
            for (((d, w), ((&x, &y), &z)), _) in r_sq[js.clone()]
                .iter_mut()
                .zip(&mut wraps[js.clone()])
                .zip(
                    sx[js.clone()]
                        .iter()
                        .zip(&sy[js.clone()])
                        .zip(&sz[js.clone()]),
                )
                .zip(js.clone())
            {
                let (dx, dy, dz) = (x - xi, y - yi, z - zi);
                let (wx, wy, wz) = (
                    (dx + ROUND) - ROUND,
                    (dy + ROUND) - ROUND,
                    (dz + ROUND) - ROUND,
                );
                let (ux, uy, uz) = (dx - wx, dy - wy, dz - wz);
                let cx = h00 * ux + h01 * uy + h02 * uz;
                let cy = h10 * ux + h11 * uy + h12 * uz;
                let cz = h20 * ux + h21 * uy + h22 * uz;
                *d = cx * cx + cy * cy + cz * cz;
                *w = [wx, wy, wz];
            }
            for j in js {
                if r_sq[j] < range_sq {
                    let shift = wraps[j].map(|w| -(w as i32));
                    let id = if shift.iter().all(|k| k.abs() <= SPAN) {
                        let slot = ((shift[0] + SPAN) as usize * SIDE + (shift[1] + SPAN) as usize)
                            * SIDE
                            + (shift[2] + SPAN) as usize;
                        if table[slot] == u16::MAX {
                            self.images.push(shift);
                            table[slot] = (self.images.len() - 1) as u16;
                        }
                        table[slot]
                    } else {
                        match self.images.iter().position(|s| *s == shift) {
                            Some(k) => k as u16,
                            None => {
                                self.images.push(shift);
                                (self.images.len() - 1) as u16
                            }
                        }
                    };
                    self.neighbours.push(j as u32);
                    self.image_index.push(id);
                }
            }
            self.start.push(self.neighbours.len() as u32);
        }
    }

    /// Any cell: every image within `m` lattice shifts, self images included.
    fn build_general(
        &mut self,
        h: &Matrix3<f64>,
        scaled: &[Vector3<f64>],
        m: [i32; 3],
        widths: [f64; 3],
        range: f64,
        range_sq: f64,
    ) {
        let n = scaled.len();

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
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The nearest-image fast path gives the general scan's list, pair for pair, in a
    /// sheared, stretched cell with atoms scattered up to a box outside it (unwrapped).
    #[test]
    fn nearest_image_path_is_the_general_scan() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let h = Matrix3::new(6.1, 0.4, -0.3, 0.0, 5.8, 0.2, 0.1, 0.0, 6.0);
        let cell = Cell::new(h).unwrap();
        let positions: Vec<[f64; 3]> = (0..250)
            .map(|_| {
                let s = Vector3::new(
                    rng.gen_range(-1.0..2.0),
                    rng.gen_range(-1.0..2.0),
                    rng.gen_range(-1.0..2.0),
                );
                let r = h * s;
                [r.x, r.y, r.z]
            })
            .collect();
        let mut fast = NeighbourList::new(2.5, 0.3);
        fast.build(&cell, &positions);
        let widths = cell.perpendicular_widths();
        assert!(
            widths.iter().all(|w| 2.8 < w / 2.0),
            "the fast path is taken"
        );
        let mut general = NeighbourList::new(2.5, 0.3);
        let scaled: Vec<Vector3<f64>> = positions
            .iter()
            .map(|r| cell.inverse() * Vector3::from(*r))
            .collect();
        general.images.push([0, 0, 0]);
        general.start.push(0);
        general.build_general(&h, &scaled, [0, 0, 0], widths, 2.8, 2.8 * 2.8);
        assert!(fast.len() > 250 * 40, "{} pairs", fast.len());
        assert_eq!(fast.start, general.start);
        assert_eq!(fast.neighbours, general.neighbours);
        assert_eq!(fast.image_index, general.image_index);
        assert_eq!(fast.images, general.images);
        assert!(fast.images.len() > 8, "many shifts: {}", fast.images.len());
    }
}
