//! Right preconditioners for the resistance problem `M F = U`.
//!
//! * [`self_resistance`]: the inverse self mobility, `a` for force rows and
//!   `4a³/3` for torque rows. It scales the system exactly as the thesis's T̃
//!   is scaled (docs/MODEL.md §4), so that every diagonal block is the identity.
//! * [`TwoLevel`]: the same, plus a coarse correction on the translations of
//!   small groups of neighbouring spheres. The mobility's large eigenvalues
//!   belong to smooth, collective force distributions (a group of spheres
//!   drags the fluid with it: the eigenvalue of a uniform force over a cloud
//!   of radius R grows like φ (R/a)²), which a diagonal cannot touch and which
//!   make GMRES's iteration count grow with N. With `Z` the indicator vectors
//!   of the groups (one per group and direction), `E = Zᵀ M Z` and
//!   `Π = Z (ZᵀZ)⁻¹ Zᵀ`,
//!
//!   ```text
//!   P = D (I − Π) + Z E⁻¹ Zᵀ
//!   ```
//!
//!   is exact on the coarse space (`Zᵀ M P Z = Zᵀ Z`, a Galerkin coarse
//!   solve) and the self-resistance scaling `D` on the rest. Measured on
//!   random clouds of 1000 spheres at φ = 5%: 58 → 30 GMRES iterations
//!   (docs/PERFORMANCE_HISTORY.md). `E` costs one pass over all pairs and a Cholesky
//!   factorisation of size 3 × groups, both once per configuration.

use crate::kernel;
use crate::operator::Blocks;
use crate::particles::Particles;
use crate::solver::{Diagonal, Preconditioner};
use faer::linalg::solvers::{Llt, Solve};
use faer::{Mat, Side};
use rayon::prelude::*;
use std::collections::HashMap;

/// The inverse of the self mobility as a diagonal right preconditioner.
pub fn self_resistance(p: &Particles, blocks: Blocks) -> Diagonal {
    let n = p.len();
    let mut d = vec![0.0; blocks.dim(n)];
    for (k, &a) in p.radius.iter().enumerate() {
        d[3 * k..3 * k + 3].fill(1.0 / kernel::self_translation(a));
        if blocks.rotation() {
            d[3 * n + 3 * k..3 * n + 3 * k + 3].fill(1.0 / kernel::self_rotation(a));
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
    /// flops and `E` at (3 × groups)² doubles. Default 600.
    pub max_groups: usize,
}

impl Default for CoarseParams {
    fn default() -> Self {
        Self {
            spheres_per_group: 4.0,
            max_groups: 600,
        }
    }
}

/// Self-resistance scaling plus a Galerkin coarse correction on groups of
/// neighbouring spheres (module documentation).
pub struct TwoLevel {
    diagonal: Diagonal,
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
        let (group, groups) = grid_groups(p, params);
        let mut size = vec![0.0; groups];
        for &g in &group {
            size[g] += 1.0;
        }
        let e = coarse_mobility(p, &group, groups);
        let coarse = e
            .llt(Side::Lower)
            .expect("Zᵀ M Z is positive definite: M is, and Z has full rank");
        Self {
            diagonal: self_resistance(p, blocks),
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
fn grid_groups(p: &Particles, params: &CoarseParams) -> (Vec<usize>, usize) {
    let n = p.len();
    let pad = p.max_radius();
    let lo = [&p.x, &p.y, &p.z].map(|c| c.iter().copied().fold(f64::INFINITY, f64::min) - pad);
    let hi = [&p.x, &p.y, &p.z].map(|c| c.iter().copied().fold(f64::NEG_INFINITY, f64::max) + pad);
    let volume: f64 = (0..3).map(|k| hi[k] - lo[k]).product();
    let mut side = (volume * params.spheres_per_group / n as f64).cbrt();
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
        if index.len() <= params.max_groups.max(1) {
            return (group, index.len());
        }
        side *= (index.len() as f64 / params.max_groups as f64).cbrt() * 1.05;
    }
}

/// `E = Zᵀ M^tt Z`: the 3 × 3 blocks `Σ_{i∈a, j∈b} M^tt_ij`, self terms
/// included, one pass over all pairs in parallel over groups of targets
/// (each task owns its block row, summed in a fixed order).
fn coarse_mobility(p: &Particles, group: &[usize], groups: usize) -> Mat<f64> {
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); groups];
    for (k, &g) in group.iter().enumerate() {
        members[g].push(k);
    }
    let dim = 3 * groups;
    let rows: Vec<Vec<f64>> = members
        .par_iter()
        .map(|targets| {
            // Row block of this group: 3 rows × dim columns, row-major.
            let mut row = vec![0.0; 3 * dim];
            for &i in targets {
                let (xi, ai) = (p.centre(i), p.radius[i]);
                for (j, &gj) in group.iter().enumerate() {
                    let col = 3 * gj;
                    if i == j {
                        for a in 0..3 {
                            row[a * dim + col + a] += kernel::self_translation(ai);
                        }
                        continue;
                    }
                    let d = xi - p.centre(j);
                    let r = d.norm();
                    let rhat = if r > 0.0 { d / r } else { d };
                    let c = kernel::pair(r, ai, p.radius[j]);
                    for a in 0..3 {
                        for b in 0..3 {
                            let iso = if a == b { c.tt_iso } else { 0.0 };
                            row[a * dim + col + b] += iso + c.tt_dyad * rhat[a] * rhat[b];
                        }
                    }
                }
            }
            row
        })
        .collect();
    Mat::from_fn(dim, dim, |r, c| rows[r / 3][(r % 3) * dim + c])
}

impl Preconditioner for TwoLevel {
    fn apply(&self, v: &[f64], z: &mut [f64]) {
        self.diagonal.apply(v, z);
        // Zᵀ v: the summed force of every group.
        let mut coarse = Mat::<f64>::zeros(3 * self.groups(), 1);
        for k in 0..self.n {
            for a in 0..3 {
                coarse[(3 * self.group[k] + a, 0)] += v[3 * k + a];
            }
        }
        let mean: Vec<f64> = (0..3 * self.groups())
            .map(|r| coarse[(r, 0)] / self.size[r / 3])
            .collect();
        self.coarse.solve_in_place(coarse.as_mut());
        // z = D (v − Π v) + Z E⁻¹ Zᵀ v on the force rows.
        for k in 0..self.n {
            for a in 0..3 {
                let r = 3 * self.group[k] + a;
                z[3 * k + a] += -self.diagonal.0[3 * k + a] * mean[r] + coarse[(r, 0)];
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
