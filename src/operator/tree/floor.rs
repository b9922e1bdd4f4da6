//! The floor's images in the tree (docs/MODEL.md §11): every sphere's
//! image below the floor is a source of its own, and the images' cells are
//! the tree's cells mirrored, so the same traversal, expansions and leaf
//! packing serve them. A target sums the images of its near leaves by the
//! exact blocks of [`crate::kernel::wall`] and the far ones through the
//! potentials of [`super::channels::image_source`].
//!
//! A sphere that overlaps the floor (`h < a`) has its wall terms at `h = a`
//! and its rows and columns damped by `h/a` ([`crate::domain`]): its wall
//! position `(x, y, z_f + h)` is then above its centre, and the cells that
//! the images' local expansions are taken about are fitted to the wall
//! positions, not to the centres (the same cells wherever no sphere
//! overlaps the floor).

use super::octree::{Lists, Node, fit_nodes, interaction_lists, sub};
use crate::domain::wall_height_and_damping;
use crate::operator::wall_sum::PackedImages;

/// What the refits of a tree keep of the floor: the interaction lists
/// between the cells and the images' cells.
pub(super) struct FloorLists {
    pub(super) lists: Lists,
    /// Whether a cell's local expansion of the images is not zero.
    pub(super) has_local: Vec<bool>,
}

/// The floor at one configuration of the spheres (sorted order).
pub(super) struct Floor {
    /// The floor's height `z_f`.
    level: f64,
    /// Each sphere's height above the floor for its wall terms.
    pub(super) heights: Vec<f64>,
    /// Each sphere's damping, if one overlaps the floor.
    pub(super) damping: Option<Vec<f64>>,
    /// The cells fitted to the wall positions: the centres of the images'
    /// local expansions.
    pub(super) targets: Vec<Node>,
    /// The images' cells: `targets` mirrored in the floor.
    pub(super) images: Vec<Node>,
    /// Every leaf's spheres as the floor's vector loop reads them, laid out
    /// like the tree's packed sources.
    pub(super) packed: PackedImages,
}

impl Floor {
    /// The floor at `level` below the sorted spheres `x`, `a` in the tree's
    /// cells `nodes`, whose leaves are packed as `slots`.
    pub(super) fn new(
        level: f64,
        nodes: &[Node],
        slots: &[Option<usize>],
        x: &[[f64; 3]],
        a: &[f64],
    ) -> Self {
        let (heights, damping): (Vec<f64>, Vec<f64>) = x
            .iter()
            .zip(a)
            .map(|(p, &r)| wall_height_and_damping(p[2] - level, r))
            .unzip();
        let wall: Vec<[f64; 3]> = x
            .iter()
            .zip(&heights)
            .map(|(p, h)| [p[0], p[1], level + h])
            .collect();
        let mut targets = nodes.to_vec();
        fit_nodes(&mut targets, &wall, a);
        let images = targets
            .iter()
            .map(|n| Node {
                centre: mirrored(n.centre, level),
                ..n.clone()
            })
            .collect();
        Self {
            level,
            packed: PackedImages::pack(slots, &wall, &heights, a),
            damping: damping.iter().any(|&d| d < 1.0).then_some(damping),
            heights,
            targets,
            images,
        }
    }

    /// The interaction lists of the cells (targets) with the images' cells
    /// (sources) at opening angle `theta`; the cells' depths `levels` and
    /// `parent`s are the tree's.
    pub(super) fn lists(
        &self,
        levels: &[(usize, usize)],
        parent: &[u32],
        theta: f64,
    ) -> FloorLists {
        let lists = interaction_lists(&self.targets, &self.images, levels, theta);
        let has_local = lists.has_local(parent);
        FloorLists { lists, has_local }
    }

    /// Sorted sphere `j`'s wall position (its horizontal position at its
    /// height for the wall terms).
    pub(super) fn wall_position(&self, x: &[[f64; 3]], j: usize) -> [f64; 3] {
        [x[j][0], x[j][1], self.level + self.heights[j]]
    }

    /// The offset of sorted sphere `j`'s image from the centre of the
    /// images' cell `k`.
    pub(super) fn image_offset(&self, x: &[[f64; 3]], j: usize, k: usize) -> [f64; 3] {
        let image = mirrored(self.wall_position(x, j), self.level);
        sub(image, self.images[k].centre)
    }
}

/// The mirror image of `p` in the floor at `level`.
fn mirrored(p: [f64; 3], level: f64) -> [f64; 3] {
    [p[0], p[1], 2.0 * level - p[2]]
}
