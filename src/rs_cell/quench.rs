//! Melt-and-quench preparation of one RS-cell glass (paper section 5.1).
//!
//! Paper protocol: dilute gas → compress → equilibrate at T = 1.0 → quench linearly to
//! T = 0.02 at 1.96e-4 per tau (dt = 0.001) → NPT at T = 0.02, zero stress → conjugate
//! gradient. Ours: random sequential insertion at the target density with a minimum
//! separation (which, like the paper's dilute-gas start, avoids overlapping atoms) and a
//! short relaxation; NVT equilibration at `t_melt`; linear quench at constant volume at
//! `quench_rate`; a zero-stress NPT hold at `t_final`; and — our addition, addressing the
//! residual stress the paper leaves unsolved — relaxation of atoms *and cell* to zero
//! stress within `stress_tol`.

use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use crate::atomistic::md::{Barostat, Md};
use crate::atomistic::minimise::{Fire, Lbfgs, MinimiseSettings, StopReason, max_block_norm};
use crate::atomistic::potential::PairPotential;
use crate::atomistic::relax::relax_fixed_cell;
use crate::atomistic::system::{DEFAULT_SKIN, Request, System, Workspace};
use crate::atomistic::voigt::voigt;
use crate::atomistic::{Cell, LennardJones};
use crate::error::base::AtomisticError;
use crate::error::base::ConfigError;

/// Parameters of the melt-and-quench protocol (reduced LJ units).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuenchProtocol {
    pub atoms: usize,
    pub density: f64,
    pub dt: f64,
    pub t_melt: f64,
    /// Equilibration time at `t_melt` (tau).
    pub equilibrate_time: f64,
    pub t_final: f64,
    /// Cooling rate dT/dt (per tau); the paper's is 1.96e-4.
    pub quench_rate: f64,
    /// Zero-stress hold at `t_final` (tau).
    pub hold_time: f64,
    /// Langevin friction (1/tau).
    pub friction: f64,
    /// Tolerance on every component of the final residual stress.
    pub stress_tol: f64,
    /// Force tolerance of the final relaxations.
    pub ftol: f64,
}

impl Default for QuenchProtocol {
    /// The fast default (builds a library in about a minute on two cores).
    fn default() -> Self {
        Self {
            atoms: 250,
            density: 1.2,
            dt: 0.002,
            t_melt: 1.0,
            equilibrate_time: 20.0,
            t_final: 0.02,
            quench_rate: 5e-3,
            hold_time: 10.0,
            friction: 1.0,
            stress_tol: 1e-8,
            ftol: 1e-10,
        }
    }
}

impl QuenchProtocol {
    /// The paper's protocol: dt = 0.001, quench at 1.96e-4 per tau (about 5 million steps).
    pub fn paper() -> Self {
        Self {
            dt: 0.001,
            equilibrate_time: 100.0,
            quench_rate: 1.96e-4,
            hold_time: 100.0,
            ..Self::default()
        }
    }

    /// Total MD steps of one glass.
    pub fn md_steps(&self) -> u64 {
        let quench = (self.t_melt - self.t_final).max(0.0) / self.quench_rate;
        ((self.equilibrate_time + quench + self.hold_time) / self.dt).round() as u64
    }

    /// Checks the values, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = [
            ("density", self.density),
            ("dt", self.dt),
            ("t_melt", self.t_melt),
            ("t_final", self.t_final),
            ("quench_rate", self.quench_rate),
            ("friction", self.friction),
            ("stress_tol", self.stress_tol),
            ("ftol", self.ftol),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::value(
                    name,
                    format!("must be finite and > 0, found {v}"),
                ));
            }
        }
        for (name, v) in [
            ("equilibrate_time", self.equilibrate_time),
            ("hold_time", self.hold_time),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError::value(
                    name,
                    format!("must be finite and >= 0, found {v}"),
                ));
            }
        }
        if self.atoms < 2 {
            return Err(ConfigError::value(
                "atoms",
                format!("must be >= 2, found {}", self.atoms),
            ));
        }
        if self.dt > 0.01 {
            return Err(ConfigError::value(
                "dt",
                format!("must be <= 0.01 for LJ stability, found {}", self.dt),
            ));
        }
        Ok(())
    }
}

