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
//!   blocks (docs/PERFORMANCE_HISTORY.md). `E` is summed group to group
//!   through nested cells ([`coarse`]): exactly, pair by pair, for groups
//!   and cells near each other, by an expansion about their centroids for
//!   those far apart, so its cost grows like the number of groups squared
//!   plus N times the near cells' spheres, not like N²; it is factorised
//!   once (Cholesky, size 3 × groups, in single precision where `E`
//!   allows: [`Factors`]), the blocks each once, per configuration.

mod coarse;
mod local;

use crate::kernel;
use crate::kernel::wall::{WallPair, wall_blocks};
use crate::operator::Blocks;
use crate::particles::Particles;
use crate::solver::{Diagonal, Preconditioner};
use crate::threads::dense_parallelism;
use coarse::{Grid, GroupSums, Groups, members_of};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt;
use faer::linalg::solvers::{PartialPivLu, Solve};
use faer::{Mat, MatMut, MatRef};
use local::LocalBlocks;
use rayon::prelude::*;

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
            let [tt, _, _, rr] = wall_blocks::<f64, true, false>(&own).matrices(0.0, 0.0);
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
    /// flops and `E` at (3 × groups)² doubles. Default 1600 (at most a
    /// 4800² matrix, 176 MiB; the grid's cells give 1475 groups at 2·10⁴
    /// spheres, factorised with `E`'s assembly in about 1 s with 2
    /// threads). Measured (docs/PERFORMANCE_HISTORY.md, "A larger coarse
    /// space"), forces to 1e-3 on the tree at φ = 10%: at 2·10⁴ spheres
    /// 1126 groups (the bound 1200) took 24 GMRES iterations and 6.1 s,
    /// 1475 (1600) 16 and 5.3 s, 1818 (2000) 15 and 6.2 s: beyond, the
    /// factorisation costs more than the iterations it saves; at 10⁵
    /// spheres 40 → 37 iterations in the same time, peak memory 522 → 555
    /// MB (with `E` held once, [`Factors::new`]); at 10⁴ spheres, φ = 30%,
    /// 6N, on the direct sum to 1e-10, 52 → 47.
    pub max_groups: usize,
    /// Most spheres a block of the fine level may hold on average when each
    /// block is the union of the eight groups of a cell of twice their side
    /// (the fine level then nests in the coarse one). Default 96: up to
    /// about 2.4·10⁴ spheres at the group cap without rotation; with it
    /// the memory bound takes over from about 1.3·10⁴ spheres. Measured
    /// with GMRES on the direct sum to 1e-10 (docs/PERFORMANCE_HISTORY.md,
    /// "Blocks of eight groups"): 10⁴ spheres, φ = 30%, 6N: 67 iterations with cells of 16
    /// spheres, 60 with cells of 74, 51 with unions of eight groups (74
    /// spheres on average); at 2·10⁴ spheres, φ = 10%, 3N, unions of 140
    /// spheres took 35 iterations against 49, but their set-up (0.25 s)
    /// and larger solves per iteration cost more than they saved GMRES on
    /// the tree.
    pub union_spheres: f64,
    /// Most bytes the factors of the unions of eight groups may take.
    /// Default 256 MiB.
    pub block_memory: f64,
    /// Aimed-for spheres per local block (cells of a uniform grid) where
    /// unions of eight groups would hold more than [`Self::union_spheres`]
    /// or take more than [`Self::block_memory`].
    /// Default 16: measured at 2·10⁴ spheres, φ = 10%, forces to 1e-3 on
    /// the tree, single spheres (the self resistances) took 38 GMRES
    /// iterations, blocks of 16 took 33, of 32 no fewer.
    pub spheres_per_block: f64,
    /// `η` of [`coarse`]: groups (and cells) whose centroids are at least
    /// `η` times the sum of their extents apart have their Galerkin block
    /// expanded. Default 1, the least that keeps every pair's offset inside
    /// the expansion's radius of convergence; it changes nothing GMRES
    /// sees: at 2·10⁴ spheres, φ = 10%, η = 0.7, 1 and ∞ (every block
    /// exact) all took 49 iterations, and η = 1 sums `E` in a twentieth of
    /// the time of η = ∞ (docs/PERFORMANCE_HISTORY.md).
    pub separation: f64,
    /// Aimed-for spheres per cell of the finest level the Galerkin blocks
    /// are summed over ([`coarse`]). Default 2: the near blocks are summed
    /// pair by pair in cells this small.
    pub spheres_per_cell: f64,
}

