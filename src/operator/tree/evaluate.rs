//! A product of the tree: the loads sorted and packed; the cells'
//! multipoles, leaves first (P2M) and up the tree (M2M); the local
//! expansions, down the tree (M2L from the far cells, L2L from the parent);
//! then for every target leaf in parallel its local expansion at each target
//! (L2P), its near leaves by the direct sum's vector loop, its overlapping
//! pairs by the kernel's exact forms, and the self terms. Above a floor the
//! same stages run a second time for the images ([`super::floor`]), with
//! their own cells, lists and potentials: a [`Layer`].

use super::cartesian::{Conversions, Lanes, P2M_CHUNK, Plan, PointSource, SourceLanes};
use super::channels::{self, image_channels, shift_psi};
use super::floor::Floor;
use super::octree::{Lists, Node, add_scaled, sub};
use super::{Prepared, Sums, TreeMobility};
use crate::kernel::{self, self_rotation, self_translation};
use crate::neighbors::OverlapLists;
use crate::operator::direct::{
    Accumulator, FAR_AWAY, LoadBlock, SourceBlock, TARGETS_PER_TASK, Target, accumulate,
    accumulate_each, accumulate_in_runs, pack_lanes,
};
use crate::operator::mutual::{Received, Sources, Tile, VelocityBlock, pairs_in_parallel, tile};
use crate::operator::wall_sum::{WallTarget, accumulate_wall};
use crate::particles::Particles;
use crate::ranks::{self, Collective, Shares};
use crate::simd::{Vector, WIDTH, dispatched};
use crate::solver::LinearOperator;
use rayon::prelude::*;
use std::ops::Range;

impl LinearOperator for TreeMobility {
    fn dim(&self) -> usize {
        self.blocks.dim(self.structure.order.len())
    }

    /// The near pairs of leaves summed both ways come first, written into
    /// `output`, so that their sums are freed before the expansions are
    /// made (the peak memory is that of either, not of both); every
    /// leaf's other sums are then added.
    fn apply(&self, input: &[f64], output: &mut [f64]) {
        let load = self.prepare(input);
        if let Some(team) = ranks::sharing() {
            let multipoles = self.multipoles(&load);
            return self.apply_shared(team, &load, &multipoles, output);
        }
        self.write_near_both_ways(&load, output);
        let multipoles = self.multipoles(&load);
        let locals = self.locals(&multipoles, None);
        for (l, leaf_sums) in self.rest_of_leaf_sums(&load, &locals).iter().enumerate() {
            self.scatter(l, leaf_sums.iter().copied(), output, Scatter::Add);
        }
    }
}

/// Whether [`TreeMobility::scatter`] writes its rows or adds to them.
#[derive(Clone, Copy, PartialEq)]
enum Scatter {
    Write,
    Add,
}

impl TreeMobility {
    /// Writes (or adds) the sums of leaf `l`'s targets, in sorted order,
    /// into their rows of `output`.
    fn scatter(
        &self,
        l: usize,
        sums: impl Iterator<Item = Sums>,
        output: &mut [f64],
        how: Scatter,
    ) {
        let n = self.structure.order.len();
        let node = &self.nodes[self.structure.leaves[l]];
        let put = |to: &mut [f64], values: &[f64; 3]| {
            for (o, v) in to.iter_mut().zip(values) {
                *o = if how == Scatter::Add { *o + v } else { *v };
            }
        };
        for (i, (u, w)) in (node.start..node.end).zip(sums) {
            let k = self.structure.order[i];
            put(&mut output[3 * k..3 * k + 3], &u);
            if self.blocks.rotation() {
                put(&mut output[3 * n + 3 * k..3 * n + 3 * k + 3], &w);
            }
        }
    }

    /// A product shared among `team` ([`crate::ranks`]), once every rank
    /// has the multipoles: this rank's leaves (a run of leaves in sorted
    /// order) from the local expansions of their cells and ancestors alone,
    /// then every rank's gathered into `output`. Each leaf's sums are the
    /// ones the product alone gives, to the bit: the rank sums every near
    /// pair of leaves both ways that touches one of its own, in the same
    /// rounds (a pair with another rank's leaf is summed by both ranks,
    /// each keeping its side), and adds the rest as one process does.
    fn apply_shared(
        &self,
        team: &dyn Collective,
        load: &Prepared,
        multipoles: &Expansions,
        output: &mut [f64],
    ) {
        let s = &self.structure;
        let size = |l: usize| self.leaf_len(l);
        let by_position = &s.leaves_by_position;
        let mut shares = self.shares.lock().unwrap_or_else(|e| e.into_inner());
        let shares = shares.get_or_insert_with(|| {
            let work = by_position
                .iter()
                .map(|&l| (size(l) * (self.near_sources(s.leaves[l]) + self.plan.len())) as f64);
            Shares::new(work.collect(), team.size())
        });
        let values =
            |units: Range<usize>| 6 * by_position[units].iter().map(|&l| size(l)).sum::<usize>();
        let compute = |units: Range<usize>| {
            let wanted: Vec<(usize, Vec<usize>)> = by_position[units]
                .iter()
                .map(|&l| (l, self.leaf_targets(l)))
                .collect();
            let mut mine = vec![false; s.leaves.len()];
            for (l, _) in &wanted {
                mine[*l] = true;
            }
            let near = self.near_both_ways(load, Some(&mine));
            let mut sums = self.sums_of_leaves(&wanted, load, multipoles, true);
            for ((l, _), leaf) in wanted.iter().zip(&mut sums) {
                for (rest, (u, w)) in leaf.iter_mut().zip(self.near_rows(*l, &near[*l])) {
                    // One process writes the near sums, then adds the rest:
                    // the same sum (addition commutes exactly).
                    for c in 0..3 {
                        rest.0[c] += u[c];
                        rest.1[c] += w[c];
                    }
                }
            }
            flatten(&sums)
        };
        let unpack = |units: Range<usize>, values: &[f64]| {
            let mut at = 0;
            for &l in &by_position[units] {
                self.scatter(
                    l,
                    unflatten(&values[at..at + 6 * size(l)]),
                    output,
                    Scatter::Write,
                );
                at += 6 * size(l);
            }
        };
        ranks::share_product(team, shares, values, compute, unpack);
    }
}

