//! A run's quadrature points as one rank holds them: the states of the points it owns
//! ([`Partition`]), and what every rank knows of all of them after each step.
//!
//! Each step, [`Points::evaluate`] hands the rank's own points to the stress service, packs
//! each point's answer into [`RECORD`] numbers (P, σ, the relaxation's time, flags, force
//! evaluations, plastic events so far), and gathers every rank's records; every rank then
//! holds the whole mesh's stresses, unpacked in mesh order, and steps the mesh identically.
//! The records are copies of the numbers the service returned, so a run is bitwise the same
//! on any number of ranks (parallel/mod.rs).

use std::time::Instant;

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use super::error::RunError;
use crate::parallel::{Partition, Ranks};
use crate::stress::{PointState, RunService, StressResult};

/// Numbers per point in a step's exchange.
pub const RECORD: usize = 22;

const RELAXED: u64 = 1;
const PLASTIC: u64 = 2;
const FAILED: u64 = 4;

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
}

/// What every rank knows of a step's points, in mesh order.
pub struct StepAnswers {
    /// P and σ of every point (reduced units).
    pub p: Vec<Matrix3<f64>>,
    pub sigma: Vec<Matrix3<f64>>,
    /// Points relaxed exactly this step.
    pub relaxed: Vec<bool>,
    /// Force evaluations this step, all points.
    pub force_evals: u64,
    /// (seconds, plastic event) of each point's relaxation.
    pub times: Vec<(f64, bool)>,
}

/// The points of one rank.
pub struct Points {
    /// The states of the points this rank owns, in mesh order (`partition.owned[rank]`).
    pub local: Vec<PointState>,
    pub partition: Partition,
    /// Every point's library cell.
    pub cells: Vec<usize>,
    /// Every point's plastic events so far (as of the last exchange).
    pub plastic_events: Vec<u64>,
    pub rank: usize,
}

impl Points {
    /// The rank's points (`local`, the states of `partition.owned[rank]`); the plastic-event
    /// counts of all are put in place by [`Points::gather_plastic_events`] (a collective
    /// operation, made once every rank has its points).
    pub fn new(
        local: Vec<PointState>,
        partition: Partition,
        cells: Vec<usize>,
        ranks: &dyn Ranks,
    ) -> Self {
        let rank = ranks.rank();
        assert_eq!(
            local.len(),
            partition.owned[rank].len(),
            "one state per owned point"
        );
        Self {
            plastic_events: vec![0; cells.len()],
            local,
            partition,
            cells,
            rank,
        }
    }

    /// Puts every point's plastic-event count in place from the owners' states.
    pub fn gather_plastic_events(&mut self, ranks: &dyn Ranks) {
        let mine: Vec<f64> = self
            .local
            .iter()
            .map(|s| s.counters.plastic_events as f64)
            .collect();
        for (r, counts) in ranks.all_gather(&mine).into_iter().enumerate() {
            for (&g, c) in self.partition.owned[r].iter().zip(counts) {
                self.plastic_events[g] = c as u64;
            }
        }
    }

    /// The global indices of this rank's points.
    pub fn owned(&self) -> &[usize] {
        &self.partition.owned[self.rank]
    }

    /// Evaluates this rank's points at their elements' `f` and gathers every point's answer.
    /// A point that failed on any rank fails the step on every rank, naming the point of
    /// the lowest index that failed.
    pub fn evaluate(
        &mut self,
        service: &dyn RunService,
        f: &[Matrix3<f64>],
        step: usize,
        ranks: &dyn Ranks,
        record: &mut RankRecord,
    ) -> Result<StepAnswers, RunError> {
        let start = Instant::now();
        let fs: Vec<Matrix3<f64>> = self.owned().iter().map(|&g| f[g]).collect();
        let results = service.evaluate_batch(&mut self.local, &fs);
        let busy = start.elapsed().as_secs_f64();
        let mut packed = Vec::with_capacity(RECORD * results.len() + 1);
        let mut first_error = None;
        for ((r, s), &g) in results.into_iter().zip(&self.local).zip(self.owned()) {
            let events = s.counters.plastic_events as f64;
            match r {
                Ok(r) => pack(&mut packed, &r, events),
                Err(e) => {
                    packed.extend(std::iter::repeat_n(0.0, RECORD - 2));
                    packed.extend([FAILED as f64, events]);
                    first_error.get_or_insert((g, e));
                }
            }
        }
        packed.push(busy);
        let all = ranks.all_gather(&packed);
        let n = self.cells.len();
        let mut answers = StepAnswers {
            p: vec![Matrix3::zeros(); n],
            sigma: vec![Matrix3::zeros(); n],
            relaxed: vec![false; n],
            force_evals: 0,
            times: vec![(0.0, false); n],
        };
        let mut failed = None;
        let mut busy_all = Vec::with_capacity(all.len());
        for (r, part) in all.iter().enumerate() {
            record.bytes_exchanged += 8 * part.len() as u64;
            let (records, busy) = part.split_at(part.len() - 1);
            busy_all.push(busy[0]);
            for (&g, x) in self.partition.owned[r].iter().zip(records.chunks(RECORD)) {
                let flags = x[20] as u64;
                if flags & FAILED != 0 {
                    failed = Some(failed.map_or(g, |f: usize| f.min(g)));
                    continue;
                }
                answers.p[g] = Matrix3::from_column_slice(&x[0..9]);
                answers.sigma[g] = Matrix3::from_column_slice(&x[9..18]);
                answers.times[g] = (x[18], flags & PLASTIC != 0);
                answers.relaxed[g] = flags & RELAXED != 0;
                answers.force_evals += x[19] as u64;
                self.plastic_events[g] = x[21] as u64;
            }
        }
        record.add_step(&busy_all);
        if let Some(element) = failed {
            return Err(self.step_failure(element, step, first_error, ranks));
        }
        Ok(answers)
    }

    /// The error every rank returns when `element` failed: its owner's own error there,
    /// the owner's message on the others.
    fn step_failure(
        &self,
        element: usize,
        step: usize,
        mine: Option<(usize, crate::stress::StressError)>,
        ranks: &dyn Ranks,
    ) -> RunError {
        let owner = self.partition.owner[element];
        let own = mine
            .filter(|(g, _)| *g == element)
            .map(|(_, source)| RunError::Stress {
                step,
                element,
                source,
            });
        let message = own.as_ref().map(|e| e.to_string()).unwrap_or_default();
        let message = ranks.broadcast_bytes(owner, message.as_bytes());
        match own {
            Some(e) => e,
            None => RunError::OnRank {
                rank: owner,
                stage: "step",
                message: String::from_utf8_lossy(&message).into_owned(),
            },
        }
    }

    /// The sum over all points of a counter of theirs.
    pub fn total(&self, ranks: &dyn Ranks, counter: fn(&PointState) -> u64) -> u64 {
        let mine: u64 = self.local.iter().map(counter).sum();
        ranks.sum(&[mine])[0]
    }
}

/// One point's answer as [`RECORD`] numbers.
fn pack(out: &mut Vec<f64>, r: &StressResult, plastic_events: f64) {
    out.extend_from_slice(r.p.as_slice());
    out.extend_from_slice(r.sigma.as_slice());
    out.push(r.seconds);
    out.push(r.relax.evaluations as f64);
    let flags =
        u64::from(r.provenance.is_relaxed()) * RELAXED + u64::from(r.plastic_event) * PLASTIC;
    out.push(flags as f64);
    out.push(plastic_events);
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
