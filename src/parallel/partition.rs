//! Which rank owns which quadrature point.
//!
//! Points are dealt out in groups that must stay together: with the cache, a library cell's
//! points share its virgin branch, so a cell's points go to one rank (else a rank would not
//! see the entries another rank's points stored, and the run would depend on the number of
//! ranks); without it, each point is a group of its own. Groups are dealt heaviest first to
//! the least loaded rank (ties: the lower group key, the lower rank), so every rank computes
//! the same partition from the same inputs.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The owner of every point, and each rank's points in mesh order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Partition {
    /// `owner[point]`: the rank that owns the point.
    pub owner: Vec<usize>,
    /// `owned[rank]`: its points, ascending.
    pub owned: Vec<Vec<usize>>,
}

/// A partition that cannot be made.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PartitionError {
    #[error(
        "{ranks} ranks for {groups} {what}: every rank needs at least one; run on at most {groups} ranks{hint}"
    )]
    TooManyRanks {
        ranks: usize,
        groups: usize,
        what: &'static str,
        hint: &'static str,
    },
}

impl Partition {
    /// Deals the points out to `ranks` ranks: `group[point]` names the group the point must
    /// stay in, `weight[point]` its expected cost (e.g. its measured relaxation time).
    /// `by_cell` says the groups are library cells (for the error's wording).
    pub fn new(
        group: &[usize],
        weight: &[f64],
        ranks: usize,
        by_cell: bool,
    ) -> Result<Self, PartitionError> {
        assert_eq!(group.len(), weight.len(), "one weight per point");
        assert!(ranks >= 1, "at least one rank");
        let mut groups: std::collections::BTreeMap<usize, (f64, Vec<usize>)> = Default::default();
        for (p, (&g, &w)) in group.iter().zip(weight).enumerate() {
            let e = groups.entry(g).or_default();
            e.0 += w.max(0.0);
            e.1.push(p);
        }
        if groups.len() < ranks {
            let (what, hint) = if by_cell {
                (
                    "library cells in use",
                    " (with the cache a cell's points stay on one rank; a library with more cells, or cache.enabled = false, allows more)",
                )
            } else {
                ("quadrature points", "")
            };
            return Err(PartitionError::TooManyRanks {
                ranks,
                groups: groups.len(),
                what,
                hint,
            });
        }
        let mut order: Vec<(usize, f64, Vec<usize>)> =
            groups.into_iter().map(|(k, (w, p))| (k, w, p)).collect();
        order.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        let mut load = vec![0.0f64; ranks];
        let mut owner = vec![0usize; group.len()];
        for (_, w, points) in order {
            let rank = (0..ranks)
                .min_by(|&a, &b| load[a].total_cmp(&load[b]).then(a.cmp(&b)))
                .expect("at least one rank");
            load[rank] += w;
            for p in points {
                owner[p] = rank;
            }
        }
        Ok(Self::from_owner(owner, ranks))
    }

    /// This partition with whole groups moved from the slowest rank to the least loaded one,
    /// one at a time, each time the group whose move lowers the larger of the two loads the
    /// most, while a move lowers it: few points move (a fresh deal would reshuffle most of
    /// them for the same balance). Deterministic: ties go to the lower group key.
    pub fn relieved(&self, group: &[usize], weight: &[f64]) -> Self {
        let ranks = self.ranks();
        let mut owner = self.owner.clone();
        let mut groups: std::collections::BTreeMap<usize, (f64, Vec<usize>)> = Default::default();
        for (p, (&g, &w)) in group.iter().zip(weight).enumerate() {
            let e = groups.entry(g).or_default();
            e.0 += w.max(0.0);
            e.1.push(p);
        }
        let mut load = vec![0.0f64; ranks];
        for (&r, w) in owner.iter().zip(weight) {
            load[r] += w.max(0.0);
        }
        for _ in 0..groups.len() {
            let by_load = |a: &usize, b: &usize| load[*a].total_cmp(&load[*b]).then(a.cmp(b));
            let hi = (0..ranks).max_by(by_load).expect("a rank");
            let lo = (0..ranks).min_by(by_load).expect("a rank");
            // the larger of the two loads after moving a group of weight w
            let after = |w: f64| (load[hi] - w).max(load[lo] + w);
            let best = groups
                .iter()
                .filter(|(_, (w, points))| owner[points[0]] == hi && after(*w) < load[hi])
                .min_by(|a, b| after(a.1.0).total_cmp(&after(b.1.0)).then(a.0.cmp(b.0)));
            let Some((_, (w, points))) = best else {
                break;
            };
            load[hi] -= w;
            load[lo] += w;
            for &p in points {
                owner[p] = lo;
            }
        }
        Self::from_owner(owner, ranks)
    }

    /// The partition of an owner list.
    pub fn from_owner(owner: Vec<usize>, ranks: usize) -> Self {
        let mut owned = vec![Vec::new(); ranks];
        for (p, &r) in owner.iter().enumerate() {
            owned[r].push(p);
        }
        Self { owner, owned }
    }

    /// The number of ranks.
    pub fn ranks(&self) -> usize {
        self.owned.len()
    }

    /// The number of points.
    pub fn points(&self) -> usize {
        self.owner.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_group_stays_on_one_rank_and_the_load_is_balanced() {
        // cells 0..4 with 4, 3, 2, 1 points
        let group = [0, 0, 0, 0, 1, 1, 1, 2, 2, 3];
        let p = Partition::new(&group, &[1.0; 10], 2, true).unwrap();
        for (i, &g) in group.iter().enumerate() {
            let first = group.iter().position(|&h| h == g).unwrap();
            assert_eq!(p.owner[i], p.owner[first], "cell {g} split");
        }
        let sizes: Vec<usize> = p.owned.iter().map(Vec::len).collect();
        assert_eq!(sizes, vec![5, 5]);
        assert!(p.owned.iter().all(|o| o.windows(2).all(|w| w[0] < w[1])));
    }

    #[test]
    fn one_rank_owns_everything_and_too_many_ranks_are_refused() {
        let p = Partition::new(&[0, 1, 2], &[1.0; 3], 1, false).unwrap();
        assert_eq!(p.owned, vec![vec![0, 1, 2]]);
        let e = Partition::new(&[5, 5, 7], &[1.0; 3], 3, true).unwrap_err();
        assert!(e.to_string().contains("3 ranks for 2 library cells"), "{e}");
    }

    #[test]
    fn relieving_moves_few_groups_to_balance() {
        // rank 0 holds groups of 3 and 1, rank 1 one of 1: moving the 1 balances at 3 / 2
        let p = Partition::from_owner(vec![0, 0, 1], 2);
        let r = p.relieved(&[0, 1, 2], &[3.0, 1.0, 1.0]);
        assert_eq!(r.owner, vec![0, 1, 1]);
        // balanced already: nothing moves
        let q = Partition::from_owner(vec![0, 1], 2);
        assert_eq!(q.relieved(&[0, 1], &[1.0, 1.0]).owner, vec![0, 1]);
    }

    #[test]
    fn weights_decide_the_deal() {
        // one heavy point balances three light ones
        let p = Partition::new(&[0, 1, 2, 3], &[3.0, 1.0, 1.0, 1.0], 2, false).unwrap();
        assert_eq!(p.owned, vec![vec![0], vec![1, 2, 3]]);
    }
}
