//! The grand mobility by a Barnes–Hut octree (docs/MODEL.md §8).
//!
//! Built once per configuration: spheres sorted by Morton code, an octree of
//! contiguous ranges of the sorted spheres (leaves of at most `leaf_size`),
//! and for every target leaf two interaction lists made by one traversal:
//! the source nodes it sees from far enough away to replace by an
//! expansion, and the source leaves it sums exactly. Each product then
//! computes the nodes' moments of the input loads and evaluates the lists,
//! in parallel over target leaves, each leaf owning its output rows.
//!
//! A node is **far** from a target leaf when, with `d` the distance between
//! their centres and `b` their radii (largest centre distance to a sphere),
//! `b_S ≤ θ (d − b_L)` — the expansion's relative error is then of order
//! `θ^(p+1)` for expansion order `p` — and no sphere of one can overlap a
//! sphere of the other, `d − b_L − b_S ≥ a_max,L + a_max,S`, so that every
//! pair it replaces obeys the far RPY form. Everything else is summed
//! exactly with the overlap-aware blocks of [`crate::kernel::pair`].
//!
//! The expansions about a node centre `c`, with `R = x_i − c`,
//! `d_j = x_j − c` and the source moments `F = Σ F_j`, `A = Σ a_j² F_j`,
//! `Q = Σ F_j d_jᵀ`, `QA = Σ a_j² F_j d_jᵀ` (order 1), `O = Σ F_j d_j d_jᵀ`
//! (order 2), `T = Σ T_j`, from docs/MODEL.md §3 written as
//! `M^tt = ¾ [G(r) + (a_i² + a_j²)/3 D(r)]`, `G(r) = I/r + r rᵀ/r³`,
//! `D(r) = I/r³ − 3 r rᵀ/r⁵`:
//!
//! ```text
//! U_i += ¾ G(R) F + ¼ a_i² D(R) F + ¼ D(R) A − ¾ ∂_k G(R) Q_·k     (order 1)
//!        − ¼ ∂_k D(R) (a_i² Q + QA)_·k                               (order 1)
//!        + ⅜ ∂_k∂_l G(R) O_·kl                                       (order 2)
//!        + ¾ (T × R)/R³
//! Ω_i += ¾ (F × R)/R³ − ¾ [e(Q)/R³ − 3 ((Q R) × R)/R⁵]             (order 1)
//!        + ⅜ [3 R (R·T)/R⁵ − T/R³]
//! ```
//!
//! with `e(Q)_a = ε_abm Q_bm` and
//! `∂_k G_ab Q_bk = [(Qᵀ − Q) R + R tr Q]_a / R³ − 3 R_a (Rᵀ Q R) / R⁵`.
//! The torque terms are kept at order 0: torques vanish in sedimentation and
//! their couplings decay a power of `r` faster than the force's.

use super::direct::{Accumulator, FAR_AWAY, LoadBlock, SourceBlock, Target, accumulate};
use super::{Blocks, Mobility};
use crate::kernel::{self, self_rotation, self_translation};
use crate::neighbors::OverlapLists;
use crate::particles::Particles;
use crate::simd::{Portable4, Real, Vector, WIDTH};
use crate::solver::LinearOperator;
use rayon::prelude::*;
use std::sync::Arc;

/// How the tree trades accuracy for speed.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TreeParams {
    /// Opening angle θ: a node is expanded when its radius is at most θ
    /// times its distance from the target leaf's nearest point.
    pub theta: f64,
    /// Expansion order of the force moments: 0 (sums), 1 (and first
    /// moments), 2 (and second moments, translation only).
    pub order: u8,
    /// Largest number of spheres in a leaf.
    pub leaf_size: usize,
}

impl Default for TreeParams {
    fn default() -> Self {
        Self {
            theta: 0.5,
            order: 2,
            leaf_size: 32,
        }
    }
}

/// Bits per axis of a Morton code (3 × 21 = 63 bits).
const MORTON_BITS: u32 = 21;

/// One node: a contiguous range of the Morton-sorted spheres.
#[derive(Clone, Debug)]
struct Node {
    start: usize,
    end: usize,
    /// Centroid of the sphere centres: the expansion centre.
    centre: [f64; 3],
    /// Largest distance from `centre` to a sphere centre in the node.
    radius: f64,
    /// Largest sphere radius in the node.
    max_sphere: f64,
    /// Children are `first_child .. first_child + children` (none for a leaf).
    first_child: usize,
    children: usize,
}

