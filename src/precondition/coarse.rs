//! The coarse levels of the resistance preconditioner: nested groups of
//! spheres and the Galerkin mobility `Zᵀ M^tt Z` between them, summed group
//! to group (docs/MODEL.md §4).
//!
//! Level 1 groups the spheres by the cells of a grid; level `l + 1` groups
//! the groups of level `l` by the cells of a grid of twice the side, so that
//! every group is the union of at most eight groups of the level below, and
//! levels are added until one has few enough groups to be solved densely.
//!
//! The Galerkin block of two groups `a`, `b` of one level is
//! `E_ab = Σ_{i∈a, j∈b} M^tt_ij`. Where the groups are well separated,
//! `|c_a − c_b| ≥ η (ρ_a + ρ_b)` (`c` the centroid of a group's centres,
//! `ρ` the largest distance of a sphere's surface from it), the sum is
//! expanded about the centroids (below); otherwise it is the sum over their
//! members' pairs, recursively down to the spheres, where it is exact.
//! `E_ba = E_ab`, each block symmetric: `M^tt_ji = M^tt_ij`, symmetric, and
//! the expansion below is even in `d` and symmetric in the two groups.
//!
//! # The expansion
//!
//! With `M^tt = (3/4) [G + (a_i² + a_j²)/6 ∇²G]` (docs/MODEL.md §3),
//! `G(d) = I/d + d dᵀ/d³` the Oseen tensor, `x_i = c_a + ξ_i`,
//! `x_j = c_b + η_j` and `d = c_a − c_b`, Taylor's theorem gives, the first
//! moments vanishing about the centroids,
//!
//! ```text
//! E_ab = (3/4) [ n_a n_b G(d) + ½ S(n_b Q_a + n_a Q_b)(d) ] + O(n_a n_b ρ³/d⁴),
//! Q_a = Σ_{i∈a} (ξ_i ξ_iᵀ + a_i²/3 I),
//! ```
//!
//! the size term of the RPY tensor entering as the isotropic part of the
//! second moment (since `∇²G = I : ∇∇G`), and `S(Q) = Q : ∇∇G` being
//!
//! ```text
//! S(Q) = (3q/d⁵ − t/d³) I + 2Q/d³ − 6 (Q d dᵀ + d dᵀ Q)/d⁵ − 3t d dᵀ/d⁵ + 15q d dᵀ/d⁷,
//! t = tr Q,  q = dᵀ Q d
//! ```
//!
//! (differentiating `G_ab = δ_ab/d + d_a d_b/d³` twice; `S(I) = ∇²G`). The
//! relative error of a block is of order `(ρ/d)³ ≤ (2η)⁻³`: the
//! preconditioner needs `E` only to a few per cent, and GMRES's answer does
//! not depend on it.

use crate::kernel;
use crate::particles::Particles;
use nalgebra::{Matrix3, Vector3};
use std::collections::HashMap;

/// One level of groups.
pub(super) struct Groups {
    /// The group of every member: of every sphere on level 1, of every
    /// group of the level below on the others.
    pub of_member: Vec<usize>,
    /// The members of every group, ascending.
    pub members: Vec<Vec<usize>>,
    /// The moments of every group's spheres.
    moments: Vec<Moments>,
}

impl Groups {
    /// Number of groups.
    pub fn len(&self) -> usize {
        self.members.len()
    }
}

/// What the expansion needs of a group's spheres.
#[derive(Clone, Copy, Debug)]
struct Moments {
    /// Spheres.
    count: f64,
    /// Centroid of the centres.
    centre: Vector3<f64>,
    /// `Σ (ξ ξᵀ + a²/3 I)`, `ξ` a centre's offset from the centroid.
    second: Matrix3<f64>,
    /// The largest distance of a sphere's surface from the centroid.
    extent: f64,
}

/// The nested groups of the spheres `p`. The last level is the cells of a
/// grid whose cells hold about `spheres_per_group` spheres on average (over
/// the spheres' bounding box), coarsened until there are at most
/// `max_groups` of them; below it, levels of cells of half the side, down to
/// cells that hold about `spheres_per_cell` spheres: these only serve to sum
/// the last level's Galerkin blocks.
pub(super) fn hierarchy(
    p: &Particles,
    spheres_per_group: f64,
    spheres_per_cell: f64,
    max_groups: usize,
) -> Hierarchy {
    let n = p.len();
    let grid = Grid::of(p);
    let mut side = grid.side(spheres_per_group);
    loop {
        let count = group_by_key(&grid.cells(side)).1.len();
        if count <= max_groups.max(1) {
            break;
        }
        side *= 1.05 * (count as f64 / max_groups as f64).cbrt();
    }
    let halvings = (side / grid.side(spheres_per_cell)).log2().floor().max(0.0) as i32;
    let mut keys = grid.cells(side / 2f64.powi(halvings));
    let mut of_sphere: Vec<usize> = (0..n).collect();
    let mut levels = Vec::new();
    let mut top_keys = Vec::new();
    for level in 0..=halvings {
        let (of_member, group_keys) = group_by_key(&keys);
        let count = group_keys.len();
        let members = members_of(&of_member, count);
        for g in &mut of_sphere {
            *g = of_member[*g];
        }
        levels.push(Groups {
            of_member,
            members,
            moments: moments(p, &of_sphere, count),
        });
        if level < halvings {
            keys = doubled(&group_keys);
        } else {
            top_keys = group_keys;
        }
    }
    Hierarchy {
        levels,
        of_sphere,
        top_keys,
    }
}

