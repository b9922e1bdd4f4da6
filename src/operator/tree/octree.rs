//! The octree's geometry, with no physics: spheres in Morton order, cells
//! as contiguous ranges of them (breadth first, children contiguous), each
//! cell's centre, reach and largest sphere, and the dual traversal that
//! gives every cell the cells it expands and every leaf the leaves it sums
//! under the opening angle θ (docs/MODEL.md §8).

use crate::particles::Particles;
use crate::simd::WIDTH;
use rayon::prelude::*;

/// Bits per axis of a Morton code (3 × 21 = 63 bits).
pub(super) const MORTON_BITS: u32 = 21;

/// One node: a contiguous range of the Morton-sorted spheres.
#[derive(Clone, Debug)]
pub(super) struct Node {
    pub(super) start: usize,
    pub(super) end: usize,
    /// Centroid of the sphere centres: the expansion centre.
    pub(super) centre: [f64; 3],
    /// Largest distance from `centre` to a sphere centre in the node.
    pub(super) radius: f64,
    /// Largest sphere radius in the node.
    pub(super) max_sphere: f64,
    /// Children are `first_child .. first_child + children` (none for a leaf).
    pub(super) first_child: usize,
    pub(super) children: usize,
}

pub(super) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(super) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(super) fn add_scaled(out: &mut [f64; 3], c: f64, v: [f64; 3]) {
    for k in 0..3 {
        out[k] += c * v[k];
    }
}

/// Spreads the low 21 bits of `v` to every third bit.
pub(super) fn spread(v: u64) -> u64 {
    let mut x = v & 0x1f_ffff;
    x = (x | x << 32) & 0x001f_0000_0000_ffff;
    x = (x | x << 16) & 0x001f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    x = (x | x << 2) & 0x1249_2492_4924_9249;
    x
}

