//! The floor's part of the direct sum (docs/MODEL.md §11): every source's
//! image acts on every target, itself included, through the blocks of
//! [`crate::kernel::wall`], evaluated on [`WIDTH`] sources at once with the
//! same vector types as the free-space sum; where every sphere has one
//! radius, by the blocks' shorter form for equal radii. Spheres that
//! overlap the floor are damped on their rows and columns
//! ([`crate::domain`]).

use super::direct::{Accumulator, FAR_AWAY, LoadBlock, pack_lanes};
use super::mutual::VelocityBlock;
use crate::kernel::wall::{WallBlocks, WallPair, wall_blocks};
use crate::particles::Particles;
use crate::simd::{Real, Vector, WIDTH};
use std::ops::Range;

/// Whether every sphere of a floor's sum has one radius: the wall blocks of
/// a pair of equal radii take fewer operations ([`wall_blocks`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Radii {
    /// One radius for all.
    Equal,
    /// Each sphere its own.
    Each,
}

impl Radii {
    /// The radii `a` of a floor's spheres.
    pub(super) fn of(a: &[f64]) -> Self {
        match a.first() {
            Some(&first) if a.iter().any(|&r| r != first) => Self::Each,
            _ => Self::Equal,
        }
    }
}

/// The images of a floor's sum as its loops read them: their blocks and
/// their radii.
#[derive(Clone, Copy)]
pub(super) struct Images<'a> {
    pub(super) blocks: &'a [WallSourceBlock],
    pub(super) radii: Radii,
}

impl<'a> Images<'a> {
    /// The blocks `range` of these.
    pub(super) fn slice(self, range: Range<usize>) -> Self {
        Self {
            blocks: &self.blocks[range],
            radii: self.radii,
        }
    }
}

/// A floor's images packed for its loops, and their radii.
pub(super) struct PackedImages {
    blocks: Vec<WallSourceBlock>,
    radii: Radii,
}

impl PackedImages {
    /// The images of the spheres of centres `x`, heights for their wall
    /// terms `heights` and radii `a`, in the lanes of `slots` (as
    /// [`WallSourceBlock::pack`] packs them).
    pub(super) fn pack(
        slots: &[Option<usize>],
        x: &[[f64; 3]],
        heights: &[f64],
        a: &[f64],
    ) -> Self {
        Self {
            blocks: WallSourceBlock::pack(slots, x, heights, a),
            radii: Radii::of(a),
        }
    }

    /// Every image, as the loops read them.
    pub(super) fn images(&self) -> Images<'_> {
        Images {
            blocks: &self.blocks,
            radii: self.radii,
        }
    }
}

/// Horizontal positions, heights and squared radii of [`WIDTH`] sources.
#[derive(Clone, Copy)]
pub(super) struct WallSourceBlock {
    x: [f64; WIDTH],
    y: [f64; WIDTH],
    h: [f64; WIDTH],
    a2: [f64; WIDTH],
}

/// The sources of the floor's sum and the damping of every sphere.
pub(super) struct WallSources {
    pub(super) packed: PackedImages,
    /// Each sphere's damping: 1 unless it overlaps the floor.
    pub(super) damping: Vec<f64>,
}

impl WallSources {
    /// The floor's sources of `p`, or `None` in unbounded fluid.
    pub(super) fn new(p: &Particles) -> Option<Box<Self>> {
        let (heights, damping) = p.wall_heights()?;
        let slots: Vec<Option<usize>> = (0..p.len().div_ceil(WIDTH) * WIDTH)
            .map(|j| (j < p.len()).then_some(j))
            .collect();
        let centres: Vec<[f64; 3]> = (0..p.len()).map(|j| [p.x[j], p.y[j], p.z[j]]).collect();
        Some(Box::new(Self {
            packed: PackedImages::pack(&slots, &centres, &heights, &p.radius),
            damping,
        }))
    }
}

impl WallSourceBlock {
    /// The floor's sources of the spheres of centres `x`, heights for their
    /// wall terms `heights` and radii `a`, in the lanes of `slots` (`None`:
    /// padding, far away, unit height and no radius, so that with no load
    /// its terms are exact zeros).
    fn pack(slots: &[Option<usize>], x: &[[f64; 3]], heights: &[f64], a: &[f64]) -> Vec<Self> {
        let padding = Self {
            x: [FAR_AWAY; WIDTH],
            y: [FAR_AWAY; WIDTH],
            h: [1.0; WIDTH],
            a2: [0.0; WIDTH],
        };
        pack_lanes(slots, padding, |b, l, j| {
            b.x[l] = x[j][0];
            b.y[l] = x[j][1];
            b.h[l] = heights[j];
            b.a2[l] = a[j] * a[j];
        })
    }
}

/// A target of the floor's sum in every lane.
#[derive(Clone, Copy)]
pub(super) struct WallTarget<V> {
    x: V,
    y: V,
    h: V,
    a2: V,
}

impl<V: Real> WallTarget<V> {
    /// The source in lane `l` of `block`.
    #[inline(always)]
    pub(super) fn of_lane(block: &WallSourceBlock, l: usize) -> Self {
        Self {
            x: V::splat(block.x[l]),
            y: V::splat(block.y[l]),
            h: V::splat(block.h[l]),
            a2: V::splat(block.a2[l]),
        }
    }

