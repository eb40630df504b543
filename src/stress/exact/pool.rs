//! The factor pool: what the exact service keeps of its points between relaxations — the
//! `newton` Hessian factors and the neighbour lists — held within a memory budget.
//!
//! A run drives it in three passes around each batch of relaxations, always in point order so
//! that a run is the same on any number of threads: [`FactorPool::before_batch`] grants the
//! room the budget has for new factors, [`ExactService::relax_batch`] keeps the first new
//! factors its relaxations make within that room, [`FactorPool::after_batch`] records which
//! points relaxed, and [`FactorPool::keep_budget`] drops the factors and lists of the points
//! relaxed longest ago after the step. The per-point record lives in the point's
//! [`RelaxSlot`], so it moves with the point between ranks and into checkpoints; the pool
//! keeps only its budget and its totals.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::ExactService;
use super::slot::RelaxSlot;
use crate::atomistic::minimise::MinimiserKind;
use crate::stress::point::PointState;

/// The default budget of kept `newton` factors (MB): the fine notched bar (9,358 points of
/// 1.1 MB) keeps under a third of its factors and stays within 4 GB.
pub const DEFAULT_FACTOR_MEMORY_MB: f64 = 3000.0;

/// Points relaxed at a time when the `newton` factor room is short
/// ([`ExactService::relax_batch`]): enough to keep every thread of a node busy, few enough that
/// their factors (1.1 MB each for 250 atoms) stay small beside the budget.
pub const FACTOR_CHUNK: usize = 128;

/// The share of the budget [`FactorPool::keep_budget`] leaves free after a step, for the
/// factors the next step's relaxations make.
pub const FACTOR_RESERVE: f64 = 0.1;

/// Neighbour-list bytes per atom in [`kept_bytes_estimate`].
pub const LIST_BYTES_PER_ATOM: f64 = 430.0;

/// Bytes a point of `atoms` atoms keeps between relaxations under the factor budget: its
/// packed f32 factor of the 3N×3N Hessian and its neighbour list (measured: 106.6 kB, 426
/// bytes an atom, for the glasses of the default library with the 0.3 σ skin).
pub fn kept_bytes_estimate(atoms: usize) -> f64 {
    let n = 3.0 * atoms as f64;
    2.0 * n * (n + 1.0) + LIST_BYTES_PER_ATOM * atoms as f64
}

/// What the pool did over a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FactorTotals {
    /// Factors dropped to keep the budget.
    pub dropped: u64,
    /// Dropped factors made again by a later relaxation.
    pub rebuilt: u64,
    /// Relaxations whose new factor was not kept (no room in the budget).
    pub not_kept: u64,
}

impl FactorTotals {
    pub fn add(&mut self, other: &Self) {
        self.dropped += other.dropped;
        self.rebuilt += other.rebuilt;
        self.not_kept += other.not_kept;
    }
}

/// The budget of what the exact service keeps per point, and what it did.
#[derive(Debug)]
pub struct FactorPool {
    /// Bytes the kept factors and lists may hold after a step; none where the minimiser keeps
    /// no factor (then a served point keeps no neighbour list either: it may not relax again
    /// for long).
    budget: Option<f64>,
    /// How many points without a factor may keep the one their relaxation makes in the next
    /// batch (atomic only so that the service stays `Sync`; unlimited until a run grants).
    room: AtomicUsize,
    totals: Mutex<FactorTotals>,
}

impl Clone for FactorPool {
    fn clone(&self) -> Self {
        Self {
            budget: self.budget,
            room: self.room().into(),
            totals: Mutex::new(self.totals()),
        }
    }
}

impl FactorPool {
    /// The pool of a service relaxing with `minimiser`, holding at most `memory_mb` MB.
    pub fn new(minimiser: MinimiserKind, memory_mb: f64) -> Self {
        Self {
            budget: (minimiser == MinimiserKind::Newton).then_some(memory_mb * 1e6),
            room: AtomicUsize::new(usize::MAX),
            totals: Mutex::new(FactorTotals::default()),
        }
    }

