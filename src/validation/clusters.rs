//! Whether a cloud has broken up (docs/MODEL.md §1, "What the cloud does"):
//! its spheres grouped friends-of-friends, two spheres in one group when a
//! chain of spheres joins them with every link shorter than a linking
//! length; the groups holding a tenth of the spheres or more are the
//! cloud's clusters (a tail's stragglers and small knots are not).

use rstar::RTree;
use rstar::primitives::GeomWithData;

/// A group counts as a cluster when it holds at least this share of the
/// spheres.
pub const CLUSTER_SHARE: f64 = 0.1;

/// The linking length, in mean spacings of the cloud at t = 0.
pub const LINKING_SPACINGS: f64 = 2.0;

/// The linking length of a cloud of `n` spheres in a ball of radius `r0`:
/// [`LINKING_SPACINGS`] × the mean spacing `(4π r0³ / (3n))^⅓`. A cloud that
/// spreads into a torus keeps its spacing below this for long; two clusters
/// that part are soon farther apart than it.
pub fn linking_length(n: usize, r0: f64) -> f64 {
    LINKING_SPACINGS * (4.0 * std::f64::consts::PI * r0.powi(3) / (3.0 * n.max(1) as f64)).cbrt()
}

/// The number of friends-of-friends groups of the centres `x` (3N) with
/// linking length `linking` that hold at least [`CLUSTER_SHARE`] of the
/// spheres (and at least two).
pub fn clusters(x: &[f64], linking: f64) -> usize {
    let n = x.len() / 3;
    let points: Vec<GeomWithData<[f64; 3], usize>> = (0..n)
        .map(|i| GeomWithData::new([x[3 * i], x[3 * i + 1], x[3 * i + 2]], i))
        .collect();
    let tree = RTree::bulk_load(points);
    let mut parent: Vec<usize> = (0..n).collect();
    for i in 0..n {
        let centre = [x[3 * i], x[3 * i + 1], x[3 * i + 2]];
        for found in tree.locate_within_distance(centre, linking * linking) {
            union(&mut parent, i, found.data);
        }
    }
    let mut sizes = vec![0usize; n];
    for i in 0..n {
        sizes[root(&mut parent, i)] += 1;
    }
    let smallest = ((CLUSTER_SHARE * n as f64).ceil() as usize).max(2);
    sizes.into_iter().filter(|&s| s >= smallest).count()
}

/// The representative of `i`'s group, halving the path on the way.
fn root(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

fn union(parent: &mut [usize], a: usize, b: usize) {
    let (ra, rb) = (root(parent, a), root(parent, b));
    if ra != rb {
        parent[ra.max(rb)] = ra.min(rb);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A line of spheres spaced 1: one group at linking 1.5, none below 1
    /// (every sphere alone, and a group of one is no cluster).
    #[test]
    fn a_chain_is_one_group_at_a_link_longer_than_its_spacing() {
        let x: Vec<f64> = (0..50).flat_map(|k| [f64::from(k), 0.0, 0.0]).collect();
        assert_eq!(clusters(&x, 1.5), 1);
        assert_eq!(clusters(&x, 0.9), 0);
    }

    /// Two lattice balls 40 apart and five stragglers between them: two
    /// clusters (the stragglers, each alone, are under a tenth).
    #[test]
    fn two_balls_apart_are_two_clusters_and_stragglers_none() {
        let mut x = Vec::new();
        for offset in [0.0, 40.0] {
            for i in -3i32..=3 {
                for j in -3i32..=3 {
                    for k in -3i32..=3 {
                        if i * i + j * j + k * k <= 9 {
                            x.extend([
                                f64::from(i) * 2.0 + offset,
                                f64::from(j) * 2.0,
                                f64::from(k) * 2.0,
                            ]);
                        }
                    }
                }
            }
        }
        for s in 1..=5 {
            x.extend([f64::from(s) * 6.0 + 3.0, 0.0, 0.0]);
        }
        assert_eq!(clusters(&x, 3.0), 2);
        // Joined by a link longer than the gaps (≤ 6): one.
        assert_eq!(clusters(&x, 7.0), 1);
    }

    /// 1000 spheres in a ball of radius 10: mean spacing (4π 1000/3000)^⅓.
    #[test]
    fn the_linking_length_is_twice_the_mean_spacing() {
        let spacing = (4.0 * std::f64::consts::PI / 3.0f64).cbrt();
        assert!((linking_length(1000, 10.0) - 2.0 * spacing).abs() < 1e-12);
    }
}
