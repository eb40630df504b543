//! What a run holds in memory, by kind: sampled after every step of the process, the
//! sample of the largest resident memory and each kind's largest kept for summary.json.

use serde::{Deserialize, Serialize};

const MIB: f64 = (1u64 << 20) as f64;

/// One sample (MiB): the process's resident memory and what the run's parts say they hold.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct MemoryKinds {
    /// The process's resident memory (`/proc/self/statm`; 0 where unknown).
    pub resident_mib: f64,
    /// The `newton` Hessian factors the points keep.
    pub factors_mib: f64,
    /// The neighbour lists the points keep.
    pub lists_mib: f64,
    /// The cache's store: entries, kd-trees, branches and error samples.
    pub cache_mib: f64,
    /// The points' own states: positions now and one relaxation back, modes, tangents.
    pub points_mib: f64,
    /// Resident memory less the kinds above: the mesh and the step's buffers, the library,
    /// the threads' stacks and workspaces, and what the allocator holds free.
    pub rest_mib: f64,
    /// Of the rest, what the allocator holds free in its heaps (glibc's `mallinfo2`; free
    /// chunks may be partly unmapped already; 0 where unknown).
    #[serde(default)]
    pub allocator_free_mib: f64,
}

impl MemoryKinds {
    /// A sample from byte counts; `resident` in bytes (None where the system does not say).
    pub fn from_bytes(
        resident: Option<f64>,
        factors: usize,
        lists: usize,
        cache: usize,
        points: usize,
    ) -> Self {
        let mib = |b: usize| b as f64 / MIB;
        let counted = mib(factors) + mib(lists) + mib(cache) + mib(points);
        let resident_mib = resident.map_or(0.0, |r| r / MIB);
        Self {
            resident_mib,
            factors_mib: mib(factors),
            lists_mib: mib(lists),
            cache_mib: mib(cache),
            points_mib: mib(points),
            rest_mib: if resident.is_some() {
                resident_mib - counted
            } else {
                0.0
            },
            allocator_free_mib: allocator_free_bytes().map_or(0.0, |b| b / MIB),
        }
    }

    fn max(&self, o: &Self) -> Self {
        Self {
            resident_mib: self.resident_mib.max(o.resident_mib),
            factors_mib: self.factors_mib.max(o.factors_mib),
            lists_mib: self.lists_mib.max(o.lists_mib),
            cache_mib: self.cache_mib.max(o.cache_mib),
            points_mib: self.points_mib.max(o.points_mib),
            rest_mib: self.rest_mib.max(o.rest_mib),
            allocator_free_mib: self.allocator_free_mib.max(o.allocator_free_mib),
        }
    }
}

/// The samples of one process's run (summary.json's `memory`; per rank under MPI, the
/// largest of the ranks').
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct MemoryRecord {
    /// Samples taken: one after each step.
    pub samples: u64,
    /// The step of the sample with the largest resident memory, and that sample.
    pub largest_at_step: usize,
    pub largest: MemoryKinds,
    /// Each kind's largest over the samples (not all at one step).
    pub most: MemoryKinds,
}

impl MemoryRecord {
    /// Adds the sample taken after `step`.
    pub fn add(&mut self, step: usize, kinds: MemoryKinds) {
        if self.samples == 0 || kinds.resident_mib > self.largest.resident_mib {
            self.largest = kinds;
            self.largest_at_step = step;
        }
        self.most = if self.samples == 0 {
            kinds
        } else {
            self.most.max(&kinds)
        };
        self.samples += 1;
    }

    /// The record as numbers, to gather over ranks ([`MemoryRecord::from_numbers`]).
    pub fn to_numbers(&self) -> Vec<f64> {
        let mut v = vec![self.samples as f64, self.largest_at_step as f64];
        for k in [&self.largest, &self.most] {
            v.extend([
                k.resident_mib,
                k.factors_mib,
                k.lists_mib,
                k.cache_mib,
                k.points_mib,
                k.rest_mib,
                k.allocator_free_mib,
            ]);
        }
        v
    }

