//! The matrix-free direct sum: `U_i = Σ_j M_ij F_j` evaluated pair by pair,
//! in parallel, from the blocks of [`crate::kernel`].
//!
//! Sources are packed in blocks of [`WIDTH`] (an array of structures of
//! arrays) and the kernel's far form, as applied to the offset
//! ([`kernel::far_for_offset`]), is evaluated on a whole block at once
//! with explicit SIMD ([`crate::simd`]): AVX-512 or AVX2 + FMA where the
//! processor has them (chosen at run time, [`crate::simd::Path`]),
//! portable code elsewhere. The common pair (apart, `r ≥ a_i + a_j`) runs
//! branch-free with one inverse square root, evaluated once for both
//! directions ([`mutual`]); pairs that overlap (listed once, when the
//! operator is built) are masked out of the vector loop and added
//! afterwards with the exact overlap forms ([`kernel::pair`]). Each
//! target's sum runs in the same order whatever the number of threads, so
//! results do not depend on it (they differ in the last bits between the
//! vector paths, by at most 1e-14 relative: `tests/simd_paths.rs`). Under
//! `mpirun` each rank sums its own strips of targets ([`mutual::far_sums`]).

use super::mutual::{self, StripSums};
use super::wall_sum::WallSources;
use super::{Blocks, Mobility};
use crate::kernel::rpy::OffsetCoefficients;
use crate::kernel::{self, far_for_offset};
use crate::neighbors::OverlapLists;
use crate::particles::Particles;
use crate::ranks::{self, Collective, Shares};
use crate::simd::{Real, Vector, WIDTH};
use crate::solver::LinearOperator;
use rayon::prelude::*;
use std::ops::Range;
use std::sync::Mutex;

/// Targets per parallel task: enough work per task to hide scheduling, and
/// the number of times each run of sources is reused from cache.
pub(super) const TARGETS_PER_TASK: usize = 16;

/// Source blocks per cache run: 128 blocks of 4 sources are 20 KiB of
/// positions and 24 KiB of loads, inside a 32–48 KiB L1 data cache.
const SOURCES_PER_RUN: usize = 128;

/// Padding sources sit this far away, with zero force and radius, so their
/// contribution is an exact zero.
pub(super) const FAR_AWAY: f64 = 1e15;

/// Positions and radii of [`WIDTH`] sources.
#[derive(Clone, Copy, Default)]
pub(super) struct SourceBlock {
    pub(super) x: [f64; WIDTH],
    pub(super) y: [f64; WIDTH],
    pub(super) z: [f64; WIDTH],
    pub(super) radius: [f64; WIDTH],
    pub(super) radius2: [f64; WIDTH],
}

/// Blocks of [`WIDTH`] lanes laid out by `slots` (each lane's sphere, or
/// `None` for padding): every block starts as `padding`, and
/// `fill(block, lane, j)` writes sphere `j` into a lane.
pub(super) fn pack_lanes<B: Copy>(
    slots: &[Option<usize>],
    padding: B,
    fill: impl Fn(&mut B, usize, usize),
) -> Vec<B> {
    slots
        .chunks_exact(WIDTH)
        .map(|lanes| {
            let mut b = padding;
            for (l, slot) in lanes.iter().enumerate() {
                if let Some(j) = *slot {
                    fill(&mut b, l, j);
                }
            }
            b
        })
        .collect()
}

/// Forces and torques of [`WIDTH`] sources.
#[derive(Clone, Copy, Default)]
pub(super) struct LoadBlock {
    pub(super) f: [[f64; WIDTH]; 3],
    pub(super) t: [[f64; WIDTH]; 3],
}

/// Direct-sum grand mobility for a fixed configuration.
pub struct DirectMobility {
    blocks: Blocks,
    particles: Particles,
    sources: Vec<SourceBlock>,
    /// Pairs closer than contact, which the vector loop masks out.
    overlaps: OverlapLists,
    /// Above a floor, the sources of its image terms.
    wall: Option<Box<WallSources>>,
    /// Forces and torques repacked from the input vector on every product,
    /// and the far sums of each strip of spheres ([`mutual`]), kept here so
    /// that a product allocates nothing of the spheres' size.
    scratch: Mutex<Box<Scratch>>,
    /// Under `mpirun`, the targets of each rank, cut at the first shared
    /// product ([`crate::ranks`]).
    shares: Mutex<Option<Shares>>,
}

