//! The grand mobility by an octree with cell–cell expansions
//! (docs/MODEL.md §8).
//!
//! Built once per configuration: spheres sorted by Morton code, an octree of
//! contiguous ranges of the sorted spheres (leaves of at most `leaf_size`),
//! and the interaction lists of a dual traversal: for every cell, the
//! source cells far enough away to exchange as expansions, and for every
//! leaf the source leaves it sums pair by pair. Each product then forms the
//! cells' multipoles of the loads (P2M at the leaves, M2M up the tree),
//! turns the far cells' multipoles into local expansions (M2L) and passes
//! them down (L2L), and evaluates, in parallel over target leaves, each
//! leaf owning its output rows: the local expansion at every target (L2P),
//! the near leaves by the direct sum's vector loop, the overlapping pairs
//! by their exact forms, and the self terms.
//!
//! A source cell is **far** from a target cell when, with `d` the distance
//! between their centres and `b` their reaches (largest centre distance to a
//! sphere), `b_t + b_s ≤ θ d` — the expansions' relative error is then of
//! order `θ^(p+1)` for expansion order `p` — and no sphere of one can
//! overlap a sphere of the other, `d − b_t − b_s ≥ a_max,t + a_max,s`, so
//! that every pair it replaces obeys the far RPY form. Everything else is
//! summed exactly with the overlap-aware blocks of [`crate::kernel::pair`].
//!
//! The stages are modules of their own: `octree` (cells, Morton order and
//! the traversal that makes the interaction lists; no physics),
//! `cartesian` (Laplace expansions of any order, no physics), `channels`
//! (the RPY far field as four or seven Laplace potentials) and `evaluate` (a
//! product), so that one stage can be replaced without touching the others.

mod cartesian;
mod channels;
mod evaluate;
mod floor;
mod near;
mod octree;

use super::direct::{LoadBlock, SourceBlock};
use super::{Blocks, Mobility};
use crate::neighbors::OverlapLists;
use crate::particles::Particles;
use crate::ranks::Shares;
use cartesian::Plan;
pub use evaluate::StageSeconds;
use evaluate::{overlap_lists, pack_sources};
use floor::{Floor, FloorLists};
use near::NearSchedule;
use octree::{
    Lists, Node, build, fit_nodes, interaction_lists, leaf_layout, levels, morton_order, parents,
    sorted_spheres,
};
use std::sync::{Arc, Mutex};

/// How the tree trades accuracy for speed.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TreeParams {
    /// Opening angle θ: two cells exchange expansions when the sum of
    /// their reaches is at most θ times the distance of their centres.
    pub theta: f64,
    /// Expansion order `p`: multipoles and local expansions keep every
    /// term of total degree up to `p` ([`MAX_ORDER`] at most), for every
    /// block of the grand mobility alike.
    pub order: u8,
    /// Largest number of spheres in a leaf.
    pub leaf_size: usize,
}

/// The largest expansion order: past it the Cartesian derivatives of
/// `1/r` lose more to rounding than a higher order gains.
pub const MAX_ORDER: u8 = 24;

impl Default for TreeParams {
    fn default() -> Self {
        Self {
            theta: 0.5,
            order: 4,
            leaf_size: 128,
        }
    }
}

/// What a tree keeps when its spheres move ([`TreeMobility::refit`]): the
/// sorted order, the cells' depths and parents, the interaction lists, the
/// lane layout of the leaves' packed sources and the expansions' tables.
struct Structure {
    /// `order[k]`: the original index of the k-th sphere in Morton order.
    order: Vec<usize>,
    /// Leaf node indices, in breadth-first order (not that of their ranges).
    leaves: Vec<usize>,
    /// Indices into `leaves` in the order of the leaves' ranges: the runs
    /// of leaves shared among ranks ([`crate::ranks`]).
    leaves_by_position: Vec<usize>,
    /// The node ranges of each depth, and every node's parent.
    levels: Vec<(usize, usize)>,
    parent: Vec<u32>,
    /// Whether a node's local expansion is not zero: it or an ancestor has
    /// far cells.
    has_local: Vec<bool>,
    lists: Lists,
    /// The near lists' pairs of leaves summed both ways, in rounds.
    near: NearSchedule,
    /// `block_ranges[node]`: a leaf's blocks of `WIDTH` packed sources
    /// (padded per leaf); `slots`: the sorted sphere of every lane (`None`
    /// for padding).
    block_ranges: Vec<(usize, usize)>,
    slots: Vec<Option<usize>>,
    /// Above a floor, the interaction lists with the images' cells.
    floor_lists: Option<FloorLists>,
}

