//! The run loop's state: everything that changes from step to step, in one value, so that a
//! checkpoint saves it and a resume puts it back whole.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::fe::dynamics::Kinematics;
use crate::fe::implicit::Equilibrium;
use crate::output::summary::{Phases, RelaxationTimes};
use crate::stress::ExactCosts;

/// The run loop's variables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopState {
    pub step: usize,
    /// Simulated time (s).
    pub time: f64,
    pub strain: f64,
    pub stress_mpa: f64,
    /// Highest and lowest nominal stress so far (MPa).
    pub peak: f64,
    pub trough: f64,
    /// Exact relaxations and force evaluations so far.
    pub exact: u64,
    pub force_evals: u64,
    pub relaxation_times: RelaxationTimes,
    /// The grips' current speed (m/s) and the loading program's leg.
    pub v_drive: f64,
    pub leg: usize,
    /// Nodal displacements and velocities.
    pub kin: Kinematics,
    /// Element deformation gradients and Cauchy stresses (Pa).
    pub f: Vec<Matrix3<f64>>,
    pub sigma: Vec<Matrix3<f64>>,
    /// Nodal internal forces (N).
    pub f_int: Vec<Vector3<f64>>,
    /// (nominal strain, nominal stress in MPa) after every step.
    pub curve: Vec<(f64, f64)>,
    pub phases: Phases,
    /// Wall time of the run over all its sessions before this one (s).
    pub wall_seconds: f64,
    /// The ranks' busy times and imbalance.
    #[serde(default)]
    pub ranks: RankRecord,
    /// The quasi-static solver's state and record (none in an explicit run).
    #[serde(default)]
    pub quasi: Option<QuasiRecord>,
    /// What this rank's exact answers cost so far, by reason and outcome.
    #[serde(default)]
    pub costs: ExactCosts,
}

/// What a quasi-static run keeps from load step to load step (scene/run/quasi_static.rs).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct QuasiRecord {
    /// The last converged equilibrium (none before the first).
    pub equilibrium: Option<Equilibrium>,
    /// The largest reaction norm so far (N): the scale of the convergence test.
    pub reference_force: f64,
    /// The F at which each point's tangent was computed.
    pub tangent_at: Vec<Matrix3<f64>>,
    /// Point evaluations (every trial of every point), for the cache's share.
    pub point_evaluations: u64,
    /// One line per load step (`solver.csv`).
    pub log: Vec<LoadStepLog>,
    /// The rigid motions the grips leave free, held by the solver.
    #[serde(default)]
    pub rigid_motions_held: usize,
}

/// A load step's record.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LoadStepLog {
    pub step: usize,
    pub strain: f64,
    pub stress_mpa: f64,
    pub strain_step: f64,
    pub increments: usize,
    pub cuts: usize,
    pub iterations: usize,
    pub evaluations: usize,
    /// Increments taken by pseudo-transient continuation, and their pseudo-time steps.
    #[serde(default)]
    pub stabilized: usize,
    #[serde(default)]
    pub pseudo_steps: usize,
    /// The last increment's residual over the reactions.
    pub residual: f64,
    /// Exact relaxations the step took (all its trials).
    pub exact: u64,
    pub seconds: f64,
}

impl LoadStepLog {
    pub const HEADER: &str = "step,strain,stress_mpa,strain_step,increments,cuts,iterations,evaluations,stabilized,pseudo_steps,residual,exact_relaxations,seconds";

    pub fn csv_line(&self) -> String {
        format!(
            "{},{:.9e},{:.9e},{:.6e},{},{},{},{},{},{},{:.3e},{},{:.3}",
            self.step,
            self.strain,
            self.stress_mpa,
            self.strain_step,
            self.increments,
            self.cuts,
            self.iterations,
            self.evaluations,
            self.stabilized,
            self.pseudo_steps,
            self.residual,
            self.exact,
            self.seconds
        )
    }
}