/// What [`hierarchy`] returns.
pub(super) struct Hierarchy {
    /// The levels, the groups (the coarse space) last.
    pub levels: Vec<Groups>,
    /// The last level's group of every sphere.
    pub of_sphere: Vec<usize>,
    /// The cell of the last level's grid of every group.
    pub top_keys: Vec<[i64; 3]>,
}

/// Cells of twice the side of the groups', each the union of the (at most
/// eight) groups in it: the group of every sphere given, the union of
/// every sphere, and the number of unions.
pub(super) fn unions_of_eight(of_sphere: &[usize], top_keys: &[[i64; 3]]) -> (Vec<usize>, usize) {
    let (of_group, keys) = group_by_key(&doubled(top_keys));
    (of_sphere.iter().map(|&g| of_group[g]).collect(), keys.len())
}

/// The groups of the last level `top` with the spheres for members,
/// `of_sphere` the group of every sphere.
pub(super) fn of_spheres(top: Groups, of_sphere: Vec<usize>) -> Groups {
    Groups {
        members: members_of(&of_sphere, top.len()),
        of_member: of_sphere,
        moments: top.moments,
    }
}

/// Cubic cells over the bounding box of the spheres' centres, padded by
/// the largest radius.
pub(super) struct Grid<'a> {
    p: &'a Particles,
    lo: [f64; 3],
    volume: f64,
}

impl<'a> Grid<'a> {
    pub fn of(p: &'a Particles) -> Self {
        let pad = p.max_radius();
        let lo = [&p.x, &p.y, &p.z].map(|c| c.iter().copied().fold(f64::INFINITY, f64::min) - pad);
        let hi =
            [&p.x, &p.y, &p.z].map(|c| c.iter().copied().fold(f64::NEG_INFINITY, f64::max) + pad);
        let volume = (0..3).map(|k| hi[k] - lo[k]).product();
        Self { p, lo, volume }
    }

    /// The side of cells that hold `spheres` spheres on average.
    fn side(&self, spheres: f64) -> f64 {
        (self.volume * spheres / self.p.len() as f64).cbrt()
    }

    /// The cell of every sphere, for cells of side `side`.
    fn cells(&self, side: f64) -> Vec<[i64; 3]> {
        let p = self.p;
        (0..p.len())
            .map(|k| {
                let c = [p.x[k], p.y[k], p.z[k]];
                [0, 1, 2].map(|d| ((c[d] - self.lo[d]) / side).floor() as i64)
            })
            .collect()
    }

    /// The spheres grouped by the non-empty cells that hold `spheres`
    /// spheres on average: each sphere's group, and the number of groups.
    pub fn groups(&self, spheres: f64) -> (Vec<usize>, usize) {
        let (group, keys) = group_by_key(&self.cells(self.side(spheres)));
        (group, keys.len())
    }
}

/// The cells of a grid of twice the side that hold the cells `keys`.
fn doubled(keys: &[[i64; 3]]) -> Vec<[i64; 3]> {
    keys.iter().map(|k| k.map(|c| c.div_euclid(2))).collect()
}

/// The members of each of `count` sets, ascending, `set[k]` that of item
/// `k`.
pub(super) fn members_of(set: &[usize], count: usize) -> Vec<Vec<usize>> {
    let mut members = vec![Vec::new(); count];
    for (k, &s) in set.iter().enumerate() {
        members[s].push(k);
    }
    members
}

/// Groups items by equal keys, numbered in order of first appearance: each
/// item's group, and each group's key.
fn group_by_key(keys: &[[i64; 3]]) -> (Vec<usize>, Vec<[i64; 3]>) {
    let mut index: HashMap<[i64; 3], usize> = HashMap::new();
    let mut group_keys = Vec::new();
    let of_item = keys
        .iter()
        .map(|key| {
            *index.entry(*key).or_insert_with(|| {
                group_keys.push(*key);
                group_keys.len() - 1
            })
        })
        .collect();
    (of_item, group_keys)
}

