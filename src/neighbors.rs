//! Pairs of overlapping spheres, found with an R*-tree (rstar), never by
//! testing all N² pairs, the spheres' queries in parallel.

use crate::particles::Particles;
use rayon::prelude::*;
use rstar::RTree;
use rstar::primitives::GeomWithData;

/// Two spheres `i < j` whose centres are closer than `a_i + a_j` (scaled by
/// `reach`: `r < reach · (a_i + a_j)`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Overlap {
    /// The lower index of the pair.
    pub i: usize,
    /// The higher index of the pair.
    pub j: usize,
    /// Centre distance.
    pub distance: f64,
}

type Indexed = GeomWithData<[f64; 3], usize>;

/// All pairs with `r < reach (a_i + a_j)`, sorted by `(i, j)`.
pub fn overlapping_pairs(p: &Particles, reach: f64) -> Vec<Overlap> {
    let points: Vec<Indexed> = (0..p.len())
        .map(|i| GeomWithData::new([p.x[i], p.y[i], p.z[i]], i))
        .collect();
    let tree = RTree::bulk_load(points);
    let a_max = p.max_radius();
    let mut pairs: Vec<Overlap> = (0..p.len())
        .into_par_iter()
        .flat_map_iter(|i| {
            let centre = [p.x[i], p.y[i], p.z[i]];
            let search = reach * (p.radius[i] + a_max);
            tree.locate_within_distance(centre, search * search)
                .filter_map(move |found| {
                    let j = found.data;
                    // The same predicate, evaluated the same way, as the
                    // direct sum's mask, so that the two agree on every pair
                    // to the last bit.
                    let d = [p.x[i] - p.x[j], p.y[i] - p.y[j], p.z[i] - p.z[j]];
                    let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                    let contact = reach * (p.radius[i] + p.radius[j]);
                    (j > i && r2 < contact * contact).then(|| Overlap {
                        i,
                        j,
                        distance: r2.sqrt(),
                    })
                })
                .collect::<Vec<_>>()
        })
        .collect();
    pairs.sort_by_key(|o| (o.i, o.j));
    pairs
}

/// For each sphere, the spheres it overlaps (`r < a_i + a_j`), both
/// directions, in compressed rows: the partners of `i` are
/// `index[start[i]..start[i + 1]]`.
#[derive(Clone, Debug, Default)]
pub struct OverlapLists {
    start: Vec<usize>,
    index: Vec<usize>,
}

impl OverlapLists {
    /// The overlapping partners of every sphere of `p`.
    pub fn new(p: &Particles) -> Self {
        let n = p.len();
        let pairs = overlapping_pairs(p, 1.0);
        let mut count = vec![0usize; n + 1];
        for o in &pairs {
            count[o.i + 1] += 1;
            count[o.j + 1] += 1;
        }
        for k in 0..n {
            count[k + 1] += count[k];
        }
        let start = count.clone();
        let mut fill = count;
        let mut index = vec![0; 2 * pairs.len()];
        for o in &pairs {
            index[fill[o.i]] = o.j;
            fill[o.i] += 1;
            index[fill[o.j]] = o.i;
            fill[o.j] += 1;
        }
        Self { start, index }
    }

    /// The spheres that overlap sphere `i`.
    pub fn partners(&self, i: usize) -> &[usize] {
        &self.index[self.start[i]..self.start[i + 1]]
    }

    /// Number of overlapping pairs.
    pub fn pairs(&self) -> usize {
        self.index.len() / 2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_exactly_the_overlapping_pairs() {
        // 0–1 overlap (r = 1.5 < 2), 1–2 touch (r = 2, not an overlap),
        // 3 is nested inside a large sphere 4.
        let p = Particles::from_spheres([
            ([0.0, 0.0, 0.0], 1.0),
            ([1.5, 0.0, 0.0], 1.0),
            ([3.5, 0.0, 0.0], 1.0),
            ([20.0, 0.0, 0.0], 0.5),
            ([20.5, 0.0, 0.0], 5.0),
        ]);
        let pairs: Vec<(usize, usize)> = overlapping_pairs(&p, 1.0)
            .iter()
            .map(|o| (o.i, o.j))
            .collect();
        assert_eq!(pairs, vec![(0, 1), (3, 4)]);
        let lists = OverlapLists::new(&p);
        assert_eq!(lists.partners(1), &[0]);
        assert_eq!(lists.partners(2), &[] as &[usize]);
        assert_eq!(lists.partners(4), &[3]);
        assert_eq!(lists.pairs(), 2);
    }
}