/// Moments of one node's loads about its centre.
#[derive(Clone, Copy, Default)]
struct Moments {
    f: [f64; 3],
    a2f: [f64; 3],
    /// `Q[b][k] = Σ F_b d_k`.
    q: [[f64; 3]; 3],
    /// `QA[b][k] = Σ a_j² F_b d_k`.
    qa: [[f64; 3]; 3],
    /// `O[b][kl] = Σ F_b d_k d_l`, the symmetric `kl` packed as
    /// xx, yy, zz, xy, xz, yz.
    o: [[f64; 6]; 3],
    /// `S_b = O_bkk` and `2 X_a − S_a`, `X_a = O_bba` (see [`quadrupole`]).
    trace_o: [f64; 3],
    x_minus_s: [f64; 3],
    t: [f64; 3],
}

/// What a tree keeps when its spheres move ([`TreeMobility::refit`]): the
/// sorted order, the leaves, their interaction lists and the lane layout of
/// their packed sources.
struct Structure {
    /// `order[k]`: the original index of the k-th sphere in Morton order.
    order: Vec<usize>,
    /// Leaf node indices, in breadth-first order (not that of their ranges).
    leaves: Vec<usize>,
    /// Per leaf: far nodes and near leaves, as ranges of `far` and `near`.
    far_ranges: Vec<(usize, usize)>,
    far: Vec<u32>,
    near_ranges: Vec<(usize, usize)>,
    near: Vec<u32>,
    /// `block_ranges[node]`: a leaf's blocks of [`WIDTH`] packed sources
    /// (padded per leaf); `slots`: the sorted sphere of every lane (`None`
    /// for padding).
    block_ranges: Vec<(usize, usize)>,
    slots: Vec<Option<usize>>,
}

/// The octree mobility operator.
pub struct TreeMobility {
    blocks: Blocks,
    params: TreeParams,
    /// Shared with the refits of this tree.
    structure: Arc<Structure>,
    /// Sorted centres and radii.
    x: Vec<[f64; 3]>,
    a: Vec<f64>,
    /// The cells, their expansion centres and reaches at these positions.
    nodes: Vec<Node>,
    /// Every leaf's spheres as the vector loop of the direct sum reads
    /// them, laid out by `structure.slots`.
    source_blocks: Vec<SourceBlock>,
    /// Overlapping pairs, by sorted index: summed with the exact forms.
    overlaps: OverlapLists,
}

/// A target's velocity and angular velocity.
type Sums = ([f64; 3], [f64; 3]);

/// What every leaf's sums read of one load ([`TreeMobility::prepare`]).
struct Prepared {
    /// Forces and torques in sorted order (torques empty without rotation).
    f: Vec<[f64; 3]>,
    t: Vec<[f64; 3]>,
    moments: Vec<Moments>,
    /// The loads packed like the leaves' sources.
    loads: Vec<LoadBlock>,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn add_scaled(out: &mut [f64; 3], c: f64, v: [f64; 3]) {
    for k in 0..3 {
        out[k] += c * v[k];
    }
}

/// Spreads the low 21 bits of `v` to every third bit.
fn spread(v: u64) -> u64 {
    let mut x = v & 0x1f_ffff;
    x = (x | x << 32) & 0x001f_0000_0000_ffff;
    x = (x | x << 16) & 0x001f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    x = (x | x << 2) & 0x1249_2492_4924_9249;
    x
}

impl TreeMobility {
    /// Builds the tree and the interaction lists for `particles`.
    pub fn new(particles: &Particles, blocks: Blocks, params: TreeParams) -> Self {
        let n = particles.len();
        let (lo, side) = bounding_cube(particles);
        let scale = ((1u64 << MORTON_BITS) - 1) as f64 / side;
        let quantise = |v: f64, l: f64| (((v - l) * scale) as u64).min((1 << MORTON_BITS) - 1);
        let mut keyed: Vec<(u64, usize)> = (0..n)
            .into_par_iter()
            .map(|k| {
                let code = spread(quantise(particles.x[k], lo[0]))
                    | spread(quantise(particles.y[k], lo[1])) << 1
                    | spread(quantise(particles.z[k], lo[2])) << 2;
                (code, k)
            })
            .collect();
        keyed.par_sort_unstable();
        let codes: Vec<u64> = keyed.iter().map(|&(c, _)| c).collect();
        let order: Vec<usize> = keyed.iter().map(|&(_, k)| k).collect();
        let (x, a) = sorted_spheres(particles, &order);
        let mut nodes = build(&codes, params.leaf_size.max(1));
        fit_nodes(&mut nodes, &x, &a);
        let leaves: Vec<usize> = (0..nodes.len())
            .filter(|&k| nodes[k].children == 0)
            .collect();
        // The interaction lists and the overlapping pairs (an R*-tree query)
        // are independent: build them side by side.
        let (lists, overlaps): (Vec<(Vec<u32>, Vec<u32>)>, _) = rayon::join(
            || {
                leaves
                    .par_iter()
                    .map(|&leaf| interaction_lists(&nodes, leaf, params.theta))
                    .collect()
            },
            || overlap_lists(&x, &a),
        );
        let (mut far, mut near) = (Vec::new(), Vec::new());
        let (mut far_ranges, mut near_ranges) = (Vec::new(), Vec::new());
        far.reserve(lists.iter().map(|(f, _)| f.len()).sum());
        near.reserve(lists.iter().map(|(_, nl)| nl.len()).sum());
        for (f, nl) in lists {
            far_ranges.push((far.len(), far.len() + f.len()));
            far.extend(f);
            near_ranges.push((near.len(), near.len() + nl.len()));
            near.extend(nl);
        }
        let (block_ranges, slots) = leaf_layout(&nodes, &leaves);
        let source_blocks = pack_sources(&slots, &x, &a);
        Self {
            blocks,
            params,
            structure: Arc::new(Structure {
                order,
                leaves,
                far_ranges,
                far,
                near_ranges,
                near,
                block_ranges,
                slots,
            }),
            x,
            a,
            nodes,
            source_blocks,
            overlaps,
        }
    }