impl DirectMobility {
    /// The direct sum over the spheres `particles`, applying `blocks`.
    pub fn new(particles: &Particles, blocks: Blocks) -> Self {
        let n = particles.len();
        let n_blocks = n.div_ceil(WIDTH);
        let padding = SourceBlock {
            x: [FAR_AWAY; WIDTH],
            y: [FAR_AWAY; WIDTH],
            z: [FAR_AWAY; WIDTH],
            ..Default::default()
        };
        let mut sources = vec![padding; n_blocks];
        for j in 0..n {
            let (b, l) = (j / WIDTH, j % WIDTH);
            let s = &mut sources[b];
            s.x[l] = particles.x[j];
            s.y[l] = particles.y[j];
            s.z[l] = particles.z[j];
            s.radius[l] = particles.radius[j];
            s.radius2[l] = particles.radius[j] * particles.radius[j];
        }
        Self {
            blocks,
            particles: particles.clone(),
            sources,
            overlaps: OverlapLists::new(particles),
            wall: WallSources::new(particles),
            scratch: Mutex::new(Box::new(Scratch {
                loads: vec![LoadBlock::default(); n_blocks],
                strips: StripSums::for_blocks(n_blocks),
            })),
            shares: Mutex::new(None),
        }
    }

    /// Packs the loads, each damped where its sphere overlaps the floor.
    fn pack_loads(&self, input: &[f64], loads: &mut [LoadBlock]) {
        let n = self.particles.len();
        for j in 0..n {
            let (b, l) = (j / WIDTH, j % WIDTH);
            let d = self.wall.as_ref().map_or(1.0, |w| w.damping[j]);
            for c in 0..3 {
                loads[b].f[c][l] = d * input[3 * j + c];
                if self.blocks.rotation() {
                    loads[b].t[c][l] = d * input[3 * n + 3 * j + c];
                }
            }
        }
    }
}

/// A product's working memory.
struct Scratch {
    loads: Vec<LoadBlock>,
    strips: Vec<StripSums>,
}

/// The velocity (and angular velocity) of one target.
#[derive(Clone, Copy, Default)]
pub(super) struct TargetSums {
    pub(super) u: [f64; 3],
    pub(super) w: [f64; 3],
}

#[inline(always)]
fn dot<V: Real>(a: [V; 3], b: [V; 3]) -> V {
    a[2].mul_add(b[2], a[1].mul_add(b[1], a[0] * b[0]))
}

/// Partial far-form sums of one target, lane by lane.
#[derive(Clone, Copy)]
pub(super) struct Accumulator<V> {
    pub(super) u: [V; 3],
    pub(super) w: [V; 3],
}

impl<V: Vector> Accumulator<V> {
    /// Nothing summed yet.
    #[inline(always)]
    pub(super) fn zero() -> Self {
        let zero = V::splat(0.0);
        Self {
            u: [zero; 3],
            w: [zero; 3],
        }
    }

    /// The lanes summed: the velocity and the angular velocity (written
    /// out, as [`Vector::load3`] is, to inline into the vector code).
    #[inline(always)]
    pub(super) fn sums(&self) -> ([f64; 3], [f64; 3]) {
        let (u, w) = (&self.u, &self.w);
        (
            [u[0].sum(), u[1].sum(), u[2].sum()],
            [w[0].sum(), w[1].sum(), w[2].sum()],
        )
    }
}

/// A target as the vector loop sees it: its position and radius in every lane.
#[derive(Clone, Copy)]
pub(super) struct Target<V> {
    pub(super) x: [V; 3],
    pub(super) a: V,
    pub(super) a2: V,
}

impl<V: Real> Target<V> {
    /// The sphere at `x` of radius `a`, in every lane.
    #[inline(always)]
    pub(super) fn at(x: [f64; 3], a: f64) -> Self {
        Self {
            x: [V::splat(x[0]), V::splat(x[1]), V::splat(x[2])],
            a: V::splat(a),
            a2: V::splat(a * a),
        }
    }

    /// The source in lane `l` of `block`.
    #[inline(always)]
    pub(super) fn of_lane(block: &SourceBlock, l: usize) -> Self {
        Self::at([block.x[l], block.y[l], block.z[l]], block.radius[l])
    }
}

