//! The fine level of the resistance preconditioner: the exact inverse
//! mobility of small blocks of neighbouring spheres (block Jacobi).

use super::coarse::Grid;
use super::self_resistance;
use crate::operator::{Blocks, DenseMobility};
use crate::particles::Particles;
use crate::solver::{Diagonal, Preconditioner};
use nalgebra::{Cholesky, DMatrix, DVector, Dyn};
use rayon::prelude::*;

/// The exact mobility of each small group of neighbouring spheres,
/// factorised: the fine part `B⁻¹` of [`TwoLevel`] (block Jacobi). It
/// resolves what the self resistances cannot: close pairs, whose relative
/// motions have mobilities far below the self mobility and which otherwise
/// make the smallest eigenvalues of the preconditioned operator.
pub(super) struct LocalBlocks {
    /// The spheres of every block.
    members: Vec<Vec<usize>>,
    /// Cholesky factors of the blocks' grand mobilities (layout of
    /// [`crate::operator`] over the block's spheres), or `None` where the
    /// block is singular to working precision (coincident spheres): the
    /// self resistances then stand in.
    factors: Vec<Option<Cholesky<f64, Dyn>>>,
    /// The self resistances of every unknown.
    diagonal: Diagonal,
    n: usize,
    rotation: bool,
}

impl LocalBlocks {
    pub(super) fn new(p: &Particles, blocks: Blocks, spheres_per_block: f64) -> Self {
        let (block, count) = Grid::of(p).groups(spheres_per_block);
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); count];
        for (k, &b) in block.iter().enumerate() {
            members[b].push(k);
        }
        let factors = members
            .par_iter()
            .map(|m| {
                let sub = p.subset(m);
                let dense = DenseMobility::assemble(&sub, blocks);
                let dim = dense.dim();
                DMatrix::from_fn(dim, dim, |r, c| dense.get(r, c)).cholesky()
            })
            .collect();
        Self {
            members,
            factors,
            diagonal: self_resistance(p, blocks),
            n: p.len(),
            rotation: blocks.rotation(),
        }
    }

    /// The unknowns of the `l`-th sphere of a block of `g` spheres in the
    /// block's layout, with those of sphere `k` in the whole layout.
    fn rows(&self, g: usize, l: usize, k: usize) -> impl Iterator<Item = (usize, usize)> {
        let translation = (0..3).map(move |a| (3 * l + a, 3 * k + a));
        let n = self.n;
        let rotation = (0..3)
            .filter(|_| self.rotation)
            .map(move |a| (3 * g + 3 * l + a, 3 * n + 3 * k + a));
        translation.chain(rotation)
    }

    /// `z = B⁻¹ v`.
    pub(super) fn apply(&self, v: &[f64], z: &mut [f64]) {
        self.diagonal.apply(v, z);
        let solved: Vec<Option<DVector<f64>>> = self
            .members
            .par_iter()
            .zip(&self.factors)
            .map(|(m, factor)| {
                let factor = factor.as_ref()?;
                let g = m.len();
                let mut x = DVector::zeros(factor.l_dirty().nrows());
                for (l, &k) in m.iter().enumerate() {
                    for (local, global) in self.rows(g, l, k) {
                        x[local] = v[global];
                    }
                }
                factor.solve_mut(&mut x);
                Some(x)
            })
            .collect();
        for (m, x) in self.members.iter().zip(solved) {
            let Some(x) = x else { continue };
            for (l, &k) in m.iter().enumerate() {
                for (local, global) in self.rows(m.len(), l, k) {
                    z[global] = x[local];
                }
            }
        }
    }
}