impl Default for CoarseParams {
    fn default() -> Self {
        Self {
            spheres_per_group: 4.0,
            max_groups: 1600,
            union_spheres: 96.0,
            block_memory: 256.0 * 1024.0 * 1024.0,
            spheres_per_block: 16.0,
            separation: 1.0,
            spheres_per_cell: 2.0,
        }
    }
}

/// Self-resistance scaling plus a Galerkin coarse correction on groups of
/// neighbouring spheres (module documentation).
pub struct TwoLevel {
    local: LocalBlocks,
    n: usize,
    /// The spheres' groups (the coarse space) as the last of the nested
    /// levels their Galerkin mobility is summed over.
    groups: Groups,
    /// The factors of `E = Zᵀ M^tt Z`.
    coarse: Factors,
}

impl TwoLevel {
    /// The two-level preconditioner of the spheres `p`.
    pub fn new(p: &Particles, blocks: Blocks, params: &CoarseParams) -> Self {
        let coarse::Hierarchy {
            mut levels,
            of_sphere,
            top_keys,
        } = coarse::hierarchy(
            p,
            params.spheres_per_group,
            params.spheres_per_cell,
            params.max_groups,
        );
        let local = LocalBlocks::new(
            p,
            blocks,
            block_members(p, blocks, params, &of_sphere, &top_keys),
        );
        let sums = GroupSums::new(p, &levels, params.separation);
        let top = levels.len() - 1;
        let count = levels[top].len();
        let coarse = Factors::new(&CoarseMatrix { sums, top, count });
        let groups = coarse::of_spheres(levels.pop().expect("one level at least"), of_sphere);
        Self {
            local,
            n: p.len(),
            groups,
            coarse,
        }
    }

    /// Number of groups (coarse unknowns / 3).
    pub fn groups(&self) -> usize {
        self.groups.len()
    }
}

/// The spheres of every block of the fine level: the unions of eight
/// groups ([`coarse::unions_of_eight`]) if they hold at most
/// `params.union_spheres` spheres on average and their factors fit in
/// `params.block_memory`, else the cells of a grid that hold
/// `params.spheres_per_block` spheres on average. `of_sphere` is the group
/// of every sphere, `top_keys` the cell of every group.
fn block_members(
    p: &Particles,
    blocks: Blocks,
    params: &CoarseParams,
    of_sphere: &[usize],
    top_keys: &[[i64; 3]],
) -> Vec<Vec<usize>> {
    let (block, count) = coarse::unions_of_eight(of_sphere, top_keys);
    let unions = members_of(&block, count);
    let bytes = LocalBlocks::bytes(unions.iter().map(Vec::len), blocks);
    if p.len() as f64 <= params.union_spheres * count as f64 && bytes <= params.block_memory {
        return unions;
    }
    let (block, count) = Grid::of(p).groups(params.spheres_per_block);
    members_of(&block, count)
}

/// An element type the coarse matrix is filled and factored in.
trait Entry: faer::traits::RealField + Copy + Send {
    /// `x` rounded to this type.
    fn of(x: f64) -> Self;
}

impl Entry for f32 {
    fn of(x: f64) -> Self {
        x as f32
    }
}

impl Entry for f64 {
    fn of(x: f64) -> Self {
        x
    }
}

/// A symmetric matrix that writes its lower triangle in either precision.
trait Symmetric: Sync {
    /// Rows (and columns).
    fn dim(&self) -> usize;
    /// Writes the lower triangle, column-major, into `lower` (`dim × dim`),
    /// its upper triangle untouched.
    fn fill_lower<T: Entry>(&self, lower: &mut [T]);
}

/// The coarse matrix `E` of the `count` groups of level `top` of `sums`.
struct CoarseMatrix<'a> {
    sums: GroupSums<'a>,
    top: usize,
    count: usize,
}

impl Symmetric for CoarseMatrix<'_> {
    fn dim(&self) -> usize {
        3 * self.count
    }

    /// The 3 × 3 blocks `E_ab`, `a ≥ b`: every group's three columns in
    /// parallel. `E_ba = E_abᵀ` (module documentation of `coarse`), so the
    /// lower triangle is the whole of it.
    fn fill_lower<T: Entry>(&self, lower: &mut [T]) {
        let dim = self.dim();
        lower
            .par_chunks_mut(3 * dim)
            .enumerate()
            .for_each(|(b, columns)| {
                for a in b..self.count {
                    let block = self.sums.block(self.top, a, b);
                    for (c, column) in columns.chunks_exact_mut(dim).enumerate() {
                        for r in 0..3 {
                            column[3 * a + r] = T::of(block[(r, c)]);
                        }
                    }
                }
            });
    }
}