    /// The same tree for the same spheres moved to the positions of
    /// `particles`: the cells (as sets of spheres) and the interaction lists
    /// are kept, the expansion centres, the leaves' packed sources and the
    /// overlapping pairs are recomputed. Within a time step the velocity is
    /// then a smooth function of the positions; a tree rebuilt at every
    /// stage jumps by about ε|U| wherever a sphere changes cell, which the
    /// step-size control reads as error. The lists were drawn for the old
    /// positions, so the accuracy holds while the spheres move little
    /// against the cells' sizes (one step).
    pub fn refit(&self, particles: &Particles) -> Self {
        let structure = &self.structure;
        assert_eq!(
            particles.len(),
            structure.order.len(),
            "refit keeps the spheres"
        );
        let (x, a) = sorted_spheres(particles, &structure.order);
        let mut nodes = self.nodes.clone();
        fit_nodes(&mut nodes, &x, &a);
        Self {
            blocks: self.blocks,
            params: self.params,
            structure: Arc::clone(structure),
            source_blocks: pack_sources(&structure.slots, &x, &a),
            overlaps: overlap_lists(&x, &a),
            x,
            a,
            nodes,
        }
    }

    /// The opening angle, order and leaf size the tree was built with.
    pub fn params(&self) -> TreeParams {
        self.params
    }

    /// The blocks of the grand mobility the tree applies.
    pub fn blocks(&self) -> Blocks {
        self.blocks
    }

    /// Moments of every node for the sorted loads `f` (and `t`).
    fn moments(&self, f: &[[f64; 3]], t: &[[f64; 3]]) -> Vec<Moments> {
        let order1 = self.params.order >= 1;
        let order2 = self.params.order >= 2;
        self.nodes
            .par_iter()
            .map(|node| {
                let mut m = Moments::default();
                for j in node.start..node.end {
                    let fj = f[j];
                    add_scaled(&mut m.f, 1.0, fj);
                    add_scaled(&mut m.a2f, self.a[j] * self.a[j], fj);
                    if order1 {
                        let d = sub(self.x[j], node.centre);
                        let a2 = self.a[j] * self.a[j];
                        for (k, fb) in fj.iter().enumerate() {
                            add_scaled(&mut m.q[k], *fb, d);
                            add_scaled(&mut m.qa[k], a2 * fb, d);
                        }
                        if order2 {
                            let dd = [
                                d[0] * d[0],
                                d[1] * d[1],
                                d[2] * d[2],
                                d[0] * d[1],
                                d[0] * d[2],
                                d[1] * d[2],
                            ];
                            for (row, fb) in m.o.iter_mut().zip(fj) {
                                for (o, p) in row.iter_mut().zip(dd) {
                                    *o += fb * p;
                                }
                            }
                        }
                    }
                    if !t.is_empty() {
                        add_scaled(&mut m.t, 1.0, t[j]);
                    }
                }
                if order2 {
                    let o = &m.o;
                    m.trace_o = [0, 1, 2].map(|b| o[b][0] + o[b][1] + o[b][2]);
                    // X_a = Σ_b O_bba: O_xxa + O_yya + O_zza.
                    let x = [
                        o[0][0] + o[1][3] + o[2][4],
                        o[0][3] + o[1][1] + o[2][5],
                        o[0][4] + o[1][5] + o[2][2],
                    ];
                    m.x_minus_s = [0, 1, 2].map(|a| 2.0 * x[a] - m.trace_o[a]);
                }
                m
            })
            .collect()
    }

