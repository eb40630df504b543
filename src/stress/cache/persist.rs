//! The cache's persistence: the cache file a scene names (`cache.file`: entries and branches,
//! kept between runs) and the whole store for a run checkpoint, both framed by
//! io/framed.rs.

use std::collections::HashMap;
use std::path::Path;

use kiddo::KdTree;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::CachedService;
use super::stats::{CacheSamples, CacheStats};
use super::store::{BranchInfo, BranchKey, Entry, Store};
use crate::io::framed::{self, FileError};

const MAGIC: &[u8; 8] = b"MSTZCACH";
/// Version 2 added the path direction and curvature of an entry; version-1 files are read
/// with none (linear predictions).
const VERSIONS: [u32; 2] = [1, 2];
const KIND: &str = "mstz cache";

/// Errors reading or writing a cache file.
#[derive(Debug, Error)]
pub enum CacheFileError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{path}: {message}")]
    Bad { path: String, message: String },
    #[error("{path}: made for a different RS-cell library (fingerprint mismatch): stale")]
    Stale { path: String },
}

/// Why a checkpoint's cache state was refused.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum RestoreError {
    #[error("the checkpoint's cache was made with a different RS-cell library")]
    ForeignLibrary,
    #[error("the checkpoint's cache names empty slot {slot} in its eviction order")]
    EmptySlot { slot: usize },
    #[error(
        "the checkpoint's cache holds an entry for library cell {cell}, which the library lacks"
    )]
    MissingCell { cell: usize },
}

#[derive(Serialize, Deserialize)]
struct CacheFile {
    library_fingerprint: u32,
    entries: Vec<Entry>,
    branches: Vec<(BranchKey, BranchInfo)>,
}

/// The whole in-memory store, for a run checkpoint: slots, free list and eviction order as
/// they are, so a resumed run evicts and answers exactly as the uninterrupted one. The
/// kd-trees are rebuilt from the live slots (nearest-entry queries do not depend on a tree's
/// internal layout).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CacheCheckpoint {
    library_fingerprint: u32,
    entries: Vec<Option<Entry>>,
    free: Vec<usize>,
    order: Vec<usize>,
    branches: Vec<(BranchKey, BranchInfo)>,
    stats: CacheStats,
    #[serde(default)]
    samples: CacheSamples,
}

/// What `mstz cache info` prints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CacheInfo {
    pub entries: usize,
    pub branches: usize,
    pub library_fingerprint: u32,
}

fn read_cache_file(path: &Path) -> Result<CacheFile, CacheFileError> {
    let (_, file) = framed::load_versions(path, MAGIC, &VERSIONS, KIND)?;
    Ok(file)
}

impl CachedService {
    /// Writes the cache (entries and branches) atomically with a version and checksum.
    pub fn save(&self, path: &Path) -> Result<(), CacheFileError> {
        let store = self.store.read().expect("cache lock");
        let file = CacheFile {
            library_fingerprint: self.library_fingerprints.current(),
            entries: store
                .order
                .iter()
                .map(|&i| store.entry(i).clone())
                .collect(),
            branches: store
                .branches
                .iter()
                .map(|(k, v)| (*k, v.clone()))
                .collect(),
        };
        framed::save(path, MAGIC, *VERSIONS.last().expect("a version"), &file)?;
        Ok(())
    }

    /// Reads and checks a saved cache without a library: its size and fingerprint.
    pub fn inspect(path: &Path) -> Result<CacheInfo, CacheFileError> {
        let file = read_cache_file(path)?;
        Ok(CacheInfo {
            entries: file.entries.len(),
            branches: file.branches.len(),
            library_fingerprint: file.library_fingerprint,
        })
    }

    /// Loads a saved cache. A corrupt or foreign file is an error; a cache made for another
    /// library is refused too (its entries would be wrong for these cells).
    pub fn load(&self, path: &Path) -> Result<usize, CacheFileError> {
        let file = read_cache_file(path)?;
        if !self.library_fingerprints.names(file.library_fingerprint) {
            return Err(CacheFileError::Stale {
                path: path.display().to_string(),
            });
        }
        // Check everything before storing anything: a bad file leaves the cache as it was.
        if let Some(e) = file
            .entries
            .iter()
            .find(|e| e.branch.0 >= self.library_cells.len() || e.c.len() != 36)
        {
            return Err(CacheFileError::Bad {
                path: path.display().to_string(),
                message: format!(
                    "entry for library cell {} with a {}-value tangent, but the library has {} cells and tangents have 36 values",
                    e.branch.0,
                    e.c.len(),
                    self.library_cells.len()
                ),
            });
        }
        let mut store = self.store.write().expect("cache lock");
        let n = file.entries.len();
        for e in file.entries {
            store.insert(e, self.settings.capacity);
        }
        store.branches.extend(file.branches);
        Ok(n)
    }