    /// Whether the minimiser keeps factors under a budget.
    pub fn budgeted(&self) -> bool {
        self.budget.is_some()
    }

    fn room(&self) -> usize {
        self.room.load(Ordering::Relaxed)
    }

    /// What the pool did so far.
    pub fn totals(&self) -> FactorTotals {
        *self
            .totals
            .lock()
            .expect("the factor totals are never poisoned")
    }

    /// Puts back the totals a checkpoint kept.
    pub fn restore(&self, totals: FactorTotals) {
        *self
            .totals
            .lock()
            .expect("the factor totals are never poisoned") = totals;
    }

    /// Before a batch of `states`: grants the room the budget has for new factors, in factors
    /// of the largest cell. The service keeps the first ones its relaxations make, in its
    /// order of relaxation, and drops the rest ([`ExactService::relax_batch`]), so a run is
    /// the same on any number of threads and the factors held never exceed the budget by more
    /// than a chunk's.
    pub fn before_batch(&self, states: &[PointState]) {
        let Some(budget) = self.budget else {
            return;
        };
        let held: usize = states.iter().map(|p| p.slots.relax.kept_bytes()).sum();
        let one = states
            .iter()
            .map(|p| kept_bytes_estimate(p.types.len()))
            .fold(1.0, f64::max);
        let room = ((budget - held as f64) / one).max(0.0).floor();
        let room = if room >= usize::MAX as f64 {
            usize::MAX
        } else {
            room as usize
        };
        self.room.store(room, Ordering::Relaxed);
    }

    /// After a batch whose answers `states[i]` were relaxed where `relaxed[i]` (else served),
    /// at step `epoch`: the relaxed points are marked, the new factors not kept counted, and
    /// without a budget a served point's neighbour list dropped.
    pub fn after_batch(&self, states: &mut [PointState], relaxed: &[bool], epoch: usize) {
        assert_eq!(states.len(), relaxed.len(), "one flag per point");
        let mut not_kept = 0;
        for (p, &r) in states.iter_mut().zip(relaxed) {
            let slot = &mut p.slots.relax;
            if r {
                slot.last_relaxed = epoch;
                not_kept += u64::from(slot.no_new_factor);
            } else if self.budget.is_none() {
                slot.list.0 = None;
            }
            slot.no_new_factor = false;
        }
        self.totals
            .lock()
            .expect("the factor totals are never poisoned")
            .not_kept += not_kept;
    }

    /// After a step: holds the points' kept factors and neighbour lists within the budget less
    /// the reserve ([`FACTOR_RESERVE`]); those of the points relaxed longest ago (then the
    /// lowest point index) go first, the list with the factor. Sequential and in point order,
    /// so a run is the same on any number of threads.
    pub fn keep_budget(&self, states: &mut [PointState]) {
        let Some(budget) = self.budget else {
            return;
        };
        let budget = budget * (1.0 - FACTOR_RESERVE);
        let mut totals = self.totals();
        let mut held = 0usize;
        for p in states.iter_mut() {
            let slot = &mut p.slots.relax;
            if slot.dropped && slot.factor.is_some() {
                slot.dropped = false;
                totals.rebuilt += 1;
            }
            held += slot.kept_bytes();
        }
        if held as f64 > budget {
            let mut order: Vec<usize> = (0..states.len())
                .filter(|&i| states[i].slots.relax.kept_bytes() > 0)
                .collect();
            order.sort_by_key(|&i| (states[i].slots.relax.last_relaxed, i));
            for i in order {
                if held as f64 <= budget {
                    break;
                }
                let slot = &mut states[i].slots.relax;
                held -= slot.kept_bytes();
                if slot.factor.is_some() {
                    slot.dropped = true;
                    totals.dropped += 1;
                }
                slot.drop_kept();
            }
        }
        self.restore(totals);
    }

