//! The direct sum's far pairs evaluated once for both directions.
//!
//! The far blocks of a pair (docs/MODEL.md §3) depend on the distance and on
//! `a_i² + a_j²` alone, and the offset reverses, `d_ji = −d_ij`, so the
//! blocks of `j` from `i` are those of `i` from `j` with the couplings'
//! sign changed ([`kernel::far_for_offset`]: only `cross_offset` multiplies
//! an odd power of `d`). One evaluation of a pair's geometry (offset,
//! inverse distance, coefficients: about half of its vector operations
//! without rotation) then serves `U_i` from `F_j` and `U_j` from `F_i`.
//!
//! The sources' blocks are cut into strips of [`BLOCKS_PER_STRIP`]; each
//! pair of distinct strips is one tile, whose spheres act on each other,
//! and a strip with itself is summed one way (the vector loop of
//! [`super::direct`], which masks the sphere itself). The tiles run in the
//! rounds of the circle method of round-robin tournaments ([`round`]), in
//! which no strip appears twice: the tiles of a round write disjoint sums
//! and run in parallel with no reduction, and every sphere's sum is added
//! in the same order whatever the number of threads.
//!
//! Above a floor the image terms go the same way: the floor's blocks of
//! `j` from `i` are those of `i` from `j` transposed (the grand mobility is
//! symmetric; [`crate::kernel::wall::WallBlocks::transposed`]), and they
//! are most of a pair's cost there.
//!
//! [`kernel::far_for_offset`]: crate::kernel::far_for_offset

use super::direct::{
    Accumulator, LoadBlock, SourceBlock, Target, TargetSums, accumulate, add_far, far_pairs,
};
use super::wall_sum::{Images, WallTarget, accumulate_wall, add_wall_both_ways};
use crate::simd::{Vector, WIDTH, dispatched};
use rayon::prelude::*;
use std::ops::Range;

/// Source blocks per strip: 128 spheres, whose positions, loads and sums
/// (17 KiB with rotation, 21 KiB above a floor) stay in a 32 KiB L1 cache
/// while a tile runs,
/// and whose tiles (16 384 pairs, some 10 µs) are long enough to hide
/// the scheduling of a round.
pub(super) const BLOCKS_PER_STRIP: usize = 16;

/// Spheres per strip.
pub(super) const SPHERES_PER_STRIP: usize = BLOCKS_PER_STRIP * WIDTH;

/// The far-form sums of one strip's spheres: what each received as a target
/// (its lanes summed) and, lane by lane, what it received as a source of
/// another strip's targets.
#[derive(Clone)]
pub(super) struct StripSums {
    /// Per sphere of the strip, as a target.
    targets: Vec<TargetSums>,
    /// Per block of the strip, as sources.
    sources: Vec<VelocityBlock>,
}

/// Velocities and angular velocities of [`WIDTH`] sources.
#[derive(Clone, Copy, Default)]
pub(super) struct VelocityBlock {
    pub(super) u: [[f64; WIDTH]; 3],
    pub(super) w: [[f64; WIDTH]; 3],
}

impl StripSums {
    /// Empty sums for every strip of `blocks` source blocks.
    pub(super) fn for_blocks(blocks: usize) -> Vec<Self> {
        (0..blocks.div_ceil(BLOCKS_PER_STRIP))
            .map(|k| {
                let count = (blocks - k * BLOCKS_PER_STRIP).min(BLOCKS_PER_STRIP);
                Self {
                    targets: vec![TargetSums::default(); count * WIDTH],
                    sources: vec![VelocityBlock::default(); count],
                }
            })
            .collect()
    }

    /// The whole far sums of the strip's spheres, one entry a sphere, after
    /// [`far_sums`].
    pub(super) fn totals(&self) -> &[TargetSums] {
        &self.targets
    }

    /// Zero sums.
    fn clear(&mut self) {
        self.targets.fill(TargetSums::default());
        self.sources.fill(VelocityBlock::default());
    }

    /// Adds what each sphere received as a source to what it received as a
    /// target.
    fn combine(&mut self) {
        for (k, t) in self.targets.iter_mut().enumerate() {
            let (s, l) = (&self.sources[k / WIDTH], k % WIDTH);
            for c in 0..3 {
                t.u[c] += s.u[c][l];
                t.w[c] += s.w[c][l];
            }
        }
    }
}

/// The number of rounds of [`round`] for `count` strips: `count − 1` for
/// an even count, `count` for an odd one.
fn rounds(count: usize) -> usize {
    (count + count % 2).saturating_sub(1)
}

/// Round `r` of the circle method of round-robin tournaments over the
/// strips `0..count`: strip `m − 1` fixed, the others turning one place a
/// round (with an odd count the missing strip `m − 1` is a bye). Over the
/// [`rounds`] every pair of distinct strips meets once, and no strip
/// appears twice in a round.
fn round(count: usize, r: usize) -> Vec<(usize, usize)> {
    let m = count + count % 2;
    let ring = m - 1;
    let mut pairs = Vec::with_capacity(m / 2);
    let mut meet = |a: usize, b: usize| {
        if a < count && b < count {
            pairs.push((a.min(b), a.max(b)));
        }
    };
    meet(r, m - 1);
    for k in 1..m / 2 {
        meet((r + k) % ring, (r + ring - k) % ring);
    }
    pairs
}

