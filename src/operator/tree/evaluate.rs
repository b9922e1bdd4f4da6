//! A product of the tree: the loads sorted and packed, the cells' moments,
//! then for every target leaf in parallel its near leaves by the direct
//! sum's vector loop, its overlapping pairs by the kernel's exact forms, its
//! far cells by their expansions, and the self terms.

use super::expansion::{expand, node_moments};
use super::octree::{add_scaled, sub};
use super::{Prepared, Sums, TreeMobility};
use crate::kernel::{self, self_rotation, self_translation};
use crate::neighbors::OverlapLists;
use crate::operator::direct::{Accumulator, FAR_AWAY, LoadBlock, SourceBlock, Target, accumulate};
use crate::particles::Particles;
use crate::simd::{Path, Portable, Vector, WIDTH};
use crate::solver::LinearOperator;
use rayon::prelude::*;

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
        let moments = node_moments(&self.nodes, &self.x, &self.a, self.params.order, &f, &t);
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

    /// Runs [`Self::leaf_sums`] with the vector type of this process
    /// ([`Path::current`]).
    fn leaf_sums_dispatch(&self, l: usize, load: &Prepared) -> Vec<Sums> {
        match Path::current() {
            // SAFETY: `Path::current` names only a path the processor supports.
            #[cfg(target_arch = "x86_64")]
            Path::Avx512 => unsafe { self.leaf_sums_avx512(l, load) },
            #[cfg(target_arch = "x86_64")]
            Path::Avx2 => unsafe { self.leaf_sums_avx2(l, load) },
            _ => self.leaf_sums_blocks::<Portable>(l, load),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,avx512f")]
    fn leaf_sums_avx512(&self, l: usize, load: &Prepared) -> Vec<Sums> {
        self.leaf_sums_blocks::<crate::simd::Avx512>(l, load)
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
        // vector-feature caller to be compiled with its instructions.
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
                expand(
                    &self.nodes[s],
                    &moments[s],
                    self.params.order,
                    ROTATION,
                    x,
                    a,
                    &mut u,
                    &mut w,
                );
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
