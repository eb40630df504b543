//! Explicit total-Lagrangian dynamics of linear tetrahedra (paper eqs. 22–26).
//!
//! `M·ü = f_ext − f_int` with the lumped (row-sum) mass matrix, `f_int^e = V0^e·Bᵀ·P^e`, and the
//! central-difference (leapfrog) scheme: velocities live at half steps,
//!
//! ```text
//! u_{n+1}     = u_n + Δt·v_{n+1/2}
//! v_{n+3/2}   = [(1 − αΔt/2)·v_{n+1/2} + Δt·M⁻¹(f_ext − f_int(u_{n+1}))] / (1 + αΔt/2)
//! ```
//!
//! with α the optional mass-proportional damping. Prescribed velocities overwrite their
//! degrees of freedom before the displacement update. Every step is a fixed sequence of
//! per-element and per-node loops whose sums run in mesh order, so results do not depend on
//! the thread count.

use nalgebra::{Matrix3, SMatrix, SymmetricEigen, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::mesh::{Mesh, TetGeometry};

/// What a degree of freedom does.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub enum Dof {
    /// Moves under the forces.
    #[default]
    Free,
    /// Held at zero velocity.
    Fixed,
    /// Moves at `weight × v_drive(t)`.
    Driven(f64),
}

/// Mesh, reference geometry and lumped masses.
#[derive(Debug, Clone)]
pub struct Model {
    pub mesh: Mesh,
    pub geometry: Vec<TetGeometry>,
    /// Mass density of each element (kg/m³).
    pub density: Vec<f64>,
    /// Lumped nodal masses (kg).
    pub mass: Vec<f64>,
}

/// Displacements and half-step velocities (m, m/s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Kinematics {
    pub u: Vec<Vector3<f64>>,
    pub v: Vec<Vector3<f64>>,
}

impl Kinematics {
    pub fn at_rest(nodes: usize) -> Self {
        Self {
            u: vec![Vector3::zeros(); nodes],
            v: vec![Vector3::zeros(); nodes],
        }
    }
}

impl Model {
    /// A model of `mesh` with one density per element.
    pub fn new(mesh: Mesh, density: Vec<f64>) -> Self {
        assert_eq!(density.len(), mesh.tets.len(), "one density per element");
        let geometry: Vec<TetGeometry> = mesh
            .tets
            .iter()
            .map(|t| TetGeometry::new(&mesh.nodes, t))
            .collect();
        let mut mass = vec![0.0; mesh.nodes.len()];
        for (e, tet) in mesh.tets.iter().enumerate() {
            let m = density[e] * geometry[e].volume / 4.0;
            for &n in tet {
                mass[n as usize] += m;
            }
        }
        Self {
            mesh,
            geometry,
            density,
            mass,
        }
    }

    pub fn elements(&self) -> usize {
        self.geometry.len()
    }

    pub fn nodes(&self) -> usize {
        self.mass.len()
    }

    /// Deformation gradient of every element.
    pub fn deformation_gradients(&self, u: &[Vector3<f64>]) -> Vec<Matrix3<f64>> {
        self.mesh
            .tets
            .par_iter()
            .zip(self.geometry.par_iter())
            .map(|(tet, g)| g.deformation_gradient(&tet.map(|n| u[n as usize])))
            .collect()
    }

    /// Deformation gradient of element `e`.
    pub fn deformation_gradient(&self, e: usize, u: &[Vector3<f64>]) -> Matrix3<f64> {
        self.geometry[e].deformation_gradient(&self.mesh.tets[e].map(|n| u[n as usize]))
    }

    /// Internal nodal forces `f_a = Σ_e V0^e·P^e·∇N_a` (N), summed in element order.
    pub fn internal_forces(&self, p: &[Matrix3<f64>], f: &mut [Vector3<f64>]) {
        assert_eq!(p.len(), self.elements());
        f.iter_mut().for_each(|x| *x = Vector3::zeros());
        for (e, tet) in self.mesh.tets.iter().enumerate() {
            let g = &self.geometry[e];
            let vp = p[e] * g.volume;
            for a in 0..4 {
                f[tet[a] as usize] += vp * g.grad[a];
            }
        }
    }

