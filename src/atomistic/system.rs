//! Atoms in a periodic cell, and the one-pass energy / force / virial kernel.
//!
//! The kernel walks the half neighbour list once and yields whichever of energy, forces
//! and virial the [`Request`] asks for. The virial returned is `W = Σ_pairs V'(r)/r · d⊗d`
//! (reduced energy), so the Cauchy stress is `σ = W / V`, tension positive, potential part
//! only. LAMMPS's pressure tensor is `p = −σ`.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::cell::Cell;
use super::neighbour::NeighbourList;
use super::potential::PairPotential;
use crate::error::base::AtomisticError;

/// Default Verlet skin (reduced length).
pub const DEFAULT_SKIN: f64 = 0.3;

/// Atoms of a periodic system: cell, types (0-based) and Cartesian positions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct System {
    pub cell: Cell,
    pub types: Vec<u8>,
    pub positions: Vec<[f64; 3]>,
}

/// The most neighbours per atom a cutoff may imply (a Lennard-Jones glass at the usual 2.5
/// sigma has about 80).
pub const MAX_NEIGHBOURS: f64 = 10_000.0;

/// Neighbours per atom within `range` at number density `density` (4/3 π r³ ρ).
pub fn neighbours_per_atom(range: f64, density: f64) -> f64 {
    4.0 / 3.0 * std::f64::consts::PI * range.powi(3) * density
}

impl System {
    /// A system; checks that types and positions have the same length and are finite.
    pub fn new(
        cell: Cell,
        types: Vec<u8>,
        positions: Vec<[f64; 3]>,
    ) -> Result<Self, AtomisticError> {
        if types.len() != positions.len() {
            return Err(AtomisticError::NonFinite {
                what: format!(
                    "system: {} types for {} positions",
                    types.len(),
                    positions.len()
                ),
            });
        }
        if positions.iter().flatten().any(|x| !x.is_finite()) {
            return Err(AtomisticError::NonFinite {
                what: "atom positions".into(),
            });
        }
        Ok(Self {
            cell,
            types,
            positions,
        })
    }

    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Refuses a pair range whose neighbour lists would not fit in memory
    /// ([`MAX_NEIGHBOURS`] per atom at this cell's density).
    pub fn check_range(&self, range: f64) -> Result<(), AtomisticError> {
        let density = self.len() as f64 / self.cell.volume();
        let per_atom = neighbours_per_atom(range, density);
        if per_atom > MAX_NEIGHBOURS || !per_atom.is_finite() {
            return Err(AtomisticError::TooManyNeighbours {
                range,
                density,
                per_atom,
                limit: MAX_NEIGHBOURS,
            });
        }
        Ok(())
    }

