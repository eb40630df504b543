//! The cache's store: entries in slots, one kd-tree per branch, the branches' origins and
//! instability markers, and first-in first-out eviction at capacity.

use std::collections::{HashMap, VecDeque};

use kiddo::{KdTree, SquaredEuclidean};
use serde::{Deserialize, Serialize};

use super::stats::{CacheSamples, CacheStats};

/// A branch: a library cell and a basin (0: the cell's virgin basin).
pub(super) type BranchKey = (usize, u64);

/// Items of one kd-tree leaf (kiddo's default bucket).
const BUCKET: usize = 32;

/// A branch's empty kd-tree, with room for one leaf. kiddo's `KdTree::new` reserves ten
/// (18 kB for six dimensions), and most branches after a plastic event hold a few entries.
pub(super) fn new_tree() -> KdTree<f64, 6> {
    KdTree::with_capacity(BUCKET)
}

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

    /// The bytes the store holds on the heap: its slots with their tangents, the eviction
    /// order, the kd-trees (leaves counted three-quarters full, as kiddo's splits leave them
    /// between half and full), the branches with their markers and the error samples.
    pub fn bytes(&self) -> usize {
        use std::mem::size_of;
        // every entry's tangent is 6×6 (counted, not walked: the store holds up to its
        // capacity, and this is asked after every step)
        let tangents = 8 * 36 * self.order.len();
        // a leaf: BUCKET points of six coordinates and BUCKET items
        let leaf = BUCKET * (6 * 8 + 8) + 16;
        let trees: usize = self
            .trees
            .values()
            .map(|t| {
                size_of::<KdTree<f64, 6>>()
                    + leaf * (4 * t.size() as usize).div_ceil(3 * BUCKET).max(1)
            })
            .sum();
        let map_slot = size_of::<BranchKey>() + 8;
        let branches: usize = self
            .branches
            .values()
            .map(|b| map_slot + size_of::<BranchInfo>() + 48 * b.markers.capacity())
            .sum();
        let samples = 8 * (self.samples.recheck.capacity() + self.samples.recheck_event.capacity())
            + 24 * self.samples.crossings.capacity();
        self.entries.capacity() * size_of::<Option<Entry>>()
            + tangents
            + 8 * (self.free.capacity() + self.order.capacity())
            + trees
            + self.trees.len() * map_slot
            + branches
            + samples
    }

    pub fn insert(&mut self, entry: Entry, capacity: usize) {
        let tree = self.trees.entry(entry.branch).or_insert_with(new_tree);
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
                    if t.size() == 0 {
                        // An emptied branch holds no memory; the next entry makes a new tree.
                        self.trees.remove(&e.branch);
                    }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(branch: BranchKey, x: f64) -> Entry {
        Entry {
            branch,
            e: [x, 0.0, 0.0, 0.0, 0.0, 0.0],
            s: [0.0; 6],
            c: vec![0.0; 36],
            t: [0.0; 6],
            b: [0.0; 6],
        }
    }

    /// A branch's tree goes when eviction empties it, and the store's bytes with it; a
    /// branch of one entry costs a leaf, not kiddo's default ten.
    #[test]
    fn evicted_branches_give_back_their_trees() {
        let mut store = Store::default();
        store.insert(entry((0, 0), 0.0), 2);
        let one = store.bytes();
        assert!(one < 8_000, "{one} bytes for one entry");
        store.insert(entry((0, 7), 0.1), 2);
        assert_eq!(store.trees.len(), 2);
        // capacity 2: the first branch's only entry is evicted, and its tree with it
        store.insert(entry((0, 8), 0.2), 2);
        assert_eq!(store.trees.len(), 2);
        assert!(!store.trees.contains_key(&(0, 0)));
        assert_eq!(store.stats.evicted, 1);
        let near =
            store.trees[&(0, 8)].nearest_one::<SquaredEuclidean>(&[0.2, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(store.entry(near.item as usize).e[0], 0.2);
        // a new entry on the emptied branch makes it a tree again
        store.insert(entry((0, 0), 0.3), 2);
        assert!(store.trees.contains_key(&(0, 0)));
        assert_eq!(store.order.len(), 2);
    }
}