/// The factors of the coarse matrix `E`: Cholesky's, as `E` is symmetric
/// and, summed exactly, positive definite (`M` is, and `Z` has full rank),
/// computed in single precision where that succeeds: twice the vector
/// lanes, half the time (0.34 against 0.62–0.74 s at 4425 unknowns on 2
/// threads, docs/PERFORMANCE_HISTORY.md). The single-precision factor `L̃`,
/// widened, is kept and applied in double precision, so the coarse solve
/// is the exact inverse of `L̃ L̃ᵀ = E + ΔE` with
/// `|ΔE| ≤ γ_{n+1} |L̃| |L̃ᵀ|`, `γ_k = k u / (1 − k u)`, `u = 2⁻²⁴`
/// (Higham, *Accuracy and Stability of Numerical Algorithms*, Theorem
/// 10.3): a fixed linear operator, as GMRES with a right preconditioner
/// needs (rounding the solve itself in single precision would not be), and
/// a preconditioner needs no more than an inverse of `E` to a few digits:
/// the coarse correction's error is about `κ(E) ‖ΔE‖ / ‖E‖`. Where single
/// precision loses definiteness (`E` too ill-conditioned for it), the
/// factors are double precision's; with its far blocks expanded `E` could
/// in principle lose definiteness in double precision too, and then
/// partial-pivoting LU serves.
enum Factors {
    /// `L` of `E = L Lᵀ`, column-major in the lower triangle of a
    /// `dim × dim` matrix (the upper one zero).
    Cholesky {
        lower: Vec<f64>,
        dim: usize,
        /// Whether `lower` is a single-precision factor, widened.
        single: bool,
    },
    Lu(PartialPivLu<f64>),
}

impl Factors {
    /// The factors of the symmetric matrix `e` (module documentation of
    /// [`Factors`]). Cholesky's are computed where the matrix is, and the
    /// single-precision matrix takes the first half of the double-precision
    /// one's memory, so that `E` (176 MiB in double precision at the bound on
    /// groups) is held once.
    fn new(e: &impl Symmetric) -> Self {
        let dim = e.dim();
        let mut lower = vec![0.0; dim * dim];
        let single = &mut bytemuck::cast_slice_mut::<f64, f32>(&mut lower)[..dim * dim];
        e.fill_lower(single);
        if cholesky_in_place(single, dim) {
            widen_in_place(&mut lower, dim * dim);
            return Self::Cholesky {
                lower,
                dim,
                single: true,
            };
        }
        e.fill_lower(&mut lower);
        if cholesky_in_place(&mut lower, dim) {
            return Self::Cholesky {
                lower,
                dim,
                single: false,
            };
        }
        e.fill_lower(&mut lower);
        let whole = Mat::from_fn(dim, dim, |r, c| lower[r.max(c) + dim * r.min(c)]);
        drop(lower);
        Self::Lu(whole.partial_piv_lu())
    }

    /// How `E` was factored, for the summary.
    fn describe(&self) -> &'static str {
        match self {
            Self::Cholesky { single: true, .. } => "Cholesky in single precision",
            Self::Cholesky { single: false, .. } => "Cholesky",
            Self::Lu(_) => "LU",
        }
    }

    /// `E⁻¹ b`.
    fn solve(&self, b: &[f64]) -> Vec<f64> {
        let mut x = Mat::from_fn(b.len(), 1, |i, _| b[i]);
        match self {
            Self::Cholesky { lower, dim, .. } => llt::solve::solve_in_place(
                MatRef::from_column_major_slice(lower, *dim, *dim),
                x.as_mut(),
                dense_parallelism(),
                MemStack::new(&mut MemBuffer::new(StackReq::EMPTY)),
            ),
            Self::Lu(f) => f.solve_in_place(x.as_mut()),
        }
        (0..b.len()).map(|i| x[(i, 0)]).collect()
    }
}