    /// Adds the expansion of `node` (moments `m`) at [`WIDTH`] targets at
    /// once (positions `x`, radii `a`, lane by lane) to `u` and `w`.
    #[inline(always)]
    fn expand<V: Real>(
        &self,
        node: &Node,
        m: &Moments,
        x: [V; 3],
        a: V,
        u: &mut [V; 3],
        w: &mut [V; 3],
    ) {
        let c = splat3::<V>(node.centre);
        let r = [x[0] - c[0], x[1] - c[1], x[2] - c[2]];
        let r2 = vdot(r, r);
        let inv = r2.inv_sqrt();
        let inv2 = inv * inv;
        let inv3 = inv * inv2;
        let inv5 = inv3 * inv2;
        let f = splat3::<V>(m.f);
        let a2f = splat3::<V>(m.a2f);
        let a2 = a * a;
        let rf = vdot(r, f);
        let ra = vdot(r, a2f);
        // ¾ G F + ¼ a_i² D F + ¼ D A.
        vadd_scaled(u, V::splat(0.75) * inv + V::splat(0.25) * a2 * inv3, f);
        vadd_scaled(
            u,
            V::splat(0.75) * rf * inv3
                - V::splat(0.75) * a2 * rf * inv5
                - V::splat(0.75) * ra * inv5,
            r,
        );
        vadd_scaled(u, V::splat(0.25) * inv3, a2f);
        let q = splat33::<V>(&m.q);
        let qr = [vdot(q[0], r), vdot(q[1], r), vdot(q[2], r)];
        if self.params.order >= 1 {
            // −¾ ∂_k G Q: ((Qᵀ − Q) R + R tr Q)/R³ − 3 R (Rᵀ Q R)/R⁵.
            let qtr = transpose_times(&q, r);
            let trace = q[0][0] + q[1][1] + q[2][2];
            let rqr = vdot(r, qr);
            for c in 0..3 {
                u[c] = u[c]
                    - V::splat(0.75)
                        * ((qtr[c] - qr[c] + r[c] * trace) * inv3
                            - V::splat(3.0) * r[c] * rqr * inv5);
            }
            dipole_of_size_terms(m, a2, r, inv2, inv5, u);
        }
        if self.params.order >= 2 {
            quadrupole(m, r, inv2, inv3, inv5, u);
        }
        if self.blocks.rotation() {
            let t = splat3::<V>(m.t);
            vadd_scaled(u, V::splat(0.75) * inv3, vcross(t, r));
            vadd_scaled(w, V::splat(0.75) * inv3, vcross(f, r));
            if self.params.order >= 1 {
                let e = [q[1][2] - q[2][1], q[2][0] - q[0][2], q[0][1] - q[1][0]];
                vadd_scaled(w, -V::splat(0.75) * inv3, e);
                vadd_scaled(w, V::splat(2.25) * inv5, vcross(qr, r));
            }
            vadd_scaled(w, V::splat(1.125) * vdot(r, t) * inv5, r);
            vadd_scaled(w, -V::splat(0.375) * inv3, t);
        }
    }
}

#[inline(always)]
fn splat3<V: Real>(v: [f64; 3]) -> [V; 3] {
    [V::splat(v[0]), V::splat(v[1]), V::splat(v[2])]
}

#[inline(always)]
fn splat33<V: Real>(m: &[[f64; 3]; 3]) -> [[V; 3]; 3] {
    [splat3(m[0]), splat3(m[1]), splat3(m[2])]
}

#[inline(always)]
fn vdot<V: Real>(a: [V; 3], b: [V; 3]) -> V {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
fn vcross<V: Real>(a: [V; 3], b: [V; 3]) -> [V; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline(always)]
fn vadd_scaled<V: Real>(out: &mut [V; 3], c: V, v: [V; 3]) {
    out[0] = c.mul_add(v[0], out[0]);
    out[1] = c.mul_add(v[1], out[1]);
    out[2] = c.mul_add(v[2], out[2]);
}

/// `Mᵀ r`.
#[inline(always)]
fn transpose_times<V: Real>(m: &[[V; 3]; 3], r: [V; 3]) -> [V; 3] {
    [
        m[0][0] * r[0] + m[1][0] * r[1] + m[2][0] * r[2],
        m[0][1] * r[0] + m[1][1] * r[1] + m[2][1] * r[2],
        m[0][2] * r[0] + m[1][2] * r[1] + m[2][2] * r[2],
    ]
}

/// The first-order term of the RPY size corrections `¼ (a_i² + a_j²) D`:
/// `U_a −= ¼ ∂_k D_ab(R) Z_bk` with `Z = a_i² Q + QA`, where
/// `∂_k D_ab Z_bk = −3 [(Z + Zᵀ) R + R tr Z]_a / R⁵ + 15 R_a (Rᵀ Z R) / R⁷`.
/// Without it a cloud's sideways loads leave an error of first order in θ
/// (relative size a² θ / R²).
#[inline(always)]
fn dipole_of_size_terms<V: Real>(m: &Moments, a2: V, r: [V; 3], inv2: V, inv5: V, u: &mut [V; 3]) {
    let q = splat33::<V>(&m.q);
    let qa = splat33::<V>(&m.qa);
    let mut z = q;
    for (zb, qab) in z.iter_mut().zip(&qa) {
        for (zbk, qabk) in zb.iter_mut().zip(qab) {
            *zbk = a2.mul_add(*zbk, *qabk);
        }
    }
    let zr = [vdot(z[0], r), vdot(z[1], r), vdot(z[2], r)];
    let ztr = transpose_times(&z, r);
    let trace = z[0][0] + z[1][1] + z[2][2];
    let rzr = vdot(r, zr);
    let inv7 = inv5 * inv2;
    let (k3, k15, quarter) = (V::splat(3.0), V::splat(15.0), V::splat(0.25));
    for c in 0..3 {
        u[c] = u[c]
            - quarter * (k15 * r[c] * rzr * inv7 - k3 * (zr[c] + ztr[c] + r[c] * trace) * inv5);
    }
}

/// The second-order term of the force expansion, `U_a += ⅜ O_bkl ∂_k∂_l G_ab(R)`:
///
/// ```text
/// ⅜ [ 3P/R⁵ + (2X − S)/R³ − 6 (WᵀR + R tr W)/R⁵ − 3 R (S·R)/R⁵ + 15 R (R·P)/R⁷ ]
/// ```
///
/// with `S_b = O_bkk`, `X_a = O_bba` (both stored with the moments, as
/// `2X − S`), `W_bk = O_bkl R_l`, `P_b = W_bk R_k`.
#[inline(always)]
fn quadrupole<V: Real>(m: &Moments, r: [V; 3], inv2: V, inv3: V, inv5: V, u: &mut [V; 3]) {
    // W = O R, row b of O packed as xx, yy, zz, xy, xz, yz.
    let mut w = [[V::splat(0.0); 3]; 3];
    for (wb, o) in w.iter_mut().zip(&m.o) {
        let o: [V; 6] = [
            V::splat(o[0]),
            V::splat(o[1]),
            V::splat(o[2]),
            V::splat(o[3]),
            V::splat(o[4]),
            V::splat(o[5]),
        ];
        wb[0] = o[0] * r[0] + o[3] * r[1] + o[4] * r[2];
        wb[1] = o[3] * r[0] + o[1] * r[1] + o[5] * r[2];
        wb[2] = o[4] * r[0] + o[5] * r[1] + o[2] * r[2];
    }
    let p = [vdot(w[0], r), vdot(w[1], r), vdot(w[2], r)];
    let wt_r = transpose_times(&w, r);
    let trace_w = w[0][0] + w[1][1] + w[2][2];
    let sr = vdot(splat3(m.trace_o), r);
    let rp = vdot(r, p);
    let x_minus_s = splat3::<V>(m.x_minus_s);
    let inv7 = inv5 * inv2;
    let radial =
        V::splat(15.0) * rp * inv7 - V::splat(6.0) * trace_w * inv5 - V::splat(3.0) * sr * inv5;
    for c in 0..3 {
        u[c] = u[c]
            + V::splat(0.375)
                * (V::splat(3.0) * p[c] * inv5 + x_minus_s[c] * inv3
                    - V::splat(6.0) * wt_r[c] * inv5
                    + r[c] * radial);
    }
}

/// The smallest cube holding every centre: its low corner and side.
fn bounding_cube(p: &Particles) -> ([f64; 3], f64) {
    let range = |v: &[f64]| {
        v.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
                (l.min(x), h.max(x))
            })
    };
    let axes = [range(&p.x), range(&p.y), range(&p.z)];
    let side = axes
        .iter()
        .map(|(l, h)| h - l)
        .fold(0.0, f64::max)
        .max(1e-300)
        * (1.0 + 1e-12);
    ([axes[0].0, axes[1].0, axes[2].0], side)
}