impl LoopState {
    /// A mesh of `nodes` nodes and `elements` elements at rest, before the first step.
    pub fn at_rest(nodes: usize, elements: usize) -> Self {
        Self {
            step: 0,
            time: 0.0,
            strain: 0.0,
            stress_mpa: 0.0,
            peak: 0.0,
            trough: 0.0,
            exact: 0,
            force_evals: 0,
            relaxation_times: RelaxationTimes::default(),
            v_drive: 0.0,
            leg: 0,
            kin: Kinematics::at_rest(nodes),
            f: vec![Matrix3::identity(); elements],
            sigma: vec![Matrix3::zeros(); elements],
            f_int: vec![Vector3::zeros(); nodes],
            curve: vec![(0.0, 0.0)],
            phases: Phases::default(),
            wall_seconds: 0.0,
            ranks: RankRecord::default(),
            quasi: None,
            costs: ExactCosts::default(),
        }
    }

    /// Whether the arrays fit `elements` elements (and agree on the node count).
    pub fn fits(&self, elements: usize) -> bool {
        self.f.len() == elements
            && self.sigma.len() == elements
            && self.kin.u.len() == self.kin.v.len()
            && self.kin.u.len() == self.f_int.len()
    }
}

/// The ranks' record of a run: per-rank busy time, points owned, and the relaxation
/// phase's imbalance (slowest rank over the mean) summed over the steps.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RankRecord {
    pub busy_seconds: Vec<f64>,
    pub imbalance_sum: f64,
    pub imbalance_max: f64,
    /// The steps' slowest-rank and mean-rank busy times, summed (their ratio is the
    /// imbalance weighted by the steps' cost: what it adds to the wall time).
    #[serde(default)]
    pub slowest_sum: f64,
    #[serde(default)]
    pub mean_sum: f64,
    pub steps: u64,
    /// Bytes each rank received in the steps' exchanges.
    pub bytes_exchanged: u64,
    /// Points moved between ranks by the balancing.
    #[serde(default)]
    pub migrations: u64,
}

impl RankRecord {
    /// Adds one step's busy times of the ranks' relaxation phases.
    pub fn add_step(&mut self, busy: &[f64]) {
        if self.busy_seconds.len() != busy.len() {
            self.busy_seconds = vec![0.0; busy.len()];
        }
        for (t, b) in self.busy_seconds.iter_mut().zip(busy) {
            *t += b;
        }
        let mean = busy.iter().sum::<f64>() / busy.len().max(1) as f64;
        let max = busy.iter().copied().fold(0.0, f64::max);
        let imbalance = if mean > 0.0 { max / mean } else { 1.0 };
        self.imbalance_sum += imbalance;
        self.slowest_sum += max;
        self.mean_sum += mean;
        self.imbalance_max = self.imbalance_max.max(imbalance);
        self.steps += 1;
    }

    /// The steps' slowest-rank busy time over their mean-rank busy time, summed over the
    /// steps: the factor by which waiting for the slowest rank lengthens the relaxations.
    pub fn weighted_imbalance(&self) -> f64 {
        if self.mean_sum > 0.0 {
            self.slowest_sum / self.mean_sum
        } else {
            1.0
        }
    }

    /// The mean over the steps of the slowest rank's relaxation time over the ranks' mean.
    pub fn mean_imbalance(&self) -> f64 {
        if self.steps == 0 {
            1.0
        } else {
            self.imbalance_sum / self.steps as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn imbalance_is_the_slowest_rank_over_the_mean() {
        let mut r = RankRecord::default();
        r.add_step(&[3.0, 1.0]);
        r.add_step(&[1.0, 1.0]);
        assert_eq!(r.busy_seconds, vec![4.0, 2.0]);
        assert!((r.mean_imbalance() - 1.25).abs() < 1e-12);
        assert_eq!(r.imbalance_max, 1.5);
        // 4 s of slowest-rank time for 3 s of mean-rank time
        assert!((r.weighted_imbalance() - 4.0 / 3.0).abs() < 1e-12);
    }
}