/// Overwrites the lower triangle of the `dim × dim` matrix `lower`
/// (column-major) with `L` of its `L Lᵀ` and zeroes its upper triangle;
/// `false` if the matrix is not positive definite in precision `T`.
fn cholesky_in_place<T: Entry>(lower: &mut [T], dim: usize) -> bool {
    let par = dense_parallelism();
    let mut scratch = MemBuffer::new(llt::factor::cholesky_in_place_scratch::<T>(
        dim,
        par,
        Default::default(),
    ));
    let definite = llt::factor::cholesky_in_place(
        MatMut::from_column_major_slice_mut(lower, dim, dim),
        Default::default(),
        par,
        MemStack::new(&mut scratch),
        Default::default(),
    );
    // The factorisation may use the upper triangle as workspace.
    for (c, column) in lower.chunks_exact_mut(dim).enumerate() {
        column[..c].fill(T::of(0.0));
    }
    definite.is_ok()
}

/// Widens the `count` single-precision numbers that fill the first half of
/// `buffer`'s bytes to the `count` double-precision numbers of `buffer`, in
/// place: from the last, so that every number is read before its bytes are
/// written over (number `k` is written over the bytes of numbers `2k` and
/// `2k + 1`, which are read first for every `k ≥ 1`).
fn widen_in_place(buffer: &mut [f64], count: usize) {
    let bytes: &mut [u8] = bytemuck::cast_slice_mut(buffer);
    for k in (0..count).rev() {
        let single: [u8; 4] = bytes[4 * k..4 * k + 4].try_into().expect("four bytes");
        let double = f64::from(f32::from_ne_bytes(single));
        bytes[8 * k..8 * k + 8].copy_from_slice(&double.to_ne_bytes());
    }
}

/// `Zᵀ v`: the sums of the 3-vectors of `v` over the members of every one
/// of `count` groups, `group[k]` that of member `k`.
fn restrict(v: &[f64], group: &[usize], count: usize) -> Vec<f64> {
    let mut sums = vec![0.0; 3 * count];
    for (k, &g) in group.iter().enumerate() {
        for a in 0..3 {
            sums[3 * g + a] += v[3 * k + a];
        }
    }
    sums
}

/// `(I − Π) v = v − Z (ZᵀZ)⁻¹ Zᵀ v`, given `sums = Zᵀ v`: every member's
/// 3-vector less its group's mean.
fn remove_means(v: &[f64], sums: &[f64], groups: &Groups) -> Vec<f64> {
    let mut fine = v.to_vec();
    for (k, &g) in groups.of_member.iter().enumerate() {
        let size = groups.members[g].len() as f64;
        for a in 0..3 {
            fine[3 * k + a] -= sums[3 * g + a] / size;
        }
    }
    fine
}

/// `y += Z c`: every member's 3-vector gains its group's.
fn prolong_add(c: &[f64], group: &[usize], y: &mut [f64]) {
    for (k, &g) in group.iter().enumerate() {
        for a in 0..3 {
            y[3 * k + a] += c[3 * g + a];
        }
    }
}

impl Preconditioner for TwoLevel {
    fn apply(&self, v: &[f64], z: &mut [f64]) {
        // z = B⁻¹ (v − Π v) + Z E⁻¹ Zᵀ v, Π acting on the force rows.
        let forces = &v[..3 * self.n];
        let sums = restrict(forces, &self.groups.of_member, self.groups.len());
        let mut fine = remove_means(forces, &sums, &self.groups);
        fine.extend_from_slice(&v[3 * self.n..]);
        self.local.apply(&fine, z);
        let coarse = self.coarse.solve(&sums);
        prolong_add(&coarse, &self.groups.of_member, &mut z[..3 * self.n]);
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
    TwoLevel(Box<TwoLevel>),
}

impl ResistancePreconditioner {
    /// The preconditioner for the spheres `p`: two-level when it pays, self resistances otherwise.
    pub fn choose(p: &Particles, blocks: Blocks) -> Self {
        if p.len() >= TWO_LEVEL_FROM {
            Self::TwoLevel(Box::new(TwoLevel::new(p, blocks, &CoarseParams::default())))
        } else {
            Self::SelfResistance(self_resistance(p, blocks))
        }
    }
}

impl std::fmt::Display for ResistancePreconditioner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::SelfResistance(_) => write!(f, "self-resistance"),
            Self::TwoLevel(t) => write!(
                f,
                "two-level ({} groups, coarse {})",
                t.groups(),
                t.coarse.describe()
            ),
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