/// [`accumulate_each`] of all `sources` for every target of `targets` into
/// its entry of each of the `L` accumulators `acc` (one per load), the
/// sources in runs of [`SOURCES_PER_RUN`] blocks, each run reused by every
/// target while it sits in the L1 cache (a whole cloud's sources do not fit
/// in cache from 10⁴ spheres on). Every lane still adds its sources in
/// order, so the tiling changes no result.
#[inline(always)]
pub(super) fn accumulate_in_runs<V: Vector, const ROTATION: bool, const L: usize>(
    sources: &[SourceBlock],
    loads: [&[LoadBlock]; L],
    targets: &[Target<V>],
    mut acc: [&mut [Accumulator<V>]; L],
) {
    for (run, sources) in sources.chunks(SOURCES_PER_RUN).enumerate() {
        let range = run * SOURCES_PER_RUN..run * SOURCES_PER_RUN + sources.len();
        let loads = loads.map(|l| &l[range.clone()]);
        for (k, t) in targets.iter().enumerate() {
            let each = acc.each_mut().map(|a| &mut a[k]);
            accumulate_each::<V, ROTATION, L>(sources, loads, t, each);
        }
    }
}

/// Adds the far-form contributions of a run of sources to one target,
/// masking out overlapping pairs and the target itself (`r = 0`).
#[inline(always)]
pub(super) fn accumulate<V: Vector, const ROTATION: bool>(
    sources: &[SourceBlock],
    loads: &[LoadBlock],
    target: &Target<V>,
    acc: &mut Accumulator<V>,
) {
    accumulate_each::<V, ROTATION, 1>(sources, [loads], target, [acc]);
}

/// [`accumulate`] for `L` loads of the same sources at once, into one
/// accumulator each: the geometry of every pair (offset, inverse distance,
/// coefficients) is computed once for all of them.
#[inline(always)]
pub(super) fn accumulate_each<V: Vector, const ROTATION: bool, const L: usize>(
    sources: &[SourceBlock],
    loads: [&[LoadBlock]; L],
    target: &Target<V>,
    acc: [&mut Accumulator<V>; L],
) {
    assert!(loads.iter().all(|l| l.len() >= sources.len()));
    let mut sums = acc.each_ref().map(|a| (a.u, a.w));
    for (b, s) in sources.iter().enumerate() {
        let pairs = far_pairs(target, s);
        for ((u, w), loads) in sums.iter_mut().zip(&loads) {
            let load = &loads[b];
            let f = V::load3(&load.f);
            let t = ROTATION.then(|| V::load3(&load.t));
            add_far::<V, ROTATION, false>(&pairs, f, t, u, w);
        }
    }
    for (a, (u, w)) in acc.into_iter().zip(sums) {
        a.u = u;
        a.w = w;
    }
}

/// A block of pairs as the far form applies them: the offsets
/// `d = x_i − x_j`, the far blocks ([`kernel::far_for_offset`]) and the
/// couplings' offset `g = cross_offset · d`.
#[derive(Clone, Copy)]
pub(super) struct FarPairs<V> {
    pub(super) d: [V; 3],
    pub(super) c: OffsetCoefficients<V>,
    pub(super) g: [V; 3],
}

/// The pairs of a target and a block of sources, all blocks zero where the
/// pair overlaps (`r < a_i + a_j`) or is the target itself (`r = 0`).
#[inline(always)]
pub(super) fn far_pairs<V: Vector>(target: &Target<V>, s: &SourceBlock) -> FarPairs<V> {
    let xi = target.x;
    let d = [
        xi[0] - V::load(&s.x),
        xi[1] - V::load(&s.y),
        xi[2] - V::load(&s.z),
    ];
    let r2 = dot(d, d);
    let contact = target.a + V::load(&s.radius);
    let inv_r = r2.inv_sqrt().keep_where_ge(r2, contact * contact);
    let c = far_for_offset(inv_r, target.a2 + V::load(&s.radius2));
    FarPairs {
        d,
        c,
        g: d.map(|x| c.cross_offset * x),
    }
}

/// `out += a × b`, lane by lane.
#[inline(always)]
fn add_cross<V: Real>(a: [V; 3], b: [V; 3], out: &mut [V; 3]) {
    for (k, o) in out.iter_mut().enumerate() {
        let (p, q) = ((k + 1) % 3, (k + 2) % 3);
        *o = (-a[q]).mul_add(b[p], a[p].mul_add(b[q], *o));
    }
}