/// Leaves' sums as the values a gather carries: per target its velocity,
/// then its angular velocity.
fn flatten(sums: &[Vec<Sums>]) -> Vec<f64> {
    sums.iter()
        .flatten()
        .flat_map(|(u, w)| u.iter().chain(w).copied())
        .collect()
}

/// The sums of `values` laid out by [`flatten`].
fn unflatten(values: &[f64]) -> impl Iterator<Item = Sums> + '_ {
    values
        .chunks_exact(6)
        .map(|v| ([v[0], v[1], v[2]], [v[3], v[4], v[5]]))
}

/// The seconds of a product's stages ([`TreeMobility::stage_seconds`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct StageSeconds {
    /// Sorting and packing the loads, P2M and M2M.
    pub multipoles: f64,
    /// M2L and L2L: the far field between cells.
    pub locals: f64,
    /// L2P, the near leaves' pair sums, overlaps and self terms.
    pub leaves: f64,
}

impl TreeMobility {
    /// One product of `input`, timed stage by stage, for the bench: the
    /// same stages as [`LinearOperator::apply`], whose result it discards.
    pub fn stage_seconds(&self, input: &[f64]) -> StageSeconds {
        let start = std::time::Instant::now();
        let load = self.prepare(input);
        let after_prepare = start.elapsed().as_secs_f64();
        drop(self.near_both_ways(&load, None));
        let near = start.elapsed().as_secs_f64() - after_prepare;
        let multipoles = self.multipoles(&load);
        let after_multipoles = start.elapsed().as_secs_f64();
        let locals = self.locals(&multipoles, None);
        let after_locals = start.elapsed().as_secs_f64();
        drop(self.rest_of_leaf_sums(&load, &locals));
        StageSeconds {
            multipoles: after_multipoles - near,
            locals: after_locals - after_multipoles,
            leaves: start.elapsed().as_secs_f64() - after_locals + near,
        }
    }

    /// The loads in sorted order and packed like the leaves' sources: what
    /// the multipoles and every leaf's sums read.
    fn prepare(&self, input: &[f64]) -> Prepared {
        let n = self.structure.order.len();
        let rotation = self.blocks.rotation();
        // Spheres that overlap the floor have their columns (forces and
        // torques) damped.
        let damping = self.floor.as_ref().and_then(|f| f.damping.as_deref());
        let f: Vec<[f64; 3]> = self
            .structure
            .order
            .iter()
            .enumerate()
            .map(|(i, &k)| {
                let d = damping.map_or(1.0, |d| d[i]);
                [input[3 * k], input[3 * k + 1], input[3 * k + 2]].map(|c| d * c)
            })
            .collect();
        let t: Vec<[f64; 3]> = if rotation {
            self.structure
                .order
                .iter()
                .enumerate()
                .map(|(i, &k)| {
                    let (o, d) = (3 * n + 3 * k, damping.map_or(1.0, |d| d[i]));
                    [input[o], input[o + 1], input[o + 2]].map(|c| d * c)
                })
                .collect()
        } else {
            Vec::new()
        };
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
        Prepared { f, t, loads }
    }