    /// Sets prescribed velocities.
    pub fn apply_constraints(&self, v: &mut [Vector3<f64>], dofs: &[[Dof; 3]], v_drive: f64) {
        for (vn, d) in v.iter_mut().zip(dofs) {
            for c in 0..3 {
                match d[c] {
                    Dof::Free => {}
                    Dof::Fixed => vn[c] = 0.0,
                    Dof::Driven(w) => vn[c] = w * v_drive,
                }
            }
        }
    }

    /// The velocity update of the central-difference scheme for free degrees of freedom,
    /// without damping or with mass-proportional damping `−α·M·(v − v_ref)`. `v_ref` is
    /// zero for plain damping (which also resists rigid motion), or a reference velocity
    /// field such as the one interpolated between the grips, which damps only the motion
    /// relative to it.
    pub fn update_velocities(
        &self,
        v: &mut [Vector3<f64>],
        f_int: &[Vector3<f64>],
        dofs: &[[Dof; 3]],
        dt: f64,
        damping: f64,
        v_ref: Option<&[Vector3<f64>]>,
    ) {
        let (a, b) = (1.0 - 0.5 * damping * dt, 1.0 / (1.0 + 0.5 * damping * dt));
        for n in 0..v.len() {
            let inv_m = 1.0 / self.mass[n];
            for c in 0..3 {
                if dofs[n][c] == Dof::Free {
                    // Damping acts on w = v − v_ref, with v_ref held over the step.
                    let r = v_ref.map_or(0.0, |r| r[n][c]);
                    v[n][c] = r + (a * (v[n][c] - r) - dt * f_int[n][c] * inv_m) * b;
                }
            }
        }
    }

    /// Kinetic energy ½·Σ m v² (J) of the given velocities.
    pub fn kinetic_energy(&self, v: &[Vector3<f64>]) -> f64 {
        0.5 * v
            .iter()
            .zip(&self.mass)
            .map(|(v, m)| m * v.norm_squared())
            .sum::<f64>()
    }

    /// Largest frequency ω (rad/s) of the lumped-mass linear-elastic mesh, bounded from
    /// above by the largest element frequency (the element eigenvalue inequality), with
    /// isotropic Lamé moduli per element (Pa). The stable central-difference step is `2/ω`.
    pub fn max_frequency(&self, lame: &[(f64, f64)]) -> f64 {
        self.geometry
            .par_iter()
            .zip(self.density.par_iter())
            .zip(lame.par_iter())
            .map(|((g, rho), &(lambda, mu))| element_max_frequency(g, *rho, lambda, mu))
            .reduce(|| 0.0, f64::max)
    }
}

/// Largest eigenfrequency of one tetrahedron with lumped mass: eigenvalues of
/// `M^-1/2·K·M^-1/2`, `K_{ai,bk} = V(λ g_ai g_bk + μ g_ak g_bi + μ δ_ik g_a·g_b)`.
pub fn element_max_frequency(g: &TetGeometry, rho: f64, lambda: f64, mu: f64) -> f64 {
    let mut k = SMatrix::<f64, 12, 12>::zeros();
    for a in 0..4 {
        for b in 0..4 {
            let (ga, gb) = (g.grad[a], g.grad[b]);
            let dot = ga.dot(&gb);
            for i in 0..3 {
                for kk in 0..3 {
                    let mut v = lambda * ga[i] * gb[kk] + mu * ga[kk] * gb[i];
                    if i == kk {
                        v += mu * dot;
                    }
                    k[(3 * a + i, 3 * b + kk)] = g.volume * v;
                }
            }
        }
    }
    let m = rho * g.volume / 4.0;
    let eig = SymmetricEigen::new(k / m);
    eig.eigenvalues.max().max(0.0).sqrt()
}

