//! Cartesian Taylor expansions of the Laplace potential `1/r`, of any order
//! `p`, for [`WIDTH`] potentials at once (the channels of
//! [`super::channels`], one per vector lane): the multipole (P2M), its
//! translation to a parent (M2M), its conversion to a local expansion
//! (M2L), the local expansion's translation to a child (L2L) and its
//! evaluation with first and second derivatives (L2P) (docs/MODEL.md §8).
//!
//! With multi-indices `m = (m₁, m₂, m₃)`, `|m| = m₁ + m₂ + m₃`,
//! `m! = m₁! m₂! m₃!`, `hᵐ = h₁^m₁ h₂^m₂ h₃^m₃` and `D_k(R) = ∂ᵏ(1/|R|)`:
//!
//! ```text
//! multipole about c:    M_m = Σ_j q_j (−δ_j)ᵐ/m!  + Σ_j Σ_i d_ji (−δ_j)^(m−e_i)/(m−e_i)!
//!                       φ(x) = Σ_m M_m D_m(x − c),   δ_j = y_j − c
//! M2M (child c', h = c' − c):   M_m ← Σ_{k≤m} M'_k (−h)^(m−k)/(m−k)!
//! M2L (R = c_t − c_s):          L_n = Σ_{|m| ≤ p−|n|} M_m D_{n+m}(R)
//!                               φ(c_t + z) = Σ_n L_n zⁿ/n!
//! L2L (child c', h = c' − c):   L'_k = Σ_{n≥k} L_n h^(n−k)/(n−k)!
//! ```
//!
//! for charges `q_j` and dipoles `d_j` (potential `d·∇_x (1/|x − y|)`), all
//! truncated at total degree `p`; a quadrupole `Σ_k Q_k ∂_k ∂_3` (of the
//! floor's images) adds `Q_ji (−δ_j)^(m−e_i−e₃)/(m−e_i−e₃)!` likewise. The derivatives obey the recurrence
//! (from `∇²(1/r) = 0` and Euler's relation; cf. Lindsay & Krasny,
//! J. Comput. Phys. 172 (2001))
//!
//! ```text
//! |k| r² D_k = −(2|k| − 1) Σ_i k_i R_i D_{k−e_i} − (|k| − 1) Σ_i k_i (k_i − 1) D_{k−2e_i}.
//! ```
//!
//! Multi-indices are stored in graded order (all of degree 0, then 1, …),
//! so the indices of degree at most `q` are a prefix of length
//! [`count`]`(q)`.
//!
//! The conversion uses that every `D_k` is harmonic,
//! `D_{k+2e₁} + D_{k+2e₂} + D_{k+2e₃} = 0`, so that only the `(q + 1)²`
//! indices with `m₃ ≤ 1` carry information (the independent components of a traceless tensor;
//! cf. Applequist, J. Phys. A 22 (1989), and Shanker & Huang, J. Comput.
//! Phys. 226 (2007)):
//!
//! ```text
//! reduced multipole:  for m₃ ≥ 2, highest m₃ first:
//!                     M_{m−2e₃+2e₁} −= M_m,  M_{m−2e₃+2e₂} −= M_m,  M_m ← 0
//! M2L:                L_n = Σ_{|m| ≤ p−|n|, m₃ ≤ 1} M_m D_{n+m}(R)   for n₃ ≤ 1
//! completed local:    L_n = −L_{n−2e₃+2e₁} − L_{n−2e₃+2e₂}           for n₃ ≥ 2
//! ```
//!
//! Each step is exact (it leaves `Σ_m M_m D_{n+m}` unchanged term by term
//! of one degree, and the truncated local expansion is itself a harmonic
//! polynomial), and the conversion costs `Σ_d (2d + 1)(p − d + 1)²` terms
//! instead of `C(p + 6, 6)`: 876 instead of 1716 at p = 7, 5551 instead of
//! 18564 at p = 12. The reduced indices are stored in graded order too, so
//! those of degree at most `q` are a prefix of length [`reduced_count`]`(q)`
//! and the M2L sum over `|m| ≤ p − |n|` runs over a contiguous run.

use crate::simd::{Real, Vector, WIDTH};

/// One coefficient of every channel.
pub(super) type Lanes = [f64; WIDTH];

/// Number of multi-indices of total degree at most `q`: `C(q + 3, 3)`.
pub(super) const fn count(q: usize) -> usize {
    (q + 1) * (q + 2) * (q + 3) / 6
}

/// Number of multi-indices of total degree at most `q` with `m₃ ≤ 1`:
/// `(q + 1)²`.
pub(super) const fn reduced_count(q: usize) -> usize {
    (q + 1) * (q + 1)
}