    /// The interactions of the spheres with one another.
    fn free_layer(&self) -> Layer<'_> {
        Layer {
            targets: &self.nodes,
            sources: &self.nodes,
            lists: &self.structure.lists,
            has_local: &self.structure.has_local,
            channels: channels::channels(self.blocks.rotation()),
            paired: false,
        }
    }

    /// The interactions of the spheres with the floor's images, if above a
    /// floor.
    fn image_layer(&self) -> Option<Layer<'_>> {
        let (floor, lists) = (self.floor.as_ref()?, self.structure.floor_lists.as_ref()?);
        Some(Layer {
            targets: &floor.targets,
            sources: &floor.images,
            lists: &lists.lists,
            has_local: &lists.has_local,
            channels: image_channels(self.blocks.rotation()),
            paired: false,
        })
    }

    /// Every cell's reduced multipole of the loads, and of their images
    /// above a floor.
    fn multipoles(&self, load: &Prepared) -> Expansions {
        let rotation = self.blocks.rotation();
        let free = self.layer_multipoles(self.free_layer(), channels::FREE_LANES, |k| {
            let node = &self.nodes[k];
            (node.start..node.end)
                .map(|j| {
                    let delta = sub(self.x[j], node.centre);
                    channels::source(delta, self.a[j], load.f[j], rotation.then(|| load.t[j]))
                })
                .collect()
        });
        let images = self
            .floor
            .as_ref()
            .zip(self.image_layer())
            .map(|(floor, layer)| {
                self.layer_multipoles(layer, channels::image_lanes(rotation), |k| {
                    let node = &floor.images[k];
                    (node.start..node.end)
                        .map(|j| {
                            let delta = floor.image_offset(&self.x, j, k);
                            let (a, h) = (self.a[j], floor.heights[j]);
                            let t = rotation.then(|| load.t[j]);
                            channels::image_source(delta, a, h, load.f[j], t)
                        })
                        .collect()
                })
            });
        Expansions { free, images }
    }

    /// Every source cell's reduced multipole in `layer`,
    /// [`super::cartesian::reduced_count`]`(p)` coefficients per cell: the
    /// leaves from their `sources` (by node index), moments in `lanes`, then
    /// the inner cells from their children, deepest level first.
    fn layer_multipoles(
        &self,
        layer: Layer<'_>,
        lanes: SourceLanes,
        sources: impl Fn(usize) -> Vec<PointSource> + Sync,
    ) -> Vec<Lanes> {
        let len = self.plan.reduced_len();
        let cells = layer.sources;
        let mut m = vec![[0.0; WIDTH]; cells.len() * len];
        m.par_chunks_mut(len)
            .enumerate()
            .filter(|(k, _)| cells[*k].children == 0)
            .for_each(|(k, out)| leaf_multipole(&self.plan, &sources(k), lanes, out));
        for &(s, e) in self.structure.levels.iter().rev() {
            let (head, children) = m.split_at_mut(e * len);
            head[s * len..]
                .par_chunks_mut(len)
                .enumerate()
                .filter(|(k, _)| cells[s + k].children > 0)
                .for_each(|(k, out)| {
                    parent_multipole(&self.plan, cells, layer.paired, s + k, children, e, out)
                });
        }
        m
    }

    /// The number of targets of leaf `l`.
    fn leaf_len(&self, l: usize) -> usize {
        let node = &self.nodes[self.structure.leaves[l]];
        node.end - node.start
    }

    /// The sorted spheres of leaf `l`, in order.
    fn leaf_targets(&self, l: usize) -> Vec<usize> {
        let node = &self.nodes[self.structure.leaves[l]];
        (node.start..node.end).collect()
    }

    /// Every leaf's sums but the near pairs of leaves summed both ways.
    fn rest_of_leaf_sums(&self, load: &Prepared, locals: &Expansions) -> Vec<Vec<Sums>> {
        (0..self.structure.leaves.len())
            .into_par_iter()
            .map(|l| leaf_sums(self, l, &self.leaf_targets(l), load, locals, true))
            .collect()
    }

    /// Writes the near pairs of leaves summed both ways
    /// ([`Self::near_both_ways`]) into every row of `output`.
    fn write_near_both_ways(&self, load: &Prepared, output: &mut [f64]) {
        for (l, sums) in self.near_both_ways(load, None).iter().enumerate() {
            self.scatter(l, self.near_rows(l, sums), output, Scatter::Write);
        }
    }

    /// The sums of leaf `l`'s spheres, in order, from its lanes `sums` of
    /// [`Self::near_both_ways`], damped above a floor as [`leaf_sums`]
    /// damps the rest of its rows.
    fn near_rows<'a>(
        &'a self,
        l: usize,
        sums: &'a [VelocityBlock],
    ) -> impl Iterator<Item = Sums> + 'a {
        let damping = self.floor.as_deref().and_then(|f| f.damping.as_deref());
        let first = self.nodes[self.structure.leaves[l]].start;
        (0..self.leaf_len(l)).map(move |k| {
            let (block, lane) = (&sums[k / WIDTH], k % WIDTH);
            let d = damping.map_or(1.0, |d| d[first + k]);
            (block.u.map(|c| d * c[lane]), block.w.map(|c| d * c[lane]))
        })
    }

    /// The far-form sums of the near pairs of leaves of
    /// [`super::near::NearSchedule::rounds`], per leaf in the lanes of its
    /// packed blocks: a leaf is a tile's targets or its sources, never
    /// both, so one set of sums a leaf takes both. With `mine`, only the
    /// pairs with one of those leaves (whose sums are then complete).
    fn near_both_ways(&self, load: &Prepared, mine: Option<&[bool]>) -> Vec<Vec<VelocityBlock>> {
        let s = &self.structure;
        let rotation = self.blocks.rotation();
        let blocks_of = |l: usize| {
            let (b0, b1) = s.block_ranges[s.leaves[l]];
            b0..b1
        };
        let group = |l: usize| Sources {
            blocks: &self.source_blocks[blocks_of(l)],
            wall: None,
            loads: &load.loads[blocks_of(l)],
        };
        let mut sums: Vec<Vec<VelocityBlock>> = (0..s.leaves.len())
            .map(|l| vec![VelocityBlock::default(); blocks_of(l).len()])
            .collect();
        for round in s.near.rounds() {
            let pairs = round
                .iter()
                .map(|&(p, q)| (p as usize, q as usize))
                .filter(|&(p, q)| mine.is_none_or(|m| m[p] || m[q]));
            pairs_in_parallel(&mut sums, pairs, |p, q, target, source| {
                let tile_of_pq = Tile {
                    targets: group(p),
                    count: self.leaf_len(p),
                    sources: group(q),
                    received: Received::Lanes(target),
                    given: source,
                };
                tile(tile_of_pq, rotation)
            });
        }
        sums
    }

    /// The sums of the targets of `wanted` (leaves, each with some of its
    /// sorted spheres), from the local expansions of their cells and those
    /// cells' ancestors alone (but for the near pairs of leaves summed both
    /// ways, if `both_ways`).
    fn sums_of_leaves(
        &self,
        wanted: &[(usize, Vec<usize>)],
        load: &Prepared,
        multipoles: &Expansions,
        both_ways: bool,
    ) -> Vec<Vec<Sums>> {
        let needed = self.needed(wanted);
        let locals = self.locals(multipoles, Some(&needed));
        wanted
            .par_iter()
            .map(|(l, targets)| leaf_sums(self, *l, targets, load, &locals, both_ways))
            .collect()
    }

    /// Every cell's local expansions (those of `needed` alone, if given)
    /// of the spheres and of the floor's images.
    fn locals(&self, multipoles: &Expansions, needed: Option<&[bool]>) -> Expansions {
        Expansions {
            free: self.layer_locals(self.free_layer(), &multipoles.free, needed),
            images: self
                .image_layer()
                .zip(multipoles.images.as_ref())
                .map(|(layer, m)| self.layer_locals(layer, m, needed)),
        }
    }

    /// Every target cell's local expansion in `layer` (those of `needed`
    /// alone, if given), parents before children: the parent's translated
    /// here plus the far cells' reduced multipoles converted.
    fn layer_locals(
        &self,
        layer: Layer<'_>,
        multipoles: &[Lanes],
        needed: Option<&[bool]>,
    ) -> Vec<Lanes> {
        let len = self.plan.len();
        let mut l = vec![[0.0; WIDTH]; self.nodes.len() * len];
        for &(s, e) in &self.structure.levels {
            let (parents, level) = l.split_at_mut(s * len);
            level[..(e - s) * len]
                .par_chunks_mut(len)
                .enumerate()
                .filter(|(k, _)| layer.has_local[s + k] && needed.is_none_or(|n| n[s + k]))
                .for_each(|(k, out)| local(self, &layer, s + k, parents, multipoles, out));
        }
        l
    }

    /// The velocity and angular velocity (zero without rotation) of the
    /// spheres `targets` (original indices) alone, the same terms as
    /// [`LinearOperator::apply`] sums for them (its near pairs of leaves in
    /// another order: the same numbers to rounding), from the local expansions of
    /// only the cells above their leaves: the accuracy control's sampled
    /// check costs the multipoles, O(N), instead of a whole product.
    pub fn apply_at(&self, input: &[f64], targets: &[usize]) -> Vec<[f64; 6]> {
        let load = self.prepare(input);
        let sample = Sample::of(self, targets);
        let wanted = &sample.wanted;
        let multipoles = self.multipoles(&load);
        let sums: Vec<Vec<Sums>> = match ranks::sharing() {
            None => self.sums_of_leaves(wanted, &load, &multipoles, false),
            // Under `mpirun`, each rank sums a run of the wanted leaves.
            Some(team) => {
                let size = |w: &(usize, Vec<usize>)| w.1.len();
                let all = ranks::gather_evenly(
                    team,
                    wanted.len(),
                    |run| 6 * wanted[run].iter().map(size).sum::<usize>(),
                    |run| flatten(&self.sums_of_leaves(&wanted[run], &load, &multipoles, false)),
                );
                let mut at = 0;
                wanted
                    .iter()
                    .map(|w| {
                        let leaf = unflatten(&all[at..at + 6 * size(w)]).collect();
                        at += 6 * size(w);
                        leaf
                    })
                    .collect()
            }
        };
        sample.pick(targets, &sums)
    }

    /// [`Self::apply_at`] for each of `inputs`, the same numbers: in
    /// unbounded fluid without rotation (and on one process), two loads at a
    /// time in one expansion ([`channels::PAIRED_CHANNELS`]), so that both
    /// cost one upward pass, one set of local expansions and the near sums'
    /// geometry once.
    pub fn apply_at_each(&self, inputs: &[&[f64]], targets: &[usize]) -> Vec<Vec<[f64; 6]>> {
        let paired = !self.blocks.rotation() && self.floor.is_none() && ranks::sharing().is_none();
        if !paired {
            return inputs.iter().map(|v| self.apply_at(v, targets)).collect();
        }
        inputs
            .chunks(2)
            .flat_map(|pair| match pair {
                [a, b] => self.apply_at_pair([a, b], targets).to_vec(),
                _ => vec![self.apply_at(pair[0], targets)],
            })
            .collect()
    }

    /// [`Self::apply_at`] of two loads in one expansion.
    fn apply_at_pair(&self, inputs: [&[f64]; 2], targets: &[usize]) -> [Vec<[f64; 6]>; 2] {
        let loads = inputs.map(|v| self.prepare(v));
        let sample = Sample::of(self, targets);
        let layer = Layer {
            channels: channels::PAIRED_CHANNELS,
            paired: true,
            ..self.free_layer()
        };
        let multipoles = self.layer_multipoles(layer, channels::PAIRED_LANES, |k| {
            let node = &self.nodes[k];
            (node.start..node.end)
                .map(|j| {
                    let delta = sub(self.x[j], node.centre);
                    channels::paired_source(delta, self.a[j], loads[0].f[j], loads[1].f[j])
                })
                .collect()
        });
        let needed = self.needed(&sample.wanted);
        let locals = self.layer_locals(layer, &multipoles, Some(&needed));
        let sums: Vec<[Vec<Sums>; 2]> = sample
            .wanted
            .par_iter()
            .map(|(l, spheres)| leaf_sums_paired(self, *l, spheres, &loads, &locals))
            .collect();
        [0, 1].map(|load| {
            let of_load: Vec<Vec<Sums>> = sums.iter().map(|s| s[load].clone()).collect();
            sample.pick(targets, &of_load)
        })
    }

    /// `positions()[k]`: where original sphere `k` sits in sorted order.
    fn positions(&self) -> Vec<usize> {
        let mut position = vec![0; self.structure.order.len()];
        for (i, &k) in self.structure.order.iter().enumerate() {
            position[k] = i;
        }
        position
    }

    /// The cells whose local expansions the leaves of `wanted` need: theirs
    /// and their ancestors'.
    fn needed(&self, wanted: &[(usize, Vec<usize>)]) -> Vec<bool> {
        let mut needed = vec![false; self.nodes.len()];
        for &(l, _) in wanted {
            let mut k = self.structure.leaves[l];
            while !needed[k] {
                needed[k] = true;
                k = self.structure.parent[k] as usize;
            }
        }
        needed
    }

    /// About `count` targets (original indices) in `leaves` leaves spread
    /// evenly over the tree's leaves, the same on every run: the accuracy
    /// control's sample, whose tree sums ([`Self::apply_at`]) then cost the
    /// local expansions and near sums of those leaves alone.
    pub fn sample_targets(&self, leaves: usize, count: usize) -> Vec<usize> {
        let all = &self.structure.leaves;
        let chosen = leaves.clamp(1, all.len());
        let per_leaf = count.div_ceil(chosen);
        (0..chosen)
            .flat_map(|k| {
                let node = &self.nodes[all[k * all.len() / chosen]];
                let take = per_leaf.min(node.end - node.start);
                (node.start..node.end)
                    .step_by((node.end - node.start) / take)
                    .take(take)
            })
            .map(|i| self.structure.order[i])
            .collect()
    }

    /// The exact velocity and angular velocity of the spheres `targets`
    /// (original indices): every pair summed by the direct sum's vector
    /// loop over all the leaves' sources, overlaps by their exact forms.
    /// The reference of the accuracy control, at the cost of `N` pairs per
    /// target.
    pub fn exact_at(&self, input: &[f64], targets: &[usize]) -> Vec<[f64; 6]> {
        self.exact_at_each(&[input], targets).swap_remove(0)
    }

    /// [`Self::exact_at`] for each of `inputs`, two at a time: the pairs'
    /// geometry (offsets, inverse distances) is computed once for both.
    pub fn exact_at_each(&self, inputs: &[&[f64]], targets: &[usize]) -> Vec<Vec<[f64; 6]>> {
        let loads: Vec<Prepared> = inputs.iter().map(|v| self.prepare(v)).collect();
        let position = self.positions();
        let sorted: Vec<usize> = targets.iter().map(|&k| position[k]).collect();
        let refs: Vec<&Prepared> = loads.iter().collect();
        // Per load, the sums of the targets `sorted`.
        let exact = |sorted: &[usize]| -> Vec<Vec<[f64; 6]>> {
            let mut all: Vec<Vec<[f64; 6]>> = vec![Vec::new(); loads.len()];
            let chunks: Vec<Vec<Vec<[f64; 6]>>> = sorted
                .par_chunks(TARGETS_PER_TASK)
                .map(|chunk| {
                    refs.chunks(2)
                        .flat_map(|pair| match pair.len() {
                            2 => exact_sums_two(self, chunk, pair),
                            _ => exact_sums_one(self, chunk, pair),
                        })
                        .collect()
                })
                .collect();
            for chunk in chunks {
                for (load, sums) in all.iter_mut().zip(chunk) {
                    load.extend(sums);
                }
            }
            all
        };
        match ranks::sharing() {
            None => exact(&sorted),
            // Under `mpirun`, each rank sums a run of the targets.
            Some(team) => {
                let per_target = 6 * loads.len();
                let flat = ranks::gather_evenly(
                    team,
                    sorted.len(),
                    |run| per_target * run.len(),
                    |run| {
                        let by_load = exact(&sorted[run]);
                        (0..by_load.first().map_or(0, Vec::len))
                            .flat_map(|t| by_load.iter().flat_map(move |l| l[t]))
                            .collect()
                    },
                );
                (0..loads.len())
                    .map(|l| {
                        flat.chunks_exact(per_target)
                            .map(|v| std::array::from_fn(|c| v[6 * l + c]))
                            .collect()
                    })
                    .collect()
            }
        }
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

    /// The overlapping pairs and the self term of sorted target `i`.
    fn add_overlaps_and_self(&self, i: usize, load: &Prepared, u: &mut [f64; 3], w: &mut [f64; 3]) {
        let (xi, ai) = (self.x[i], self.a[i]);
        for &j in self.overlaps.partners(i) {
            self.add_pair(xi, ai, j, &load.f, &load.t, u, w);
        }
        add_scaled(u, self_translation(ai), load.f[i]);
        if self.blocks.rotation() {
            add_scaled(w, self_rotation(ai), load.t[i]);
        }
    }
}

