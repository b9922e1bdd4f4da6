//! Right preconditioners for the resistance problem `M F = U`.
//!
//! * [`self_resistance`]: the inverse self mobility, `a` for force rows and
//!   `4a³/3` for torque rows. It scales the system exactly as the thesis's T̃
//!   is scaled (docs/MODEL.md §4), so that every diagonal block is the identity.
//! * [`TwoLevel`]: the exact inverse mobility of small blocks of
//!   neighbouring spheres, plus a coarse correction on the translations of
//!   groups of them. Close pairs give the preconditioned operator its
//!   smallest eigenvalues (their relative motions have mobilities far
//!   below the self mobility), which the block inverses `B⁻¹` remove; the
//!   mobility's large eigenvalues belong to smooth, collective force
//!   distributions (a group of spheres drags the fluid with it: the
//!   eigenvalue of a uniform force over a cloud of radius R grows like
//!   φ (R/a)²), which no local inverse can touch and which make GMRES's
//!   iteration count grow with N. With `Z` the indicator vectors of the
//!   groups (one per group and direction), `E = Zᵀ M Z` and
//!   `Π = Z (ZᵀZ)⁻¹ Zᵀ`,
//!
//!   ```text
//!   P = B⁻¹ (I − Π) + Z E⁻¹ Zᵀ
//!   ```
//!
//!   is exact on the coarse space (`Zᵀ M P Z = Zᵀ Z`, a Galerkin coarse
//!   solve) and the block inverses on the rest. Measured on random clouds
//!   of 1000 spheres at φ = 5%: 58 → 30 GMRES iterations with diagonal
//!   blocks (docs/PERFORMANCE_HISTORY.md). `E` costs one vectorised pass
//!   over all pairs and a Cholesky factorisation of size 3 × groups, the
//!   blocks a dense Cholesky factorisation each, all once per
//!   configuration.

use crate::kernel;
use crate::kernel::wall::{WallPair, wall_blocks};
use crate::neighbors::OverlapLists;
use crate::operator::{Blocks, DenseMobility};
use crate::particles::Particles;
use crate::ranks;
use crate::simd::{Vector, WIDTH, dispatched};
use crate::solver::{Diagonal, Preconditioner};
use faer::linalg::solvers::{Llt, Solve};
use faer::{Mat, Side};
use nalgebra::{Cholesky, DMatrix, DVector, Dyn};
use rayon::prelude::*;
use std::collections::HashMap;

/// The inverse of the self mobility's diagonal as a diagonal right
/// preconditioner: `a` and `4a³/3` in unbounded fluid, the inverse of the
/// diagonal of the self block with its wall terms above a floor
/// (docs/MODEL.md §11; a sphere damped to a zero diagonal keeps the free
/// value, which only scales).
pub fn self_resistance(p: &Particles, blocks: Blocks) -> Diagonal {
    let n = p.len();
    let mut d = vec![0.0; blocks.dim(n)];
    let wall = p.wall_heights();
    for (k, &a) in p.radius.iter().enumerate() {
        let (mut t, mut r) = (
            [kernel::self_translation(a); 3],
            [kernel::self_rotation(a); 3],
        );
        if let Some((heights, damping)) = &wall {
            let own = WallPair {
                rx: 0.0,
                ry: 0.0,
                hi: heights[k],
                hj: heights[k],
                ai2: a * a,
                aj2: a * a,
            };
            let [tt, _, _, rr] = wall_blocks::<f64, true>(&own).matrices(0.0, 0.0);
            let d2 = damping[k] * damping[k];
            for c in 0..3 {
                t[c] = d2 * (t[c] + tt[c][c]);
                r[c] = d2 * (r[c] + rr[c][c]);
            }
        }
        let inverse = |m: f64, free: f64| if m > 0.0 { 1.0 / m } else { 1.0 / free };
        for c in 0..3 {
            d[3 * k + c] = inverse(t[c], kernel::self_translation(a));
            if blocks.rotation() {
                d[3 * n + 3 * k + c] = inverse(r[c], kernel::self_rotation(a));
            }
        }
    }
    Diagonal(d)
}