/// Adds the far blocks of `pairs` applied to the force `f` (and the torque
/// `t`, with rotation) to the velocity `u` and angular velocity `w`:
/// `u += tt_iso f + tt_offset (d·f) d + t × g`,
/// `w += f × g + rr_iso t + rr_offset (d·t) d` (docs/MODEL.md §3;
/// `cross_offset (t × d) = t × g`). `REVERSED` applies the blocks of the
/// other direction, source from target: `d → −d`, which only the
/// couplings see (the other terms are even in `d`).
#[inline(always)]
pub(super) fn add_far<V: Real, const ROTATION: bool, const REVERSED: bool>(
    pairs: &FarPairs<V>,
    f: [V; 3],
    t: Option<[V; 3]>,
    u: &mut [V; 3],
    w: &mut [V; 3],
) {
    let FarPairs { d, c, g } = pairs;
    let rf = dot(*d, f) * c.tt_offset;
    for k in 0..3 {
        u[k] = c.tt_iso.mul_add(f[k], rf.mul_add(d[k], u[k]));
    }
    if let (true, Some(t)) = (ROTATION, t) {
        if REVERSED {
            add_cross(*g, t, u);
            add_cross(*g, f, w);
        } else {
            add_cross(t, *g, u);
            add_cross(f, *g, w);
        }
        let rt = dot(*d, t) * c.rr_offset;
        for k in 0..3 {
            w[k] = rt.mul_add(d[k], c.rr_iso.mul_add(t[k], w[k]));
        }
    }
}

/// Adds the exact overlap blocks of the sources that overlap target `i`
/// (their loads damped as in [`DirectMobility::pack_loads`]).
fn add_overlapping<const ROTATION: bool>(
    op: &DirectMobility,
    input: &[f64],
    i: usize,
    sums: &mut TargetSums,
) {
    let p = &op.particles;
    let n = p.len();
    let ai = p.radius[i];
    let damping = |k: usize| op.wall.as_ref().map_or(1.0, |w| w.damping[k]);
    let triple =
        |v: &[f64], k: usize| [v[3 * k], v[3 * k + 1], v[3 * k + 2]].map(|x| damping(k) * x);
    let xi = [p.x[i], p.y[i], p.z[i]];
    for &j in op.overlaps.partners(i) {
        let d = [xi[0] - p.x[j], xi[1] - p.y[j], xi[2] - p.z[j]];
        let t = ROTATION.then(|| triple(&input[3 * n..], j));
        kernel::add_pair_velocity(
            d,
            ai,
            p.radius[j],
            triple(input, j),
            t,
            &mut sums.u,
            &mut sums.w,
        );
    }
}

/// Targets `first..`, one per three entries of `u` (and of `w` with
/// rotation), each written into its own output rows: far sums and the
/// floor's terms (`far`, one per target, from [`mutual::far_sums`]),
/// overlap corrections, self term.
fn finish_targets<const ROTATION: bool>(
    op: &DirectMobility,
    input: &[f64],
    first: usize,
    far: &[TargetSums],
    u: &mut [f64],
    w: &mut [f64],
) {
    let p = &op.particles;
    let n = p.len();
    debug_assert_eq!(far.len(), u.len() / 3);
    for (k, (u_i, &far)) in u.chunks_exact_mut(3).zip(far).enumerate() {
        let i = first + k;
        let mut sums = far;
        add_overlapping::<ROTATION>(op, input, i, &mut sums);
        let radius = p.radius[i];
        let d = op.wall.as_ref().map_or(1.0, |w| w.damping[i]);
        for c in 0..3 {
            let own = d * input[3 * i + c];
            u_i[c] = sums.u[c] + kernel::self_translation(radius) * own;
            if ROTATION {
                let own = d * input[3 * n + 3 * i + c];
                w[3 * k + c] = sums.w[c] + kernel::self_rotation(radius) * own;
            }
        }
        if op.wall.is_some() {
            for c in 0..3 {
                u_i[c] *= d;
                if ROTATION {
                    w[3 * k + c] *= d;
                }
            }
        }
    }
}

