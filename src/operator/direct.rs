//! The matrix-free direct sum: `U_i = Σ_j M_ij F_j` evaluated pair by pair,
//! in parallel over targets, from the blocks of [`crate::kernel`].
//!
//! Sources are packed in blocks of [`WIDTH`] (an array of structures of
//! arrays) and the kernel's far form, as applied to the offset
//! ([`kernel::far_for_offset`]), is evaluated on a whole block at once
//! with explicit SIMD ([`crate::simd`]): AVX-512 or AVX2 + FMA where the
//! processor has them (chosen at run time, [`Path`]),
//! portable code elsewhere. The common pair (apart, `r ≥ a_i + a_j`) runs
//! branch-free with one inverse square root; pairs that overlap (listed
//! once, when the operator is built) are masked out of the vector loop and
//! added afterwards with the exact overlap forms ([`kernel::pair`]). Each
//! target's sum runs in the same order whatever the number of threads, so
//! results do not depend on it (they differ in the last bits between the
//! vector paths, by at most 1e-14 relative: `tests/simd_paths.rs`).

use super::wall_sum::{WallSources, WallTarget, accumulate_wall};
use super::{Blocks, Mobility};
use crate::kernel::{self, far_for_offset};
use crate::neighbors::OverlapLists;
use crate::particles::Particles;
use crate::ranks::{self, Collective, Shares};
use crate::simd::{Path, Portable, Real, Vector, WIDTH};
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
    /// kept here so that a product allocates nothing.
    loads: Mutex<Vec<LoadBlock>>,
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
            loads: Mutex::new(vec![LoadBlock::default(); n_blocks]),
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

/// The velocity (and angular velocity) of one target.
#[derive(Clone, Copy, Default)]
struct TargetSums {
    u: [f64; 3],
    w: [f64; 3],
}