/// The spheres as sources: their blocks, above a floor their images'
/// blocks (the same layout), and the loads.
#[derive(Clone, Copy)]
pub(super) struct Sources<'a> {
    pub(super) blocks: &'a [SourceBlock],
    pub(super) wall: Option<Images<'a>>,
    pub(super) loads: &'a [LoadBlock],
}

impl<'a> Sources<'a> {
    /// The blocks of strip `k`.
    fn strip(&self, k: usize) -> Self {
        let start = k * BLOCKS_PER_STRIP;
        let range = start..(start + BLOCKS_PER_STRIP).min(self.blocks.len());
        Self {
            blocks: &self.blocks[range.clone()],
            wall: self.wall.map(|w| w.slice(range.clone())),
            loads: &self.loads[range],
        }
    }
}

/// The far-form sums (and above a floor, the image terms) of the spheres
/// of the strips `wanted` of `sources` (the first `n` lanes; the rest
/// padding), into `strips` (from [`StripSums::for_blocks`]), read back by
/// [`StripSums::totals`].
///
/// One process wants every strip; under `mpirun` a rank wants its own
/// run of strips ([`crate::ranks`]), and runs only the tiles that touch one
/// of them, whole, in the same rounds: each of its spheres then adds the same
/// terms in the same order as when every strip is wanted, so the ranks'
/// sums are one process's to the bit. A tile across two ranks is summed
/// by both, each keeping its side; the other strips' sums are left zero or
/// partial.
pub(super) fn far_sums(
    sources: Sources,
    n: usize,
    strips: &mut [StripSums],
    wanted: Range<usize>,
    rotation: bool,
) {
    let spheres = |k: usize| (n - k * SPHERES_PER_STRIP).min(SPHERES_PER_STRIP);
    strips.par_iter_mut().enumerate().for_each(|(k, strip)| {
        if wanted.contains(&k) {
            own_strip(sources.strip(k), spheres(k), strip, rotation)
        } else {
            strip.clear()
        }
    });
    let count = strips.len();
    for r in 0..rounds(count) {
        let touching = round(count, r)
            .into_iter()
            .filter(|(p, q)| wanted.contains(p) || wanted.contains(q));
        pairs_in_parallel(strips, touching, |p, q, target, source| {
            let tile_of_pq = Tile {
                targets: sources.strip(p),
                count: spheres(p),
                sources: sources.strip(q),
                received: Received::Spheres(&mut target.targets),
                given: &mut source.sources,
            };
            tile(tile_of_pq, rotation)
        });
    }
    strips[wanted].par_iter_mut().for_each(StripSums::combine);
}

/// Calls `work(p, q, &mut items[p], &mut items[q])` for every pair of
/// `pairs` (a round: no index twice, `p ≠ q`) in parallel: the pairs own
/// disjoint entries, so no reduction is needed.
pub(super) fn pairs_in_parallel<T: Send>(
    items: &mut [T],
    pairs: impl IntoIterator<Item = (usize, usize)>,
    work: impl Fn(usize, usize, &mut T, &mut T) + Sync,
) {
    let mut free: Vec<Option<&mut T>> = items.iter_mut().map(Some).collect();
    let owned: Vec<_> = pairs
        .into_iter()
        .map(|(p, q)| {
            let first = free[p].take().expect("each index once a round");
            let second = free[q].take().expect("each index once a round");
            (p, q, first, second)
        })
        .collect();
    owned
        .into_par_iter()
        .for_each(|(p, q, first, second)| work(p, q, first, second));
}

dispatched! {
    /// The far sums of a strip's `count` spheres from the strip itself
    /// (with the images of its spheres, the target's own included), one
    /// way, into `strip`, zeroing what a previous product left there.
    fn own_strip => own_strip_with(sources: Sources, count: usize, strip: &mut StripSums, rotation: bool) -> ()
}

#[inline(always)]
fn own_strip_with<V: Vector>(
    sources: Sources,
    count: usize,
    strip: &mut StripSums,
    rotation: bool,
) {
    if rotation {
        own_strip_of::<V, true>(sources, count, strip)
    } else {
        own_strip_of::<V, false>(sources, count, strip)
    }
}