/// The sampled spheres of the accuracy control as the tree sums them: the
/// wanted leaves, each with its sampled spheres (sorted indices, in order).
struct Sample {
    /// `sorted[k]`: where original sphere `k` sits in sorted order.
    sorted: Vec<usize>,
    /// `leaf_of[i]`: the leaf of sorted sphere `i`.
    leaf_of: Vec<usize>,
    wanted: Vec<(usize, Vec<usize>)>,
}

impl Sample {
    /// The leaves of the spheres `targets` (original indices) of `tree`.
    fn of(tree: &TreeMobility, targets: &[usize]) -> Self {
        let s = &tree.structure;
        let sorted = tree.positions();
        let mut leaf_of = vec![0; s.order.len()];
        for (l, &node) in s.leaves.iter().enumerate() {
            leaf_of[tree.nodes[node].start..tree.nodes[node].end].fill(l);
        }
        let mut by_leaf: Vec<(usize, usize)> = targets
            .iter()
            .map(|&k| (leaf_of[sorted[k]], sorted[k]))
            .collect();
        by_leaf.sort_unstable();
        by_leaf.dedup();
        let mut wanted: Vec<(usize, Vec<usize>)> = Vec::new();
        for &(l, i) in &by_leaf {
            match wanted.last_mut() {
                Some((last, spheres)) if *last == l => spheres.push(i),
                _ => wanted.push((l, vec![i])),
            }
        }
        Self {
            sorted,
            leaf_of,
            wanted,
        }
    }