    /// The closest pair of atoms (periodic images included) nearer than `range`: `(i, j,
    /// distance)` with i < j, or None.
    pub fn closest_pair(&self, range: f64) -> Option<(usize, usize, f64)> {
        let mut list = NeighbourList::new(range, 0.0);
        list.build(&self.cell, &self.positions);
        let mut shifts = Vec::new();
        list.populate_shifts(&self.cell, &mut shifts);
        let mut best: Option<(usize, usize, f64)> = None;
        for i in 0..self.len() {
            let (js, images) = list.neighbours_of(i);
            let ri = self.positions[i];
            for (&j, &k) in js.iter().zip(images) {
                let (rj, t) = (self.positions[j as usize], shifts[k as usize]);
                let d = (0..3)
                    .map(|c| (rj[c] - ri[c] + t[c]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if d < range && best.is_none_or(|b| d < b.2) {
                    best = Some((i.min(j as usize), i.max(j as usize), d));
                }
            }
        }
        best
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Number density N/V.
    pub fn density(&self) -> f64 {
        self.len() as f64 / self.cell.volume()
    }

    /// Map cell and atoms affinely: `h → F·h`, `r → F·r`.
    pub fn deform(&mut self, f: &Matrix3<f64>) -> Result<(), AtomisticError> {
        self.cell = self.cell.deformed(f)?;
        for r in &mut self.positions {
            let v = f * Vector3::new(r[0], r[1], r[2]);
            *r = [v.x, v.y, v.z];
        }
        Ok(())
    }

    /// Wrap every atom into the cell.
    pub fn wrap(&mut self) {
        for r in &mut self.positions {
            let w = self.cell.wrap(&Vector3::new(r[0], r[1], r[2]));
            *r = [w.x, w.y, w.z];
        }
    }

    /// Scaled coordinates of every atom (not wrapped).
    pub fn scaled_positions(&self) -> Vec<[f64; 3]> {
        self.positions
            .iter()
            .map(|r| {
                let s = self.cell.to_scaled(&Vector3::new(r[0], r[1], r[2]));
                [s.x, s.y, s.z]
            })
            .collect()
    }
}

/// Which quantities one kernel pass computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Request {
    pub energy: bool,
    pub forces: bool,
    pub virial: bool,
}

impl Request {
    pub const ALL: Self = Self {
        energy: true,
        forces: true,
        virial: true,
    };
    pub const ENERGY_FORCES: Self = Self {
        energy: true,
        forces: true,
        virial: false,
    };
}

/// Result of one kernel pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// Total potential energy (reduced energy); 0 unless requested.
    pub energy: f64,
    /// `Σ V'(r)/r d⊗d`, i.e. Cauchy stress times volume; zero unless requested.
    pub virial: Matrix3<f64>,
    /// Number of pairs inside the cutoff (each pair once).
    pub pairs_in_range: u64,
}

impl Evaluation {
    /// Cauchy stress (tension positive) of this evaluation in `cell`.
    pub fn cauchy_stress(&self, cell: &Cell) -> Matrix3<f64> {
        self.virial / cell.volume()
    }
}

/// Reusable buffers for repeated evaluations of one system: neighbour list and shifts.
#[derive(Debug, Clone)]
pub struct Workspace {
    pub list: NeighbourList,
    shifts: Vec<[f64; 3]>,
    pub evaluations: u64,
}

impl Workspace {
    /// A workspace for a potential with cutoff `cutoff`.
    pub fn new(cutoff: f64, skin: f64) -> Self {
        Self {
            list: NeighbourList::new(cutoff, skin),
            shifts: Vec::new(),
            evaluations: 0,
        }
    }

    /// Bytes the workspace holds, on the heap and in itself.
    pub fn bytes(&self) -> usize {
        std::mem::size_of::<Self>() + self.list.bytes() + 24 * self.shifts.capacity()
    }

    /// Make the list valid for `positions` (rebuilding only if needed) and its image shifts
    /// those of `cell`.
    fn prepare(&mut self, cell: &Cell, positions: &[[f64; 3]]) {
        self.list.ensure(cell, positions);
        self.list.populate_shifts(cell, &mut self.shifts);
    }

    /// Evaluate the requested quantities for atoms at `positions` in `cell`, rebuilding the
    /// neighbour list when needed. `forces` (length N) is overwritten when requested.
    pub fn evaluate<P: PairPotential>(
        &mut self,
        potential: &P,
        cell: &Cell,
        types: &[u8],
        positions: &[[f64; 3]],
        forces: &mut [[f64; 3]],
        request: Request,
    ) -> Evaluation {
        self.prepare(cell, positions);
        self.evaluations += 1;
        compute_with_list(
            potential,
            &self.list,
            &self.shifts,
            types,
            positions,
            forces,
            request,
        )
    }

    /// The translation-lifted Hessian at `positions` from this workspace's neighbour list
    /// (rebuilt only if no longer valid): [`crate::atomistic::hessian::lifted_hessian`]
    /// without building a list of its own.
    pub fn lifted_hessian<P: PairPotential>(
        &mut self,
        potential: &P,
        cell: &Cell,
        types: &[u8],
        positions: &[[f64; 3]],
    ) -> nalgebra::DMatrix<f64> {
        self.prepare(cell, positions);
        crate::atomistic::hessian::lifted_hessian_with_list(
            potential,
            &self.list,
            &self.shifts,
            types,
            positions,
        )
    }