/// How [`TwoLevel`] groups spheres.
#[derive(Clone, Debug, PartialEq)]
pub struct CoarseParams {
    /// Aimed-for spheres per group (cells of a uniform grid). Default 4:
    /// smaller groups resolve more of the smooth spectrum (measured: 8 per
    /// group gave 42 iterations, 4 gave 34, 3 gave 30 at N = 1000).
    pub spheres_per_group: f64,
    /// Most groups, which bounds the coarse factorisation at (3 × groups)³/3
    /// flops and `E` at (3 × groups)² doubles. Default 1200 (a 3600² matrix,
    /// 100 MiB, factorised in about 0.3 s with 2 threads): measured at
    /// 2·10⁴ spheres, φ = 10%, forces to 1e-3 on the tree, 600 groups took
    /// 33 GMRES iterations and 1200 took 25.
    pub max_groups: usize,
    /// Aimed-for spheres per local block (cells of a uniform grid, however
    /// many): the fine part inverts the exact mobility of each block.
    /// Default 16: measured at 2·10⁴ spheres, φ = 10%, forces to 1e-3 on
    /// the tree, single spheres (the self resistances) took 38 GMRES
    /// iterations, blocks of 16 took 33, of 32 no fewer.
    pub spheres_per_block: f64,
}

impl Default for CoarseParams {
    fn default() -> Self {
        Self {
            spheres_per_group: 4.0,
            max_groups: 1200,
            spheres_per_block: 16.0,
        }
    }
}

/// Self-resistance scaling plus a Galerkin coarse correction on groups of
/// neighbouring spheres (module documentation).
pub struct TwoLevel {
    local: LocalBlocks,
    n: usize,
    /// Group of every sphere.
    group: Vec<usize>,
    /// Spheres in every group.
    size: Vec<f64>,
    /// Cholesky factor of `E = Zᵀ M^tt Z`.
    coarse: Llt<f64>,
}

impl TwoLevel {
    /// The two-level preconditioner of the spheres `p`.
    pub fn new(p: &Particles, blocks: Blocks, params: &CoarseParams) -> Self {
        let (group, groups) = grid_groups(p, params.spheres_per_group, params.max_groups);
        let mut size = vec![0.0; groups];
        for &g in &group {
            size[g] += 1.0;
        }
        let e = coarse_mobility(p, &group, groups);
        let coarse = e
            .llt(Side::Lower)
            .expect("Zᵀ M Z is positive definite: M is, and Z has full rank");
        Self {
            local: LocalBlocks::new(p, blocks, params.spheres_per_block),
            n: p.len(),
            group,
            size,
            coarse,
        }
    }

    /// Number of groups (coarse unknowns / 3).
    pub fn groups(&self) -> usize {
        self.size.len()
    }
}

/// Groups spheres by the cells of a uniform grid whose cell volume holds
/// about `spheres_per_group` spheres on average, coarsened until there are at
/// most `max_groups` non-empty cells. Returns each sphere's group and the
/// number of groups.
fn grid_groups(p: &Particles, spheres_per_group: f64, max_groups: usize) -> (Vec<usize>, usize) {
    let n = p.len();
    let pad = p.max_radius();
    let lo = [&p.x, &p.y, &p.z].map(|c| c.iter().copied().fold(f64::INFINITY, f64::min) - pad);
    let hi = [&p.x, &p.y, &p.z].map(|c| c.iter().copied().fold(f64::NEG_INFINITY, f64::max) + pad);
    let volume: f64 = (0..3).map(|k| hi[k] - lo[k]).product();
    let mut side = (volume * spheres_per_group / n as f64).cbrt();
    loop {
        let mut index: HashMap<[i64; 3], usize> = HashMap::new();
        let group: Vec<usize> = (0..n)
            .map(|k| {
                let c = [p.x[k], p.y[k], p.z[k]];
                let key = [0, 1, 2].map(|d| ((c[d] - lo[d]) / side).floor() as i64);
                let next = index.len();
                *index.entry(key).or_insert(next)
            })
            .collect();
        if index.len() <= max_groups.max(1) {
            return (group, index.len());
        }
        side *= (index.len() as f64 / max_groups as f64).cbrt() * 1.05;
    }
}

/// Positions, radii and lane weights (1 for a sphere, 0 for padding) of
/// up to [`WIDTH`] spheres of one group.
#[derive(Clone, Copy)]
struct GroupBlock {
    x: [[f64; WIDTH]; 3],
    radius: [f64; WIDTH],
    radius2: [f64; WIDTH],
    weight: [f64; WIDTH],
}