/// Centres and radii in the sorted order.
fn sorted_spheres(particles: &Particles, order: &[usize]) -> (Vec<[f64; 3]>, Vec<f64>) {
    let x = order
        .iter()
        .map(|&k| [particles.x[k], particles.y[k], particles.z[k]])
        .collect();
    let a = order.iter().map(|&k| particles.radius[k]).collect();
    (x, a)
}

/// Every node's expansion centre (the centroid of its sphere centres), its
/// reach from that centre and its largest sphere.
fn fit_nodes(nodes: &mut [Node], x: &[[f64; 3]], a: &[f64]) {
    nodes.par_iter_mut().for_each(|node| {
        let count = (node.end - node.start) as f64;
        let mut c = [0.0; 3];
        for p in &x[node.start..node.end] {
            add_scaled(&mut c, 1.0 / count, *p);
        }
        node.centre = c;
        node.radius = x[node.start..node.end]
            .iter()
            .map(|p| dot(sub(*p, c), sub(*p, c)).sqrt())
            .fold(0.0, f64::max);
        node.max_sphere = a[node.start..node.end].iter().copied().fold(0.0, f64::max);
    });
}

/// The overlapping pairs of the sorted spheres.
fn overlap_lists(x: &[[f64; 3]], a: &[f64]) -> OverlapLists {
    OverlapLists::new(&Particles::from_spheres(
        x.iter().zip(a).map(|(p, &r)| (*p, r)),
    ))
}

