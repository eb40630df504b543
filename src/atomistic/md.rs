//! Molecular dynamics for melt-and-quench: velocity Verlet, a Langevin thermostat (BAOAB
//! splitting, exact Ornstein–Uhlenbeck velocity update) and a weak-coupling zero-stress
//! barostat acting on the full cell matrix. Unit masses, reduced LJ units
//! (time unit tau = sigma·sqrt(m/eps)).
//!
//! With the thermostat off the step is plain velocity Verlet (B A A B), which conserves
//! energy to O(dt²) — tested.

use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;

use super::potential::PairPotential;
use super::system::{Request, System, Workspace};

/// Weak-coupling (Berendsen-type) barostat on the full cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Barostat {
    /// Target Cauchy stress (tension positive); zero for a stress-free glass.
    pub target_stress: Matrix3<f64>,
    /// Coupling time (tau).
    pub tau: f64,
    /// Assumed compressibility 1/K (reduced units) that converts stress error to strain.
    pub compressibility: f64,
    /// Largest strain increment per step, for stability.
    pub max_strain_per_step: f64,
}

impl Default for Barostat {
    fn default() -> Self {
        Self {
            target_stress: Matrix3::zeros(),
            tau: 1.0,
            compressibility: 1.0 / 40.0,
            max_strain_per_step: 1e-3,
        }
    }
}

/// An MD trajectory's mutable state.
pub struct Md {
    pub system: System,
    pub velocities: Vec<[f64; 3]>,
    pub forces: Vec<[f64; 3]>,
    pub workspace: Workspace,
    pub dt: f64,
    /// Langevin friction (1/tau); `None` for NVE.
    pub friction: Option<f64>,
    pub barostat: Option<Barostat>,
    pub potential_energy: f64,
    virial: Matrix3<f64>,
    pub steps: u64,
}

impl Md {
    /// Start from `system` at rest; forces are evaluated immediately.
    pub fn new<P: PairPotential>(potential: &P, system: System, dt: f64, skin: f64) -> Self {
        let n = system.len();
        let mut md = Self {
            system,
            velocities: vec![[0.0; 3]; n],
            forces: vec![[0.0; 3]; n],
            workspace: Workspace::new(potential.cutoff(), skin),
            dt,
            friction: None,
            barostat: None,
            potential_energy: 0.0,
            virial: Matrix3::zeros(),
            steps: 0,
        };
        md.compute_forces(potential);
        md
    }

    fn compute_forces<P: PairPotential>(&mut self, potential: &P) {
        let ev =
            self.workspace
                .evaluate_system(potential, &self.system, &mut self.forces, Request::ALL);
        self.potential_energy = ev.energy;
        self.virial = ev.virial;
    }

    /// Draw Maxwell–Boltzmann velocities at temperature `t`, with zero total momentum.
    pub fn thermalise<R: Rng>(&mut self, t: f64, rng: &mut R) {
        let s = t.sqrt();
        for v in &mut self.velocities {
            for c in v.iter_mut() {
                let z: f64 = rng.sample(StandardNormal);
                *c = s * z;
            }
        }
        self.remove_drift();
        let t_now = self.temperature();
        if t_now > 0.0 {
            let f = (t / t_now).sqrt();
            self.velocities.iter_mut().flatten().for_each(|c| *c *= f);
        }
    }

    fn remove_drift(&mut self) {
        let n = self.velocities.len() as f64;
        let mut p = [0.0; 3];
        for v in &self.velocities {
            for k in 0..3 {
                p[k] += v[k];
            }
        }
        for v in &mut self.velocities {
            for k in 0..3 {
                v[k] -= p[k] / n;
            }
        }
    }

    /// Kinetic energy Σ ½ v².
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * self.velocities.iter().flatten().map(|c| c * c).sum::<f64>()
    }

    /// Instantaneous temperature 2K/(3N − 3) (LAMMPS's convention).
    pub fn temperature(&self) -> f64 {
        let dof = (3 * self.velocities.len()).saturating_sub(3).max(1) as f64;
        2.0 * self.kinetic_energy() / dof
    }

    /// Total Cauchy stress including the kinetic part, tension positive.
    pub fn stress(&self) -> Matrix3<f64> {
        let mut k = Matrix3::zeros();
        for v in &self.velocities {
            let v = Vector3::new(v[0], v[1], v[2]);
            k += v * v.transpose();
        }
        (self.virial - k) / self.system.cell.volume()
    }

    /// One step at thermostat temperature `t` (ignored for NVE).
    pub fn step<P: PairPotential, R: Rng>(&mut self, potential: &P, t: f64, rng: &mut R) {
        let dt = self.dt;
        let half = 0.5 * dt;
        // B
        for (v, f) in self.velocities.iter_mut().zip(&self.forces) {
            for k in 0..3 {
                v[k] += half * f[k];
            }
        }
        // A
        for (r, v) in self.system.positions.iter_mut().zip(&self.velocities) {
            for k in 0..3 {
                r[k] += half * v[k];
            }
        }
        // O
        if let Some(gamma) = self.friction {
            let c = (-gamma * dt).exp();
            let s = ((1.0 - c * c) * t).sqrt();
            for v in &mut self.velocities {
                for c_k in v.iter_mut() {
                    let z: f64 = rng.sample(StandardNormal);
                    *c_k = c * *c_k + s * z;
                }
            }
        }
        // A
        for (r, v) in self.system.positions.iter_mut().zip(&self.velocities) {
            for k in 0..3 {
                r[k] += half * v[k];
            }
        }
        if let Some(baro) = self.barostat {
            self.apply_barostat(&baro);
        }
        self.compute_forces(potential);
        // B
        for (v, f) in self.velocities.iter_mut().zip(&self.forces) {
            for k in 0..3 {
                v[k] += half * f[k];
            }
        }
        self.steps += 1;
    }

    fn apply_barostat(&mut self, baro: &Barostat) {
        let err = self.stress() - baro.target_stress;
        let err = 0.5 * (err + err.transpose());
        // excess tension shrinks the cell
        let mut strain = -err * (baro.compressibility * self.dt / baro.tau);
        let m = strain.abs().max();
        if m > baro.max_strain_per_step {
            strain *= baro.max_strain_per_step / m;
        }
        let mu = Matrix3::identity() + strain;
        // Deform cell and positions (the list's validity test accounts for the cell change);
        // velocities are not rescaled (Berendsen). A strain that would invert the cell is
        // skipped.
        let _ = self.system.deform(&mu);
    }
}
