//! The near field's pairs of leaves evaluated once for both directions, as
//! the direct sum evaluates its pairs ([`crate::operator::mutual`]): the
//! far-form blocks of a pair are those of the reversed pair with the
//! couplings' sign changed, so one evaluation of a pair's geometry serves
//! `U_i` from `F_j` and `U_j` from `F_i`.
//!
//! A pair of distinct leaves is summed both ways when each is in the
//! other's near list (the interaction lists need not be symmetric: the
//! traversal may reach the two orders by different splits). The pairs run
//! in rounds in which no leaf appears twice, drawn once per tree by a
//! greedy edge colouring, so that a round's tiles write disjoint sums and
//! run in parallel, and every sphere's sum is added in the same order
//! whatever the number of threads. A leaf with itself, and a leaf in the
//! near list of one that is not in its own, are summed one way by each
//! target as before ([`NearSchedule::one_way`]).

use super::octree::Lists;
use rayon::prelude::*;

/// Which near pairs of leaves a product sums both ways, in what rounds,
/// and which each leaf sums one way. Leaves are indices into the tree's
/// list of leaves, cells node indices.
pub(super) struct NearSchedule {
    rounds: Vec<Vec<(u32, u32)>>,
    one_way_ranges: Vec<(u32, u32)>,
    one_way: Vec<u32>,
}

impl NearSchedule {
    /// The schedule of the near lists of `lists` for the leaves `leaves`
    /// (node indices) of a tree of `nodes` cells.
    pub(super) fn new(lists: &Lists, leaves: &[usize], nodes: usize) -> Self {
        let near = |k: usize| {
            let (s, e) = lists.near_ranges[k];
            &lists.near[s as usize..e as usize]
        };
        let mut leaf_of = vec![u32::MAX; nodes];
        for (l, &k) in leaves.iter().enumerate() {
            leaf_of[k] = l as u32;
        }
        let sorted: Vec<Vec<u32>> = leaves
            .par_iter()
            .map(|&k| {
                let mut list = near(k).to_vec();
                list.sort_unstable();
                list
            })
            .collect();
        // Leaf b of leaf a's list is summed both ways when it is another
        // leaf whose own list holds a.
        let mutual = |a: usize, b: u32| {
            let lb = leaf_of[b as usize];
            lb != u32::MAX
                && lb as usize != a
                && sorted[lb as usize]
                    .binary_search(&(leaves[a] as u32))
                    .is_ok()
        };
        let mut rounds: Vec<Vec<(u32, u32)>> = Vec::new();
        let mut busy = Busy::new(leaves.len());
        let mut one_way_ranges = Vec::with_capacity(leaves.len());
        let mut one_way = Vec::new();
        for (a, &k) in leaves.iter().enumerate() {
            let start = one_way.len() as u32;
            for &b in near(k) {
                if !mutual(a, b) {
                    one_way.push(b);
                    continue;
                }
                let lb = leaf_of[b as usize] as usize;
                if lb < a {
                    continue;
                }
                let r = busy.first_free(a, lb);
                busy.take(a, lb, r);
                if r == rounds.len() {
                    rounds.push(Vec::new());
                }
                rounds[r].push((a as u32, lb as u32));
            }
            one_way_ranges.push((start, one_way.len() as u32));
        }
        Self {
            rounds,
            one_way_ranges,
            one_way,
        }
    }

    /// The rounds of pairs `(a, b)` of distinct leaves, each in the other's
    /// near list, no leaf twice in a round.
    pub(super) fn rounds(&self) -> &[Vec<(u32, u32)>] {
        &self.rounds
    }

    /// The near cells that the targets of leaf `l` sum one way: the leaf
    /// itself, and any near leaf whose list lacks `l`.
    pub(super) fn one_way(&self, l: usize) -> &[u32] {
        let (s, e) = self.one_way_ranges[l];
        &self.one_way[s as usize..e as usize]
    }
}

/// The rounds each leaf already takes part in, a bit per round.
struct Busy {
    words: Vec<Vec<u64>>,
}

impl Busy {
    fn new(leaves: usize) -> Self {
        Self {
            words: vec![Vec::new(); leaves],
        }
    }

    /// The first round in which neither `a` nor `b` takes part.
    fn first_free(&self, a: usize, b: usize) -> usize {
        let (wa, wb) = (&self.words[a], &self.words[b]);
        let word = |w: &[u64], k: usize| w.get(k).copied().unwrap_or(0);
        (0..)
            .find_map(|k| {
                let free = !(word(wa, k) | word(wb, k));
                (free != 0).then(|| 64 * k + free.trailing_zeros() as usize)
            })
            .expect("an empty word past both leaves' rounds")
    }

    /// Marks round `r` taken by `a` and `b`.
    fn take(&mut self, a: usize, b: usize, r: usize) {
        for l in [a, b] {
            let w = &mut self.words[l];
            if w.len() <= r / 64 {
                w.resize(r / 64 + 1, 0);
            }
            w[r / 64] |= 1 << (r % 64);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Lists of four leaves (nodes 1–4 of 5): each pair of distinct leaves
    /// in both lists once in some round, no leaf twice in a round, the rest
    /// one way — the leaf itself and the one-sided pair 4 → 1.
    #[test]
    fn every_near_pair_is_summed_once() {
        let near_of: [&[u32]; 5] = [&[], &[1, 2, 3], &[1, 2, 3, 4], &[3, 1, 2, 4], &[4, 2, 3, 1]];
        let mut lists = Lists {
            far_ranges: vec![(0, 0); 5],
            far: Vec::new(),
            near_ranges: Vec::new(),
            near: Vec::new(),
        };
        for l in near_of {
            let s = lists.near.len() as u32;
            lists.near.extend_from_slice(l);
            lists.near_ranges.push((s, lists.near.len() as u32));
        }
        let leaves = [1, 2, 3, 4];
        let schedule = NearSchedule::new(&lists, &leaves, 5);
        let mut both = Vec::new();
        for round in schedule.rounds() {
            let mut seen = Vec::new();
            for &(a, b) in round {
                assert!(!seen.contains(&a) && !seen.contains(&b), "{round:?}");
                seen.extend([a, b]);
                both.push((leaves[a as usize], leaves[b as usize]));
            }
        }
        both.sort_unstable();
        assert_eq!(both, [(1, 2), (1, 3), (2, 3), (2, 4), (3, 4)]);
        let one_way: Vec<&[u32]> = (0..4).map(|l| schedule.one_way(l)).collect();
        assert_eq!(one_way, [&[1][..], &[2], &[3], &[4, 1]]);
    }
}