    /// The sums of `targets` from `sums`, the sums of the wanted leaves'
    /// spheres.
    fn pick(&self, targets: &[usize], sums: &[Vec<Sums>]) -> Vec<[f64; 6]> {
        targets
            .iter()
            .map(|&k| {
                let (i, l) = (self.sorted[k], self.leaf_of[self.sorted[k]]);
                let w = self
                    .wanted
                    .binary_search_by_key(&l, |w| w.0)
                    .expect("every target's leaf was summed");
                let at = self.wanted[w]
                    .1
                    .binary_search(&i)
                    .expect("and the target in it");
                let (u, w) = sums[w][at];
                [u[0], u[1], u[2], w[0], w[1], w[2]]
            })
            .collect()
    }
}

/// One kind of interaction that the tree expands: the spheres' with one
/// another, or with the floor's images ([`super::floor`]). Both have the
/// tree's cells (as sets of spheres) and depths; they differ in where the
/// cells are, in their interaction lists and in the potentials expanded.
#[derive(Clone, Copy)]
struct Layer<'a> {
    /// The cells as targets: the centres of the local expansions.
    targets: &'a [Node],
    /// The cells as sources: the centres of the multipoles.
    sources: &'a [Node],
    lists: &'a Lists,
    /// Whether a target cell's local expansion is not zero.
    has_local: &'a [bool],
    /// The potentials expanded ([`channels::channels`],
    /// [`image_channels`] or [`channels::PAIRED_CHANNELS`]).
    channels: usize,
    /// Whether the channels hold two loads ([`channels::PAIRED_CHANNELS`]).
    paired: bool,
}

/// Multipoles or local expansions of every cell: the spheres', and the
/// floor's images' above a floor.
pub(super) struct Expansions {
    free: Vec<Lanes>,
    images: Option<Vec<Lanes>>,
}

dispatched! {
    /// The reduced multipole of a leaf from its `sources` (P2M), their
    /// moments in `lanes`.
    fn leaf_multipole => leaf_multipole_with(plan: &Plan, sources: &[PointSource], lanes: SourceLanes, out: &mut [Lanes]) -> ()
}

#[inline(always)]
fn leaf_multipole_with<V: Vector>(
    plan: &Plan,
    sources: &[PointSource],
    lanes: SourceLanes,
    out: &mut [Lanes],
) {
    let mut scratch = vec![0.0; P2M_CHUNK * plan.len()];
    let mut full = vec![[0.0; WIDTH]; plan.len()];
    plan.p2m::<V>(sources, lanes, &mut scratch, &mut full);
    plan.reduce(&mut full, out);
}

dispatched! {
    /// The reduced multipole of inner cell `k` of `cells` from its
    /// children's reduced multipoles (M2M), which `children` holds from
    /// node `first` on.
    fn parent_multipole => parent_multipole_with(plan: &Plan, cells: &[Node], paired: bool, k: usize, children: &[Lanes], first: usize, out: &mut [Lanes]) -> ()
}

#[inline(always)]
fn parent_multipole_with<V: Vector>(
    plan: &Plan,
    cells: &[Node],
    paired: bool,
    k: usize,
    children: &[Lanes],
    first: usize,
    out: &mut [Lanes],
) {
    let len = plan.reduced_len();
    let node = &cells[k];
    let mut scratch = vec![0.0; plan.len()];
    let mut full = vec![[0.0; WIDTH]; plan.len()];
    let mut moved = vec![[0.0; WIDTH]; len];
    for c in node.first_child..node.first_child + node.children {
        let h = sub(cells[c].centre, node.centre);
        moved.copy_from_slice(&children[(c - first) * len..(c - first + 1) * len]);
        shift_psi(&mut moved, h, paired);
        plan.m2m::<V>(h, &moved, &mut scratch, &mut full);
    }
    plan.reduce(&mut full, out);
}

