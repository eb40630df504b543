//! The run loop's state: everything that changes from step to step, in one value, so that a
//! checkpoint saves it and a resume puts it back whole.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::points::RankRecord;
use crate::fe::dynamics::Kinematics;
use crate::output::summary::{Phases, RelaxationTimes};
use crate::stress::PointState;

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
    /// The `newton` factor budget's record (of this rank's points, in their order): the step
    /// of each point's last exact relaxation,
    /// whether its factor was dropped, and the factors dropped and rebuilt so far.
    #[serde(default)]
    pub factors: FactorRecord,
    /// The ranks' busy times and imbalance.
    #[serde(default)]
    pub ranks: RankRecord,
}

/// What the `newton` factor budget keeps track of ([`FactorRecord::keep_budget`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FactorRecord {
    pub last_relaxed: Vec<usize>,
    pub dropped: Vec<bool>,
    pub dropped_total: u64,
    pub rebuilt_total: u64,
}

impl LoopState {
    /// A mesh of `nodes` nodes and `elements` elements at rest, before the first step, of
    /// which this rank holds `points` quadrature points.
    pub fn at_rest(nodes: usize, elements: usize, points: usize) -> Self {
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
            factors: FactorRecord {
                last_relaxed: vec![0; points],
                dropped: vec![false; points],
                ..FactorRecord::default()
            },
            ranks: RankRecord::default(),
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

impl FactorRecord {
    /// Holds the points' kept `newton` factors within `budget` bytes (after a step): those of
    /// the points relaxed longest ago (then the lowest point index) go first. Sequential and
    /// in point order, so a run is the same on any number of threads.
    pub fn keep_budget(&mut self, states: &mut [PointState], budget: f64) {
        let mut held = 0usize;
        for (i, p) in states.iter().enumerate() {
            let bytes = p.slots.relax.factor_bytes();
            if self.dropped[i] && bytes > 0 {
                self.dropped[i] = false;
                self.rebuilt_total += 1;
            }
            held += bytes;
        }
        if held as f64 <= budget {
            return;
        }
        let mut order: Vec<usize> = (0..states.len())
            .filter(|&i| states[i].slots.relax.factor.is_some())
            .collect();
        order.sort_by_key(|&i| (self.last_relaxed[i], i));
        for i in order {
            if held as f64 <= budget {
                break;
            }
            held -= states[i].slots.relax.factor_bytes();
            states[i].slots.relax.factor = None;
            self.dropped[i] = true;
            self.dropped_total += 1;
        }
    }
}