/// The spheres of one group in [`GroupBlock`]s.
fn pack_group(p: &Particles, members: &[usize]) -> Vec<GroupBlock> {
    members
        .chunks(WIDTH)
        .map(|lanes| {
            let mut b = GroupBlock {
                // Padding far away, weight 0: an exact zero.
                x: [[1e15; WIDTH]; 3],
                radius: [0.0; WIDTH],
                radius2: [0.0; WIDTH],
                weight: [0.0; WIDTH],
            };
            for (l, &j) in lanes.iter().enumerate() {
                b.x[0][l] = p.x[j];
                b.x[1][l] = p.y[j];
                b.x[2][l] = p.z[j];
                b.radius[l] = p.radius[j];
                b.radius2[l] = p.radius[j] * p.radius[j];
                b.weight[l] = 1.0;
            }
            b
        })
        .collect()
}

/// `E = Zᵀ M^tt Z`: the 3 × 3 blocks `Σ_{i∈a, j∈b} M^tt_ij`, self terms
/// included, one pass over all pairs in parallel over groups of targets
/// (each task owns its block row, summed in a fixed order; under `mpirun`
/// each rank a run of the groups, [`crate::ranks`]). Apart pairs run
/// through the far form [`kernel::far`] a vector of sources at a time
/// (overlapping pairs masked, as in the direct sum), overlapping pairs and
/// the self terms through their exact forms.
fn coarse_mobility(p: &Particles, group: &[usize], groups: usize) -> Mat<f64> {
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); groups];
    for (k, &g) in group.iter().enumerate() {
        members[g].push(k);
    }
    let sources: Vec<Vec<GroupBlock>> = members.iter().map(|m| pack_group(p, m)).collect();
    let overlaps = OverlapLists::new(p);
    let dim = 3 * groups;
    let row_of = |targets: &Vec<usize>| {
        // Row block of this group: 3 rows × dim columns, row-major.
        let mut row = vec![0.0; 3 * dim];
        coarse_row(p, targets, &sources, &mut row);
        for &i in targets {
            let (xi, ai) = (p.centre(i), p.radius[i]);
            for a in 0..3 {
                row[a * dim + 3 * group[i] + a] += kernel::self_translation(ai);
            }
            for &j in overlaps.partners(i) {
                let d = xi - p.centre(j);
                let r = d.norm();
                let rhat = if r > 0.0 { d / r } else { d };
                let c = kernel::pair(r, ai, p.radius[j]);
                let col = 3 * group[j];
                for a in 0..3 {
                    for b in 0..3 {
                        let iso = if a == b { c.tt_iso } else { 0.0 };
                        row[a * dim + col + b] += iso + c.tt_dyad * rhat[a] * rhat[b];
                    }
                }
            }
        }
        row
    };
    let rows: Vec<Vec<f64>> = match ranks::sharing() {
        None => members.par_iter().map(row_of).collect(),
        // Under `mpirun`, each rank sums a run of the groups' rows.
        Some(team) => ranks::gather_evenly(
            team,
            groups,
            |run| 3 * dim * run.len(),
            |run| {
                members[run]
                    .par_iter()
                    .map(row_of)
                    .collect::<Vec<_>>()
                    .concat()
            },
        )
        .chunks_exact(3 * dim)
        .map(<[f64]>::to_vec)
        .collect(),
    };
    Mat::from_fn(dim, dim, |r, c| rows[r / 3][(r % 3) * dim + c])
}

dispatched! {
    /// The far-form sums `Σ_{i∈targets, j∈b} M^tt_ij` of apart pairs for
    /// every group `b`, added to the block row `row` (3 rows of `3 ×
    /// groups`).
    fn coarse_row => coarse_row_with(p: &Particles, targets: &[usize], sources: &[Vec<GroupBlock>], row: &mut [f64]) -> ()
}

