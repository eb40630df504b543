//! The cache's store: entries in slots, one kd-tree per branch, the branches' origins and
//! instability markers, and first-in first-out eviction at capacity.

use std::collections::{HashMap, VecDeque};

use kiddo::{KdTree, SquaredEuclidean};
use serde::{Deserialize, Serialize};

use super::stats::{CacheSamples, CacheStats};

/// A branch: a library cell and a basin (0: the cell's virgin basin).
pub(super) type BranchKey = (usize, u64);

/// One exact result: key E' and value S' (cell frame, Mandel), tangent `c` (6×6 column-major).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct Entry {
    pub branch: BranchKey,
    pub e: [f64; 6],
    pub s: [f64; 6],
    pub c: Vec<f64>,
    /// Unit direction of the path into the entry and the stress curvature along it (zero:
    /// none known; version-1 files have none).
    #[serde(default)]
    pub t: [f64; 6],
    #[serde(default)]
    pub b: [f64; 6],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct BranchInfo {
    /// Where the branch was created (E') and the energy per atom there: a persisted branch
    /// is trusted only when a new run creates it at the same place with the same energy.
    pub origin: [f64; 6],
    pub origin_energy: f64,
    pub markers: Vec<[f64; 6]>,
}

#[derive(Default)]
pub(super) struct Store {
    pub entries: Vec<Option<Entry>>,
    pub free: Vec<usize>,
    pub order: VecDeque<usize>,
    pub trees: HashMap<BranchKey, KdTree<f64, 6>>,
    pub branches: HashMap<BranchKey, BranchInfo>,
    pub stats: CacheStats,
    /// Errors of the re-checks and of the answers served across events, in order.
    pub samples: CacheSamples,
}

impl Store {
    pub fn entry(&self, i: usize) -> &Entry {
        self.entries[i]
            .as_ref()
            .expect("tree items point at live entries")
    }

    /// The counters with the store's sizes.
    pub fn stats(&self) -> CacheStats {
        let mut s = self.stats.clone();
        s.entries = self.order.len();
        s.branches = self.trees.len();
        s.markers = self.branches.values().map(|b| b.markers.len()).sum();
        s
    }

    pub fn insert(&mut self, entry: Entry, capacity: usize) {
        let tree = self.trees.entry(entry.branch).or_default();
        // An identical key replaces the stored one (kd-trees dislike duplicates).
        if tree.size() > 0 {
            let nearest = tree.nearest_one::<SquaredEuclidean>(&entry.e);
            if nearest.distance == 0.0 {
                self.entries[nearest.item as usize] = Some(entry);
                return;
            }
        }
        let slot = match self.free.pop() {
            Some(s) => {
                self.entries[s] = Some(entry.clone());
                s
            }
            None => {
                self.entries.push(Some(entry.clone()));
                self.entries.len() - 1
            }
        };
        tree.add(&entry.e, slot as u64);
        self.order.push_back(slot);
        while self.order.len() > capacity {
            let old = self.order.pop_front().expect("non-empty");
            if let Some(e) = self.entries[old].take() {
                if let Some(t) = self.trees.get_mut(&e.branch) {
                    t.remove(&e.e, old as u64);
                }
                self.free.push(old);
                self.stats.evicted += 1;
            }
        }
    }

    /// Marks `branch` unstable at `e` (a plastic event was found there).
    pub fn mark(&mut self, branch: BranchKey, e: [f64; 6]) {
        self.branches
            .entry(branch)
            .or_insert_with(|| BranchInfo {
                origin: [0.0; 6],
                origin_energy: f64::NAN,
                markers: Vec::new(),
            })
            .markers
            .push(e);
    }

    /// Opens `branch` at `origin` with energy `energy`, unless a persisted branch of this id
    /// starts at the same place with the same energy (the same basin); a branch of this id
    /// that does not is another basin, and is dropped with its entries.
    pub fn open_branch(&mut self, branch: BranchKey, origin: [f64; 6], energy: f64) {
        let fresh = match self.branches.get(&branch) {
            Some(b) => b.origin != origin || b.origin_energy != energy,
            None => true,
        };
        if fresh {
            self.purge_branch(branch);
            self.branches.insert(
                branch,
                BranchInfo {
                    origin,
                    origin_energy: energy,
                    markers: Vec::new(),
                },
            );
        }
    }

    fn purge_branch(&mut self, key: BranchKey) {
        if self.trees.remove(&key).is_some() {
            for slot in 0..self.entries.len() {
                if self.entries[slot].as_ref().is_some_and(|e| e.branch == key) {
                    self.entries[slot] = None;
                    self.free.push(slot);
                }
            }
            self.order.retain(|&s| self.entries[s].is_some());
        }
        self.branches.remove(&key);
    }
}
