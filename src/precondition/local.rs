//! The fine level of the resistance preconditioner: the exact inverse
//! mobility of small blocks of neighbouring spheres (block Jacobi).

use super::self_resistance;
use crate::operator::{Blocks, DenseMobility};
use crate::particles::Particles;
use crate::solver::{Diagonal, Preconditioner};
use faer::linalg::solvers::{Llt, Solve};
use faer::{Mat, Side};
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
    factors: Vec<Option<Llt<f64>>>,
    /// The self resistances of every unknown.
    diagonal: Diagonal,
    n: usize,
    rotation: bool,
}

impl LocalBlocks {
    /// The blocks `members` (every sphere in one) of the spheres `p`.
    pub(super) fn new(p: &Particles, blocks: Blocks, members: Vec<Vec<usize>>) -> Self {
        let factors = members
            .par_iter()
            .map(|m| {
                let dense = DenseMobility::assemble(&p.subset(m), blocks);
                let dim = dense.dim();
                Mat::from_fn(dim, dim, |r, c| dense.get(r, c))
                    .llt(Side::Lower)
                    .ok()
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

    /// Bytes the factors of blocks of `sizes` spheres take, with the
    /// unknowns `blocks`.
    pub(super) fn bytes(sizes: impl Iterator<Item = usize>, blocks: Blocks) -> f64 {
        sizes
            .map(|b| (blocks.dim(b) as f64).powi(2) * std::mem::size_of::<f64>() as f64)
            .sum()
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
        let solved: Vec<Option<Mat<f64>>> = self
            .members
            .par_iter()
            .zip(&self.factors)
            .map(|(m, factor)| {
                let factor = factor.as_ref()?;
                let g = m.len();
                let mut x = Mat::zeros(factor.L().nrows(), 1);
                for (l, &k) in m.iter().enumerate() {
                    for (local, global) in self.rows(g, l, k) {
                        x[(local, 0)] = v[global];
                    }
                }
                factor.solve_in_place(x.as_mut());
                Some(x)
            })
            .collect();
        for (m, x) in self.members.iter().zip(solved) {
            let Some(x) = x else { continue };
            for (l, &k) in m.iter().enumerate() {
                for (local, global) in self.rows(m.len(), l, k) {
                    z[global] = x[(local, 0)];
                }
            }
        }
    }
}