/// The index tables of one expansion order, built once per tree.
#[derive(Debug)]
pub(super) struct Plan {
    order: usize,
    /// `monomial_step[m] = (k, axis, 1/m_axis)` with `m = k + e_axis`, for
    /// every `m` but 0: `hᵐ/m! = h^k/k! · h_axis / m_axis`.
    monomial_step: Vec<(u32, u8, f64)>,
    /// The derivative recurrence of every `k` but 0, as terms `(index of
    /// k − e_i or k − 2e_i, coefficient, axis i or 3 for none)`, in runs
    /// `recurrence_runs[k]` of `recurrence`.
    recurrence: Vec<(u32, f64, u8)>,
    recurrence_runs: Vec<(u32, u32)>,
    /// The derivatives the conversion reads, `k₃ ≤ 2`, in graded order (so
    /// each one's recurrence reads only earlier ones).
    conversion_derivatives: Vec<u32>,
    /// The full index of every reduced index (`m₃ ≤ 1`), in graded order.
    reduced: Vec<u32>,
    /// `(m, m − 2e₃ + 2e₁, m − 2e₃ + 2e₂)` for every `m` with `m₃ ≥ 2`,
    /// highest `m₃` first: the steps that reduce a multipole.
    reduction: Vec<(u32, u32, u32)>,
    /// `(n, n − 2e₃ + 2e₁, n − 2e₃ + 2e₂)` for every `n` with `n₃ ≥ 2`,
    /// lowest `n₃` first: the steps that complete a local expansion.
    completion: Vec<(u32, u32, u32)>,
    /// The M2L sums in blocks of [`M2L_BLOCK`] reduced local coefficients
    /// `n` of one degree `d`, which share the reduced multipole terms `m = 0
    /// .. reduced_count(p − d)`: each block's run of `m2l_sum` holds, for
    /// every `m`, the full indices of the block's `n + m` (padding repeats
    /// the block's first `n`).
    m2l_blocks: Vec<M2lBlock>,
    m2l_sum: Vec<[u32; M2L_BLOCK]>,
    /// M2M from a reduced child: for every `m` (full index), a run
    /// `m2m_runs[m]` of `m2m_terms`, `(reduced index of k, index of m − k)`
    /// for every `k ≤ m` with `k₃ ≤ 1`.
    m2m_runs: Vec<(u32, u32)>,
    m2m_terms: Vec<(u32, u32)>,
    /// L2L into the reduced coefficients: for every reduced `k`, a run
    /// `l2l_runs[k]` of `l2l_terms`, `(index of n, index of n − k)` for
    /// every `n ≥ k` with `|n| ≤ p`.
    l2l_runs: Vec<(u32, u32)>,
    l2l_terms: Vec<(u32, u32)>,
    /// `index of n + e_a` for `n` of degree ≤ p − 1, and of `n + e_a + e_b`
    /// (`ab` = xx, yy, zz, xy, xz, yz) for degree ≤ p − 2.
    plus_one: [Vec<u32>; 3],
    plus_two: [Vec<u32>; 6],
}

/// Where the multi-index `m` is stored in graded order: after every index
/// of lower degree `d`, then by falling `m₁`, then by falling `m₂`.
pub(super) const fn index_of(m: [usize; 3]) -> usize {
    let d = m[0] + m[1] + m[2];
    let below = if d == 0 { 0 } else { count(d - 1) };
    below + (d - m[0]) * (d - m[0] + 1) / 2 + (d - m[0] - m[1])
}

/// One source of a multipole: its offset from the cell's centre, its
/// charge in every channel, a dipole (of one channel) and, for the floor's
/// images, a second dipole and a quadrupole of another channel
/// ([`Plan::p2m`]).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct PointSource {
    pub(super) delta: [f64; 3],
    pub(super) charges: Lanes,
    pub(super) dipole: [f64; 3],
    /// A dipole of the channel [`SourceLanes::second`].
    pub(super) second_dipole: [f64; 3],
    /// `Q_k` of the quadrupole `Σ_k Q_k ∂_k ∂_3` of the channel
    /// [`SourceLanes::second`] (potential `Σ_k Q_k ∂ₓ_k ∂ₓ_3 (1/|x − y|)`).
    pub(super) z_quadrupole: [f64; 3],
}

/// Which channels carry the sources' dipoles and quadrupoles.
#[derive(Clone, Copy, Debug)]
pub(super) struct SourceLanes {
    /// The channel of [`PointSource::dipole`].
    pub(super) dipole: usize,
    /// The channel of [`PointSource::second_dipole`] and
    /// [`PointSource::z_quadrupole`], if the sources have them.
    pub(super) second: Option<usize>,
}

/// Sources per step of [`Plan::p2m`].
pub(super) const P2M_CHUNK: usize = 4;

/// Local coefficients per M2L block.
const M2L_BLOCK: usize = 2;

/// Channels per pass of the M2L sums.
const CHANNEL_GROUP: usize = 4;

/// [`M2L_BLOCK`] local coefficients of one degree (their reduced indices)
/// and where their sums are listed.
#[derive(Debug)]
struct M2lBlock {
    slots: [u32; M2L_BLOCK],
    used: usize,
    start: usize,
    terms: usize,
}

/// The pairs `(a, b)` of the packed symmetric second derivatives.
pub(super) const PAIRS: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];