dispatched! {
    /// The local expansion of target cell `k` of `layer`: its parent's (in
    /// `parents`) translated (L2L) plus its far cells' reduced multipoles
    /// converted (M2L), then completed.
    fn local => local_with(tree: &TreeMobility, layer: &Layer, k: usize, parents: &[Lanes], multipoles: &[Lanes], out: &mut [Lanes]) -> ()
}

#[inline(always)]
fn local_with<V: Vector>(
    tree: &TreeMobility,
    layer: &Layer,
    k: usize,
    parents: &[Lanes],
    multipoles: &[Lanes],
    out: &mut [Lanes],
) {
    let plan = &tree.plan;
    let len = plan.len();
    let node = &layer.targets[k];
    let mut scratch = vec![0.0; len];
    let parent = tree.structure.parent[k] as usize;
    if k > 0 && layer.has_local[parent] {
        let h = sub(node.centre, layer.targets[parent].centre);
        let mut parent_local = parents[parent * len..(parent + 1) * len].to_vec();
        shift_psi(&mut parent_local, [-h[0], -h[1], -h[2]], layer.paired);
        plan.l2l::<V>(h, &parent_local, &mut scratch, out);
    }
    const FREE: usize = channels::channels(false);
    const ROTATION: usize = channels::channels(true);
    const IMAGES: usize = image_channels(false);
    const IMAGES_ROTATION: usize = image_channels(true);
    match layer.channels {
        FREE => convert_far::<V, FREE>(plan, layer, k, multipoles, out),
        ROTATION => convert_far::<V, ROTATION>(plan, layer, k, multipoles, out),
        IMAGES => convert_far::<V, IMAGES>(plan, layer, k, multipoles, out),
        _ => convert_far::<V, IMAGES_ROTATION>(plan, layer, k, multipoles, out),
    }
    plan.complete(out);
}

/// Adds the conversions (M2L) of the far cells of target cell `k` of
/// `layer` to the coefficients with `n₃ ≤ 1` of its local expansion `out`,
/// [`WIDTH`] far cells at a time, one per vector lane, `C` potentials each.
#[inline(always)]
fn convert_far<V: Vector, const C: usize>(
    plan: &Plan,
    layer: &Layer,
    k: usize,
    multipoles: &[Lanes],
    out: &mut [Lanes],
) {
    let (fs, fe) = layer.lists.far_ranges[k];
    if fe == fs {
        return;
    }
    let centre = layer.targets[k].centre;
    let reduced_len = plan.reduced_len();
    let mut batch = Conversions::<V, C>::new(plan);
    for group in layer.lists.far[fs as usize..fe as usize].chunks(WIDTH) {
        let cells: Vec<&[Lanes]> = group
            .iter()
            .map(|&far| &multipoles[far as usize * reduced_len..(far as usize + 1) * reduced_len])
            .collect();
        plan.load_batch(&cells, &mut batch);
        // Lanes past the group's end convert zero multipoles from the first
        // cell's distance, so that their derivatives stay finite.
        let distance = |far: u32| sub(centre, layer.sources[far as usize].centre);
        let mut r = [distance(group[0]); WIDTH];
        for (lane, &far) in r.iter_mut().zip(group) {
            *lane = distance(far);
        }
        let r: [V; 3] = [0, 1, 2].map(|a| V::load(&r.map(|lane| lane[a])));
        let back = [-r[0], -r[1], -r[2]];
        channels::shift_psi_lanes(&mut batch.multipoles, back, layer.paired);
        plan.m2l(r, &mut batch);
    }
    plan.add_conversions(&mut batch, out);
}

dispatched! {
    /// Velocities (and angular velocities) of the targets of leaf `l`, but
    /// for its near pairs summed both ways if `both_ways` (then summed by
    /// [`TreeMobility::near_both_ways`]).
    fn leaf_sums => leaf_sums_with(tree: &TreeMobility, l: usize, targets: &[usize], load: &Prepared, locals: &Expansions, both_ways: bool) -> Vec<Sums>
}

#[inline(always)]
fn leaf_sums_with<V: Vector>(
    tree: &TreeMobility,
    l: usize,
    targets: &[usize],
    load: &Prepared,
    locals: &Expansions,
    both_ways: bool,
) -> Vec<Sums> {
    if tree.blocks.rotation() {
        leaf_sums_blocks::<V, true>(tree, l, targets, load, locals, both_ways)
    } else {
        leaf_sums_blocks::<V, false>(tree, l, targets, load, locals, both_ways)
    }
}

