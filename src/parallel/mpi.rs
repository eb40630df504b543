//! The ranks of MPI's world (the `mpi` feature): a program started by `mpirun -np N` or
//! `srun` runs as N ranks; started alone, it is one rank.
//!
//! Only the main thread calls MPI (the threads of a rank's rayon pool relax points and
//! never communicate), so MPI is initialised at the `Funneled` level.

use mpi::Threading;
use mpi::datatype::{Partition, PartitionMut};
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;

use super::Ranks;

/// MPI, initialised: keep it alive until the program ends; dropping it finalises MPI.
pub struct Universe {
    _universe: mpi::environment::Universe,
}

/// The world communicator as [`Ranks`].
pub struct MpiRanks {
    world: SimpleCommunicator,
    rank: usize,
    size: usize,
}

// SAFETY: MPI is initialised at the Funneled level and only the main thread makes MPI calls
// (the run loop's collectives); the rayon workers never touch the communicator.
unsafe impl Send for MpiRanks {}
// SAFETY: as for Send: the communicator is only used from the main thread.
unsafe impl Sync for MpiRanks {}

/// Initialises MPI and makes its world the process's [`super::world`]. None when MPI was
/// already initialised.
pub fn initialise() -> Option<Universe> {
    let (universe, _) = mpi::initialize_with_threading(Threading::Funneled)?;
    let world = universe.world();
    let ranks = MpiRanks {
        rank: world.rank() as usize,
        size: world.size() as usize,
        world,
    };
    super::set_world(Box::new(ranks));
    Some(Universe {
        _universe: universe,
    })
}

fn counts_and_displacements(counts: &[usize]) -> (Vec<i32>, Vec<i32>) {
    let counts: Vec<i32> = counts
        .iter()
        .map(|&c| i32::try_from(c).expect("a message under 2^31 elements"))
        .collect();
    let displs = counts
        .iter()
        .scan(0i32, |acc, &c| {
            let d = *acc;
            *acc += c;
            Some(d)
        })
        .collect();
    (counts, displs)
}

fn split<T: Clone>(all: &[T], counts: &[i32]) -> Vec<Vec<T>> {
    let mut at = 0usize;
    counts
        .iter()
        .map(|&c| {
            let part = all[at..at + c as usize].to_vec();
            at += c as usize;
            part
        })
        .collect()
}

impl Ranks for MpiRanks {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.size
    }

    fn all_gather(&self, local: &[f64]) -> Vec<Vec<f64>> {
        let mut counts = vec![0u64; self.size];
        self.world
            .all_gather_into(&(local.len() as u64), &mut counts[..]);
        let counts: Vec<usize> = counts.iter().map(|&c| c as usize).collect();
        let (counts, displs) = counts_and_displacements(&counts);
        let mut all = vec![0.0f64; counts.iter().map(|&c| c as usize).sum()];
        {
            let mut partition = PartitionMut::new(&mut all[..], &counts[..], &displs[..]);
            self.world.all_gather_varcount_into(local, &mut partition);
        }
        split(&all, &counts)
    }

    fn sum(&self, local: &[u64]) -> Vec<u64> {
        let mut out = vec![0u64; local.len()];
        self.world
            .all_reduce_into(local, &mut out[..], mpi::collective::SystemOperation::sum());
        out
    }

    fn gather_bytes(&self, local: &[u8]) -> Option<Vec<Vec<u8>>> {
        let root = self.world.process_at_rank(0);
        let n = local.len() as u64;
        if self.rank == 0 {
            let mut counts = vec![0u64; self.size];
            root.gather_into_root(&n, &mut counts[..]);
            let counts: Vec<usize> = counts.iter().map(|&c| c as usize).collect();
            let (counts, displs) = counts_and_displacements(&counts);
            let mut all = vec![0u8; counts.iter().map(|&c| c as usize).sum()];
            {
                let mut partition = PartitionMut::new(&mut all[..], &counts[..], &displs[..]);
                root.gather_varcount_into_root(local, &mut partition);
            }
            Some(split(&all, &counts))
        } else {
            root.gather_into(&n);
            root.gather_varcount_into(local);
            None
        }
    }

    fn exchange_bytes(&self, outgoing: &[Vec<u8>]) -> Vec<Vec<u8>> {
        assert_eq!(outgoing.len(), self.size, "one message per rank");
        let sizes: Vec<u64> = outgoing.iter().map(|m| m.len() as u64).collect();
        let mut incoming = vec![0u64; self.size];
        self.world.all_to_all_into(&sizes[..], &mut incoming[..]);
        let out_counts: Vec<usize> = outgoing.iter().map(Vec::len).collect();
        let in_counts: Vec<usize> = incoming.iter().map(|&c| c as usize).collect();
        let (send_counts, send_displs) = counts_and_displacements(&out_counts);
        let (recv_counts, recv_displs) = counts_and_displacements(&in_counts);
        let send: Vec<u8> = outgoing.concat();
        let mut all = vec![0u8; in_counts.iter().sum()];
        {
            let send = Partition::new(&send[..], &send_counts[..], &send_displs[..]);
            let mut recv = PartitionMut::new(&mut all[..], &recv_counts[..], &recv_displs[..]);
            self.world.all_to_all_varcount_into(&send, &mut recv);
        }
        split(&all, &recv_counts)
    }

    fn broadcast_bytes(&self, from: usize, bytes: &[u8]) -> Vec<u8> {
        let root = self.world.process_at_rank(from as i32);
        let mut n = bytes.len() as u64;
        root.broadcast_into(&mut n);
        let mut buf = if self.rank == from {
            bytes.to_vec()
        } else {
            vec![0u8; n as usize]
        };
        root.broadcast_into(&mut buf[..]);
        buf
    }

    fn barrier(&self) {
        self.world.barrier();
    }
}