/// The lanes of every leaf's packed sources: each node's range of blocks of
/// [`WIDTH`] (leaves padded to whole blocks), and the sorted sphere of every
/// lane (`None` for padding).
fn leaf_layout(nodes: &[Node], leaves: &[usize]) -> (Vec<(usize, usize)>, Vec<Option<usize>>) {
    let mut block_ranges = vec![(0, 0); nodes.len()];
    let mut slots = Vec::new();
    for &leaf in leaves {
        let first = slots.len() / WIDTH;
        let (start, end) = (nodes[leaf].start, nodes[leaf].end);
        for chunk_start in (start..end).step_by(WIDTH) {
            slots.extend((chunk_start..chunk_start + WIDTH).map(|j| (j < end).then_some(j)));
        }
        block_ranges[leaf] = (first, slots.len() / WIDTH);
    }
    (block_ranges, slots)
}

/// The sorted spheres packed in the lanes of `slots`, padding far away.
fn pack_sources(slots: &[Option<usize>], x: &[[f64; 3]], a: &[f64]) -> Vec<SourceBlock> {
    let padding = SourceBlock {
        x: [FAR_AWAY; WIDTH],
        y: [FAR_AWAY; WIDTH],
        z: [FAR_AWAY; WIDTH],
        ..Default::default()
    };
    slots
        .chunks_exact(WIDTH)
        .map(|lanes| {
            let mut b = padding;
            for (l, slot) in lanes.iter().enumerate() {
                if let Some(j) = *slot {
                    b.x[l] = x[j][0];
                    b.y[l] = x[j][1];
                    b.z[l] = x[j][2];
                    b.radius[l] = a[j];
                    b.radius2[l] = a[j] * a[j];
                }
            }
            b
        })
        .collect()
}

/// The octree over the Morton-sorted `codes`, breadth first so that every
/// node's children are contiguous. A node with more than `leaf_size`
/// spheres splits into its non-empty octants at the first depth where it
/// has two or more; a node whose spheres share every bit stays a leaf.
fn build(codes: &[u64], leaf_size: usize) -> Vec<Node> {
    let node = |start, end| Node {
        start,
        end,
        centre: [0.0; 3],
        radius: 0.0,
        max_sphere: 0.0,
        first_child: 0,
        children: 0,
    };
    let mut nodes = vec![node(0, codes.len())];
    let mut levels = vec![0u32];
    let mut k = 0;
    while k < nodes.len() {
        let (start, end) = (nodes[k].start, nodes[k].end);
        let mut level = levels[k];
        if end - start > leaf_size {
            while level < MORTON_BITS {
                let shift = 3 * (MORTON_BITS - 1 - level);
                let octant = |c: u64| (c >> shift) & 7;
                let mut ranges = Vec::with_capacity(8);
                let mut lo = start;
                while lo < end {
                    let o = octant(codes[lo]);
                    let hi = lo + codes[lo..end].partition_point(|&c| octant(c) <= o);
                    ranges.push((lo, hi));
                    lo = hi;
                }
                level += 1;
                if ranges.len() > 1 {
                    nodes[k].first_child = nodes.len();
                    nodes[k].children = ranges.len();
                    for (lo, hi) in ranges {
                        nodes.push(node(lo, hi));
                        levels.push(level);
                    }
                    break;
                }
            }
        }
        k += 1;
    }
    nodes
}

/// The far nodes and near leaves of target leaf `leaf`.
fn interaction_lists(nodes: &[Node], leaf: usize, theta: f64) -> (Vec<u32>, Vec<u32>) {
    let target = &nodes[leaf];
    let (mut far, mut near) = (Vec::new(), Vec::new());
    let mut stack = vec![0usize];
    while let Some(k) = stack.pop() {
        let s = &nodes[k];
        let d = dot(sub(s.centre, target.centre), sub(s.centre, target.centre)).sqrt();
        let clear = d - target.radius - s.radius >= target.max_sphere + s.max_sphere;
        if clear && s.radius <= theta * (d - target.radius) {
            far.push(k as u32);
        } else if s.children == 0 {
            near.push(k as u32);
        } else {
            stack.extend((s.first_child..s.first_child + s.children).rev());
        }
    }
    (far, near)
}

