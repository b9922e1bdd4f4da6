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
//! The stages are modules of their own: `octree` (cells, Morton order and
//! the traversal that makes the interaction lists; no physics), `expansion`
//! (the moments of a cell and their expansions at targets) and `evaluate`
//! (a product: near sums, far expansions, self terms), so that one stage
//! can be replaced without touching the others.

mod evaluate;
mod expansion;
mod octree;

use super::direct::{LoadBlock, SourceBlock};
use super::{Blocks, Mobility};
use crate::neighbors::OverlapLists;
use crate::particles::Particles;
use evaluate::{overlap_lists, pack_sources};
use expansion::Moments;
use octree::{
    Node, build, fit_nodes, interaction_lists, leaf_layout, morton_order, sorted_spheres,
};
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
    /// `block_ranges[node]`: a leaf's blocks of `WIDTH` packed sources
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

impl TreeMobility {
    /// Builds the tree and the interaction lists for `particles`.
    pub fn new(particles: &Particles, blocks: Blocks, params: TreeParams) -> Self {
        let (codes, order) = morton_order(particles);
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
}

impl Mobility for TreeMobility {
    fn blocks(&self) -> Blocks {
        self.blocks
    }

    fn particles(&self) -> usize {
        self.structure.order.len()
    }
}