/// `a × b`, lane by lane.
#[inline(always)]
fn cross<V: Real>(a: [V; 3], b: [V; 3]) -> [V; 3] {
    [
        a[1].mul_add(b[2], -(a[2] * b[1])),
        a[2].mul_add(b[0], -(a[0] * b[2])),
        a[0].mul_add(b[1], -(a[1] * b[0])),
    ]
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

    /// The lanes summed: the velocity and the angular velocity.
    #[inline(always)]
    pub(super) fn sums(&self) -> ([f64; 3], [f64; 3]) {
        (self.u.map(V::sum), self.w.map(V::sum))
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
            x: x.map(V::splat),
            a: V::splat(a),
            a2: V::splat(a * a),
        }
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
        for ((u, w), loads) in sums.iter_mut().zip(&loads) {
            let load = &loads[b];
            let f = load.f.each_ref().map(V::load);
            let rf = dot(d, f) * c.tt_offset;
            for k in 0..3 {
                u[k] = c.tt_iso.mul_add(f[k], rf.mul_add(d[k], u[k]));
            }
            if ROTATION {
                let t = load.t.each_ref().map(V::load);
                let (txr, fxr) = (cross(t, d), cross(f, d));
                let rt = dot(d, t) * c.rr_offset;
                for k in 0..3 {
                    u[k] = c.cross_offset.mul_add(txr[k], u[k]);
                    w[k] = w[k]
                        + c.cross_offset
                            .mul_add(fxr[k], c.rr_iso.mul_add(t[k], rt * d[k]));
                }
            }
        }
    }
    for (a, (u, w)) in acc.into_iter().zip(sums) {
        a.u = u;
        a.w = w;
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
/// rotation), at most [`TARGETS_PER_TASK`], each written into its own output
/// rows: far sums, overlap corrections, self term.
///
/// The far sums run over the sources in runs of [`SOURCES_PER_RUN`] blocks,
/// each run reused by every target of the task while it sits in the L1 cache
/// (a whole cloud's sources do not fit in cache from 10⁴ spheres on). Every
/// lane still adds its sources in order, so the tiling changes no result.
#[inline(always)]
fn targets<V: Vector, const ROTATION: bool>(
    op: &DirectMobility,
    loads: &[LoadBlock],
    input: &[f64],
    first: usize,
    u: &mut [f64],
    w: &mut [f64],
) {
    let p = &op.particles;
    let n = p.len();
    let count = u.len() / 3;
    debug_assert!(count <= TARGETS_PER_TASK);
    let mut acc = [Accumulator::zero(); TARGETS_PER_TASK];
    let mut tgt = [Target::at([0.0; 3], 0.0); TARGETS_PER_TASK];
    for (k, t) in tgt.iter_mut().enumerate().take(count) {
        let i = first + k;
        *t = Target::at([p.x[i], p.y[i], p.z[i]], p.radius[i]);
    }
    accumulate_in_runs::<V, ROTATION, 1>(&op.sources, [loads], &tgt[..count], [&mut acc[..count]]);
    if let Some(wall) = &op.wall {
        for (k, a) in acc.iter_mut().enumerate().take(count) {
            let target = WallTarget::of(p, first + k, wall.heights[first + k]);
            accumulate_wall::<V, ROTATION>(&wall.blocks, loads, &target, a);
        }
    }
    for (k, (u_i, a)) in u.chunks_exact_mut(3).zip(&acc).enumerate() {
        let i = first + k;
        let (far_u, far_w) = a.sums();
        let mut sums = TargetSums { u: far_u, w: far_w };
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

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn targets_avx2<const ROTATION: bool>(
    op: &DirectMobility,
    loads: &[LoadBlock],
    input: &[f64],
    first: usize,
    u: &mut [f64],
    w: &mut [f64],
) {
    targets::<crate::simd::Avx2, ROTATION>(op, loads, input, first, u, w)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,avx512f")]
fn targets_avx512<const ROTATION: bool>(
    op: &DirectMobility,
    loads: &[LoadBlock],
    input: &[f64],
    first: usize,
    u: &mut [f64],
    w: &mut [f64],
) {
    targets::<crate::simd::Avx512, ROTATION>(op, loads, input, first, u, w)
}

/// Runs [`targets`] with the vector type of this process ([`Path::current`]).
fn targets_dispatch<const ROTATION: bool>(
    op: &DirectMobility,
    loads: &[LoadBlock],
    input: &[f64],
    first: usize,
    u: &mut [f64],
    w: &mut [f64],
) {
    match Path::current() {
        // SAFETY: `Path::current` names only a path the processor supports.
        #[cfg(target_arch = "x86_64")]
        Path::Avx512 => unsafe { targets_avx512::<ROTATION>(op, loads, input, first, u, w) },
        #[cfg(target_arch = "x86_64")]
        Path::Avx2 => unsafe { targets_avx2::<ROTATION>(op, loads, input, first, u, w) },
        _ => targets::<Portable, ROTATION>(op, loads, input, first, u, w),
    }
}

impl DirectMobility {
    /// The velocities of targets `targets` into `u` (3 per target) and,
    /// with rotation, their angular velocities into `w`, in parallel.
    fn apply_to(
        &self,
        input: &[f64],
        loads: &[LoadBlock],
        targets: Range<usize>,
        u: &mut [f64],
        w: &mut [f64],
    ) {
        let chunk = 3 * TARGETS_PER_TASK;
        let first = |c: usize| targets.start + c * TARGETS_PER_TASK;
        if self.blocks.rotation() {
            u.par_chunks_mut(chunk)
                .zip(w.par_chunks_mut(chunk))
                .enumerate()
                .for_each(|(c, (u, w))| {
                    targets_dispatch::<true>(self, loads, input, first(c), u, w)
                });
        } else {
            u.par_chunks_mut(chunk).enumerate().for_each(|(c, u)| {
                targets_dispatch::<false>(self, loads, input, first(c), u, &mut [])
            });
        }
    }

    /// A product shared among `team` ([`crate::ranks`]): this rank's
    /// targets, then every rank's gathered into `output`. Each target's
    /// sum is the one [`Self::apply_to`] gives alone.
    fn apply_shared(
        &self,
        team: &dyn Collective,
        input: &[f64],
        loads: &[LoadBlock],
        output: &mut [f64],
    ) {
        let n = self.particles.len();
        // Per target: its velocity, then (with rotation) its angular velocity.
        let per_target = if self.blocks.rotation() { 6 } else { 3 };
        let mut shares = self.shares.lock().unwrap_or_else(|e| e.into_inner());
        let shares = shares.get_or_insert_with(|| {
            let work = (0..n).map(|i| (n + self.overlaps.partners(i).len()) as f64);
            Shares::new(work.collect(), team.size())
        });
        let (u, w) = output.split_at_mut(3 * n);
        ranks::share_product(
            team,
            shares,
            |range| per_target * range.len(),
            |range| {
                let mut mine = vec![0.0; per_target * range.len()];
                let (u, w) = mine.split_at_mut(3 * range.len());
                self.apply_to(input, loads, range, u, w);
                mine
            },
            |range, values| {
                let (vu, vw) = values.split_at(3 * range.len());
                u[3 * range.start..3 * range.end].copy_from_slice(vu);
                if self.blocks.rotation() {
                    w[3 * range.start..3 * range.end].copy_from_slice(vw);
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
        let mut loads = self.loads.lock().unwrap_or_else(|e| e.into_inner());
        self.pack_loads(input, &mut loads);
        let loads = &loads[..];
        match ranks::sharing() {
            Some(team) => self.apply_shared(team, input, loads, output),
            None => {
                let (u, w) = output.split_at_mut(3 * n);
                self.apply_to(input, loads, 0..n, u, w);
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