/// The sorted spheres `targets` of leaf `l` (in their order): the near
/// leaves by the direct sum's vector loop (far form, overlapping pairs
/// masked; with `both_ways` only those not summed both ways), the
/// overlapping pairs by their
/// exact forms, the self terms, and the leaf's local expansion; above a
/// floor, the near leaves' images by the floor's vector loop and the local
/// expansion of the images, and the rows of spheres that overlap the floor
/// damped.
#[inline(always)]
fn leaf_sums_blocks<V: Vector, const ROTATION: bool>(
    tree: &TreeMobility,
    l: usize,
    targets: &[usize],
    load: &Prepared,
    locals: &Expansions,
    both_ways: bool,
) -> Vec<Sums> {
    let s = &tree.structure;
    let plan = &tree.plan;
    let k = s.leaves[l];
    let (ns, ne) = s.lists.near_ranges[k];
    let one_way = if both_ways {
        s.near.one_way(l)
    } else {
        &s.lists.near[ns as usize..ne as usize]
    };
    let floor = tree.floor.as_deref().zip(s.floor_lists.as_ref());
    // Plain loops, no closures: everything here must inline into the
    // vector-feature caller to be compiled with its instructions.
    let mut out = Vec::with_capacity(targets.len());
    for &i in targets {
        let target = Target::at(tree.x[i], tree.a[i]);
        let mut acc = Accumulator::zero();
        for &src in one_way {
            let (b0, b1) = s.block_ranges[src as usize];
            accumulate::<V, ROTATION>(
                &tree.source_blocks[b0..b1],
                &load.loads[b0..b1],
                &target,
                &mut acc,
            );
        }
        if let Some((floor, lists)) = floor {
            let target = WallTarget::at([tree.x[i][0], tree.x[i][1]], floor.heights[i], tree.a[i]);
            let (fs, fe) = lists.lists.near_ranges[k];
            for &src in &lists.lists.near[fs as usize..fe as usize] {
                let (b0, b1) = s.block_ranges[src as usize];
                accumulate_wall::<V, ROTATION>(
                    floor.packed.images().slice(b0..b1),
                    &load.loads[b0..b1],
                    &target,
                    &mut acc,
                );
            }
        }
        let (mut u, mut w) = acc.sums();
        tree.add_overlaps_and_self(i, load, &mut u, &mut w);
        out.push((u, w));
    }
    if s.has_local[k] {
        let local = &locals.free[k * plan.len()..(k + 1) * plan.len()];
        if ROTATION {
            add_local_expansion::<V, { channels::channels(true) }>(
                tree, k, targets, local, &mut out,
            );
        } else {
            add_local_expansion::<V, { channels::channels(false) }>(
                tree, k, targets, local, &mut out,
            );
        }
    }
    if let Some((floor, lists)) = floor {
        if let (true, Some(images)) = (lists.has_local[k], &locals.images) {
            let local = &images[k * plan.len()..(k + 1) * plan.len()];
            if ROTATION {
                add_image_expansion::<V, { image_channels(true) }>(
                    tree, floor, k, targets, local, &mut out,
                );
            } else {
                add_image_expansion::<V, { image_channels(false) }>(
                    tree, floor, k, targets, local, &mut out,
                );
            }
        }
        if let Some(d) = &floor.damping {
            for (sums, &i) in out.iter_mut().zip(targets) {
                let di = d[i];
                sums.0 = sums.0.map(|c| di * c);
                sums.1 = sums.1.map(|c| di * c);
            }
        }
    }
    out
}

dispatched! {
    /// [`leaf_sums`] of two loads from their paired local expansions
    /// (translation in unbounded fluid).
    fn leaf_sums_paired => leaf_sums_paired_with(tree: &TreeMobility, l: usize, targets: &[usize], loads: &[Prepared; 2], locals: &[Lanes]) -> [Vec<Sums>; 2]
}

#[inline(always)]
fn leaf_sums_paired_with<V: Vector>(
    tree: &TreeMobility,
    l: usize,
    targets: &[usize],
    loads: &[Prepared; 2],
    locals: &[Lanes],
) -> [Vec<Sums>; 2] {
    let s = &tree.structure;
    let plan = &tree.plan;
    let k = s.leaves[l];
    let node = &tree.nodes[k];
    let (ns, ne) = s.lists.near_ranges[k];
    // Plain loops, no closures: everything here must inline into the
    // vector-feature caller to be compiled with its instructions.
    let mut out = [
        Vec::with_capacity(targets.len()),
        Vec::with_capacity(targets.len()),
    ];
    for &i in targets {
        let target = Target::at(tree.x[i], tree.a[i]);
        let (mut first, mut second) = (Accumulator::zero(), Accumulator::zero());
        for &src in &s.lists.near[ns as usize..ne as usize] {
            let (b0, b1) = s.block_ranges[src as usize];
            let blocks = [&loads[0].loads[b0..b1], &loads[1].loads[b0..b1]];
            let acc = [&mut first, &mut second];
            accumulate_each::<V, false, 2>(&tree.source_blocks[b0..b1], blocks, &target, acc);
        }
        for ((acc, load), out) in [first, second].iter().zip(loads).zip(&mut out) {
            let (mut u, mut w) = acc.sums();
            tree.add_overlaps_and_self(i, load, &mut u, &mut w);
            out.push((u, w));
        }
    }
    if s.has_local[k] {
        let local = &locals[k * plan.len()..(k + 1) * plan.len()];
        let mut scratch = vec![V::splat(0.0); plan.len()];
        for (at, chunk) in targets.chunks(WIDTH).enumerate() {
            let (z, a) = target_lanes::<V>(tree, chunk, node.centre, |i| tree.x[i]);
            let e = plan.l2p::<V, { channels::PAIRED_CHANNELS }>(z, local, &mut scratch);
            for (half, out) in channels::halves(&e).iter().zip(&mut out) {
                let (u, _) = channels::velocities(half, z, a);
                let u = V::store3(u);
                for (lane, sums) in out[at * WIDTH..at * WIDTH + chunk.len()]
                    .iter_mut()
                    .enumerate()
                {
                    for (s, uc) in sums.0.iter_mut().zip(&u) {
                        *s += uc[lane];
                    }
                }
            }
        }
    }
    out
}

/// At most [`WIDTH`] sorted spheres `chunk` as offsets `z` from `centre`
/// of the points `at(i)`, and their radii, in lanes; lanes past the chunk's
/// end are at the centre with radius 0.
#[inline(always)]
fn target_lanes<V: Vector>(
    tree: &TreeMobility,
    chunk: &[usize],
    centre: [f64; 3],
    at: impl Fn(usize) -> [f64; 3],
) -> ([V; 3], V) {
    let mut z = [[0.0; WIDTH]; 3];
    let mut a = [0.0; WIDTH];
    for (lane, &i) in chunk.iter().enumerate() {
        let p = at(i);
        for c in 0..3 {
            z[c][lane] = p[c] - centre[c];
        }
        a[lane] = tree.a[i];
    }
    (
        [V::load(&z[0]), V::load(&z[1]), V::load(&z[2])],
        V::load(&a),
    )
}

/// Adds the velocities from the local expansion `local` of leaf cell `k`
/// (L2P) to `out`, the sums of its sorted spheres `targets`: [`WIDTH`]
/// targets at a time, one per vector lane, `C` potentials.
#[inline(always)]
fn add_local_expansion<V: Vector, const C: usize>(
    tree: &TreeMobility,
    k: usize,
    targets: &[usize],
    local: &[Lanes],
    out: &mut [Sums],
) {
    let node = &tree.nodes[k];
    let mut scratch = vec![V::splat(0.0); tree.plan.len()];
    for (chunk, out) in targets.chunks(WIDTH).zip(out.chunks_mut(WIDTH)) {
        let (z, a) = target_lanes::<V>(tree, chunk, node.centre, |i| tree.x[i]);
        let e = tree.plan.l2p::<V, C>(z, local, &mut scratch);
        let (u, w) = channels::velocities(&e, z, a);
        let (u, w) = (V::store3(u), V::store3(w));
        for (lane, sums) in out.iter_mut().enumerate() {
            for c in 0..3 {
                sums.0[c] += u[c][lane];
                sums.1[c] += w[c][lane];
            }
        }
    }
}