impl LinearOperator for TreeMobility {
    fn dim(&self) -> usize {
        self.blocks.dim(self.structure.order.len())
    }

    fn apply(&self, input: &[f64], output: &mut [f64]) {
        let n = self.structure.order.len();
        let rotation = self.blocks.rotation();
        let load = self.prepare(input);
        let sums: Vec<Vec<Sums>> = (0..self.structure.leaves.len())
            .into_par_iter()
            .map(|l| self.leaf_sums_dispatch(l, &load))
            .collect();
        for (l, leaf_sums) in sums.iter().enumerate() {
            let node = &self.nodes[self.structure.leaves[l]];
            for (i, (u, w)) in (node.start..node.end).zip(leaf_sums) {
                let k = self.structure.order[i];
                output[3 * k..3 * k + 3].copy_from_slice(u);
                if rotation {
                    output[3 * n + 3 * k..3 * n + 3 * k + 3].copy_from_slice(w);
                }
            }
        }
    }
}

impl TreeMobility {
    /// The loads in sorted order, the nodes' moments and the loads packed
    /// like the leaves' sources: what every leaf's sums read.
    fn prepare(&self, input: &[f64]) -> Prepared {
        let n = self.structure.order.len();
        let rotation = self.blocks.rotation();
        let f: Vec<[f64; 3]> = self
            .structure
            .order
            .iter()
            .map(|&k| [input[3 * k], input[3 * k + 1], input[3 * k + 2]])
            .collect();
        let t: Vec<[f64; 3]> = if rotation {
            self.structure
                .order
                .iter()
                .map(|&k| {
                    let o = 3 * n + 3 * k;
                    [input[o], input[o + 1], input[o + 2]]
                })
                .collect()
        } else {
            Vec::new()
        };
        let moments = self.moments(&f, &t);
        let loads: Vec<LoadBlock> = self
            .structure
            .slots
            .chunks_exact(WIDTH)
            .map(|lanes| {
                let mut b = LoadBlock::default();
                for (l, slot) in lanes.iter().enumerate() {
                    if let Some(j) = *slot {
                        for c in 0..3 {
                            b.f[c][l] = f[j][c];
                            if rotation {
                                b.t[c][l] = t[j][c];
                            }
                        }
                    }
                }
                b
            })
            .collect();
        Prepared {
            f,
            t,
            moments,
            loads,
        }
    }

    /// The velocity and angular velocity (zero without rotation) of the
    /// spheres `targets` (original indices) alone, the same numbers as
    /// [`LinearOperator::apply`] gives them, from the sums of only the
    /// leaves that hold them: the accuracy control's sampled check costs
    /// the moments, O(N), instead of a whole product.
    pub fn apply_at(&self, input: &[f64], targets: &[usize]) -> Vec<[f64; 6]> {
        let load = self.prepare(input);
        let mut sorted = vec![0; self.structure.order.len()];
        for (i, &k) in self.structure.order.iter().enumerate() {
            sorted[k] = i;
        }
        let mut leaf_of_sorted = vec![0; self.structure.order.len()];
        for (l, &node) in self.structure.leaves.iter().enumerate() {
            leaf_of_sorted[self.nodes[node].start..self.nodes[node].end].fill(l);
        }
        let leaf_of = |i: usize| leaf_of_sorted[i];
        let mut wanted: Vec<usize> = targets.iter().map(|&k| leaf_of(sorted[k])).collect();
        wanted.sort_unstable();
        wanted.dedup();
        let sums: Vec<Vec<Sums>> = wanted
            .par_iter()
            .map(|&l| self.leaf_sums_dispatch(l, &load))
            .collect();
        targets
            .iter()
            .map(|&k| {
                let (i, l) = (sorted[k], leaf_of(sorted[k]));
                let leaf = wanted
                    .binary_search(&l)
                    .expect("every target's leaf was summed");
                let (u, w) = sums[leaf][i - self.nodes[self.structure.leaves[l]].start];
                [u[0], u[1], u[2], w[0], w[1], w[2]]
            })
            .collect()
    }