/// Equivalent (von Mises) shear strain of OVITO's atomic-strain modifier, from the
/// Green–Lagrange strain `E = (FᵀF − I)/2`:
/// `sqrt(E_xy² + E_xz² + E_yz² + ((E_xx−E_yy)² + (E_yy−E_zz)² + (E_xx−E_zz)²)/6)`.
pub fn equivalent_shear_strain(f: &Matrix3<f64>) -> f64 {
    let e = 0.5 * (f.transpose() * f - Matrix3::identity());
    let d = (e[(0, 0)] - e[(1, 1)]).powi(2)
        + (e[(1, 1)] - e[(2, 2)]).powi(2)
        + (e[(0, 0)] - e[(2, 2)]).powi(2);
    (e[(0, 1)].powi(2) + e[(0, 2)].powi(2) + e[(1, 2)].powi(2) + d / 6.0).sqrt()
}

/// Von Mises equivalent stress of a Cauchy stress.
pub fn von_mises(s: &Matrix3<f64>) -> f64 {
    let d = (s[(0, 0)] - s[(1, 1)]).powi(2)
        + (s[(1, 1)] - s[(2, 2)]).powi(2)
        + (s[(2, 2)] - s[(0, 0)]).powi(2);
    let t = s[(0, 1)].powi(2) + s[(1, 2)].powi(2) + s[(0, 2)].powi(2);
    (0.5 * d + 3.0 * t).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fe::box_mesh;

    #[test]
    fn element_frequency_of_a_bar_is_bounded_by_the_wave_speed() {
        // For linear elements the largest frequency exceeds 2c/h_min: the critical step is
        // below the transit time of the smallest altitude (about h/c).
        let mesh = box_mesh([1.0, 1.0, 1.0], [2, 2, 2]).unwrap();
        let model = Model::new(mesh, vec![1.0; 48]);
        let (lambda, mu) = (1.0, 1.0);
        let omega = model.max_frequency(&vec![(lambda, mu); 48]);
        let c = ((lambda + 2.0 * mu) / 1.0f64).sqrt();
        let dt = 2.0 / omega;
        let h = model.mesh.min_altitude();
        assert!(dt < h / c && dt > 0.2 * h / c, "dt {dt}, h/c {}", h / c);
    }

    #[test]
    fn forces_of_a_uniform_stress_sum_to_zero_and_balance_the_faces() {
        let mesh = box_mesh([2.0, 1.0, 1.0], [3, 2, 2]).unwrap();
        let n = mesh.tets.len();
        let model = Model::new(mesh, vec![1.0; n]);
        let p = Matrix3::new(3.0, 0.5, 0.2, 0.5, 1.0, 0.1, 0.2, 0.1, 2.0);
        let mut f = vec![Vector3::zeros(); model.nodes()];
        model.internal_forces(&vec![p; n], &mut f);
        let total: Vector3<f64> = f.iter().sum();
        assert!(total.norm() < 1e-12, "{total}");
        // Force on the face x = 2 equals P·N·A with N = +x, A = 1.
        let face = model.mesh.set("xmax").unwrap();
        let fx: Vector3<f64> = face.iter().map(|&i| f[i as usize]).sum();
        let expected = p * Vector3::x();
        assert!((fx - expected).norm() < 1e-12, "{fx} vs {expected}");
        // Interior nodes carry no force under a uniform stress.
        let (lo, hi) = model.mesh.bounds();
        for (i, x) in model.mesh.nodes.iter().enumerate() {
            let interior = (0..3).all(|c| x[c] > lo[c] + 1e-9 && x[c] < hi[c] - 1e-9);
            if interior {
                assert!(f[i].norm() < 1e-12);
            }
        }
    }

    #[test]
    fn equivalent_measures() {
        let mut f = Matrix3::identity();
        f[(0, 2)] = 0.1;
        // Simple shear γ: E_xz = γ/2, E_zz = γ²/2.
        let e = equivalent_shear_strain(&f);
        let exz: f64 = 0.05;
        let ezz: f64 = 0.005;
        let expected = (exz * exz + (ezz * ezz + ezz * ezz) / 6.0).sqrt();
        assert!((e - expected).abs() < 1e-15);
        let s = Matrix3::from_diagonal(&Vector3::new(1.0, 0.0, 0.0));
        assert!((von_mises(&s) - 1.0).abs() < 1e-15);
    }
}