    /// [`Workspace::lifted_hessian`]'s lower triangle in single precision
    /// ([`crate::atomistic::hessian::lifted_hessian_lower_f32`]), for a Cholesky factor.
    pub fn lifted_hessian_lower_f32<P: PairPotential>(
        &mut self,
        potential: &P,
        cell: &Cell,
        types: &[u8],
        positions: &[[f64; 3]],
    ) -> faer::Mat<f32> {
        self.prepare(cell, positions);
        crate::atomistic::hessian::lifted_hessian_lower_f32(
            potential,
            &self.list,
            &self.shifts,
            types,
            positions,
        )
    }

    /// Convenience: evaluate a [`System`].
    pub fn evaluate_system<P: PairPotential>(
        &mut self,
        potential: &P,
        system: &System,
        forces: &mut [[f64; 3]],
        request: Request,
    ) -> Evaluation {
        self.evaluate(
            potential,
            &system.cell,
            &system.types,
            &system.positions,
            forces,
            request,
        )
    }
}

/// The pair loop. `shifts[k]` is the Cartesian vector of image `k` of `list`.
pub fn compute_with_list<P: PairPotential>(
    potential: &P,
    list: &NeighbourList,
    shifts: &[[f64; 3]],
    types: &[u8],
    positions: &[[f64; 3]],
    forces: &mut [[f64; 3]],
    request: Request,
) -> Evaluation {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU was just checked to support AVX-512F.
            return unsafe {
                compute_avx512(potential, list, shifts, types, positions, forces, request)
            };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU was just checked to support AVX2.
            return unsafe {
                compute_avx2(potential, list, shifts, types, positions, forces, request)
            };
        }
    }
    compute_portable(potential, list, shifts, types, positions, forces, request)
}

/// The same loop compiled for AVX2 (four pairs per division and square root). No fused
/// multiply-adds: the results are bitwise those of the portable build.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn compute_avx2<P: PairPotential>(
    potential: &P,
    list: &NeighbourList,
    shifts: &[[f64; 3]],
    types: &[u8],
    positions: &[[f64; 3]],
    forces: &mut [[f64; 3]],
    request: Request,
) -> Evaluation {
    compute_portable(potential, list, shifts, types, positions, forces, request)
}

/// The same loop compiled for AVX-512 (eight pairs per division and square root). No fused
/// multiply-adds: the results are bitwise those of the portable and AVX2 builds.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2")]
unsafe fn compute_avx512<P: PairPotential>(
    potential: &P,
    list: &NeighbourList,
    shifts: &[[f64; 3]],
    types: &[u8],
    positions: &[[f64; 3]],
    forces: &mut [[f64; 3]],
    request: Request,
) -> Evaluation {
    compute_portable(potential, list, shifts, types, positions, forces, request)
}

#[inline(always)]
fn compute_portable<P: PairPotential>(
    potential: &P,
    list: &NeighbourList,
    shifts: &[[f64; 3]],
    types: &[u8],
    positions: &[[f64; 3]],
    forces: &mut [[f64; 3]],
    request: Request,
) -> Evaluation {
    match (request.forces, request.virial) {
        (true, true) => {
            pair_loop::<P, true, true>(potential, list, shifts, types, positions, forces)
        }
        (true, false) => {
            pair_loop::<P, true, false>(potential, list, shifts, types, positions, forces)
        }
        (false, true) => {
            pair_loop::<P, false, true>(potential, list, shifts, types, positions, forces)
        }
        (false, false) => {
            pair_loop::<P, false, false>(potential, list, shifts, types, positions, forces)
        }
    }
}

/// Pairs of one atom gathered inside the cutoff, processed in a second, branch-free pass.
const CHUNK: usize = 64;