    /// The record [`MemoryRecord::to_numbers`] gave (None: not 16 numbers).
    pub fn from_numbers(v: &[f64]) -> Option<Self> {
        if v.len() != 16 {
            return None;
        }
        let kinds = |k: &[f64]| MemoryKinds {
            resident_mib: k[0],
            factors_mib: k[1],
            lists_mib: k[2],
            cache_mib: k[3],
            points_mib: k[4],
            rest_mib: k[5],
            allocator_free_mib: k[6],
        };
        Some(Self {
            samples: v[0] as u64,
            largest_at_step: v[1] as usize,
            largest: kinds(&v[2..9]),
            most: kinds(&v[9..16]),
        })
    }

    /// The record of the rank whose largest sample is largest (the first such rank).
    pub fn largest_of(records: &[Self]) -> Self {
        records.iter().fold(Self::default(), |best, r| {
            if r.samples > 0
                && (best.samples == 0 || r.largest.resident_mib > best.largest.resident_mib)
            {
                *r
            } else {
                best
            }
        })
    }
}

/// The process's resident memory now (bytes), from `/proc/self/statm`; None where the system
/// has no such file.
pub fn resident_bytes() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: f64 = text.split_whitespace().nth(1)?.parse().ok()?;
    // SAFETY: sysconf reads a system constant and has no preconditions.
    let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    (page > 0).then_some(pages * page as f64)
}

/// Blocks of 128 kB and more (the kept `newton` factors, 1.1 MB for 250 atoms) taken from
/// the system one by one and given back when freed. glibc starts with that threshold but
/// raises it to the largest block freed, so that after the first factor is dropped the
/// factors live in its heaps, where the holes left by the budget's drops are not given back
/// and resident memory grows past the budget (summary.json's `allocator_free_mib` shows them;
/// docs/scenes.md, "Memory", gives the measured figures). A threshold set in the environment
/// (`MALLOC_MMAP_THRESHOLD_`) is left as it is; other C libraries are left alone.
pub fn return_large_blocks() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    if std::env::var_os("MALLOC_MMAP_THRESHOLD_").is_none() {
        // SAFETY: mallopt sets an allocator parameter; it may be called at any time.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
        }
    }
}

/// The bytes glibc's allocator holds free in its heaps (`mallinfo2`'s `fordblks`); None
/// with another allocator or C library.
pub fn allocator_free_bytes() -> Option<f64> {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallinfo2 only reads the allocator's statistics.
        let info = unsafe { libc::mallinfo2() };
        Some(info.fordblks as f64)
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rest is what the counted kinds leave of the resident memory; the largest sample
    /// is kept with its step, and each kind's largest on its own.
    #[test]
    fn the_record_keeps_the_largest_sample_and_each_kinds_largest() {
        let m = 1 << 20;
        let a = MemoryKinds::from_bytes(Some(10.0 * m as f64), 4 * m, m, 2 * m, m);
        assert_eq!(a.rest_mib, 2.0);
        let b = MemoryKinds::from_bytes(Some(12.0 * m as f64), 2 * m, m, 5 * m, m);
        let mut r = MemoryRecord::default();
        r.add(3, a);
        r.add(4, b);
        r.add(5, a);
        assert_eq!((r.samples, r.largest_at_step), (3, 4));
        assert_eq!(r.largest, b);
        assert_eq!((r.most.factors_mib, r.most.cache_mib), (4.0, 5.0));
        assert_eq!(MemoryRecord::largest_of(&[r, MemoryRecord::default()]), r);
        assert_eq!(MemoryRecord::from_numbers(&r.to_numbers()), Some(r));
        let unknown = MemoryKinds::from_bytes(None, m, 0, 0, 0);
        assert_eq!((unknown.resident_mib, unknown.rest_mib), (0.0, 0.0));
    }

    /// The process's resident memory is read on Linux: it covers 64 MiB just touched.
    #[cfg(target_os = "linux")]
    #[test]
    fn resident_memory_is_read() {
        let v = std::hint::black_box(vec![1u8; 64 << 20]);
        let now = resident_bytes().expect("Linux has /proc/self/statm");
        assert!(now >= v.len() as f64, "{now}");
        assert_eq!(v[v.len() - 1], 1);
    }
}
