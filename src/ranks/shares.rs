//! How a product's work units (targets of the direct sum, leaves of the
//! tree) are divided among the ranks: contiguous runs of units of equal
//! estimated work, the estimate corrected after every product by the
//! seconds each rank measured.

use std::ops::Range;

/// Units from measured work: after a product, the units of each rank have
/// their weights scaled so that they sum to the seconds that rank took;
/// the runs are then cut anew at equal cumulative weight. Every rank holds
/// the same weights (the seconds are gathered), so every rank cuts alike.
#[derive(Clone, Debug)]
pub(crate) struct Shares {
    /// Estimated work of every unit.
    weights: Vec<f64>,
    /// `bounds[r]..bounds[r + 1]`: rank `r`'s units.
    bounds: Vec<usize>,
}

impl Shares {
    /// `ranks` runs of `weights` (one per unit, each > 0) of equal total.
    pub(crate) fn new(weights: Vec<f64>, ranks: usize) -> Self {
        let mut shares = Self {
            weights,
            bounds: Vec::new(),
        };
        shares.cut(ranks);
        shares
    }

    /// Rank `r`'s units.
    pub(crate) fn range(&self, r: usize) -> Range<usize> {
        self.bounds[r]..self.bounds[r + 1]
    }

    /// The number of ranks.
    pub(crate) fn ranks(&self) -> usize {
        self.bounds.len() - 1
    }

    /// Corrects the weights by each rank's measured `seconds` and cuts
    /// the runs anew. A rank with no units, or no time measured, keeps its
    /// weights.
    pub(crate) fn rebalance(&mut self, seconds: &[f64]) {
        let ranks = self.ranks();
        assert_eq!(seconds.len(), ranks, "one time per rank");
        for (r, &s) in seconds.iter().enumerate() {
            let range = self.range(r);
            let estimate: f64 = self.weights[range.clone()].iter().sum();
            if estimate > 0.0 && s > 0.0 && s.is_finite() {
                let scale = s / estimate;
                self.weights[range].iter_mut().for_each(|w| *w *= scale);
            }
        }
        self.cut(ranks);
    }

    /// Cuts the units into `ranks` contiguous runs, each ending where the
    /// cumulative weight first reaches its fraction of the total.
    fn cut(&mut self, ranks: usize) {
        let total: f64 = self.weights.iter().sum();
        self.bounds = vec![0; ranks + 1];
        let mut sum = 0.0;
        let mut r = 1;
        for (k, w) in self.weights.iter().enumerate() {
            sum += w;
            while r < ranks && sum >= total * r as f64 / ranks as f64 {
                self.bounds[r] = k + 1;
                r += 1;
            }
        }
        for b in &mut self.bounds[r..] {
            *b = self.weights.len();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lengths(s: &Shares) -> Vec<usize> {
        (0..s.ranks()).map(|r| s.range(r).len()).collect()
    }

    #[test]
    fn equal_weights_cut_into_equal_runs() {
        let s = Shares::new(vec![1.0; 12], 3);
        assert_eq!(lengths(&s), [4, 4, 4]);
        let s = Shares::new(vec![1.0; 2], 3);
        assert_eq!(lengths(&s).iter().sum::<usize>(), 2);
        assert_eq!(s.range(2).end, 2);
    }

    #[test]
    fn runs_cover_every_unit_once() {
        let weights: Vec<f64> = (0..101).map(|k| 1.0 + (k % 7) as f64).collect();
        for ranks in 1..6 {
            let s = Shares::new(weights.clone(), ranks);
            assert_eq!(s.range(0).start, 0);
            assert_eq!(s.range(ranks - 1).end, 101);
            for r in 1..ranks {
                assert_eq!(s.range(r - 1).end, s.range(r).start);
            }
        }
    }

    #[test]
    fn measured_times_move_the_cut_towards_equal_work() {
        // Units of the first half truly cost 3, the rest 1; estimated
        // alike. The first rank's 8 units take 24 s, the second's 8 s.
        let mut s = Shares::new(vec![1.0; 16], 2);
        assert_eq!(lengths(&s), [8, 8]);
        s.rebalance(&[24.0, 8.0]);
        // The true work 3·8 + 8 = 32 halves at 16: after 5⅓ units.
        assert_eq!(lengths(&s), [6, 10]);
        s.rebalance(&[18.0, 14.0]);
        assert_eq!(lengths(&s), [6, 10]);
    }
}