/// The moments of the `count` groups of the spheres, `group[k]` that of
/// sphere `k`.
fn moments(p: &Particles, group: &[usize], count: usize) -> Vec<Moments> {
    let mut m = vec![
        Moments {
            count: 0.0,
            centre: Vector3::zeros(),
            second: Matrix3::zeros(),
            extent: 0.0,
        };
        count
    ];
    for (k, &g) in group.iter().enumerate() {
        m[g].count += 1.0;
        m[g].centre += p.centre(k);
    }
    for g in &mut m {
        g.centre /= g.count;
    }
    for (k, &g) in group.iter().enumerate() {
        let xi = p.centre(k) - m[g].centre;
        let a = p.radius[k];
        m[g].second += xi * xi.transpose() + Matrix3::identity() * (a * a / 3.0);
        m[g].extent = m[g].extent.max(xi.norm() + a);
    }
    m
}

/// The Galerkin blocks `E_ab` of the groups of any level (module
/// documentation).
pub(super) struct GroupSums<'a> {
    p: &'a Particles,
    levels: &'a [Groups],
    /// `η`: groups whose centroids are at least `η (ρ_a + ρ_b)` apart are
    /// expanded.
    separation: f64,
}

impl<'a> GroupSums<'a> {
    pub fn new(p: &'a Particles, levels: &'a [Groups], separation: f64) -> Self {
        Self {
            p,
            levels,
            separation,
        }
    }

    /// `E_ab` for groups `a` and `b` of level `level + 1` (0 the spheres'
    /// groups).
    pub fn block(&self, level: usize, a: usize, b: usize) -> Matrix3<f64> {
        let groups = &self.levels[level];
        let (ma, mb) = (&groups.moments[a], &groups.moments[b]);
        let d = ma.centre - mb.centre;
        if a != b && d.norm() >= self.separation * (ma.extent + mb.extent) {
            return expanded(ma, mb, &d);
        }
        let mut sum = Matrix3::zeros();
        for &i in &groups.members[a] {
            for &j in &groups.members[b] {
                sum += if level == 0 {
                    self.pair(i, j)
                } else {
                    self.block(level - 1, i, j)
                };
            }
        }
        sum
    }

    /// `M^tt_ij` of two spheres (the self block if `i = j`).
    fn pair(&self, i: usize, j: usize) -> Matrix3<f64> {
        let p = self.p;
        if i == j {
            return Matrix3::identity() * kernel::self_translation(p.radius[i]);
        }
        let d = p.centre(i) - p.centre(j);
        let r = d.norm();
        let rhat = if r > 0.0 { d / r } else { d };
        kernel::pair(r, p.radius[i], p.radius[j]).tt(&rhat)
    }
}