/// Random sequential insertion of `n` atoms (80:20 by the potential's mixture) in a cube at
/// number density `density`, followed by a short FIRE relaxation that removes close contacts.
pub fn random_glass_start<R: Rng>(
    potential: &LennardJones,
    n: usize,
    density: f64,
    rng: &mut R,
) -> Result<System, AtomisticError> {
    let l = (n as f64 / density).cbrt();
    let cell = Cell::cubic(l)?;
    let n_b = (n as f64 * potential.mixture().fraction_b).round() as usize;
    let mut types: Vec<u8> = (0..n).map(|i| u8::from(i >= n - n_b)).collect();
    types.shuffle(rng);
    let mut positions: Vec<[f64; 3]> = Vec::with_capacity(n);
    let mut d_min: f64 = 0.8;
    let mut tries = 0usize;
    while positions.len() < n {
        let s = Vector3::new(rng.r#gen::<f64>(), rng.r#gen::<f64>(), rng.r#gen::<f64>());
        let r = cell.to_cartesian(&s);
        let ok = positions.iter().all(|p| {
            let mut d = cell.to_scaled(&(Vector3::new(p[0], p[1], p[2]) - r));
            d.apply(|x| *x -= x.round());
            cell.to_cartesian(&d).norm_squared() >= d_min * d_min
        });
        tries += 1;
        if ok {
            positions.push([r.x, r.y, r.z]);
        } else if tries > 2000 * n {
            d_min *= 0.95;
            tries = 0;
        }
    }
    let mut system = System::new(cell, types, positions)?;
    let mut ws = Workspace::new(potential.cutoff(), DEFAULT_SKIN);
    // (the back step of the FIRE every library was built with: see Fire::legacy_back_step)
    let mut fire = Fire::default();
    fire.legacy_back_step = true;
    let settings = MinimiseSettings {
        ftol: 1e-2,
        max_iterations: 5000,
        max_step: 0.05,
        ..Default::default()
    };
    relax_fixed_cell(potential, &mut system, &mut ws, &mut fire, &settings);
    system.wrap();
    Ok(system)
}

/// Outcome of the zero-stress relaxation of atoms and cell.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ZeroStressReport {
    pub cell_iterations: usize,
    pub force_evaluations: usize,
    pub residual_stress: [f64; 6],
    pub max_force: f64,
    pub converged: bool,
}

/// Relax atoms and cell to zero Cauchy stress: alternate fixed-cell relaxations with cell
/// strains `Δε = −(σ_dev/(2G) + tr(σ)/(9K)·I)`, with G and K chosen above a glass's relaxed
/// moduli so that the fixed-point iteration contracts.
pub fn relax_to_zero_stress<P: PairPotential>(
    potential: &P,
    system: &mut System,
    ftol: f64,
    stress_tol: f64,
) -> ZeroStressReport {
    let (g_mod, k_mod) = (25.0, 90.0);
    let mut ws = Workspace::new(potential.cutoff(), DEFAULT_SKIN);
    let settings = MinimiseSettings {
        ftol,
        ..Default::default()
    };
    let mut forces = vec![[0.0; 3]; system.len()];
    let mut evals = 0;
    let mut iterations = 0;
    loop {
        let mut lbfgs = Lbfgs::default();
        let report = relax_fixed_cell(potential, system, &mut ws, &mut lbfgs, &settings);
        evals += report.evaluations;
        let ev = ws.evaluate_system(potential, system, &mut forces, Request::ALL);
        let sigma = ev.cauchy_stress(&system.cell);
        let worst = sigma.abs().max();
        iterations += 1;
        if std::env::var_os("MSTZ_DEBUG").is_some() {
            eprintln!(
                "zero-stress iteration {iterations}: {:?} stress {:?}",
                report,
                voigt(&sigma)
            );
        }
        let done = worst <= stress_tol && report.stop == StopReason::Converged;
        if done || iterations >= 200 {
            system.wrap();
            return ZeroStressReport {
                cell_iterations: iterations,
                force_evaluations: evals,
                residual_stress: voigt(&sigma),
                max_force: max_block_norm(forces.as_flattened()),
                converged: done,
            };
        }
        let p = sigma.trace() / 3.0;
        let dev = sigma - Matrix3::identity() * p;
        // Tension (σ > 0) is relieved by shrinking the cell, compression by expanding it.
        let strain = -(dev / (2.0 * g_mod) + Matrix3::identity() * (p / (3.0 * k_mod)));
        let f = Matrix3::identity() + strain;
        if system.deform(&f).is_err() {
            return ZeroStressReport {
                cell_iterations: iterations,
                force_evaluations: evals,
                residual_stress: voigt(&sigma),
                max_force: f64::NAN,
                converged: false,
            };
        }
    }
}

