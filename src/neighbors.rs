//! Pairs of overlapping spheres, never by testing all N² pairs: a grid of
//! cells where the spheres fill their bounding box, an R*-tree (rstar)
//! where they do not, the spheres' searches in parallel.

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

/// All pairs with `r < reach (a_i + a_j)`, sorted by `(i, j)`: from a grid
/// of cells where the spheres fill their bounding box (`CellGrid`), else
/// from an R*-tree.
pub fn overlapping_pairs(p: &Particles, reach: f64) -> Vec<Overlap> {
    let mut pairs = match CellGrid::new(p, reach) {
        Some(grid) => grid.overlapping_pairs(reach),
        None => rtree_pairs(p, reach),
    };
    pairs.par_sort_unstable_by_key(|o| (o.i, o.j));
    pairs
}

/// Whether spheres `i ≠ j` overlap by `r < reach (a_i + a_j)`, as the pair
/// `(min, max)` with its distance: the same predicate, evaluated the same
/// way, as the direct sum's mask, so that the two agree on every pair to
/// the last bit (either order gives the same `r²`: `xj − xi = −(xi − xj)`
/// exactly).
#[inline]
fn overlap(
    i: usize,
    xi: [f64; 3],
    ai: f64,
    j: usize,
    xj: [f64; 3],
    aj: f64,
    reach: f64,
) -> Option<Overlap> {
    let d = [xi[0] - xj[0], xi[1] - xj[1], xi[2] - xj[2]];
    let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let contact = reach * (ai + aj);
    (r2 < contact * contact).then(|| Overlap {
        i: i.min(j),
        j: i.max(j),
        distance: r2.sqrt(),
    })
}

