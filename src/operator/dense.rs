//! The grand mobility assembled as a dense matrix: the reference that every
//! fast path is checked against, and the matrix the LU solver factors.

use super::{Blocks, Mobility};
use crate::kernel::wall::{WallPair, wall_blocks};
use crate::kernel::{self, PairCoefficients};
use crate::particles::Particles;
use crate::solver::LinearOperator;
use crate::threads::dense_parallelism;
use faer::{Accum, MatMut, MatRef};
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

/// Column-major dense mobility, `dim × dim` with `dim` = 3N or 6N.
pub struct DenseMobility {
    blocks: Blocks,
    n: usize,
    data: Vec<f64>,
}

impl DenseMobility {
    /// Bytes the matrix of `n` spheres needs.
    pub fn required_bytes(n: usize, blocks: Blocks) -> u64 {
        let dim = blocks.dim(n) as u64;
        dim * dim * std::mem::size_of::<f64>() as u64
    }

    /// Assembles every block from [`kernel::pair`] (and, above a floor,
    /// [`kernel::wall`] on every pair and every sphere itself), in parallel
    /// over source columns (each task owns three contiguous columns).
    pub fn assemble(particles: &Particles, blocks: Blocks) -> Self {
        let n = particles.len();
        let dim = blocks.dim(n);
        let mut data = vec![0.0; dim * dim];
        let wall = particles.wall_heights();
        data.par_chunks_mut(3 * dim)
            .enumerate()
            .for_each(|(triple, columns)| {
                let (source, torque_columns) = if triple < n {
                    (triple, false)
                } else {
                    (triple - n, true)
                };
                fill_source_columns(particles, blocks, source, torque_columns, columns, dim);
                if let Some((heights, damping)) = &wall {
                    let sphere = Wall { heights, damping };
                    add_wall_columns(
                        particles,
                        blocks,
                        &sphere,
                        source,
                        torque_columns,
                        columns,
                        dim,
                    );
                }
            });
        Self { blocks, n, data }
    }

    /// Rows (= columns): 3N or 6N.
    pub fn dim(&self) -> usize {
        self.blocks.dim(self.n)
    }

    /// The matrix as a faer view.
    pub fn as_faer(&self) -> MatRef<'_, f64> {
        MatRef::from_column_major_slice(&self.data, self.dim(), self.dim())
    }

    /// The matrix as a mutable faer view (for in-place factorisation).
    pub fn as_faer_mut(&mut self) -> MatMut<'_, f64> {
        let dim = self.dim();
        MatMut::from_column_major_slice_mut(&mut self.data, dim, dim)
    }

    /// The column-major entries, for in-place factorisation.
    pub fn into_column_major(self) -> Vec<f64> {
        self.data
    }

    /// Entry `(row, col)`.
    pub fn get(&self, row: usize, col: usize) -> f64 {
        self.data[col * self.dim() + row]
    }
}

/// Writes the three columns of source `j`'s force (or torque) into `columns`
/// (column-major, `dim` rows each).
fn fill_source_columns(
    p: &Particles,
    blocks: Blocks,
    j: usize,
    torque: bool,
    columns: &mut [f64],
    dim: usize,
) {
    let n = p.len();
    let aj = p.radius[j];
    let xj = p.centre(j);
    for i in 0..n {
        let (upper, lower) = if i == j {
            let (t, r) = (kernel::self_translation(aj), kernel::self_rotation(aj));
            if torque {
                (Matrix3::zeros(), Matrix3::identity() * r)
            } else {
                (Matrix3::identity() * t, Matrix3::zeros())
            }
        } else {
            let d = p.centre(i) - xj;
            let r = d.norm();
            let rhat = if r > 0.0 { d / r } else { Vector3::zeros() };
            let c: PairCoefficients = kernel::pair(r, p.radius[i], aj);
            if torque {
                (c.tr(&rhat), c.rr(&rhat))
            } else {
                (c.tt(&rhat), c.rt(&rhat))
            }
        };
        for beta in 0..3 {
            let column = &mut columns[beta * dim..(beta + 1) * dim];
            for alpha in 0..3 {
                column[3 * i + alpha] = upper[(alpha, beta)];
                if blocks.rotation() {
                    column[3 * n + 3 * i + alpha] = lower[(alpha, beta)];
                }
            }
        }
    }
}

/// Every sphere's height for its wall terms and the damping of its rows
/// and columns ([`crate::domain::wall_height_and_damping`]).
struct Wall<'a> {
    heights: &'a [f64],
    damping: &'a [f64],
}

/// Adds the floor's blocks to the three columns of source `j`'s force (or
/// torque), every target including `j` itself, and damps the columns and
/// rows of spheres that overlap the floor (docs/MODEL.md §11).
fn add_wall_columns(
    p: &Particles,
    blocks: Blocks,
    wall: &Wall,
    j: usize,
    torque: bool,
    columns: &mut [f64],
    dim: usize,
) {
    let n = p.len();
    let aj = p.radius[j];
    for i in 0..n {
        let (rx, ry) = (p.x[i] - p.x[j], p.y[i] - p.y[j]);
        let pair = WallPair {
            rx,
            ry,
            hi: wall.heights[i],
            hj: wall.heights[j],
            ai2: p.radius[i] * p.radius[i],
            aj2: aj * aj,
        };
        let [tt, tr, rt, rr] = if blocks.rotation() {
            wall_blocks::<f64, true, false>(&pair).matrices(rx, ry)
        } else {
            wall_blocks::<f64, false, false>(&pair).matrices(rx, ry)
        };
        let (upper, lower) = if torque { (tr, rr) } else { (tt, rt) };
        let scale = wall.damping[i] * wall.damping[j];
        for beta in 0..3 {
            let column = &mut columns[beta * dim..(beta + 1) * dim];
            for alpha in 0..3 {
                let row = 3 * i + alpha;
                column[row] = scale * (column[row] + upper[alpha][beta]);
                if blocks.rotation() {
                    let row = 3 * n + row;
                    column[row] = scale * (column[row] + lower[alpha][beta]);
                }
            }
        }
    }
}

impl LinearOperator for DenseMobility {
    fn dim(&self) -> usize {
        DenseMobility::dim(self)
    }

    fn apply(&self, x: &[f64], y: &mut [f64]) {
        let dim = self.dim();
        let x = MatRef::from_column_major_slice(x, dim, 1);
        let y = MatMut::from_column_major_slice_mut(y, dim, 1);
        faer::linalg::matmul::matmul(
            y,
            Accum::Replace,
            self.as_faer(),
            x,
            1.0,
            dense_parallelism(),
        );
    }
}

impl Mobility for DenseMobility {
    fn blocks(&self) -> Blocks {
        self.blocks
    }

    fn particles(&self) -> usize {
        self.n
    }
}