    /// Runs [`Self::leaf_sums`] with the best vector type of this processor.
    fn leaf_sums_dispatch(&self, l: usize, load: &Prepared) -> Vec<Sums> {
        #[cfg(target_arch = "x86_64")]
        if crate::simd::Avx2::available() {
            // SAFETY: the processor supports AVX2 and FMA, checked just above.
            return unsafe { self.leaf_sums_avx2(l, load) };
        }
        self.leaf_sums_blocks::<Portable4>(l, load)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn leaf_sums_avx2(&self, l: usize, load: &Prepared) -> Vec<Sums> {
        self.leaf_sums_blocks::<crate::simd::Avx2>(l, load)
    }

    /// [`Self::leaf_sums`] with or without the rotation blocks.
    #[inline(always)]
    fn leaf_sums_blocks<V: Vector>(&self, l: usize, load: &Prepared) -> Vec<Sums> {
        if self.blocks.rotation() {
            self.leaf_sums::<V, true>(l, load)
        } else {
            self.leaf_sums::<V, false>(l, load)
        }
    }

    /// Velocities (and angular velocities) of the targets of leaf `l`: the
    /// near leaves by the direct sum's vector loop (far form, overlapping
    /// pairs masked), the overlapping pairs by their exact forms, the far
    /// nodes by their expansions, and the self terms.
    #[inline(always)]
    fn leaf_sums<V: Vector, const ROTATION: bool>(&self, l: usize, load: &Prepared) -> Vec<Sums> {
        let Prepared {
            f,
            t,
            moments,
            loads,
        } = load;
        let node = &self.nodes[self.structure.leaves[l]];
        let (fs, fe) = self.structure.far_ranges[l];
        let (ns, ne) = self.structure.near_ranges[l];
        let zero = V::splat(0.0);
        // Plain loops, no closures: everything here must inline into the
        // AVX2 caller to be compiled with its instructions.
        let mut out = Vec::with_capacity(node.end - node.start);
        for i in node.start..node.end {
            let (xi, ai) = (self.x[i], self.a[i]);
            let target = Target {
                x: [V::splat(xi[0]), V::splat(xi[1]), V::splat(xi[2])],
                a: V::splat(ai),
                a2: V::splat(ai * ai),
            };
            let mut acc = Accumulator {
                u: [zero; 3],
                w: [zero; 3],
            };
            for &s in &self.structure.near[ns..ne] {
                let (b0, b1) = self.structure.block_ranges[s as usize];
                accumulate::<V, ROTATION>(
                    &self.source_blocks[b0..b1],
                    &loads[b0..b1],
                    &target,
                    &mut acc,
                );
            }
            let mut u = [acc.u[0].sum(), acc.u[1].sum(), acc.u[2].sum()];
            let mut w = [acc.w[0].sum(), acc.w[1].sum(), acc.w[2].sum()];
            for &j in self.overlaps.partners(i) {
                self.add_pair(xi, ai, j, f, t, &mut u, &mut w);
            }
            add_scaled(&mut u, self_translation(ai), f[i]);
            if ROTATION {
                add_scaled(&mut w, self_rotation(ai), t[i]);
            }
            out.push((u, w));
        }
        // Far nodes: the leaf's targets share the list, WIDTH at a time (the
        // last group repeats its last target in the unused lanes).
        for group in (node.start..node.end).step_by(WIDTH) {
            let mut lanes = [[0.0; WIDTH]; 4];
            for (l, i) in (group..group + WIDTH).enumerate() {
                let i = i.min(node.end - 1);
                lanes[0][l] = self.x[i][0];
                lanes[1][l] = self.x[i][1];
                lanes[2][l] = self.x[i][2];
                lanes[3][l] = self.a[i];
            }
            let x = [V::load(&lanes[0]), V::load(&lanes[1]), V::load(&lanes[2])];
            let a = V::load(&lanes[3]);
            let mut u = [zero; 3];
            let mut w = [zero; 3];
            for &s in &self.structure.far[fs..fe] {
                let s = s as usize;
                self.expand(&self.nodes[s], &moments[s], x, a, &mut u, &mut w);
            }
            let (u, w) = (
                [u[0].store(), u[1].store(), u[2].store()],
                [w[0].store(), w[1].store(), w[2].store()],
            );
            for l in 0..WIDTH.min(node.end - group) {
                let (ut, wt) = &mut out[group + l - node.start];
                for c in 0..3 {
                    ut[c] += u[c][l];
                    wt[c] += w[c][l];
                }
            }
        }
        out
    }

    /// The exact, overlap-aware pair blocks of source `j` at target `xi`.
    #[allow(clippy::too_many_arguments)]
    fn add_pair(
        &self,
        xi: [f64; 3],
        ai: f64,
        j: usize,
        f: &[[f64; 3]],
        t: &[[f64; 3]],
        u: &mut [f64; 3],
        w: &mut [f64; 3],
    ) {
        let t = self.blocks.rotation().then(|| t[j]);
        kernel::add_pair_velocity(sub(xi, self.x[j]), ai, self.a[j], f[j], t, u, w);
    }
}

impl Mobility for TreeMobility {
    fn blocks(&self) -> Blocks {
        self.blocks
    }

    fn particles(&self) -> usize {
        self.structure.order.len()
    }
}