#[inline(always)]
fn coarse_row_with<V: Vector>(
    p: &Particles,
    targets: &[usize],
    sources: &[Vec<GroupBlock>],
    row: &mut [f64],
) {
    let dim = row.len() / 3;
    for (b, blocks) in sources.iter().enumerate() {
        // xx, yy, zz, xy, xz, yz of Σ (tt_iso I + tt_dyad r̂r̂ᵀ).
        let mut acc = [V::splat(0.0); 6];
        for &i in targets {
            let xi = [p.x[i], p.y[i], p.z[i]].map(V::splat);
            let (ai, ai2) = (V::splat(p.radius[i]), V::splat(p.radius[i] * p.radius[i]));
            for s in blocks {
                let d = [0, 1, 2].map(|k| xi[k] - V::load(&s.x[k]));
                let r2 = d[2].mul_add(d[2], d[1].mul_add(d[1], d[0] * d[0]));
                let contact = ai + V::load(&s.radius);
                let inv_r = r2.inv_sqrt().keep_where_ge(r2, contact * contact);
                let c = kernel::far_for_offset(inv_r, ai2 + V::load(&s.radius2));
                let weight = V::load(&s.weight);
                let iso = c.tt_iso * weight;
                let dyad = c.tt_offset * weight;
                for (k, (a, bb)) in [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
                    .into_iter()
                    .enumerate()
                {
                    let diagonal = if a == bb { iso } else { V::splat(0.0) };
                    acc[k] = (dyad * d[a]).mul_add(d[bb], acc[k] + diagonal);
                }
            }
        }
        let col = 3 * b;
        for (k, (a, bb)) in [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
            .into_iter()
            .enumerate()
        {
            let sum = acc[k].sum();
            row[a * dim + col + bb] += sum;
            if a != bb {
                row[bb * dim + col + a] += sum;
            }
        }
    }
}

impl Preconditioner for TwoLevel {
    fn apply(&self, v: &[f64], z: &mut [f64]) {
        // Zᵀ v: the summed force of every group.
        let mut coarse = Mat::<f64>::zeros(3 * self.groups(), 1);
        for k in 0..self.n {
            for a in 0..3 {
                coarse[(3 * self.group[k] + a, 0)] += v[3 * k + a];
            }
        }
        // z = B⁻¹ (v − Π v) + Z E⁻¹ Zᵀ v, Π acting on the force rows.
        let mut fine = v.to_vec();
        for k in 0..self.n {
            for a in 0..3 {
                let r = 3 * self.group[k] + a;
                fine[3 * k + a] -= coarse[(r, 0)] / self.size[r / 3];
            }
        }
        self.local.apply(&fine, z);
        self.coarse.solve_in_place(coarse.as_mut());
        for k in 0..self.n {
            for a in 0..3 {
                z[3 * k + a] += coarse[(3 * self.group[k] + a, 0)];
            }
        }
    }
}

/// The exact mobility of each small group of neighbouring spheres,
/// factorised: the fine part `B⁻¹` of [`TwoLevel`] (block Jacobi). It
/// resolves what the self resistances cannot: close pairs, whose relative
/// motions have mobilities far below the self mobility and which otherwise
/// make the smallest eigenvalues of the preconditioned operator.
struct LocalBlocks {
    /// The spheres of every block.
    members: Vec<Vec<usize>>,
    /// Cholesky factors of the blocks' grand mobilities (layout of
    /// [`crate::operator`] over the block's spheres), or `None` where the
    /// block is singular to working precision (coincident spheres): the
    /// self resistances then stand in.
    factors: Vec<Option<Cholesky<f64, Dyn>>>,
    /// The self resistances of every unknown.
    diagonal: Diagonal,
    n: usize,
    rotation: bool,
}

impl LocalBlocks {
    fn new(p: &Particles, blocks: Blocks, spheres_per_block: f64) -> Self {
        let (block, count) = grid_groups(p, spheres_per_block, usize::MAX);
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); count];
        for (k, &b) in block.iter().enumerate() {
            members[b].push(k);
        }
        let factors = members
            .par_iter()
            .map(|m| {
                let sub = p.subset(m);
                let dense = DenseMobility::assemble(&sub, blocks);
                let dim = dense.dim();
                DMatrix::from_fn(dim, dim, |r, c| dense.get(r, c)).cholesky()
            })
            .collect();
        Self {
            members,
            factors,
            diagonal: self_resistance(p, blocks),
            n: p.len(),
            rotation: blocks.rotation(),
        }
    }

    /// The unknowns of the `l`-th sphere of a block of `g` spheres in the
    /// block's layout, with those of sphere `k` in the whole layout.
    fn rows(&self, g: usize, l: usize, k: usize) -> impl Iterator<Item = (usize, usize)> {
        let translation = (0..3).map(move |a| (3 * l + a, 3 * k + a));
        let n = self.n;
        let rotation = (0..3)
            .filter(|_| self.rotation)
            .map(move |a| (3 * g + 3 * l + a, 3 * n + 3 * k + a));
        translation.chain(rotation)
    }

    /// `z = B⁻¹ v`.
    fn apply(&self, v: &[f64], z: &mut [f64]) {
        self.diagonal.apply(v, z);
        let solved: Vec<Option<DVector<f64>>> = self
            .members
            .par_iter()
            .zip(&self.factors)
            .map(|(m, factor)| {
                let factor = factor.as_ref()?;
                let g = m.len();
                let mut x = DVector::zeros(factor.l_dirty().nrows());
                for (l, &k) in m.iter().enumerate() {
                    for (local, global) in self.rows(g, l, k) {
                        x[local] = v[global];
                    }
                }
                factor.solve_mut(&mut x);
                Some(x)
            })
            .collect();
        for (m, x) in self.members.iter().zip(solved) {
            let Some(x) = x else { continue };
            for (l, &k) in m.iter().enumerate() {
                for (local, global) in self.rows(m.len(), l, k) {
                    z[global] = x[local];
                }
            }
        }
    }
}