impl Plan {
    /// The tables of expansions truncated at total degree `order`.
    pub(super) fn new(order: usize) -> Self {
        let p = order;
        let mut indices = Vec::with_capacity(count(p));
        for degree in 0..=p {
            for a in (0..=degree).rev() {
                for b in (0..=degree - a).rev() {
                    indices.push([a, b, degree - a - b]);
                }
            }
        }
        debug_assert!(indices.iter().enumerate().all(|(k, &m)| index_of(m) == k));
        let index = |m: [usize; 3]| index_of(m) as u32;
        let minus = |m: [usize; 3], axis: usize, by: usize| {
            let mut k = m;
            k[axis] -= by;
            k
        };
        let mut monomial_step = vec![(0, 0, 0.0)];
        let mut recurrence = Vec::new();
        let mut recurrence_runs = vec![(0, 0)];
        for &m in &indices[1..] {
            let axis = (0..3).find(|&i| m[i] > 0).expect("m is not 0");
            monomial_step.push((index(minus(m, axis, 1)), axis as u8, 1.0 / m[axis] as f64));
            let degree = (m[0] + m[1] + m[2]) as f64;
            let start = recurrence.len() as u32;
            for i in 0..3 {
                let ki = m[i] as f64;
                if m[i] >= 1 {
                    let c = -(2.0 * degree - 1.0) * ki / degree;
                    recurrence.push((index(minus(m, i, 1)), c, i as u8));
                }
                if m[i] >= 2 {
                    let c = -(degree - 1.0) * ki * (ki - 1.0) / degree;
                    recurrence.push((index(minus(m, i, 2)), c, 3));
                }
            }
            recurrence_runs.push((start, recurrence.len() as u32));
        }
        let reduced_indices: Vec<[usize; 3]> =
            indices.iter().copied().filter(|m| m[2] <= 1).collect();
        debug_assert!((0..=p).all(|q| {
            reduced_indices
                .iter()
                .filter(|m| m[0] + m[1] + m[2] <= q)
                .count()
                == reduced_count(q)
        }));
        let reduced = reduced_indices.iter().map(|&m| index(m)).collect();
        let traced = |m: &[usize; 3]| {
            let mut a = minus(*m, 2, 2);
            let mut b = a;
            a[0] += 2;
            b[1] += 2;
            (index(*m), index(a), index(b))
        };
        let mut by_third: Vec<[usize; 3]> = indices.iter().copied().filter(|m| m[2] >= 2).collect();
        by_third.sort_by_key(|m| m[2]);
        let completion = by_third.iter().map(traced).collect();
        let reduction = by_third.iter().rev().map(traced).collect();
        let conversion_derivatives = indices
            .iter()
            .filter(|m| m[2] <= 2)
            .map(|&m| index(m))
            .collect();
        let mut m2l_blocks = Vec::new();
        let mut m2l_sum = Vec::new();
        for d in 0..=p {
            let first = if d == 0 { 0 } else { reduced_count(d - 1) };
            let of_degree: Vec<usize> = (first..reduced_count(d)).collect();
            for group in of_degree.chunks(M2L_BLOCK) {
                let slots = std::array::from_fn(|q| *group.get(q).unwrap_or(&group[0]));
                let terms = reduced_count(p - d);
                let start = m2l_sum.len();
                for m in &reduced_indices[..terms] {
                    m2l_sum.push(slots.map(|slot: usize| {
                        let n = reduced_indices[slot];
                        index([n[0] + m[0], n[1] + m[1], n[2] + m[2]])
                    }));
                }
                m2l_blocks.push(M2lBlock {
                    slots: slots.map(|slot| slot as u32),
                    used: group.len(),
                    start,
                    terms,
                });
            }
        }
        let below_or_at = |k: &[usize; 3], m: &[usize; 3]| (0..3).all(|i| k[i] <= m[i]);
        let difference =
            |m: &[usize; 3], k: &[usize; 3]| index([m[0] - k[0], m[1] - k[1], m[2] - k[2]]);
        let mut m2m_runs = Vec::with_capacity(indices.len());
        let mut m2m_terms = Vec::new();
        for m in &indices {
            let start = m2m_terms.len() as u32;
            for (slot, k) in reduced_indices.iter().enumerate() {
                if below_or_at(k, m) {
                    m2m_terms.push((slot as u32, difference(m, k)));
                }
            }
            m2m_runs.push((start, m2m_terms.len() as u32));
        }
        let mut l2l_runs = Vec::with_capacity(reduced_indices.len());
        let mut l2l_terms = Vec::new();
        for k in &reduced_indices {
            let start = l2l_terms.len() as u32;
            for n in &indices {
                if below_or_at(k, n) {
                    l2l_terms.push((index(*n), difference(n, k)));
                }
            }
            l2l_runs.push((start, l2l_terms.len() as u32));
        }
        let below = |q: Option<usize>| q.map_or(0, count);
        let plus_one = [0, 1, 2].map(|a| {
            indices[..below(p.checked_sub(1))]
                .iter()
                .map(|n| {
                    let mut k = *n;
                    k[a] += 1;
                    index(k)
                })
                .collect()
        });
        let plus_two = PAIRS.map(|(a, b)| {
            indices[..below(p.checked_sub(2))]
                .iter()
                .map(|n| {
                    let mut k = *n;
                    k[a] += 1;
                    k[b] += 1;
                    index(k)
                })
                .collect()
        });
        Self {
            order,
            monomial_step,
            recurrence,
            recurrence_runs,
            conversion_derivatives,
            reduced,
            reduction,
            completion,
            m2l_blocks,
            m2l_sum,
            m2m_runs,
            m2m_terms,
            l2l_runs,
            l2l_terms,
            plus_one,
            plus_two,
        }
    }

    /// Multiply-adds of one M2L of `channels` potentials as executed: the
    /// reduced pairs `(n, m)` with `|n| + |m| ≤ p`, the `n` padded to
    /// blocks of [`M2L_BLOCK`].
    pub(super) fn conversion_multiply_adds(&self, channels: usize) -> usize {
        self.m2l_blocks
            .iter()
            .map(|b| b.terms * M2L_BLOCK)
            .sum::<usize>()
            * channels
    }

    /// Coefficients per expansion.
    pub(super) fn len(&self) -> usize {
        count(self.order)
    }

    /// Coefficients per reduced multipole.
    pub(super) fn reduced_len(&self) -> usize {
        reduced_count(self.order)
    }

    /// The reduced form of the multipole `full` (of [`Self::len`]
    /// coefficients, which it overwrites) into `out` (of
    /// [`Self::reduced_len`]): the same potential far away, from the
    /// indices with `m₃ ≤ 1` alone.
    pub(super) fn reduce(&self, full: &mut [Lanes], out: &mut [Lanes]) {
        for &(m, a, b) in &self.reduction {
            let moved = full[m as usize];
            for c in 0..WIDTH {
                full[a as usize][c] -= moved[c];
                full[b as usize][c] -= moved[c];
            }
        }
        for (o, &m) in out.iter_mut().zip(&self.reduced) {
            *o = full[m as usize];
        }
    }

    /// Fills in the coefficients with `n₃ ≥ 2` of a local expansion from
    /// those with `n₃ ≤ 1`, which alone the conversion adds to.
    pub(super) fn complete(&self, local: &mut [Lanes]) {
        for &(n, a, b) in &self.completion {
            let (la, lb) = (local[a as usize], local[b as usize]);
            local[n as usize] = std::array::from_fn(|c| -la[c] - lb[c]);
        }
    }

    /// `hᵐ/m!` for every `m`, into `out` (length [`Self::len`]), lane by
    /// lane.
    #[inline(always)]
    pub(super) fn monomials<T: Real>(&self, h: [T; 3], out: &mut [T]) {
        out[0] = T::splat(1.0);
        for k in 1..out.len() {
            let (prev, axis, inv) = self.monomial_step[k];
            out[k] = out[prev as usize] * h[axis as usize] * T::splat(inv);
        }
    }