#[inline(always)]
fn pair_loop<P: PairPotential, const FORCES: bool, const VIRIAL: bool>(
    potential: &P,
    list: &NeighbourList,
    shifts: &[[f64; 3]],
    types: &[u8],
    positions: &[[f64; 3]],
    forces: &mut [[f64; 3]],
) -> Evaluation {
    let n = positions.len();
    if FORCES {
        forces[..n].iter_mut().for_each(|f| *f = [0.0; 3]);
    }
    let cutoff_sq = potential.cutoff() * potential.cutoff();
    let mut energy = 0.0;
    let mut w = [0.0f64; 6]; // xx yy zz yz xz xy
    let mut in_range = 0u64;
    // Compacted in-range pairs of the current atom.
    let mut cj = [0u32; CHUNK];
    let mut cd = [[0.0f64; 3]; CHUNK];
    let mut cr = [0.0f64; CHUNK];
    let mut cp = [0u8; CHUNK];
    let mut ce = [0.0f64; CHUNK];
    let mut cf = [0.0f64; CHUNK];
    for i in 0..n {
        let (js, imgs) = list.neighbours_of(i);
        let ri = positions[i];
        let ti = types[i] as usize;
        let mut fi = [0.0f64; 3];
        for (jc, ic) in js.chunks(CHUNK).zip(imgs.chunks(CHUNK)) {
            // pass 1: distances, branch-free compaction of the pairs inside the cutoff
            let mut m = 0usize;
            for (&j, &img) in jc.iter().zip(ic) {
                let s = shifts[img as usize];
                let rj = positions[j as usize];
                let d = [
                    rj[0] - ri[0] + s[0],
                    rj[1] - ri[1] + s[1],
                    rj[2] - ri[2] + s[2],
                ];
                let r_sq = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                cj[m] = j;
                cd[m] = d;
                cr[m] = r_sq;
                cp[m] = potential.pair_index(ti, types[j as usize] as usize) as u8;
                m += usize::from(r_sq < cutoff_sq);
            }
            in_range += m as u64;
            // pass 2: the potential on in-range pairs only, all at once (vectorised)
            potential.energy_fpair_many(&cp[..m], &cr[..m], &mut ce[..m], &mut cf[..m]);
            // pass 3: sums and scatter, in pair order
            for k in 0..m {
                let j = cj[k] as usize;
                let d = cd[k];
                let (e, fpair) = (ce[k], cf[k]);
                energy += e;
                // force on i is −fpair·d (d points from i to j); on j, +fpair·d
                let fd = [fpair * d[0], fpair * d[1], fpair * d[2]];
                if FORCES && j != i {
                    fi[0] -= fd[0];
                    fi[1] -= fd[1];
                    fi[2] -= fd[2];
                    let fj = &mut forces[j];
                    fj[0] += fd[0];
                    fj[1] += fd[1];
                    fj[2] += fd[2];
                }
                if VIRIAL {
                    // V'(r)/r d⊗d = −fpair d⊗d
                    w[0] -= fd[0] * d[0];
                    w[1] -= fd[1] * d[1];
                    w[2] -= fd[2] * d[2];
                    w[3] -= fd[1] * d[2];
                    w[4] -= fd[0] * d[2];
                    w[5] -= fd[0] * d[1];
                }
            }
        }
        if FORCES {
            let f = &mut forces[i];
            f[0] += fi[0];
            f[1] += fi[1];
            f[2] += fi[2];
        }
    }
    let virial = Matrix3::new(w[0], w[5], w[4], w[5], w[1], w[3], w[4], w[3], w[2]);
    Evaluation {
        energy,
        virial,
        pairs_in_range: in_range,
    }
}