/// The smallest cube holding every centre: its low corner and side.
pub(super) fn bounding_cube(p: &Particles) -> ([f64; 3], f64) {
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
pub(super) fn sorted_spheres(particles: &Particles, order: &[usize]) -> (Vec<[f64; 3]>, Vec<f64>) {
    let x = order
        .iter()
        .map(|&k| [particles.x[k], particles.y[k], particles.z[k]])
        .collect();
    let a = order.iter().map(|&k| particles.radius[k]).collect();
    (x, a)
}

/// Every node's expansion centre (the centroid of its sphere centres), its
/// reach from that centre and its largest sphere.
pub(super) fn fit_nodes(nodes: &mut [Node], x: &[[f64; 3]], a: &[f64]) {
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

/// The lanes of every leaf's packed sources: each node's range of blocks of
/// [`WIDTH`] (leaves padded to whole blocks), and the sorted sphere of every
/// lane (`None` for padding).
pub(super) fn leaf_layout(
    nodes: &[Node],
    leaves: &[usize],
) -> (Vec<(usize, usize)>, Vec<Option<usize>>) {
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

/// The octree over the Morton-sorted `codes`, breadth first so that every
/// node's children are contiguous. A node with more than `leaf_size`
/// spheres splits into its non-empty octants at the first depth where it
/// has two or more; a node whose spheres share every bit stays a leaf.
pub(super) fn build(codes: &[u64], leaf_size: usize) -> Vec<Node> {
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

/// The tree's depths: the nodes of depth `d` are `levels[d].0 .. levels[d].1`
/// (breadth first, so a level's children are the next level).
pub(super) fn levels(nodes: &[Node]) -> Vec<(usize, usize)> {
    let mut levels = vec![(0, 1)];
    loop {
        let (s, e) = *levels.last().expect("the root's level");
        let next = nodes[s..e]
            .iter()
            .filter(|n| n.children > 0)
            .map(|n| n.first_child + n.children)
            .max();
        match next {
            Some(end) => levels.push((e, end)),
            None => return levels,
        }
    }
}

/// Every node's parent (the root its own).
pub(super) fn parents(nodes: &[Node]) -> Vec<u32> {
    let mut parent = vec![0; nodes.len()];
    for (k, n) in nodes.iter().enumerate() {
        parent[n.first_child..n.first_child + n.children].fill(k as u32);
    }
    parent
}

/// What each node exchanges: the source cells whose multipoles it turns
/// into its local expansion (`far`, any node), and the source leaves it
/// sums pair by pair (`near`, leaves only), as ranges per node.
pub(super) struct Lists {
    pub(super) far_ranges: Vec<(u32, u32)>,
    pub(super) far: Vec<u32>,
    pub(super) near_ranges: Vec<(u32, u32)>,
    pub(super) near: Vec<u32>,
}

impl Lists {
    /// Whether each target cell's local expansion is not zero: it or an
    /// ancestor (by `parent`, parents before children) has far cells.
    pub(super) fn has_local(&self, parent: &[u32]) -> Vec<bool> {
        let mut has_local = vec![false; self.far_ranges.len()];
        for k in 0..has_local.len() {
            let (s, e) = self.far_ranges[k];
            has_local[k] = e > s || (k > 0 && has_local[parent[k] as usize]);
        }
        has_local
    }
}

/// Whether source `s` may be expanded at target `t`: the expansions
/// converge, `b_t + b_s ≤ θ d` (`d` the distance of their centres, `b`
/// their reaches), and no sphere of one overlaps a sphere of the other, so
/// that every pair they stand for obeys the far form.
pub(super) fn separated(t: &Node, s: &Node, theta: f64) -> bool {
    let d = dot(sub(s.centre, t.centre), sub(s.centre, t.centre)).sqrt();
    let reach = t.radius + s.radius;
    reach <= theta * d && d - reach >= t.max_sphere + s.max_sphere
}

/// The interaction lists of a dual traversal (Dehnen, J. Comput. Phys. 179
/// (2002)), breadth first: every node receives from its parent the source
/// cells not yet accounted for (the root: the root). A separated source
/// goes to `far`; otherwise the larger of the two is split: a target leaf
/// opens the source (or sums it, if a leaf too), an inner target passes the
/// source on to its children unless the source is the larger. Every
/// (target sphere, source sphere) pair is then counted once, in the far
/// list of one ancestor of the target or the near list of its leaf.
///
/// `targets` and `sources` are the same cells (as sets of spheres), placed
/// apart for the floor's images (whose cells are the mirror images of the
/// targets') and the same for the spheres among themselves.
pub(super) fn interaction_lists(
    targets: &[Node],
    sources: &[Node],
    levels: &[(usize, usize)],
    theta: f64,
) -> Lists {
    let parent = parents(targets);
    let mut far_of = vec![Vec::new(); targets.len()];
    let mut near_of = vec![Vec::new(); targets.len()];
    let mut handed: Vec<Vec<u32>> = vec![vec![0]];
    let mut handed_from = 0;
    for &(s, e) in levels {
        let results: Vec<(Vec<u32>, Vec<u32>, Vec<u32>)> = (s..e)
            .into_par_iter()
            .map(|t| {
                let given = if t == 0 {
                    &handed[0]
                } else {
                    &handed[parent[t] as usize - handed_from]
                };
                visit(targets, sources, t, given, theta)
            })
            .collect();
        handed = Vec::with_capacity(results.len());
        for (t, (far, near, pass)) in (s..e).zip(results) {
            far_of[t] = far;
            near_of[t] = near;
            handed.push(pass);
        }
        handed_from = s;
    }
    let flatten = |lists: Vec<Vec<u32>>| {
        let mut ranges = Vec::with_capacity(lists.len());
        let mut all = Vec::with_capacity(lists.iter().map(Vec::len).sum());
        for l in lists {
            ranges.push((all.len() as u32, (all.len() + l.len()) as u32));
            all.extend(l);
        }
        (ranges, all)
    };
    let (far_ranges, far) = flatten(far_of);
    let (near_ranges, near) = flatten(near_of);
    Lists {
        far_ranges,
        far,
        near_ranges,
        near,
    }
}

/// The far sources, near leaves and sources handed on of target `t`, given
/// the sources `given` by its parent.
fn visit(
    targets: &[Node],
    sources: &[Node],
    t: usize,
    given: &[u32],
    theta: f64,
) -> (Vec<u32>, Vec<u32>, Vec<u32>) {
    let target = &targets[t];
    let (mut far, mut near, mut pass) = (Vec::new(), Vec::new(), Vec::new());
    let mut stack: Vec<u32> = given.iter().rev().copied().collect();
    while let Some(k) = stack.pop() {
        let s = &sources[k as usize];
        if separated(target, s, theta) {
            far.push(k);
        } else if target.children == 0 {
            if s.children == 0 {
                near.push(k);
            } else {
                stack.extend(
                    (s.first_child..s.first_child + s.children)
                        .rev()
                        .map(|c| c as u32),
                );
            }
        } else if s.children == 0 || target.radius >= s.radius {
            pass.push(k);
        } else {
            stack.extend(
                (s.first_child..s.first_child + s.children)
                    .rev()
                    .map(|c| c as u32),
            );
        }
    }
    (far, near, pass)
}

/// The Morton order of `particles`: every centre quantised to
/// [`MORTON_BITS`] bits per axis in their bounding cube, interleaved, and
/// sorted; returns the sorted codes and the original index of each.
pub(super) fn morton_order(particles: &Particles) -> (Vec<u64>, Vec<usize>) {
    let (lo, side) = bounding_cube(particles);
    let scale = ((1u64 << MORTON_BITS) - 1) as f64 / side;
    let quantise = |v: f64, l: f64| (((v - l) * scale) as u64).min((1 << MORTON_BITS) - 1);
    let mut keyed: Vec<(u64, usize)> = (0..particles.len())
        .into_par_iter()
        .map(|k| {
            let code = spread(quantise(particles.x[k], lo[0]))
                | spread(quantise(particles.y[k], lo[1])) << 1
                | spread(quantise(particles.z[k], lo[2])) << 2;
            (code, k)
        })
        .collect();
    keyed.par_sort_unstable();
    keyed.into_iter().unzip()
}