    /// `D_k(R) = ∂ᵏ(1/|R|)` for every `k`, into `out` (length
    /// [`Self::len`]).
    #[cfg(test)]
    fn derivatives(&self, r: [f64; 3], out: &mut [f64]) {
        let all: Vec<u32> = (0..self.len() as u32).collect();
        self.derivatives_at(r, &all, out);
    }

    /// `D_k(R) = ∂ᵏ(1/|R|)` for the indices `which` (graded order, closed
    /// under the recurrence, starting with 0), into `out` (length
    /// [`Self::len`]; the others are left alone), lane by lane.
    #[inline(always)]
    fn derivatives_at<V: Real>(&self, r: [V; 3], which: &[u32], out: &mut [V]) {
        let r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
        let inv_r = r2.inv_sqrt();
        let inv_r2 = inv_r * inv_r;
        let rr = [r[0], r[1], r[2], V::splat(1.0)];
        out[0] = inv_r;
        for &k in &which[1..] {
            let k = k as usize;
            let (s, e) = self.recurrence_runs[k];
            let mut sum = V::splat(0.0);
            for &(prev, c, axis) in &self.recurrence[s as usize..e as usize] {
                sum = (V::splat(c) * rr[axis as usize]).mul_add(out[prev as usize], sum);
            }
            out[k] = sum * inv_r2;
        }
    }

    /// Adds the multipoles about the cell centre of `sources` to `m`: each
    /// source's charges in every channel, its dipole in the channel
    /// `lanes.dipole` alone, its second dipole and quadrupole in
    /// `lanes.second`. `scratch` holds [`P2M_CHUNK`] × [`Self::len`]
    /// values. The sources are taken [`P2M_CHUNK`] at a time, so that each
    /// coefficient is loaded and stored once per chunk.
    #[inline(always)]
    pub(super) fn p2m<V: Vector>(
        &self,
        sources: &[PointSource],
        lanes: SourceLanes,
        scratch: &mut [f64],
        m: &mut [Lanes],
    ) {
        let len = self.len();
        for chunk in sources.chunks(P2M_CHUNK) {
            let mut charges = [V::splat(0.0); P2M_CHUNK];
            let mut dipoles = [[0.0; 3]; P2M_CHUNK];
            for (j, w) in scratch.chunks_exact_mut(len).take(P2M_CHUNK).enumerate() {
                match chunk.get(j) {
                    Some(s) => {
                        self.monomials([-s.delta[0], -s.delta[1], -s.delta[2]], w);
                        charges[j] = V::load(&s.charges);
                        dipoles[j] = s.dipole;
                    }
                    None => w.fill(0.0),
                }
            }
            for (k, mk) in m.iter_mut().enumerate() {
                let mut acc = V::load(mk);
                for (j, q) in charges.iter().enumerate() {
                    acc = V::splat(scratch[j * len + k]).mul_add(*q, acc);
                }
                *mk = acc.store();
            }
            let first = self.plus_one.each_ref().map(Vec::as_slice);
            self.add_moments(&dipoles, first, scratch, lanes.dipole, m);
            if let Some(lane) = lanes.second {
                let moments = |of: fn(&PointSource) -> [f64; 3]| {
                    let mut v = [[0.0; 3]; P2M_CHUNK];
                    for (vj, s) in v.iter_mut().zip(chunk) {
                        *vj = of(s);
                    }
                    v
                };
                let second = moments(|s| s.second_dipole);
                self.add_moments(&second, first, scratch, lane, m);
                // Q_k ∂_k ∂_3: the second derivatives xz, yz, zz of PAIRS.
                let z_pairs = [4, 5, 2].map(|ab| self.plus_two[ab].as_slice());
                let quadrupoles = moments(|s| s.z_quadrupole);
                self.add_moments(&quadrupoles, z_pairs, scratch, lane, m);
            }
        }
    }

    /// Adds to channel `lane` of `m` the moments `Σ_a v_ja ∂_a` of the
    /// sources of a chunk whose monomials `(−δ_j)ⁿ/n!` `scratch` holds:
    /// `M_{n + e(a)} += v_ja (−δ_j)ⁿ/n!`, with `plus[a][n]` the index of
    /// `n + e(a)` (a derivative of first or second order).
    fn add_moments(
        &self,
        v: &[[f64; 3]; P2M_CHUNK],
        plus: [&[u32]; 3],
        scratch: &[f64],
        lane: usize,
        m: &mut [Lanes],
    ) {
        let len = self.len();
        for (a, plus) in plus.iter().enumerate() {
            for (n, &target) in plus.iter().enumerate() {
                let mut sum = 0.0;
                for (j, vj) in v.iter().enumerate() {
                    sum += vj[a] * scratch[j * len + n];
                }
                m[target as usize][lane] += sum;
            }
        }
    }

    /// Adds the reduced multipole `child` ([`Self::reduce`]), about a centre
    /// `h` from the parent's, to the parent's full multipole `parent`: the
    /// same potential far away as the child's full multipole would give.
    /// One sum per parent coefficient, kept in registers.
    #[inline(always)]
    pub(super) fn m2m<V: Vector>(
        &self,
        h: [f64; 3],
        child: &[Lanes],
        scratch: &mut [f64],
        parent: &mut [Lanes],
    ) {
        self.monomials([-h[0], -h[1], -h[2]], scratch);
        for (pm, &(s, e)) in parent.iter_mut().zip(&self.m2m_runs) {
            let mut acc = V::load(pm);
            for &(k, diff) in &self.m2m_terms[s as usize..e as usize] {
                acc = V::splat(scratch[diff as usize]).mul_add(V::load(&child[k as usize]), acc);
            }
            *pm = acc.store();
        }
    }

    /// Fills the lanes of `batch` with the reduced multipoles `cells` (at
    /// most [`WIDTH`], lane `s` from `cells[s]`, the rest zero), their
    /// channels `0 .. C`.
    #[inline(always)]
    pub(super) fn load_batch<V: Vector, const C: usize>(
        &self,
        cells: &[&[Lanes]],
        batch: &mut Conversions<V, C>,
    ) {
        for (k, coefficient) in batch.multipoles.iter_mut().enumerate() {
            for (c, channel) in coefficient.iter_mut().enumerate() {
                let mut lanes = [0.0; WIDTH];
                for (lane, cell) in lanes.iter_mut().zip(cells) {
                    *lane = cell[k][c];
                }
                *channel = V::load(&lanes);
            }
        }
    }