/// Adds the velocities from the local expansion of the floor's images
/// `local` of leaf cell `k` (L2P, at the wall positions) to `out`, the sums
/// of its sorted spheres `targets`, [`WIDTH`] targets at a time, `C`
/// potentials.
#[inline(always)]
fn add_image_expansion<V: Vector, const C: usize>(
    tree: &TreeMobility,
    floor: &Floor,
    k: usize,
    targets: &[usize],
    local: &[Lanes],
    out: &mut [Sums],
) {
    let node = &floor.targets[k];
    let mut scratch = vec![V::splat(0.0); tree.plan.len()];
    for (chunk, out) in targets.chunks(WIDTH).zip(out.chunks_mut(WIDTH)) {
        let at = |i| floor.wall_position(&tree.x, i);
        let (z, a) = target_lanes::<V>(tree, chunk, node.centre, at);
        let mut h = [1.0; WIDTH];
        for (hl, &i) in h.iter_mut().zip(chunk) {
            *hl = floor.heights[i];
        }
        let e = tree.plan.l2p::<V, C>(z, local, &mut scratch);
        let (u, w) = channels::image_velocities(&e, z, a, V::load(&h));
        let (u, w) = (V::store3(u), V::store3(w));
        for (lane, sums) in out.iter_mut().enumerate() {
            for c in 0..3 {
                sums.0[c] += u[c][lane];
                sums.1[c] += w[c][lane];
            }
        }
    }
}

dispatched! {
    /// The exact sums of the sorted targets `targets` over every source, for
    /// one load.
    fn exact_sums_one => exact_sums_with::<1>(tree: &TreeMobility, targets: &[usize], loads: &[&Prepared]) -> Vec<Vec<[f64; 6]>>
}

dispatched! {
    /// [`exact_sums_one`] for two loads at once.
    fn exact_sums_two => exact_sums_with::<2>(tree: &TreeMobility, targets: &[usize], loads: &[&Prepared]) -> Vec<Vec<[f64; 6]>>
}

#[inline(always)]
fn exact_sums_with<V: Vector, const L: usize>(
    tree: &TreeMobility,
    targets: &[usize],
    loads: &[&Prepared],
) -> Vec<Vec<[f64; 6]>> {
    let loads: [&Prepared; L] = std::array::from_fn(|l| loads[l]);
    if tree.blocks.rotation() {
        exact_sums_blocks::<V, true, L>(tree, targets, loads)
    } else {
        exact_sums_blocks::<V, false, L>(tree, targets, loads)
    }
}

/// [`exact_sums_one`]: every source by the direct sum's tiled vector loop
/// (the pairs' geometry once for all `L` loads), then the overlapping pairs
/// and self terms; above a floor, every image by the floor's vector loop,
/// and the rows of spheres that overlap the floor damped. The sums of each
/// load, target by target.
#[inline(always)]
fn exact_sums_blocks<V: Vector, const ROTATION: bool, const L: usize>(
    tree: &TreeMobility,
    targets: &[usize],
    loads: [&Prepared; L],
) -> Vec<Vec<[f64; 6]>> {
    // Plain loops, no closures: everything here must inline into the
    // vector-feature caller to be compiled with its instructions.
    let mut points = Vec::with_capacity(targets.len());
    for &i in targets {
        points.push(Target::at(tree.x[i], tree.a[i]));
    }
    let mut acc: [Vec<Accumulator<V>>; L] =
        std::array::from_fn(|_| vec![Accumulator::zero(); targets.len()]);
    let blocks = loads.map(|load| load.loads.as_slice());
    let each = acc.each_mut().map(|a| a.as_mut_slice());
    accumulate_in_runs::<V, ROTATION, L>(&tree.source_blocks, blocks, &points, each);
    let mut out = Vec::with_capacity(L);
    for (load, acc) in loads.iter().zip(&mut acc) {
        if let Some(floor) = tree.floor.as_deref() {
            for (&i, sums) in targets.iter().zip(acc.iter_mut()) {
                let (x, a) = (tree.x[i], tree.a[i]);
                let target = WallTarget::at([x[0], x[1]], floor.heights[i], a);
                accumulate_wall::<V, ROTATION>(floor.packed.images(), &load.loads, &target, sums);
            }
        }
        let mut sums_of_load = Vec::with_capacity(targets.len());
        for (&i, sums) in targets.iter().zip(acc.iter()) {
            let (mut u, mut w) = sums.sums();
            tree.add_overlaps_and_self(i, load, &mut u, &mut w);
            let d = tree
                .floor
                .as_ref()
                .and_then(|f| f.damping.as_ref())
                .map_or(1.0, |d| d[i]);
            sums_of_load.push([u[0], u[1], u[2], w[0], w[1], w[2]].map(|c| d * c));
        }
        out.push(sums_of_load);
    }
    out
}

/// The overlapping pairs of the sorted spheres.
pub(super) fn overlap_lists(x: &[[f64; 3]], a: &[f64]) -> OverlapLists {
    OverlapLists::new(&Particles::from_spheres(
        x.iter().zip(a).map(|(p, &r)| (*p, r)),
    ))
}

/// The sorted spheres packed in the lanes of `slots`, padding far away.
pub(super) fn pack_sources(slots: &[Option<usize>], x: &[[f64; 3]], a: &[f64]) -> Vec<SourceBlock> {
    let padding = SourceBlock {
        x: [FAR_AWAY; WIDTH],
        y: [FAR_AWAY; WIDTH],
        z: [FAR_AWAY; WIDTH],
        ..Default::default()
    };
    pack_lanes(slots, padding, |b, l, j| {
        b.x[l] = x[j][0];
        b.y[l] = x[j][1];
        b.z[l] = x[j][2];
        b.radius[l] = a[j];
        b.radius2[l] = a[j] * a[j];
    })
}