/// One R*-tree query per sphere, in parallel: for scenes whose spheres
/// leave most of their bounding box empty.
fn rtree_pairs(p: &Particles, reach: f64) -> Vec<Overlap> {
    let points: Vec<Indexed> = (0..p.len())
        .map(|i| GeomWithData::new([p.x[i], p.y[i], p.z[i]], i))
        .collect();
    let tree = RTree::bulk_load(points);
    let a_max = p.max_radius();
    (0..p.len())
        .into_par_iter()
        .flat_map_iter(|i| {
            let centre = [p.x[i], p.y[i], p.z[i]];
            let search = reach * (p.radius[i] + a_max);
            let tree = &tree;
            tree.locate_within_distance(centre, search * search)
                .filter(move |found| found.data > i)
                .filter_map(move |found| {
                    let j = found.data;
                    overlap(
                        i,
                        centre,
                        p.radius[i],
                        j,
                        found.geom().to_owned(),
                        p.radius[j],
                        reach,
                    )
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The spheres binned in cubic cells of side `h ≥ 2 reach a_max`, so that
/// two spheres that overlap lie in the same or adjacent cells (each
/// coordinate differs by less than `reach (a_i + a_j) ≤ h`), stored in cell
/// order (counting sort) so that the search reads memory in order.
///
/// Measured on 10⁶ spheres of radii 0.5–1.5 at volume fraction 5%
/// (AMD EPYC, 2 threads, 2026-12-19, a probe that is not committed):
/// 0.25–0.30 s against 2.0–2.2 s for one R*-tree query per sphere, most of
/// the octree's build; see docs/PERFORMANCE_HISTORY.md "Finding overlaps".
struct CellGrid {
    lower: [f64; 3],
    side: f64,
    dims: [usize; 3],
    /// The spheres of cell `c` are `sorted[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    /// Centre, radius and index of every sphere, in cell order.
    sorted: Vec<([f64; 3], f64, usize)>,
}

impl CellGrid {
    /// At most this many cells per sphere (the grid's memory), beyond a few.
    const CELLS_PER_SPHERE: usize = 2;

    /// Cells may grow to this multiple of the smallest side before the
    /// box counts as mostly empty (each sphere would then test hundreds of
    /// others) and the R*-tree is the better search.
    const MAX_GROWTH: f64 = 8.0;

    /// The grid of `p`'s spheres for `reach`, or `None` where a grid is a
    /// poor search (see [`Self::MAX_GROWTH`]).
    fn new(p: &Particles, reach: f64) -> Option<Self> {
        let n = p.len();
        let smallest = 2.0 * reach * p.max_radius();
        // A zero side (no radii, or a zero reach) or NaN bins nothing.
        let binnable = smallest > 0.0 && n > 0 && n < u32::MAX as usize;
        if !binnable {
            return None;
        }
        let coords = [&p.x, &p.y, &p.z];
        let lower = coords.map(|v| v.iter().copied().fold(f64::INFINITY, f64::min));
        let upper = coords.map(|v| v.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        let most = Self::CELLS_PER_SPHERE * n + 64;
        let mut side = smallest;
        let dims = loop {
            let dims = [0, 1, 2].map(|k| ((upper[k] - lower[k]) / side) as usize + 1);
            if dims
                .iter()
                .try_fold(1usize, |c, &d| c.checked_mul(d))
                .is_some_and(|c| c <= most)
            {
                break dims;
            }
            side *= 1.25;
            if side > Self::MAX_GROWTH * smallest {
                return None;
            }
        };
        let mut grid = Self {
            lower,
            side,
            dims,
            start: Vec::new(),
            sorted: Vec::new(),
        };
        let home: Vec<usize> = (0..n)
            .map(|i| grid.flat(grid.cell([p.x[i], p.y[i], p.z[i]])))
            .collect();
        let mut start = vec![0u32; dims[0] * dims[1] * dims[2] + 1];
        for &c in &home {
            start[c + 1] += 1;
        }
        for c in 1..start.len() {
            start[c] += start[c - 1];
        }
        let mut fill = start.clone();
        let mut order = vec![0usize; n];
        for (i, &c) in home.iter().enumerate() {
            order[fill[c] as usize] = i;
            fill[c] += 1;
        }
        grid.sorted = order
            .into_iter()
            .map(|i| ([p.x[i], p.y[i], p.z[i]], p.radius[i], i))
            .collect();
        grid.start = start;
        Some(grid)
    }

    /// The cell holding point `x`.
    fn cell(&self, x: [f64; 3]) -> [usize; 3] {
        [0, 1, 2].map(|k| (((x[k] - self.lower[k]) / self.side) as usize).min(self.dims[k] - 1))
    }

    fn flat(&self, c: [usize; 3]) -> usize {
        (c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]
    }

    /// Every overlapping pair once: each sphere tests the spheres after it
    /// in its own cell and those of the 13 adjacent cells that come after
    /// its cell in the order `(c_x, c_y, c_z)` (half of the 26, in five
    /// runs of memory: the rest of its own cell with the next along z; the
    /// three of the next row along y; the nine of the next plane along x).
    fn overlapping_pairs(&self, reach: f64) -> Vec<Overlap> {
        let last = |k: usize| self.dims[k] - 1;
        // The spheres of the cells (a, b, z) for z in c − 1 ..= c + 1.
        let column = |a: usize, b: usize, c: usize| {
            let first = self.flat([a, b, c.saturating_sub(1)]);
            let end = self.flat([a, b, (c + 1).min(last(2))]);
            self.start[first] as usize..self.start[end + 1] as usize
        };
        (0..self.sorted.len())
            .into_par_iter()
            .flat_map_iter(|s| {
                let (xi, ai, i) = self.sorted[s];
                let c = self.cell(xi);
                let above = self.flat([c[0], c[1], (c[2] + 1).min(last(2))]);
                let next = |k: usize| (c[k] < last(k)).then_some(c[k] + 1);
                let beside = |a: Option<usize>, b: Option<usize>| match (a, b) {
                    (Some(a), Some(b)) => column(a, b, c[2]),
                    _ => 0..0,
                };
                let runs = [
                    s + 1..self.start[above + 1] as usize,
                    beside(Some(c[0]), next(1)),
                    beside(next(0), c[1].checked_sub(1)),
                    beside(next(0), Some(c[1])),
                    beside(next(0), next(1)),
                ];
                let mut found = Vec::new();
                for run in runs {
                    found.extend(
                        self.sorted[run]
                            .iter()
                            .filter_map(|&(xj, aj, j)| overlap(i, xi, ai, j, xj, aj, reach)),
                    );
                }
                found
            })
            .collect()
    }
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

    /// Spheres of radii 0.3–3 scattered so that many overlap, some nested:
    /// the grid and the R*-tree find the same pairs with the same
    /// distances, at two reaches; a scene of two far-apart clumps leaves
    /// its box empty and takes the R*-tree.
    #[test]
    fn the_grid_and_the_tree_find_the_same_pairs() {
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let spheres: Vec<([f64; 3], f64)> = (0..3000)
            .map(|_| {
                let x = [30.0 * next(), 30.0 * next(), 30.0 * next()];
                (x, 0.3 + 2.7 * next() * next())
            })
            .collect();
        let p = Particles::from_spheres(spheres.iter().copied());
        for reach in [1.0, 1.3] {
            let grid = CellGrid::new(&p, reach).expect("a filled box gets a grid");
            let mut from_grid = grid.overlapping_pairs(reach);
            from_grid.sort_by_key(|o| (o.i, o.j));
            let mut from_tree = rtree_pairs(&p, reach);
            from_tree.sort_by_key(|o| (o.i, o.j));
            assert!(from_grid.len() > 1000, "{} pairs", from_grid.len());
            assert_eq!(from_grid, from_tree);
            assert_eq!(overlapping_pairs(&p, reach), from_grid);
        }
        let clumps = Particles::from_spheres([
            ([0.0, 0.0, 0.0], 1.0),
            ([1.0, 0.0, 0.0], 1.0),
            ([1e6, 0.0, 0.0], 1.0),
            ([1e6, 1.5, 0.0], 1.0),
        ]);
        assert!(CellGrid::new(&clumps, 1.0).is_none());
        let pairs: Vec<_> = overlapping_pairs(&clumps, 1.0)
            .iter()
            .map(|o| (o.i, o.j))
            .collect();
        assert_eq!(pairs, vec![(0, 1), (2, 3)]);
    }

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