/// The octree mobility operator (its clones share every array).
#[derive(Clone)]
pub struct TreeMobility {
    blocks: Blocks,
    params: TreeParams,
    /// Shared with the refits of this tree.
    structure: Arc<Structure>,
    /// The expansions' index tables of `params.order`.
    plan: Arc<Plan>,
    /// Sorted centres and radii.
    x: Arc<Vec<[f64; 3]>>,
    a: Arc<Vec<f64>>,
    /// The cells, their expansion centres and reaches at these positions.
    nodes: Arc<Vec<Node>>,
    /// Every leaf's spheres as the vector loop of the direct sum reads
    /// them, laid out by `structure.slots`.
    source_blocks: Arc<Vec<SourceBlock>>,
    /// Overlapping pairs, by sorted index: summed with the exact forms.
    overlaps: Arc<OverlapLists>,
    /// Above a floor, its images at these positions.
    floor: Option<Arc<Floor>>,
    /// Under `mpirun`, the leaves of each rank, cut at the first shared
    /// product and kept by the refits, whose leaves are the same
    /// ([`crate::ranks`]).
    shares: Arc<Mutex<Option<Shares>>>,
}

/// A target's velocity and angular velocity.
type Sums = ([f64; 3], [f64; 3]);

/// What every leaf's sums read of one load ([`TreeMobility::prepare`]).
struct Prepared {
    /// Forces and torques in sorted order (torques empty without rotation).
    f: Vec<[f64; 3]>,
    t: Vec<[f64; 3]>,
    /// The loads packed like the leaves' sources.
    loads: Vec<LoadBlock>,
}

impl TreeMobility {
    /// Builds the tree and the interaction lists for `particles` (above a
    /// floor, with its images: [`floor`]).
    pub fn new(particles: &Particles, blocks: Blocks, params: TreeParams) -> Self {
        let params = TreeParams {
            order: params.order.min(MAX_ORDER),
            ..params
        };
        let (codes, order) = morton_order(particles);
        let (x, a) = sorted_spheres(particles, &order);
        let mut nodes = build(&codes, params.leaf_size.max(1));
        fit_nodes(&mut nodes, &x, &a);
        let leaves: Vec<usize> = (0..nodes.len())
            .filter(|&k| nodes[k].children == 0)
            .collect();
        let levels = levels(&nodes);
        let parent = parents(&nodes);
        // The interaction lists and the overlapping pairs (a grid search,
        // crate::neighbors) are independent: build them side by side.
        let (lists, overlaps) = rayon::join(
            || interaction_lists(&nodes, &nodes, &levels, params.theta),
            || overlap_lists(&x, &a),
        );
        let has_local = lists.has_local(&parent);
        let near = NearSchedule::new(&lists, &leaves, nodes.len());
        let (block_ranges, slots) = leaf_layout(&nodes, &leaves);
        let mut leaves_by_position: Vec<usize> = (0..leaves.len()).collect();
        leaves_by_position.sort_unstable_by_key(|&l| nodes[leaves[l]].start);
        let source_blocks = pack_sources(&slots, &x, &a);
        let floor = particles
            .domain
            .floor()
            .map(|level| Floor::new(level, &nodes, &slots, &x, &a));
        let floor_lists = floor
            .as_ref()
            .map(|f| f.lists(&levels, &parent, params.theta));
        Self {
            blocks,
            params,
            structure: Arc::new(Structure {
                order,
                leaves,
                leaves_by_position,
                levels,
                parent,
                has_local,
                lists,
                near,
                block_ranges,
                slots,
                floor_lists,
            }),
            plan: Arc::new(Plan::new(usize::from(params.order))),
            x: Arc::new(x),
            a: Arc::new(a),
            nodes: Arc::new(nodes),
            source_blocks: Arc::new(source_blocks),
            overlaps: Arc::new(overlaps),
            floor: floor.map(Arc::new),
            shares: Arc::default(),
        }
    }

    /// The same tree with expansions of order `order` (at most
    /// [`MAX_ORDER`]): the cells and interaction lists depend on θ alone, so
    /// the accuracy control raises the order without rebuilding them.
    pub fn set_order(&mut self, order: u8) {
        let order = order.min(MAX_ORDER);
        self.params.order = order;
        self.plan = Arc::new(Plan::new(usize::from(order)));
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
        let mut nodes = self.nodes.to_vec();
        fit_nodes(&mut nodes, &x, &a);
        let floor = particles
            .domain
            .floor()
            .map(|level| Arc::new(Floor::new(level, &nodes, &structure.slots, &x, &a)));
        Self {
            blocks: self.blocks,
            params: self.params,
            structure: Arc::clone(structure),
            plan: Arc::clone(&self.plan),
            source_blocks: Arc::new(pack_sources(&structure.slots, &x, &a)),
            overlaps: Arc::new(overlap_lists(&x, &a)),
            floor,
            x: Arc::new(x),
            a: Arc::new(a),
            nodes: Arc::new(nodes),
            shares: Arc::clone(&self.shares),
        }
    }