    /// A sphere of radius `a` above the point `horizontal` of the floor, at
    /// height `h` for its wall terms.
    #[inline(always)]
    pub(super) fn at(horizontal: [f64; 2], h: f64, a: f64) -> Self {
        Self {
            x: V::splat(horizontal[0]),
            y: V::splat(horizontal[1]),
            h: V::splat(h),
            a2: V::splat(a * a),
        }
    }
}

/// Adds the floor's terms of every source to one target.
#[inline(always)]
pub(super) fn accumulate_wall<V: Vector, const ROTATION: bool>(
    sources: Images,
    loads: &[LoadBlock],
    target: &WallTarget<V>,
    acc: &mut Accumulator<V>,
) {
    match sources.radii {
        Radii::Equal => accumulate_wall_of::<V, ROTATION, true>(sources.blocks, loads, target, acc),
        Radii::Each => accumulate_wall_of::<V, ROTATION, false>(sources.blocks, loads, target, acc),
    }
}

#[inline(always)]
fn accumulate_wall_of<V: Vector, const ROTATION: bool, const EQUAL_RADII: bool>(
    sources: &[WallSourceBlock],
    loads: &[LoadBlock],
    target: &WallTarget<V>,
    acc: &mut Accumulator<V>,
) {
    for (s, load) in sources.iter().zip(loads) {
        let g = pair(target, s);
        let b = wall_blocks::<V, ROTATION, EQUAL_RADII>(&g);
        let f = V::load3(&load.f);
        let t = ROTATION.then(|| V::load3(&load.t));
        apply::<V, ROTATION>(&b, &g, f, t, &mut acc.u, &mut acc.w);
    }
}

/// Adds the floor's terms of the sources and a target to each other: the
/// sources' on the target to `acc`, the target's (force `f_i`, torque
/// `t_i`) on each source to its sums in `given`, lane by lane, through the
/// same blocks transposed ([`WallBlocks::transposed`]).
///
/// [`WallBlocks::transposed`]: crate::kernel::wall::WallBlocks::transposed
#[inline(always)]
pub(super) fn add_wall_both_ways<V: Vector, const ROTATION: bool>(
    sources: Images,
    loads: &[LoadBlock],
    target: &WallTarget<V>,
    own: ([V; 3], Option<[V; 3]>),
    acc: &mut Accumulator<V>,
    given: &mut [VelocityBlock],
) {
    match sources.radii {
        Radii::Equal => {
            both_ways_of::<V, ROTATION, true>(sources.blocks, loads, target, own, acc, given)
        }
        Radii::Each => {
            both_ways_of::<V, ROTATION, false>(sources.blocks, loads, target, own, acc, given)
        }
    }
}

#[inline(always)]
fn both_ways_of<V: Vector, const ROTATION: bool, const EQUAL_RADII: bool>(
    sources: &[WallSourceBlock],
    loads: &[LoadBlock],
    target: &WallTarget<V>,
    (f_i, t_i): ([V; 3], Option<[V; 3]>),
    acc: &mut Accumulator<V>,
    given: &mut [VelocityBlock],
) {
    for ((s, load), out) in sources.iter().zip(loads).zip(given) {
        let mut u = V::load3(&out.u);
        let mut w = V::load3(&out.w);
        let g = pair(target, s);
        let b = wall_blocks::<V, ROTATION, EQUAL_RADII>(&g);
        let f = V::load3(&load.f);
        let t = ROTATION.then(|| V::load3(&load.t));
        apply::<V, ROTATION>(&b, &g, f, t, &mut acc.u, &mut acc.w);
        apply::<V, ROTATION>(&b.transposed(), &g, f_i, t_i, &mut u, &mut w);
        out.u = V::store3(u);
        if ROTATION {
            out.w = V::store3(w);
        }
    }
}

/// The image geometry of a target and a block of sources.
#[inline(always)]
fn pair<V: Vector>(target: &WallTarget<V>, s: &WallSourceBlock) -> WallPair<V> {
    WallPair {
        rx: target.x - V::load(&s.x),
        ry: target.y - V::load(&s.y),
        hi: target.h,
        hj: V::load(&s.h),
        ai2: target.a2,
        aj2: V::load(&s.a2),
    }
}

/// `u += tt f + tr t`, `w += rt f + rr t` (translation alone without
/// `ROTATION`).
#[inline(always)]
fn apply<V: Vector, const ROTATION: bool>(
    b: &WallBlocks<V>,
    g: &WallPair<V>,
    f: [V; 3],
    t: Option<[V; 3]>,
    u: &mut [V; 3],
    w: &mut [V; 3],
) {
    b.tt.add_to(g.rx, g.ry, f, u);
    if let (true, Some(t)) = (ROTATION, t) {
        b.tr.add_to(g.rx, g.ry, t, u);
        b.rt.add_to(g.rx, g.ry, f, w);
        b.rr.add_to(g.rx, g.ry, t, w);
    }
}