    /// Adds, lane by lane, the local expansions about `c_t` of the reduced
    /// multipoles ([`Self::reduce`]) in `batch` about the centres `c_s`,
    /// `r = c_t − c_s` (one per lane), to the batch's sums of the local
    /// coefficients with `n₃ ≤ 1` ([`Self::add_conversions`] then adds them
    /// to the expansion, [`Self::complete`] fills in the others). One
    /// vector lane per far cell: the derivatives of `1/r` and every term of
    /// the sum serve [`WIDTH`] conversions at once.
    #[inline(always)]
    pub(super) fn m2l<V: Vector, const C: usize>(&self, r: [V; 3], batch: &mut Conversions<V, C>) {
        self.derivatives_at(r, &self.conversion_derivatives, &mut batch.derivatives);
        self.accumulate::<V, C, 0>(batch);
        if C > CHANNEL_GROUP {
            self.accumulate::<V, C, CHANNEL_GROUP>(batch);
        }
    }

    /// The sums of [`Self::m2l`] for the channels `FIRST ..` (at most
    /// [`CHANNEL_GROUP`] of them), so that the sums of one block stay in
    /// sixteen AVX2 registers.
    #[inline(always)]
    fn accumulate<V: Vector, const C: usize, const FIRST: usize>(
        &self,
        batch: &mut Conversions<V, C>,
    ) {
        let channels = (C - FIRST).min(CHANNEL_GROUP);
        let d = &batch.derivatives;
        for block in &self.m2l_blocks {
            let mut acc = [[V::splat(0.0); CHANNEL_GROUP]; M2L_BLOCK];
            let sums = &self.m2l_sum[block.start..block.start + block.terms];
            for (mk, nm) in batch.multipoles.iter().zip(sums) {
                for q in 0..M2L_BLOCK {
                    let dq = d[nm[q] as usize];
                    for g in 0..channels {
                        acc[q][g] = dq.mul_add(mk[FIRST + g], acc[q][g]);
                    }
                }
            }
            for (slot, sum) in block.slots.iter().zip(&acc).take(block.used) {
                let total = &mut batch.sums[*slot as usize];
                for g in 0..channels {
                    total[FIRST + g] = total[FIRST + g] + sum[g];
                }
            }
        }
    }

    /// Adds the conversions summed in `batch` (all lanes) to the
    /// coefficients with `n₃ ≤ 1` of `local`, and empties the sums.
    /// Inlined: a call would be compiled without the caller's vector
    /// instructions, and its lane sums and splats would each be a call.
    #[inline(always)]
    pub(super) fn add_conversions<V: Vector, const C: usize>(
        &self,
        batch: &mut Conversions<V, C>,
        local: &mut [Lanes],
    ) {
        for (total, &n) in batch.sums.iter_mut().zip(&self.reduced) {
            for c in 0..C {
                local[n as usize][c] += total[c].sum();
                total[c] = V::splat(0.0);
            }
        }
    }

    /// Adds the local expansion `parent`, translated to a child's centre `h`
    /// from the parent's, to the coefficients with `n₃ ≤ 1` of the child's
    /// `child` ([`Self::complete`] fills in the others). One sum per child
    /// coefficient, kept in registers.
    #[inline(always)]
    pub(super) fn l2l<V: Vector>(
        &self,
        h: [f64; 3],
        parent: &[Lanes],
        scratch: &mut [f64],
        child: &mut [Lanes],
    ) {
        self.monomials(h, scratch);
        for (&k, &(s, e)) in self.reduced.iter().zip(&self.l2l_runs) {
            let ck = &mut child[k as usize];
            let mut acc = V::load(ck);
            for &(n, diff) in &self.l2l_terms[s as usize..e as usize] {
                acc = V::splat(scratch[diff as usize]).mul_add(V::load(&parent[n as usize]), acc);
            }
            *ck = acc.store();
        }
    }

    /// The local expansion `local` at [`WIDTH`] points `z` from its centre,
    /// one per lane: the value, the gradient and the second derivatives
    /// (packed as [`PAIRS`]) of the channels `0 .. C`. `scratch` holds
    /// [`Self::len`] values.
    #[inline(always)]
    pub(super) fn l2p<V: Vector, const C: usize>(
        &self,
        z: [V; 3],
        local: &[Lanes],
        scratch: &mut [V],
    ) -> Evaluation<V, C> {
        self.monomials(z, scratch);
        // Plain loops, no closures: this must inline into the caller compiled
        // with the vector instructions.
        let zero = V::splat(0.0);
        let mut value = [zero; C];
        for (l, &w) in local.iter().zip(scratch.iter()) {
            for c in 0..C {
                value[c] = w.mul_add(V::splat(l[c]), value[c]);
            }
        }
        let mut gradient = [[zero; C]; 3];
        for (g, plus) in gradient.iter_mut().zip(&self.plus_one) {
            for (&k, &w) in plus.iter().zip(scratch.iter()) {
                let l = &local[k as usize];
                for c in 0..C {
                    g[c] = w.mul_add(V::splat(l[c]), g[c]);
                }
            }
        }
        let mut second = [[zero; C]; 6];
        for (h, plus) in second.iter_mut().zip(&self.plus_two) {
            for (&k, &w) in plus.iter().zip(scratch.iter()) {
                let l = &local[k as usize];
                for c in 0..C {
                    h[c] = w.mul_add(V::splat(l[c]), h[c]);
                }
            }
        }
        Evaluation {
            value,
            gradient,
            second,
        }
    }
}

