//! Ranks: the processes of a run and the few collective operations the run loop needs
//! (docs/scaling.md).
//!
//! A run's macro problem (mesh, grips, loading) is small and is held whole by every rank,
//! which steps it identically; the quadrature points, where the work is, are split between
//! the ranks ([`Partition`]). Each step the ranks exchange their points' stresses
//! ([`Ranks::all_gather`]) and every rank assembles the same forces from them in mesh order,
//! so a run is the same, bit for bit, on any number of ranks.
//!
//! One process is [`Single`]; with the `mpi` feature, a program started by `mpirun` or
//! `srun` is the ranks of MPI's world (parallel/mpi.rs). [`world`] is the ranks of this
//! process, set once at start-up by [`set_world`].

#[cfg(feature = "mpi")]
pub mod mpi;
mod partition;

use std::sync::OnceLock;

pub use partition::{Partition, PartitionError};

/// The collective operations of a run's ranks. Every rank calls each of them in the same
/// order; a rank that stopped calling would leave the others waiting, so failures are
/// first agreed on ([`Ranks::agree`]) and then acted on by all.
pub trait Ranks: Send + Sync {
    /// This process's rank, from 0.
    fn rank(&self) -> usize;

    /// How many ranks there are.
    fn size(&self) -> usize;

    /// Every rank's `local`, in rank order, on every rank.
    fn all_gather(&self, local: &[f64]) -> Vec<Vec<f64>>;

    /// The sum over the ranks of each element of `local`, on every rank.
    fn sum(&self, local: &[u64]) -> Vec<u64>;

    /// Every rank's bytes, in rank order, on rank 0 (None on the others).
    fn gather_bytes(&self, local: &[u8]) -> Option<Vec<Vec<u8>>>;

    /// Sends `outgoing[d]` to each rank d (one entry per rank; this rank's own is kept) and
    /// returns what each rank sent to this one, in rank order.
    fn exchange_bytes(&self, outgoing: &[Vec<u8>]) -> Vec<Vec<u8>>;

    /// `bytes` of rank `from` on every rank (the other ranks' arguments are ignored).
    fn broadcast_bytes(&self, from: usize, bytes: &[u8]) -> Vec<u8>;

    /// Waits until every rank has come here.
    fn barrier(&self);

    /// Whether this is rank 0, the rank that writes the outputs and reports progress.
    fn is_root(&self) -> bool {
        self.rank() == 0
    }

    /// Agrees on whether every rank succeeded (`failure` is this rank's message if it did
    /// not): None on every rank if all did, else on every rank the lowest failing rank and
    /// its message.
    fn agree(&self, failure: Option<String>) -> Option<(usize, String)> {
        let failed: Vec<u64> = (0..self.size())
            .map(|r| u64::from(r == self.rank() && failure.is_some()))
            .collect();
        let first = self.sum(&failed).iter().position(|&f| f > 0)?;
        let message = match &failure {
            Some(m) if first == self.rank() => m.clone(),
            _ => String::new(),
        };
        let bytes = self.broadcast_bytes(first, message.as_bytes());
        Some((first, String::from_utf8_lossy(&bytes).into_owned()))
    }
}

/// One process on its own.
#[derive(Debug, Clone, Copy, Default)]
pub struct Single;

impl Ranks for Single {
    fn rank(&self) -> usize {
        0
    }

    fn size(&self) -> usize {
        1
    }

    fn all_gather(&self, local: &[f64]) -> Vec<Vec<f64>> {
        vec![local.to_vec()]
    }

    fn sum(&self, local: &[u64]) -> Vec<u64> {
        local.to_vec()
    }

    fn gather_bytes(&self, local: &[u8]) -> Option<Vec<Vec<u8>>> {
        Some(vec![local.to_vec()])
    }

    fn exchange_bytes(&self, outgoing: &[Vec<u8>]) -> Vec<Vec<u8>> {
        outgoing.to_vec()
    }

    fn broadcast_bytes(&self, _from: usize, bytes: &[u8]) -> Vec<u8> {
        bytes.to_vec()
    }

    fn barrier(&self) {}
}

/// How many of this run's ranks share this node, as the launcher says
/// (`OMPI_COMM_WORLD_LOCAL_SIZE`, `SLURM_NTASKS_PER_NODE` or `MPI_LOCALNRANKS`; 1 when
/// it does not, or when there is one rank).
pub fn ranks_on_node() -> usize {
    if world().size() == 1 {
        return 1;
    }
    [
        "OMPI_COMM_WORLD_LOCAL_SIZE",
        "SLURM_NTASKS_PER_NODE",
        "MPI_LOCALNRANKS",
    ]
    .iter()
    .find_map(|v| std::env::var(v).ok()?.trim().parse::<usize>().ok())
    .filter(|&n| n >= 1)
    .unwrap_or(1)
}

/// The cores of this node shared out between its ranks (None for a single rank: all of
/// them, as rayon takes by default).
pub fn cores_per_local_rank() -> Option<usize> {
    let on_node = ranks_on_node();
    (world().size() > 1).then(|| {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        (cores / on_node).max(1)
    })
}

static WORLD: OnceLock<Box<dyn Ranks>> = OnceLock::new();

/// The ranks of this process: those [`set_world`] set, else [`Single`].
pub fn world() -> &'static dyn Ranks {
    WORLD.get_or_init(|| Box::new(Single)).as_ref()
}

/// Sets the ranks [`world`] returns; only the first call (before any [`world`]) counts.
/// Returns whether it did.
pub fn set_world(ranks: Box<dyn Ranks>) -> bool {
    WORLD.set(ranks).is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_single_rank_agrees_with_itself() {
        let one = Single;
        assert_eq!(one.agree(None), None);
        assert_eq!(one.agree(Some("bad".into())), Some((0, "bad".into())));
        assert_eq!(one.all_gather(&[1.0, 2.0]), vec![vec![1.0, 2.0]]);
        assert_eq!(one.sum(&[3, 4]), vec![3, 4]);
    }
}