/// Largest per-atom force magnitude.
pub fn max_atom_force(forces: &[[f64; 3]]) -> f64 {
    forces
        .iter()
        .map(|f| f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
        .fold(0.0, f64::max)
        .sqrt()
}

/// First Piola-Kirchhoff stress `P = J·σ·F^−T` from Cauchy stress and F.
pub fn first_piola_kirchhoff(sigma: &Matrix3<f64>, f: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let j = f.determinant();
    let f_inv_t = f.try_inverse()?.transpose();
    Some(j * sigma * f_inv_t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atomistic::LennardJones;
    use rand::{Rng, SeedableRng};

    /// The closest pair is found across the periodic boundary, and none beyond the range.
    #[test]
    fn the_closest_pair_counts_periodic_images() {
        let cell = Cell::new(Matrix3::from_diagonal_element(4.0)).unwrap();
        let positions = vec![[0.05, 1.0, 1.0], [3.0, 3.0, 3.0], [3.9, 1.0, 1.0]];
        let s = System::new(cell, vec![0, 1, 0], positions).unwrap();
        let (i, j, d) = s.closest_pair(0.5).expect("atoms 0 and 2 are 0.15 apart");
        assert_eq!((i, j), (0, 2));
        assert!((d - 0.15).abs() < 1e-12, "{d}");
        assert_eq!(s.closest_pair(0.1), None);
    }

    /// The AVX2 and AVX-512 builds of the pair loop give bitwise the portable one's energy,
    /// forces and virial (no fused multiply-adds, sums in the same order), with and without
    /// the virial.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn simd_pair_loops_are_bitwise_the_portable_one() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let h = Matrix3::new(6.0, 0.3, 0.0, 0.0, 6.0, 0.0, 0.0, 0.0, 6.0);
        let cell = Cell::new(h).unwrap();
        let mut positions = Vec::new();
        let mut types = Vec::new();
        for a in 0..6 {
            for b in 0..6 {
                for c in 0..6 {
                    let s = Vector3::new(a as f64, b as f64, c as f64) / 6.0
                        + Vector3::from_fn(|_, _| rng.gen_range(-0.02..0.02));
                    let r = h * s;
                    positions.push([r.x, r.y, r.z]);
                    types.push(u8::from(rng.gen_bool(0.2)));
                }
            }
        }
        let lj = LennardJones::kob_andersen_smooth();
        let mut list = NeighbourList::new(lj.cutoff(), 0.3);
        list.build(&cell, &positions);
        let mut shifts = Vec::new();
        list.populate_shifts(&cell, &mut shifts);
        let n = positions.len();
        type Kernel = unsafe fn(
            &LennardJones,
            &NeighbourList,
            &[[f64; 3]],
            &[u8],
            &[[f64; 3]],
            &mut [[f64; 3]],
            Request,
        ) -> Evaluation;
        let mut kernels: Vec<(&str, Kernel)> = vec![("avx2", compute_avx2::<LennardJones>)];
        if std::arch::is_x86_feature_detected!("avx512f") {
            kernels.push(("avx512", compute_avx512::<LennardJones>));
        }
        let bits = |f: &[[f64; 3]]| f.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        for request in [Request::ALL, Request::ENERGY_FORCES] {
            let mut f1 = vec![[0.0; 3]; n];
            let a = compute_portable(&lj, &list, &shifts, &types, &positions, &mut f1, request);
            assert!(a.pairs_in_range > 1000);
            assert!(
                f1.iter().flatten().any(|x| x.abs() > 1e-3),
                "the forces are not trivial"
            );
            for (name, kernel) in &kernels {
                let mut f2 = vec![[0.0; 3]; n];
                // SAFETY: the CPU supports the kernel's instructions (checked above).
                let b =
                    unsafe { kernel(&lj, &list, &shifts, &types, &positions, &mut f2, request) };
                assert_eq!(a.energy.to_bits(), b.energy.to_bits(), "{name}");
                assert!(
                    a.virial
                        .iter()
                        .zip(b.virial.iter())
                        .all(|(x, y)| x.to_bits() == y.to_bits()),
                    "{name}"
                );
                assert_eq!(bits(&f1), bits(&f2), "{name}");
            }
        }
    }
}