impl DirectMobility {
    /// The velocities of the spheres of strips `wanted` ([`mutual`]) into
    /// `u` (3 per sphere) and, with rotation, their angular velocities
    /// into `w`, the far sums of each pair evaluated once for both
    /// directions ([`mutual::far_sums`]).
    fn apply_mutual(
        &self,
        input: &[f64],
        scratch: &mut Scratch,
        wanted: Range<usize>,
        u: &mut [f64],
        w: &mut [f64],
    ) {
        let n = self.particles.len();
        let rotation = self.blocks.rotation();
        let sources = mutual::Sources {
            blocks: &self.sources,
            wall: self.wall.as_ref().map(|w| w.packed.images()),
            loads: &scratch.loads,
        };
        let first_strip = wanted.start;
        mutual::far_sums(sources, n, &mut scratch.strips, wanted, rotation);
        let strips = &scratch.strips[..];
        // The rest of each sphere's sum, a strip at a time.
        let finish = |k: usize, u: &mut [f64], w: &mut [f64]| {
            let strip = first_strip + k;
            let far = strips[strip].totals();
            let far = &far[..u.len() / 3];
            let first = strip * mutual::SPHERES_PER_STRIP;
            if rotation {
                finish_targets::<true>(self, input, first, far, u, w)
            } else {
                finish_targets::<false>(self, input, first, far, u, w)
            }
        };
        let per_strip = 3 * mutual::SPHERES_PER_STRIP;
        if rotation {
            u.par_chunks_mut(per_strip)
                .zip(w.par_chunks_mut(per_strip))
                .enumerate()
                .for_each(|(k, (u, w))| finish(k, u, w));
        } else {
            u.par_chunks_mut(per_strip)
                .enumerate()
                .for_each(|(k, u)| finish(k, u, &mut []));
        }
    }

    /// The spheres of strips `strips`.
    fn spheres_of(&self, strips: Range<usize>) -> Range<usize> {
        let n = self.particles.len();
        let at = |k: usize| (k * mutual::SPHERES_PER_STRIP).min(n);
        at(strips.start)..at(strips.end)
    }

    /// A product shared among `team` ([`crate::ranks`]) by strips of
    /// spheres: this rank's strips ([`mutual::far_sums`] sums each of
    /// their spheres as [`Self::apply_mutual`] does alone, to the bit),
    /// then every rank's gathered into `output`.
    fn apply_shared(
        &self,
        team: &dyn Collective,
        input: &[f64],
        scratch: &mut Scratch,
        output: &mut [f64],
    ) {
        let n = self.particles.len();
        // Per sphere: its velocity, then (with rotation) its angular velocity.
        let per_target = if self.blocks.rotation() { 6 } else { 3 };
        let mut shares = self.shares.lock().unwrap_or_else(|e| e.into_inner());
        let shares = shares.get_or_insert_with(|| {
            let work = (0..scratch.strips.len()).map(|k| {
                let pairs = |i: usize| n + self.overlaps.partners(i).len();
                self.spheres_of(k..k + 1).map(pairs).sum::<usize>() as f64
            });
            Shares::new(work.collect(), team.size())
        });
        let (u, w) = output.split_at_mut(3 * n);
        ranks::share_product(
            team,
            shares,
            |strips| per_target * self.spheres_of(strips).len(),
            |strips| {
                let count = self.spheres_of(strips.clone()).len();
                let mut mine = vec![0.0; per_target * count];
                let (u, w) = mine.split_at_mut(3 * count);
                self.apply_mutual(input, scratch, strips, u, w);
                mine
            },
            |strips, values| {
                let spheres = self.spheres_of(strips);
                let (vu, vw) = values.split_at(3 * spheres.len());
                u[3 * spheres.start..3 * spheres.end].copy_from_slice(vu);
                if self.blocks.rotation() {
                    w[3 * spheres.start..3 * spheres.end].copy_from_slice(vw);
                }
            },
        );
    }
}

impl LinearOperator for DirectMobility {
    fn dim(&self) -> usize {
        self.blocks.dim(self.particles.len())
    }

    fn apply(&self, input: &[f64], output: &mut [f64]) {
        let n = self.particles.len();
        assert_eq!(input.len(), self.dim(), "input length");
        assert_eq!(output.len(), self.dim(), "output length");
        let mut scratch = self.scratch.lock().unwrap_or_else(|e| e.into_inner());
        self.pack_loads(input, &mut scratch.loads);
        match ranks::sharing() {
            Some(team) => self.apply_shared(team, input, &mut scratch, output),
            None => {
                let (u, w) = output.split_at_mut(3 * n);
                let every_strip = 0..scratch.strips.len();
                self.apply_mutual(input, &mut scratch, every_strip, u, w);
            }
        }
    }
}

impl Mobility for DirectMobility {
    fn blocks(&self) -> Blocks {
        self.blocks
    }

    fn particles(&self) -> usize {
        self.particles.len()
    }
}