/// The working storage of one cell's conversions ([`Plan::m2l`]): up to
/// [`WIDTH`] far cells' reduced multipoles, one per lane, channels `0 ..
/// C`; the derivatives of `1/r`; the lanes' sums of the local coefficients
/// with `n₃ ≤ 1`, in reduced order.
pub(super) struct Conversions<V, const C: usize> {
    pub(super) multipoles: Vec<[V; C]>,
    derivatives: Vec<V>,
    sums: Vec<[V; C]>,
}

impl<V: Vector, const C: usize> Conversions<V, C> {
    /// Zeroed storage for the expansions of `plan`.
    #[inline(always)]
    pub(super) fn new(plan: &Plan) -> Self {
        let zero = V::splat(0.0);
        Self {
            multipoles: vec![[zero; C]; plan.reduced_len()],
            derivatives: vec![zero; plan.len()],
            sums: vec![[zero; C]; plan.reduced_len()],
        }
    }
}

/// A local expansion evaluated at [`WIDTH`] points, one per lane: channel
/// `c` of the value, of the gradient's component `a` and of the second
/// derivative `ab` are `value[c]`, `gradient[a][c]`, `second[ab][c]`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Evaluation<V, const C: usize> {
    pub(super) value: [V; C],
    pub(super) gradient: [[V; C]; 3],
    /// `∂_a ∂_b` for the pairs of [`PAIRS`].
    pub(super) second: [[V; C]; 6],
}

#[cfg(test)]
mod tests {
    //! Every translation against the direct evaluation of the potentials it
    //! represents, at an order where the truncation error is far below the
    //! tolerance (separation ratio 1/4 at order 14: 4⁻¹⁵ ≈ 1e-9).

    use super::*;
    use crate::simd::Portable;

    const ORDER: usize = 14;

    /// The channel that carries the sources' dipoles.
    const DIPOLE_LANE: usize = 4;
    /// The channel that carries the second dipoles and the quadrupoles.
    const SECOND_LANE: usize = 6;

    /// A charge in every channel, a dipole in [`DIPOLE_LANE`], and a second
    /// dipole and a quadrupole `Σ_k Q_k ∂_k ∂_3` in [`SECOND_LANE`].
    struct Source {
        y: [f64; 3],
        q: Lanes,
        d: [f64; 3],
        d2: [f64; 3],
        zq: [f64; 3],
    }

    fn sources(centre: [f64; 3], spread: f64) -> Vec<Source> {
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        (0..20)
            .map(|_| Source {
                y: [0, 1, 2].map(|k| centre[k] + spread * next()),
                q: [0; WIDTH].map(|_| next()),
                d: [0, 1, 2].map(|_| next()),
                d2: [0, 1, 2].map(|_| next()),
                zq: [0, 1, 2].map(|_| next()),
            })
            .collect()
    }

    /// The exact potential, gradient and second derivatives at `x`.
    fn exact(sources: &[Source], x: [f64; 3]) -> (Lanes, [Lanes; 3], [Lanes; 6]) {
        let (mut v, mut g, mut h) = ([0.0; WIDTH], [[0.0; WIDTH]; 3], [[0.0; WIDTH]; 6]);
        // Derivatives of 1/|x − y| with respect to x to fourth order, by the
        // same recurrence (checked against closed forms in
        // `derivatives_match_closed_forms`).
        let plan = Plan::new(4);
        let mut d = vec![0.0; plan.len()];
        for s in sources {
            plan.derivatives([x[0] - s.y[0], x[1] - s.y[1], x[2] - s.y[2]], &mut d);
            let e = |m: [usize; 3]| d[index_of(m)];
            let plus = |m: [usize; 3], a: usize| {
                let mut k = m;
                k[a] += 1;
                k
            };
            for c in 0..WIDTH {
                let moments = |m: [usize; 3]| match c {
                    DIPOLE_LANE => (0..3).map(|a| s.d[a] * e(plus(m, a))).sum::<f64>(),
                    SECOND_LANE => (0..3)
                        .map(|a| s.d2[a] * e(plus(m, a)) + s.zq[a] * e(plus(plus(m, a), 2)))
                        .sum::<f64>(),
                    _ => 0.0,
                };
                v[c] += s.q[c] * e([0, 0, 0]) + moments([0, 0, 0]);
                for (a, ga) in g.iter_mut().enumerate() {
                    let m = plus([0, 0, 0], a);
                    ga[c] += s.q[c] * e(m) + moments(m);
                }
                for (ab, &(a, b)) in PAIRS.iter().enumerate() {
                    let m = plus(plus([0, 0, 0], a), b);
                    h[ab][c] += s.q[c] * e(m) + moments(m);
                }
            }
        }
        (v, g, h)
    }

    fn multipole(plan: &Plan, sources: &[Source], centre: [f64; 3]) -> Vec<Lanes> {
        let mut m = vec![[0.0; WIDTH]; plan.len()];
        let mut scratch = vec![0.0; P2M_CHUNK * plan.len()];
        let points: Vec<PointSource> = sources
            .iter()
            .map(|s| PointSource {
                delta: [0, 1, 2].map(|k| s.y[k] - centre[k]),
                charges: s.q,
                dipole: s.d,
                second_dipole: s.d2,
                z_quadrupole: s.zq,
            })
            .collect();
        let lanes = SourceLanes {
            dipole: DIPOLE_LANE,
            second: Some(SECOND_LANE),
        };
        plan.p2m::<Portable>(&points, lanes, &mut scratch, &mut m);
        m
    }

    /// The local expansion about `c_s + r` of the multipole `m` about
    /// `c_s`: reduced, converted and completed, as the tree does it.
    fn converted(plan: &Plan, r: [f64; 3], m: &[Lanes]) -> Vec<Lanes> {
        converted_together(plan, &[(r, m)])
    }