/// From this many spheres on, [`ResistancePreconditioner::choose`] takes the
/// two-level preconditioner; below, GMRES needs only a few dozen iterations
/// with the diagonal alone and the coarse set-up would not pay.
pub const TWO_LEVEL_FROM: usize = 64;

/// The preconditioner a resistance solve uses, chosen from the scene's size.
pub enum ResistancePreconditioner {
    /// The inverse self mobility of every sphere.
    SelfResistance(Diagonal),
    /// The self resistances with a coarse correction.
    TwoLevel(TwoLevel),
}

impl ResistancePreconditioner {
    /// The preconditioner for the spheres `p`: two-level when it pays, self resistances otherwise.
    pub fn choose(p: &Particles, blocks: Blocks) -> Self {
        if p.len() >= TWO_LEVEL_FROM {
            Self::TwoLevel(TwoLevel::new(p, blocks, &CoarseParams::default()))
        } else {
            Self::SelfResistance(self_resistance(p, blocks))
        }
    }
}

impl std::fmt::Display for ResistancePreconditioner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::SelfResistance(_) => write!(f, "self-resistance"),
            Self::TwoLevel(t) => write!(f, "two-level ({} groups)", t.groups()),
        }
    }
}

impl Preconditioner for ResistancePreconditioner {
    fn apply(&self, v: &[f64], z: &mut [f64]) {
        match self {
            Self::SelfResistance(d) => d.apply(v, z),
            Self::TwoLevel(t) => t.apply(v, z),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    /// `E` pair by pair from the exact blocks of [`kernel::pair`].
    fn coarse_pair_by_pair(p: &Particles, group: &[usize], groups: usize) -> Mat<f64> {
        let mut e = Mat::<f64>::zeros(3 * groups, 3 * groups);
        for i in 0..p.len() {
            for j in 0..p.len() {
                let block = if i == j {
                    nalgebra::Matrix3::identity() * kernel::self_translation(p.radius[i])
                } else {
                    let d: Vector3<f64> = p.centre(i) - p.centre(j);
                    let r = d.norm();
                    let rhat = if r > 0.0 { d / r } else { d };
                    kernel::pair(r, p.radius[i], p.radius[j]).tt(&rhat)
                };
                for a in 0..3 {
                    for b in 0..3 {
                        e[(3 * group[i] + a, 3 * group[j] + b)] += block[(a, b)];
                    }
                }
            }
        }
        e
    }

    /// Polydisperse spheres (radii 0.5–2), some overlapping, one nested in
    /// another and two coincident: the vector pass with its masked pairs
    /// gives the pair-by-pair sum to rounding (sums of ~10² terms of one
    /// sign: 1e-13 relative).
    #[test]
    fn coarse_matrix_equals_the_pair_by_pair_sum() {
        let mut state = 7u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut spheres: Vec<([f64; 3], f64)> = (0..150)
            .map(|_| ([0, 1, 2].map(|_| 12.0 * next()), 0.5 + 1.5 * next()))
            .collect();
        spheres.push(([3.0, 3.0, 3.0], 2.0));
        spheres.push(([3.2, 3.0, 3.0], 0.5));
        spheres.push(([8.0, 1.0, 2.0], 1.0));
        spheres.push(([8.0, 1.0, 2.0], 1.0));
        let p = Particles::from_spheres(spheres);
        let (group, groups) = grid_groups(&p, 5.0, 40);
        let fast = coarse_mobility(&p, &group, groups);
        let exact = coarse_pair_by_pair(&p, &group, groups);
        let error = (&fast - &exact).norm_l2() / exact.norm_l2();
        assert!(error < 1e-13, "{error:e}");
    }
}