#[inline(always)]
fn own_strip_of<V: Vector, const ROTATION: bool>(
    sources: Sources,
    count: usize,
    strip: &mut StripSums,
) {
    strip.sources.fill(VelocityBlock::default());
    for (k, sums) in strip.targets.iter_mut().enumerate() {
        *sums = TargetSums::default();
        if k < count {
            let (s, l) = (&sources.blocks[k / WIDTH], k % WIDTH);
            let target = Target::<V>::of_lane(s, l);
            let mut acc = Accumulator::zero();
            accumulate::<V, ROTATION>(sources.blocks, sources.loads, &target, &mut acc);
            if let Some(wall) = sources.wall {
                let target = WallTarget::of_lane(&wall.blocks[k / WIDTH], l);
                accumulate_wall::<V, ROTATION>(wall, sources.loads, &target, &mut acc);
            }
            (sums.u, sums.w) = acc.sums();
        }
    }
}

dispatched! {
    /// The far sums of a tile's targets and sources on each other, added to
    /// theirs.
    pub(super) fn tile => tile_with(tile: Tile, rotation: bool) -> ()
}

/// The spheres of a tile: the first `count` of `targets` and every one of
/// `sources`, with the sums they add to.
pub(super) struct Tile<'a> {
    pub(super) targets: Sources<'a>,
    pub(super) count: usize,
    pub(super) sources: Sources<'a>,
    pub(super) received: Received<'a>,
    /// The sources' sums, one entry a block.
    pub(super) given: &'a mut [VelocityBlock],
}

/// Where a tile's targets add what they receive: one entry a sphere, or
/// the lanes of their own blocks (which a tile whose sources they are not
/// leaves alone: the tree's leaves, [`super::tree`], keep one set of sums).
pub(super) enum Received<'a> {
    Spheres(&'a mut [TargetSums]),
    Lanes(&'a mut [VelocityBlock]),
}

impl Received<'_> {
    /// Adds `(u, w)` to target `i`.
    #[inline(always)]
    fn add(&mut self, i: usize, (u, w): ([f64; 3], [f64; 3])) {
        match self {
            Self::Spheres(sums) => {
                for c in 0..3 {
                    sums[i].u[c] += u[c];
                    sums[i].w[c] += w[c];
                }
            }
            Self::Lanes(blocks) => {
                let (block, lane) = (&mut blocks[i / WIDTH], i % WIDTH);
                for c in 0..3 {
                    block.u[c][lane] += u[c];
                    block.w[c][lane] += w[c];
                }
            }
        }
    }
}

#[inline(always)]
fn tile_with<V: Vector>(tile: Tile, rotation: bool) {
    if rotation {
        tile_of::<V, true>(tile)
    } else {
        tile_of::<V, false>(tile)
    }
}

#[inline(always)]
fn tile_of<V: Vector, const ROTATION: bool>(tile: Tile) {
    let Tile {
        targets,
        count,
        sources,
        mut received,
        given,
    } = tile;
    let (blocks, loads) = (sources.blocks, sources.loads);
    assert!(loads.len() >= blocks.len() && given.len() >= blocks.len());
    for i in 0..count {
        let (b, l) = (i / WIDTH, i % WIDTH);
        let (s, load) = (&targets.blocks[b], &targets.loads[b]);
        let target = Target::<V>::of_lane(s, l);
        let f_i = load.f.each_ref().map(|f| V::splat(f[l]));
        let t_i = ROTATION.then(|| load.t.each_ref().map(|t| V::splat(t[l])));
        let mut acc = Accumulator::<V>::zero();
        for (k, (s, load)) in blocks.iter().zip(loads).enumerate() {
            let pairs = far_pairs(&target, s);
            let f = V::load3(&load.f);
            let t = ROTATION.then(|| V::load3(&load.t));
            add_far::<V, ROTATION, false>(&pairs, f, t, &mut acc.u, &mut acc.w);
            let out = &mut given[k];
            let mut u = V::load3(&out.u);
            let mut w = V::load3(&out.w);
            add_far::<V, ROTATION, true>(&pairs, f_i, t_i, &mut u, &mut w);
            out.u = V::store3(u);
            if ROTATION {
                out.w = V::store3(w);
            }
        }
        if let (Some(target_wall), Some(wall)) = (targets.wall, sources.wall) {
            let target = WallTarget::of_lane(&target_wall.blocks[b], l);
            add_wall_both_ways::<V, ROTATION>(wall, loads, &target, (f_i, t_i), &mut acc, given);
        }
        received.add(i, acc.sums());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every unordered pair of distinct strips exactly once, and no strip
    /// twice in a round, for even and odd counts.
    #[test]
    fn rounds_meet_every_pair_once() {
        for count in 0..12 {
            let mut met = vec![vec![0; count]; count];
            for r in 0..rounds(count) {
                let mut seen = vec![false; count];
                for (p, q) in round(count, r) {
                    assert!(p < q && q < count);
                    assert!(!seen[p] && !seen[q], "count {count}: a strip twice");
                    seen[p] = true;
                    seen[q] = true;
                    met[p][q] += 1;
                }
            }
            for (p, row) in met.iter().enumerate() {
                for (q, &times) in row.iter().enumerate().skip(p + 1) {
                    assert_eq!(times, 1, "count {count}: strips {p}, {q}");
                }
            }
        }
    }
}