    /// The sum of the local expansions of several multipoles, converted in
    /// the lanes of one batch.
    fn converted_together(plan: &Plan, far: &[([f64; 3], &[Lanes])]) -> Vec<Lanes> {
        let reduced: Vec<Vec<Lanes>> = far
            .iter()
            .map(|(_, m)| {
                let mut full = m.to_vec();
                let mut out = vec![[0.0; WIDTH]; plan.reduced_len()];
                plan.reduce(&mut full, &mut out);
                out
            })
            .collect();
        let cells: Vec<&[Lanes]> = reduced.iter().map(|m| m.as_slice()).collect();
        let mut batch = Conversions::<Portable, WIDTH>::new(plan);
        plan.load_batch(&cells, &mut batch);
        // Padding lanes take the first lane's distance: zero multipoles,
        // finite derivatives.
        let r = [0, 1, 2].map(|a| {
            let mut lanes = [far[0].0[a]; WIDTH];
            for (lane, (r, _)) in lanes.iter_mut().zip(far) {
                *lane = r[a];
            }
            Portable::load(&lanes)
        });
        plan.m2l(r, &mut batch);
        let mut local = vec![[0.0; WIDTH]; plan.len()];
        plan.add_conversions(&mut batch, &mut local);
        plan.complete(&mut local);
        local
    }

    /// The local expansion `local` at `z` (in every lane): value, gradient
    /// and second derivatives of every channel.
    fn evaluated(plan: &Plan, local: &[Lanes], z: [f64; 3]) -> (Lanes, [Lanes; 3], [Lanes; 6]) {
        let mut scratch = vec![Portable::splat(0.0); plan.len()];
        let e = plan.l2p::<Portable, WIDTH>(z.map(Portable::splat), local, &mut scratch);
        let first_lane = |channels: &[Portable; WIDTH]| channels.map(|c| c.store()[0]);
        (
            first_lane(&e.value),
            e.gradient.each_ref().map(first_lane),
            e.second.each_ref().map(first_lane),
        )
    }

    /// The multipole's potential at `x` directly: `Σ_m M_m D_m(x − c)`.
    fn multipole_value(plan: &Plan, m: &[Lanes], centre: [f64; 3], x: [f64; 3]) -> Lanes {
        let mut d = vec![0.0; plan.len()];
        plan.derivatives([0, 1, 2].map(|k| x[k] - centre[k]), &mut d);
        let mut v = [0.0; WIDTH];
        for (mk, dk) in m.iter().zip(&d) {
            for c in 0..WIDTH {
                v[c] += mk[c] * dk;
            }
        }
        v
    }

    fn relative(approx: &[f64], exact: &[f64]) -> f64 {
        let diff: f64 = approx.iter().zip(exact).map(|(a, e)| (a - e).powi(2)).sum();
        let size: f64 = exact.iter().map(|e| e * e).sum();
        (diff / size).sqrt()
    }

    #[test]
    fn derivatives_match_closed_forms() {
        let plan = Plan::new(3);
        let r = [0.3, -1.2, 0.7];
        let mut d = vec![0.0; plan.len()];
        plan.derivatives(r, &mut d);
        let r2: f64 = r.iter().map(|x| x * x).sum();
        let n = r2.sqrt();
        assert!((d[index_of([0, 0, 0])] - 1.0 / n).abs() < 1e-15);
        assert!((d[index_of([0, 1, 0])] + r[1] / n.powi(3)).abs() < 1e-15);
        let xz = 3.0 * r[0] * r[2] / n.powi(5);
        assert!((d[index_of([1, 0, 1])] - xz).abs() < 1e-14);
        let xx = 3.0 * r[0] * r[0] / n.powi(5) - 1.0 / n.powi(3);
        assert!((d[index_of([2, 0, 0])] - xx).abs() < 1e-14);
        // ∂x∂y∂z(1/r) = −15 x y z / r⁷.
        let xyz = -15.0 * r[0] * r[1] * r[2] / n.powi(7);
        assert!((d[index_of([1, 1, 1])] - xyz).abs() < 1e-14);
        // Harmonic: the Laplacian of every derivative vanishes.
        let lap = d[index_of([3, 0, 0])] + d[index_of([1, 2, 0])] + d[index_of([1, 0, 2])];
        assert!(lap.abs() < 1e-13, "{lap}");
    }

    #[test]
    fn p2m_matches_the_direct_potential() {
        let plan = Plan::new(ORDER);
        let centre = [0.1, 0.2, -0.1];
        let src = sources(centre, 1.0);
        let m = multipole(&plan, &src, centre);
        let x = [3.0, -2.5, 2.0];
        let approx = multipole_value(&plan, &m, centre, x);
        let error = relative(&approx, &exact(&src, x).0);
        assert!(error < 1e-8, "P2M error {error:e}");
    }

    #[test]
    fn m2m_equals_the_multipole_about_the_new_centre() {
        let plan = Plan::new(ORDER);
        let child = [0.3, -0.2, 0.25];
        let parent = [0.0, 0.1, -0.2];
        let src = sources(child, 0.5);
        let reduced = |mut full: Vec<Lanes>| {
            let mut out = vec![[0.0; WIDTH]; plan.reduced_len()];
            plan.reduce(&mut full, &mut out);
            out
        };
        let direct = reduced(multipole(&plan, &src, parent));
        let mut moved = vec![[0.0; WIDTH]; plan.len()];
        let mut scratch = vec![0.0; plan.len()];
        let h = [0, 1, 2].map(|k| child[k] - parent[k]);
        let child = reduced(multipole(&plan, &src, child));
        plan.m2m::<Portable>(h, &child, &mut scratch, &mut moved);
        // Translation is exact degree by degree: the same reduced moments
        // as the multipole taken about the parent's centre.
        let flat = |m: &[Lanes]| m.iter().flatten().copied().collect::<Vec<_>>();
        let error = relative(&flat(&reduced(moved)), &flat(&direct));
        assert!(error < 1e-13, "M2M error {error:e}");
    }