    /// How many of `states` hold a factor.
    pub fn factors_kept(states: &[PointState]) -> u64 {
        states
            .iter()
            .map(|p| u64::from(p.slots.relax.factor.is_some()))
            .sum()
    }

    /// The bytes of the factors `states` hold.
    pub fn factor_bytes(states: &[PointState]) -> usize {
        states.iter().map(|p| p.slots.relax.factor_bytes()).sum()
    }

    /// The bytes `states` will keep between relaxations at most: with a budget the factors
    /// and lists within it, a chunk's factors made before the room is applied and one per
    /// thread being made; otherwise the neighbour list of every point.
    pub fn memory_estimate(&self, states: &[PointState], threads: usize) -> f64 {
        let Some(budget) = self.budget else {
            return states
                .iter()
                .map(|s| LIST_BYTES_PER_ATOM * s.types.len() as f64)
                .sum();
        };
        let all: f64 = states
            .iter()
            .map(|s| kept_bytes_estimate(s.types.len()))
            .sum();
        let one = all / states.len().max(1) as f64;
        // Within a step a chunk of relaxations may make its factors before the room is
        // applied (`relax_batch`), and each thread one more.
        all.min(budget + (FACTOR_CHUNK + threads) as f64 * one)
    }
}

impl ExactService {
    /// The budget of what the service keeps per point.
    pub fn pool(&self) -> &FactorPool {
        &self.pool
    }

    /// Relaxes `items` (point index and state), one rayon job each, and returns the results
    /// in the items' order. Within the factor room, all at once. Otherwise in chunks of
    /// [`FACTOR_CHUNK`], in the items' order: after each chunk the new `newton` factors are
    /// kept in that order while the room lasts, and the others dropped (the point's
    /// `no_new_factor` says so). At most a chunk's factors are ever held beyond the room, and
    /// which are kept does not depend on the threads.
    pub fn relax_batch<R: Send>(
        &self,
        items: Vec<(usize, &mut PointState)>,
        relax: impl Fn(usize, &mut PointState) -> R + Sync,
    ) -> Vec<(usize, R)> {
        let room = self.pool.room();
        let factorless = items
            .iter()
            .filter(|(_, s)| s.slots.relax.factor.is_none())
            .count();
        if factorless <= room {
            return items
                .into_par_iter()
                .with_max_len(1)
                .map(|(i, s)| (i, relax(i, s)))
                .collect();
        }
        let mut out = Vec::with_capacity(items.len());
        let mut kept = 0usize;
        let mut rest = items.into_iter();
        loop {
            let chunk: Vec<(usize, &mut PointState)> = rest.by_ref().take(FACTOR_CHUNK).collect();
            if chunk.is_empty() {
                return out;
            }
            let had: Vec<bool> = chunk
                .iter()
                .map(|(_, s)| s.slots.relax.factor.is_some())
                .collect();
            let done: Vec<(usize, R, &mut PointState)> = chunk
                .into_par_iter()
                .with_max_len(1)
                .map(|(i, s)| {
                    let r = relax(i, s);
                    (i, r, s)
                })
                .collect();
            for ((i, r, s), had) in done.into_iter().zip(had) {
                grant(&mut s.slots.relax, had, &mut kept, room);
                out.push((i, r));
            }
        }
    }

    /// Whether the service relaxes a batch as one (no room to keep count of).
    pub(super) fn unlimited_room(&self) -> bool {
        self.pool.room() == usize::MAX
    }
}

/// Keeps the new factor of a slot that `had` none while `kept < room`, else drops it.
fn grant(slot: &mut RelaxSlot, had: bool, kept: &mut usize, room: usize) {
    if !had && slot.factor.is_some() {
        if *kept < room {
            *kept += 1;
        } else {
            slot.drop_kept();
            slot.no_new_factor = true;
        }
    }
}