    /// Within the size and memory bounds every block of the fine level is
    /// the union of whole groups, at most eight, within both bounds; with
    /// either bound exceeded the blocks are the grid's cells of
    /// `spheres_per_block`. Either way every sphere is in exactly one block.
    #[test]
    fn blocks_are_unions_of_groups_within_their_bounds() {
        let p = Particles::from_spheres((0..512).map(|k| {
            let c = [k % 8, (k / 8) % 8, k / 64].map(|i| 2.5 * i as f64);
            ([c[0] + 0.1 * (k % 3) as f64, c[1], c[2]], 1.0)
        }));
        let params = CoarseParams::default();
        let h = coarse::hierarchy(
            &p,
            params.spheres_per_group,
            params.spheres_per_cell,
            params.max_groups,
        );
        let blocks = Blocks::from_rotation(true);
        let once = |members: &[Vec<usize>]| {
            let mut seen = vec![0; p.len()];
            members.iter().flatten().for_each(|&k| seen[k] += 1);
            seen.iter().all(|&s| s == 1)
        };
        let nested = block_members(&p, blocks, &params, &h.of_sphere, &h.top_keys);
        assert!(once(&nested));
        let group_count = h.top_keys.len();
        for block in &nested {
            let mut groups: Vec<usize> = block.iter().map(|&k| h.of_sphere[k]).collect();
            groups.sort_unstable();
            groups.dedup();
            assert!(groups.len() <= 8);
            let whole: usize = groups
                .iter()
                .map(|&g| h.of_sphere.iter().filter(|&&o| o == g).count())
                .sum();
            assert_eq!(whole, block.len(), "a block holds part of a group");
        }
        assert!(nested.len() < group_count, "{} blocks", nested.len());
        assert!(LocalBlocks::bytes(nested.iter().map(Vec::len), blocks) <= params.block_memory);

        let tight = CoarseParams {
            block_memory: 0.0,
            ..params
        };
        let cells = block_members(&p, blocks, &tight, &h.of_sphere, &h.top_keys);
        assert!(once(&cells));
        let (of_cell, count) = Grid::of(&p).groups(tight.spheres_per_block);
        assert_eq!(cells, members_of(&of_cell, count));
    }

    /// A 3 × 3 symmetric matrix from a function of its row and column.
    struct Small(fn(usize, usize) -> f64);

    impl Symmetric for Small {
        fn dim(&self) -> usize {
            3
        }

        fn fill_lower<T: Entry>(&self, lower: &mut [T]) {
            for c in 0..3 {
                for r in c..3 {
                    lower[r + 3 * c] = T::of((self.0)(r, c));
                }
            }
        }
    }

    /// A well-conditioned definite matrix takes single-precision Cholesky
    /// factors, one definite only in double precision (its two first rows
    /// differ by 1e-8, which single precision rounds away) double
    /// precision's, an indefinite one (what expanded far blocks could in
    /// principle make of `E`) LU's. Each solves its system to the backward
    /// error of its factorisation: `|b − E x| ≤ γ |E| |x|` row by row, with
    /// `γ` some units of the rounding of the precision factored in (2⁻²⁴,
    /// 2⁻⁵³) for these three unknowns.
    #[test]
    fn coarse_factors_solve_in_the_precision_the_matrix_allows() {
        let well: fn(usize, usize) -> f64 = |r, c| if r == c { 4.0 } else { 1.0 };
        let near_singular: fn(usize, usize) -> f64 = |r, c| match (r.min(c), r.max(c)) {
            (0, 1) => 1.0 - 1e-8,
            (2, 2) => 3.0,
            (a, b) if a == b => 1.0,
            _ => 0.0,
        };
        let indefinite: fn(usize, usize) -> f64 = |r, c| if r == c { -1.0 } else { 1.0 };
        for (entry, kind, rounding) in [
            (well, "single", 1e-6),
            (near_singular, "double", 1e-15),
            (indefinite, "LU", 1e-15),
        ] {
            let factors = Factors::new(&Small(entry));
            let chosen = match factors {
                Factors::Cholesky { single: true, .. } => "single",
                Factors::Cholesky { single: false, .. } => "double",
                Factors::Lu(_) => "LU",
            };
            assert_eq!(chosen, kind);
            let x = factors.solve(&[1.0, 2.0, 3.0]);
            for r in 0..3 {
                let row: f64 = (0..3).map(|c| entry(r, c) * x[c]).sum();
                let scale: f64 = (0..3).map(|c| (entry(r, c) * x[c]).abs()).sum();
                assert!(
                    (row - (r + 1) as f64).abs() <= rounding * scale,
                    "{kind}: row {r}: {row} (scale {scale})"
                );
            }
        }
    }
}
