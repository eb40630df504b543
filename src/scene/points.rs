//! A run's quadrature points as one rank holds them: the states of the points it owns
//! ([`Partition`]), and what every rank knows of all of them after each step.
//!
//! Each step, [`Points::evaluate`] hands the rank's own points to the stress service, packs
//! each point's answer as a [`PointRecord`] (scene/exchange.rs: P, σ, the relaxation's time,
//! force evaluations, its outcome, plastic events so far), and gathers every rank's records; every rank then
//! holds the whole mesh's stresses, unpacked in mesh order, and steps the mesh identically.
//! The records are copies of the numbers the service returned, so a run is bitwise the same
//! on any number of ranks (parallel/mod.rs).

use std::time::Instant;

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use super::error::RunError;
use super::exchange::PointRecord;
use super::state::RankRecord;
use crate::parallel::{Partition, Ranks};
use crate::stress::cache::CacheCells;
use crate::stress::{ExactCosts, PointState, RunService, StressError};

/// What the balancing measures between two of its looks: each point's relaxation time and
/// each rank's busy core time (busy seconds times its threads).
#[derive(Debug, Clone, Default)]
struct Window {
    relaxation: Vec<f64>,
    core_busy: Vec<f64>,
}

/// Points on their way to another rank: their states (the services' slots in them), and the
/// cache branches of their cells.
#[derive(Serialize, Deserialize)]
struct Migrants {
    points: Vec<PointState>,
    cache: Option<CacheCells>,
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
    /// What this rank's exact answers of the step cost, by reason (not exchanged: each rank
    /// adds up its own, and the summary merges them).
    pub costs: ExactCosts,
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
    window: Window,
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
            window: Window::default(),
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
        let mut packed = Vec::with_capacity(PointRecord::LEN * results.len() + 2);
        let mut first_error = None;
        let mut costs = ExactCosts::default();
        for ((r, s), &g) in results.into_iter().zip(&self.local).zip(self.owned()) {
            let events = s.counters.plastic_events;
            match r {
                Ok(r) => {
                    costs.add(&r);
                    PointRecord::answered(&r, events).pack(&mut packed);
                }
                Err(e) => {
                    let abandoned = matches!(e, StressError::Interrupted { .. });
                    PointRecord::failed(abandoned, events).pack(&mut packed);
                    if !abandoned {
                        first_error.get_or_insert((g, e));
                    }
                }
            }
        }
        packed.extend([busy, rayon::current_num_threads() as f64]);
        let all = ranks.all_gather(&packed);
        let (answers, failed, abandoned) = self.unpack(&all, costs, record);
        if let Some(element) = failed {
            // (a point that failed on its own is the step's outcome, abandoned or not)
            return Err(self.step_failure(element, step, first_error, ranks));
        }
        if abandoned {
            return Err(RunError::Abandoned {
                step,
                checkpoint: None,
                dir: String::new(),
            });
        }
        Ok(answers)
    }

    /// Every rank's packed records (`all`, in rank order) unpacked in mesh order; also the
    /// lowest point that failed on its own, and whether any was abandoned. Counts the
    /// exchange and the ranks' busy times in `record`.
    fn unpack(
        &mut self,
        all: &[Vec<f64>],
        costs: ExactCosts,
        record: &mut RankRecord,
    ) -> (StepAnswers, Option<usize>, bool) {
        let n = self.cells.len();
        let mut answers = StepAnswers {
            p: vec![Matrix3::zeros(); n],
            sigma: vec![Matrix3::zeros(); n],
            relaxed: vec![false; n],
            force_evals: 0,
            times: vec![(0.0, false); n],
            costs,
        };
        let mut failed = None;
        let mut abandoned = false;
        let mut busy_all = Vec::with_capacity(all.len());
        let w = &mut self.window;
        w.relaxation.resize(n, 0.0);
        w.core_busy.resize(all.len(), 0.0);
        for (r, part) in all.iter().enumerate() {
            record.bytes_exchanged += 8 * part.len() as u64;
            let (records, tail) = part.split_at(part.len() - 2);
            busy_all.push(tail[0]);
            w.core_busy[r] += tail[0] * tail[1];
            let owned = self.partition.owned[r].iter();
            for (&g, x) in owned.zip(records.chunks(PointRecord::LEN)) {
                let x = PointRecord::unpack(x);
                if x.outcome.abandoned {
                    abandoned = true;
                    continue;
                }
                if x.outcome.failed {
                    failed = Some(failed.map_or(g, |f: usize| f.min(g)));
                    continue;
                }
                answers.p[g] = x.p;
                answers.sigma[g] = x.sigma;
                answers.times[g] = (x.seconds, x.outcome.plastic);
                w.relaxation[g] += x.seconds;
                answers.relaxed[g] = x.outcome.relaxed;
                answers.force_evals += x.evaluations;
                self.plastic_events[g] = x.plastic_events;
            }
        }
        record.add_step(&busy_all);
        (answers, failed, abandoned)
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

    /// Weighs the points by their cost since the last look (their relaxation time, plus an
    /// even share of the ranks' other busy time), relieves the slowest ranks of whole groups
    /// ([`Partition::relieved`]) when that cuts the slowest rank's load by at least
    /// `min_gain`, and moves the points that change rank (their slots hold what the service
    /// keeps of them) and their cells' cache branches.
    /// Every rank decides from the same gathered numbers, so all make the same deal. Returns
    /// the points moved.
    pub fn rebalance(
        &mut self,
        service: &dyn RunService,
        ranks: &dyn Ranks,
        by_cell: bool,
        min_gain: f64,
    ) -> usize {
        let w = std::mem::take(&mut self.window);
        let n = self.cells.len();
        if w.relaxation.len() != n || ranks.size() == 1 {
            return 0;
        }
        let share = ((w.core_busy.iter().sum::<f64>() - w.relaxation.iter().sum::<f64>())
            / n as f64)
            .max(0.0);
        let weight: Vec<f64> = w.relaxation.iter().map(|t| t + share).collect();
        let group: Vec<usize> = match by_cell {
            true => self.cells.clone(),
            false => (0..n).collect(),
        };
        let deal = self.partition.relieved(&group, &weight);
        let slowest = |owner: &[usize]| {
            let mut load = vec![0.0f64; ranks.size()];
            for (&r, w) in owner.iter().zip(&weight) {
                load[r] += w;
            }
            load.into_iter().fold(0.0, f64::max)
        };
        if !(slowest(&deal.owner) < (1.0 - min_gain) * slowest(&self.partition.owner)) {
            return 0;
        }
        let moved = (0..n)
            .filter(|&g| deal.owner[g] != self.partition.owner[g])
            .count();
        self.migrate(deal, service, ranks);
        moved
    }

    /// Moves the points whose owner `deal` changes, and makes `deal` the partition.
    fn migrate(&mut self, deal: Partition, service: &dyn RunService, ranks: &dyn Ranks) {
        let me = self.rank;
        let mut kept = Vec::new();
        let mut leaving: Vec<Vec<PointState>> = vec![Vec::new(); ranks.size()];
        for state in std::mem::take(&mut self.local) {
            let to = deal.owner[state.point];
            match to == me {
                true => kept.push(state),
                false => leaving[to].push(state),
            }
        }
        let outgoing: Vec<Vec<u8>> = leaving
            .into_iter()
            .map(|points| {
                let mut cells: Vec<usize> = points.iter().map(|p| p.cell_id).collect();
                cells.sort_unstable();
                cells.dedup();
                // (a cell's points all move together when the cache groups them by cell)
                let cache = match cells.is_empty() {
                    true => None,
                    false => service.cache().map(|c| c.take_cells(&cells)),
                };
                let batch = Migrants { points, cache };
                rmp_serde::to_vec(&batch).expect("points serialise")
            })
            .collect();
        for bytes in ranks
            .exchange_bytes(&outgoing)
            .iter()
            .filter(|b| !b.is_empty())
        {
            let batch: Migrants = rmp_serde::from_slice(bytes).expect("a rank's own encoding");
            kept.extend(batch.points);
            if let (Some(cells), Some(cache)) = (batch.cache, service.cache()) {
                cache.put_cells(cells);
            }
        }
        kept.sort_by_key(|p| p.point);
        self.local = kept;
        self.partition = deal;
        assert_eq!(self.local.len(), self.partition.owned[me].len());
    }

    /// The flags of this rank's points, in their order, from flags of all points.
    pub fn local_flags(&self, all: &[bool]) -> Vec<bool> {
        self.partition.owned[self.rank]
            .iter()
            .map(|&g| all[g])
            .collect()
    }

    /// The sum over all points of a counter of theirs.
    pub fn total(&self, ranks: &dyn Ranks, counter: fn(&PointState) -> u64) -> u64 {
        let mine: u64 = self.local.iter().map(counter).sum();
        ranks.sum(&[mine])[0]
    }
}