/// Result of quenching one glass.
#[derive(Debug, Clone)]
pub struct QuenchedGlass {
    pub system: System,
    pub energy_per_atom: f64,
    pub zero_stress: ZeroStressReport,
    pub md_steps: u64,
}

/// Run the full protocol for one glass with its own random stream. `progress` is called
/// with the fraction of MD steps done, now and then.
pub fn quench_glass<R: Rng>(
    potential: &LennardJones,
    protocol: &QuenchProtocol,
    rng: &mut R,
    mut progress: impl FnMut(f64),
) -> Result<QuenchedGlass, AtomisticError> {
    let start = random_glass_start(potential, protocol.atoms, protocol.density, rng)?;
    let mut md = Md::new(potential, start, protocol.dt, DEFAULT_SKIN);
    md.friction = Some(protocol.friction);
    md.thermalise(protocol.t_melt, rng);
    let total = protocol.md_steps().max(1);
    let n_eq = (protocol.equilibrate_time / protocol.dt).round() as u64;
    let quench_time = (protocol.t_melt - protocol.t_final).max(0.0) / protocol.quench_rate;
    let n_q = (quench_time / protocol.dt).round() as u64;
    let n_hold = (protocol.hold_time / protocol.dt).round() as u64;
    let report_every = (total / 50).max(1);
    let mut done = 0u64;
    let mut tick = |done: u64| {
        if done.is_multiple_of(report_every) {
            progress(done as f64 / total as f64);
        }
    };
    for _ in 0..n_eq {
        md.step(potential, protocol.t_melt, rng);
        done += 1;
        tick(done);
    }
    for k in 0..n_q {
        let t =
            protocol.t_melt - (protocol.t_melt - protocol.t_final) * (k + 1) as f64 / n_q as f64;
        md.step(potential, t, rng);
        done += 1;
        tick(done);
    }
    md.barostat = Some(Barostat::default());
    for _ in 0..n_hold {
        md.step(potential, protocol.t_final, rng);
        done += 1;
        tick(done);
    }
    let mut system = md.system;
    if system.positions.iter().flatten().any(|x| !x.is_finite()) {
        return Err(AtomisticError::NonFinite {
            what: "positions after the quench (time step too large?)".into(),
        });
    }
    system.wrap();
    let zero_stress =
        relax_to_zero_stress(potential, &mut system, protocol.ftol, protocol.stress_tol);
    let mut ws = Workspace::new(potential.cutoff(), DEFAULT_SKIN);
    let mut forces = vec![[0.0; 3]; system.len()];
    let ev = ws.evaluate_system(potential, &system, &mut forces, Request::ALL);
    progress(1.0);
    Ok(QuenchedGlass {
        energy_per_atom: ev.energy / system.len() as f64,
        system,
        zero_stress,
        md_steps: done,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    /// The integrator the quench runs on, from the quench's own start.
    fn nve_conserves_energy() {
        let pot = LennardJones::kob_andersen_smooth();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let sys = random_glass_start(&pot, 250, 1.2, &mut rng).unwrap();
        let mut md = Md::new(&pot, sys, 0.001, 0.3);
        md.thermalise(0.5, &mut rng);
        // equilibrate a little so the start is not a special configuration
        for _ in 0..500 {
            md.step(&pot, 0.5, &mut rng);
        }
        let e0 = md.potential_energy + md.kinetic_energy();
        let mut drift: f64 = 0.0;
        for _ in 0..4000 {
            md.step(&pot, 0.5, &mut rng);
            let e = md.potential_energy + md.kinetic_energy();
            drift = drift.max((e - e0).abs());
        }
        let per_atom = drift / 250.0;
        assert!(
            per_atom < 2e-4,
            "NVE energy fluctuation {per_atom} per atom"
        );
    }
}