    /// The same tree with expansions of order `order`, sharing this one's
    /// cells, lists and spheres: what an inexact Krylov method multiplies
    /// with when a product may be less accurate (crate::resistance).
    pub fn with_order(&self, order: u8) -> Self {
        let order = order.min(MAX_ORDER);
        Self {
            blocks: self.blocks,
            params: TreeParams {
                order,
                ..self.params
            },
            structure: Arc::clone(&self.structure),
            plan: Arc::new(Plan::new(usize::from(order))),
            x: Arc::clone(&self.x),
            a: Arc::clone(&self.a),
            nodes: Arc::clone(&self.nodes),
            source_blocks: Arc::clone(&self.source_blocks),
            overlaps: Arc::clone(&self.overlaps),
            floor: self.floor.clone(),
            shares: Arc::clone(&self.shares),
        }
    }

    /// The same tree with opening angle `theta` and expansions of order
    /// `order`, sharing this one's cells and spheres: only the interaction
    /// lists (and the floor's) are drawn anew, the cells being the same
    /// sets of spheres whatever the angle. A larger angle turns more leaf
    /// pairs into expansions, so its products sum fewer pairs one by one:
    /// what the looser products of an inexact Krylov solve take
    /// (crate::resistance).
    pub fn with_angle(&self, theta: f64, order: u8) -> Self {
        let s = &self.structure;
        let lists = interaction_lists(&self.nodes, &self.nodes, &s.levels, theta);
        let has_local = lists.has_local(&s.parent);
        let near = NearSchedule::new(&lists, &s.leaves, self.nodes.len());
        let floor_lists = self
            .floor
            .as_ref()
            .map(|f| f.lists(&s.levels, &s.parent, theta));
        let tree = self.with_order(order);
        Self {
            params: TreeParams {
                theta,
                ..tree.params
            },
            structure: Arc::new(Structure {
                order: s.order.clone(),
                leaves: s.leaves.clone(),
                leaves_by_position: s.leaves_by_position.clone(),
                levels: s.levels.clone(),
                parent: s.parent.clone(),
                has_local,
                lists,
                near,
                block_ranges: s.block_ranges.clone(),
                slots: s.slots.clone(),
                floor_lists,
            }),
            // The leaves' work differs with the lists: cut anew.
            shares: Arc::default(),
            ..tree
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

/// How much work a product of the tree does: what the bench reports per
/// target, to aim the next speed-up by measurement.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TreeCounts {
    /// Cells of the tree.
    pub cells: usize,
    /// Leaves among them.
    pub leaves: usize,
    /// Multipole-to-local conversions.
    pub conversions: usize,
    /// Pairs summed one by one in the near field (including each target
    /// with itself, which the vector loop masks).
    pub near_pairs: usize,
    /// Coefficients of one expansion (each holding every potential).
    pub coefficients: usize,
    /// Multiply-adds of one conversion as executed: the pairs of reduced
    /// multi-indices `(n, m)` with `|n| + |m| ≤ p`, `n₃, m₃ ≤ 1`, the `n`
    /// padded to blocks, times the potentials converted (4, or 7 with
    /// rotation).
    pub conversion_multiply_adds: usize,
}

impl TreeMobility {
    /// The spheres of the near leaves of leaf node `k`: the sources each of
    /// its targets sums pair by pair.
    fn near_sources(&self, k: usize) -> usize {
        let s = &self.structure;
        let (b, e) = s.lists.near_ranges[k];
        s.lists.near[b as usize..e as usize]
            .iter()
            .map(|&j| self.nodes[j as usize].end - self.nodes[j as usize].start)
            .sum()
    }

    /// The work of one product.
    pub fn counts(&self) -> TreeCounts {
        let s = &self.structure;
        let size = |k: usize| self.nodes[k].end - self.nodes[k].start;
        let near_pairs = s
            .leaves
            .iter()
            .map(|&k| self.near_sources(k) * size(k))
            .sum();
        TreeCounts {
            cells: self.nodes.len(),
            leaves: s.leaves.len(),
            conversions: s.lists.far.len(),
            near_pairs,
            coefficients: self.plan.len(),
            conversion_multiply_adds: self
                .plan
                .conversion_multiply_adds(channels::channels(self.blocks.rotation())),
        }
    }
}