    /// The store as it is, for a run checkpoint.
    pub fn checkpoint(&self) -> CacheCheckpoint {
        let store = self.store.read().expect("cache lock");
        let mut branches: Vec<(BranchKey, BranchInfo)> = store
            .branches
            .iter()
            .map(|(k, v)| (*k, v.clone()))
            .collect();
        branches.sort_by_key(|(k, _)| *k);
        CacheCheckpoint {
            library_fingerprint: self.library_fingerprints.current(),
            entries: store.entries.clone(),
            free: store.free.clone(),
            order: store.order.iter().copied().collect(),
            branches,
            stats: store.stats.clone(),
            samples: store.samples.clone(),
        }
    }

    /// Puts a checkpoint's store in place; a refused state leaves the cache as it was.
    pub fn restore(&self, state: &CacheCheckpoint) -> Result<(), RestoreError> {
        if !self.library_fingerprints.names(state.library_fingerprint) {
            return Err(RestoreError::ForeignLibrary);
        }
        let mut trees: HashMap<BranchKey, KdTree<f64, 6>> = HashMap::new();
        for &slot in &state.order {
            let e = state
                .entries
                .get(slot)
                .and_then(Option::as_ref)
                .ok_or(RestoreError::EmptySlot { slot })?;
            if e.branch.0 >= self.library_cells.len() {
                return Err(RestoreError::MissingCell { cell: e.branch.0 });
            }
            trees
                .entry(e.branch)
                .or_insert_with(super::store::new_tree)
                .add(&e.e, slot as u64);
        }
        let mut store = self.store.write().expect("cache lock");
        *store = Store {
            entries: state.entries.clone(),
            free: state.free.clone(),
            order: state.order.iter().copied().collect(),
            trees,
            branches: state.branches.iter().cloned().collect(),
            stats: state.stats.clone(),
            samples: state.samples.clone(),
        };
        Ok(())
    }
}

/// Library cells' branches as they move from one rank's cache to another's: their entries in
/// the store's order and their branches' records.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CacheCells {
    entries: Vec<Entry>,
    branches: Vec<(BranchKey, BranchInfo)>,
}

impl CacheCells {
    /// The number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether there are no entries and no branches.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty() && self.branches.is_empty()
    }
}

impl CachedService {
    /// Takes the branches of library cells `cells` out of the store (for another rank).
    /// Counters stay: they count what this store did.
    pub fn take_cells(&self, cells: &[usize]) -> CacheCells {
        let mut guard = self.store.write().expect("cache lock");
        let Store {
            entries,
            free,
            order,
            trees,
            branches,
            ..
        } = &mut *guard;
        let moving = |k: &BranchKey| cells.contains(&k.0);
        let taken: Vec<Entry> = order
            .iter()
            .filter_map(|&slot| entries[slot].as_ref())
            .filter(|e| moving(&e.branch))
            .cloned()
            .collect();
        let mut records: Vec<(BranchKey, BranchInfo)> = branches
            .iter()
            .filter(|(k, _)| moving(k))
            .map(|(k, v)| (*k, v.clone()))
            .collect();
        records.sort_by_key(|(k, _)| *k);
        trees.retain(|k, _| !moving(k));
        branches.retain(|k, _| !moving(k));
        for (slot, e) in entries.iter_mut().enumerate() {
            if e.as_ref().is_some_and(|e| moving(&e.branch)) {
                *e = None;
                free.push(slot);
            }
        }
        order.retain(|&slot| entries[slot].is_some());
        CacheCells {
            entries: taken,
            branches: records,
        }
    }

    /// Puts branches another rank took ([`CachedService::take_cells`]) into the store, the
    /// entries in the order they were stored there: the kd-trees answer as before.
    pub fn put_cells(&self, cells: CacheCells) {
        let mut store = self.store.write().expect("cache lock");
        for e in cells.entries {
            store.insert(e, self.settings.capacity);
        }
        store.branches.extend(cells.branches);
    }
}