/// `E_ab` from the groups' moments, `d = c_a − c_b` (module documentation).
fn expanded(a: &Moments, b: &Moments, d: &Vector3<f64>) -> Matrix3<f64> {
    let r2 = d.norm_squared();
    let r = r2.sqrt();
    let (inv_r, inv_r2) = (1.0 / r, 1.0 / r2);
    let inv_r3 = inv_r * inv_r2;
    let (inv_r5, inv_r7) = (inv_r3 * inv_r2, inv_r3 * inv_r2 * inv_r2);
    let ddt = d * d.transpose();
    let oseen = Matrix3::identity() * inv_r + ddt * inv_r3;
    let q = a.second * b.count + b.second * a.count;
    let t = q.trace();
    let qd = q * d;
    let dqd = d.dot(&qd);
    let s = Matrix3::identity() * (3.0 * dqd * inv_r5 - t * inv_r3) + q * (2.0 * inv_r3)
        - (qd * d.transpose() + d * qd.transpose()) * (6.0 * inv_r5)
        + ddt * (15.0 * dqd * inv_r7 - 3.0 * t * inv_r5);
    (oseen * (a.count * b.count) + s * 0.5) * 0.75
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uniform(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Polydisperse spheres (radii 0.5–2), some overlapping, one nested in
    /// another, two coincident.
    fn spheres() -> Particles {
        let mut state = 7u64;
        let mut spheres: Vec<([f64; 3], f64)> = (0..300)
            .map(|_| {
                let x = [0, 1, 2].map(|_| 16.0 * uniform(&mut state));
                (x, 0.5 + 1.5 * uniform(&mut state))
            })
            .collect();
        spheres.push(([3.0, 3.0, 3.0], 2.0));
        spheres.push(([3.2, 3.0, 3.0], 0.5));
        spheres.push(([8.0, 1.0, 2.0], 1.0));
        spheres.push(([8.0, 1.0, 2.0], 1.0));
        Particles::from_spheres(spheres)
    }

    /// `E` of the last level pair by pair over all spheres.
    fn pair_by_pair(p: &Particles, levels: &[Groups]) -> Vec<Vec<Matrix3<f64>>> {
        let mut group: Vec<usize> = (0..p.len()).collect();
        for l in levels {
            for g in &mut group {
                *g = l.of_member[*g];
            }
        }
        let count = levels.last().unwrap().len();
        let sums = GroupSums::new(p, levels, f64::INFINITY);
        let mut e = vec![vec![Matrix3::zeros(); count]; count];
        for i in 0..p.len() {
            for j in 0..p.len() {
                e[group[i]][group[j]] += sums.pair(i, j);
            }
        }
        e
    }

    fn relative_difference(
        levels: &[Groups],
        sums: &GroupSums,
        exact: &[Vec<Matrix3<f64>>],
    ) -> f64 {
        let top = levels.len() - 1;
        let (mut diff, mut norm) = (0.0, 0.0);
        for (a, row) in exact.iter().enumerate() {
            for (b, e) in row.iter().enumerate() {
                diff += (sums.block(top, a, b) - e).norm_squared();
                norm += e.norm_squared();
            }
        }
        (diff / norm).sqrt()
    }

    /// Every sphere lands in exactly one group of every level, every group
    /// of a level lies in one of the next, and the last level is small
    /// enough.
    #[test]
    fn levels_nest() {
        let p = spheres();
        let levels = hierarchy(&p, 8.0, 0.25, 10).levels;
        assert!(levels.len() >= 3, "{} levels", levels.len());
        assert!(levels.last().unwrap().len() <= 10);
        let mut below = p.len();
        for l in &levels {
            assert_eq!(l.of_member.len(), below);
            let mut seen = vec![0; below];
            for (g, m) in l.members.iter().enumerate() {
                assert!(!m.is_empty());
                for &k in m {
                    assert_eq!(l.of_member[k], g);
                    seen[k] += 1;
                }
            }
            assert!(seen.iter().all(|&s| s == 1));
            // At most the eight cells of the level below in a group.
            if below != p.len() {
                assert!(l.members.iter().all(|m| m.len() <= 8));
            }
            below = l.len();
        }
    }

    /// Without expansion (η = ∞) the recursive sums are the pair-by-pair
    /// sums to rounding (sums of ~10⁴ terms of one sign: 1e-13).
    #[test]
    fn unexpanded_sums_are_the_pair_by_pair_sums() {
        let p = spheres();
        let levels = hierarchy(&p, 8.0, 1.0, 12).levels;
        let exact = pair_by_pair(&p, &levels);
        let sums = GroupSums::new(&p, &levels, f64::INFINITY);
        let error = relative_difference(&levels, &sums, &exact);
        assert!(error < 1e-13, "{error:e}");
    }

    /// The expansion's error falls as `(ρ/d)³`: one pair of groups at
    /// distances d and 2d, whose errors have a ratio near 8 (the next term,
    /// `(ρ/d)⁴`, makes it up to 16; a wrong second-moment term would leave
    /// `(ρ/d)²`, a ratio of 4); and the whole matrix of the polydisperse
    /// spheres at η = 1, where `(ρ/d)³ ≤ 1/8` block by block but most
    /// blocks are far better, within 1%.
    #[test]
    fn expanded_sums_converge_at_third_order() {
        let mut state = 3u64;
        let clusters: Vec<([f64; 3], f64)> = (0..40)
            .map(|_| {
                let x = [0, 1, 2].map(|_| 3.0 * (uniform(&mut state) - 0.5));
                (x, 0.3 + 0.4 * uniform(&mut state))
            })
            .collect();
        let errors: Vec<f64> = [12.0, 24.0]
            .map(|distance| {
                let mut spheres = clusters.clone();
                for s in &mut spheres[20..] {
                    s.0[0] += distance;
                }
                let p = Particles::from_spheres(spheres);
                let level = Groups {
                    of_member: (0..40).map(|k| k / 20).collect(),
                    members: vec![(0..20).collect(), (20..40).collect()],
                    moments: moments(&p, &(0..40).map(|k| k / 20).collect::<Vec<_>>(), 2),
                };
                let sums = GroupSums::new(&p, std::slice::from_ref(&level), f64::INFINITY);
                let exact = sums.block(0, 0, 1);
                let m = &level.moments;
                let fast = expanded(&m[0], &m[1], &(m[0].centre - m[1].centre));
                (fast - exact).norm() / exact.norm()
            })
            .into();
        let ratio = errors[0] / errors[1];
        assert!((7.0..16.0).contains(&ratio), "{errors:?}");
        assert!(errors[0] < 1e-2, "{errors:?}");

        let p = spheres();
        let levels = hierarchy(&p, 8.0, 1.0, 12).levels;
        let exact = pair_by_pair(&p, &levels);
        let error = relative_difference(&levels, &GroupSums::new(&p, &levels, 1.0), &exact);
        assert!(error < 1e-2, "{error:e}");
    }
}