    #[test]
    fn m2l_and_l2p_match_the_direct_potential_and_derivatives() {
        let plan = Plan::new(ORDER);
        let (cs, ct) = ([0.0, 0.0, 0.0], [4.0, 3.0, -2.0]);
        let src = sources(cs, 1.0);
        let r = [0, 1, 2].map(|k| ct[k] - cs[k]);
        let local = converted(&plan, r, &multipole(&plan, &src, cs));
        let z = [0.4, -0.3, 0.5];
        let x = [0, 1, 2].map(|k| ct[k] + z[k]);
        let (value, gradient, second) = evaluated(&plan, &local, z);
        let (v, g, h) = exact(&src, x);
        assert!(relative(&value, &v) < 1e-7);
        for (a, (approx, exact)) in gradient.iter().zip(&g).enumerate() {
            let err = relative(approx, exact);
            assert!(err < 1e-6, "gradient {a}: {err:e}");
        }
        for (ab, (approx, exact)) in second.iter().zip(&h).enumerate() {
            let err = relative(approx, exact);
            assert!(err < 1e-5, "second derivative {ab}: {err:e}");
        }
    }

    #[test]
    fn l2l_keeps_the_local_expansion() {
        let plan = Plan::new(ORDER);
        let (cs, ct) = ([0.0, 0.0, 0.0], [5.0, -4.0, 3.0]);
        let src = sources(cs, 1.0);
        let mut scratch = vec![0.0; plan.len()];
        let r = [0, 1, 2].map(|k| ct[k] - cs[k]);
        let parent = converted(&plan, r, &multipole(&plan, &src, cs));
        let h = [0.5, 0.4, -0.3];
        let mut child = vec![[0.0; WIDTH]; plan.len()];
        plan.l2l::<Portable>(h, &parent, &mut scratch, &mut child);
        plan.complete(&mut child);
        let z = [0.2, -0.3, 0.1];
        let x = [0, 1, 2].map(|k| ct[k] + h[k] + z[k]);
        let (value, gradient, _) = evaluated(&plan, &child, z);
        let (v, g, _) = exact(&src, x);
        assert!(relative(&value, &v) < 1e-7);
        for (approx, exact) in gradient.iter().zip(&g) {
            assert!(relative(approx, exact) < 1e-6);
        }
    }

    /// Sources within √3/2 of their centre, the target within 0.54 of its
    /// own, 3 apart: the truncation error falls like ρ^(p+1), ρ ≤ (0.87 +
    /// 0.54)/3 ≈ 0.47, so by ρ⁴ ≈ 0.05 every four orders in the worst case;
    /// a factor 5 leaves room for the oscillation between neighbouring
    /// orders of a random set of charges.
    #[test]
    fn the_error_falls_with_the_order() {
        let (cs, ct) = ([0.0; 3], [3.0, 0.0, 0.0]);
        let src = sources(cs, 1.0);
        let z = [0.3, 0.2, -0.4];
        let x = [0, 1, 2].map(|k| ct[k] + z[k]);
        let v = exact(&src, x).0;
        let errors: Vec<f64> = [2, 6, 10, 14]
            .iter()
            .map(|&p| {
                let plan = Plan::new(p);
                let local = converted(&plan, ct, &multipole(&plan, &src, cs));
                relative(&evaluated(&plan, &local, z).0, &v)
            })
            .collect();
        for w in errors.windows(2) {
            assert!(w[1] < w[0] / 5.0, "errors {errors:?}");
        }
    }

    /// The reduced conversion gives the full sum `L_n = Σ_{|m| ≤ p−|n|}
    /// M_m D_{n+m}` for every `n`, to rounding: reducing and completing are
    /// exact identities of harmonic derivatives, not approximations.
    #[test]
    fn the_reduced_conversion_equals_the_full_sum() {
        for p in [0, 1, 2, 5, 9] {
            let plan = Plan::new(p);
            let src = sources([0.1, -0.2, 0.05], 1.0);
            let m = multipole(&plan, &src, [0.0; 3]);
            let r = [2.5, -1.5, 3.0];
            let mut d = vec![0.0; plan.len()];
            plan.derivatives(r, &mut d);
            let mut indices = vec![[0; 3]; plan.len()];
            for a in 0..=p {
                for b in 0..=p - a {
                    for c in 0..=p - a - b {
                        indices[index_of([a, b, c])] = [a, b, c];
                    }
                }
            }
            let mut full = vec![[0.0; WIDTH]; plan.len()];
            for (ln, n) in full.iter_mut().zip(&indices) {
                for (mk, k) in m.iter().zip(&indices) {
                    let degree = n.iter().sum::<usize>() + k.iter().sum::<usize>();
                    if degree <= p {
                        let dk = d[index_of([n[0] + k[0], n[1] + k[1], n[2] + k[2]])];
                        for c in 0..WIDTH {
                            ln[c] += mk[c] * dk;
                        }
                    }
                }
            }
            let flat = |l: &[Lanes]| l.iter().flatten().copied().collect::<Vec<_>>();
            let error = relative(&flat(&converted(&plan, r, &m)), &flat(&full));
            assert!(error < 1e-13, "order {p}: {error:e}");
        }
    }

    /// Conversions in the lanes of one batch add up to the conversions one
    /// by one.
    #[test]
    fn a_batch_converts_each_lane_on_its_own() {
        let plan = Plan::new(6);
        let far: Vec<([f64; 3], Vec<Lanes>)> = (0..3)
            .map(|k| {
                let c = [0.3 * k as f64, -0.2, 0.1 * k as f64];
                let r = [3.0 - c[0], 2.0 + k as f64 - c[1], -1.5 - c[2]];
                (r, multipole(&plan, &sources(c, 1.0), c))
            })
            .collect();
        let pairs: Vec<([f64; 3], &[Lanes])> =
            far.iter().map(|(r, m)| (*r, m.as_slice())).collect();
        let together = converted_together(&plan, &pairs);
        let mut alone = vec![[0.0; WIDTH]; plan.len()];
        for (r, m) in &pairs {
            for (sum, l) in alone.iter_mut().zip(converted(&plan, *r, m)) {
                for c in 0..WIDTH {
                    sum[c] += l[c];
                }
            }
        }
        let flat = |l: &[Lanes]| l.iter().flatten().copied().collect::<Vec<_>>();
        let error = relative(&flat(&together), &flat(&alone));
        assert!(error < 1e-14, "{error:e}");
    }
}
