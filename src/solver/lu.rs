//! Dense LU with partial pivoting (faer), factored once and solved many
//! times: the reference the matrix-free path is checked against.
//!
//! The backend was chosen by measurement (docs/PERFORMANCE_HISTORY.md, "Dense LU
//! backend"): faer's parallel LU against nalgebra's on a 6000 × 6000 system.

use super::SolverError;
use crate::threads::dense_parallelism;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::lu::partial_pivoting::{factor, solve};
use faer::perm::PermRef;
use faer::{MatMut, MatRef};

/// An LU factorisation `P A = L U`, stored in place of `A`.
pub struct DenseLu {
    dim: usize,
    factors: Vec<f64>,
    perm_forward: Vec<usize>,
    perm_inverse: Vec<usize>,
}

/// Bytes of memory the system reports as available (`MemAvailable` in
/// /proc/meminfo), or `None` where that cannot be read.
pub fn available_memory() -> Option<u64> {
    crate::memory::meminfo_bytes("MemAvailable:")
}

/// Refuses, before anything is allocated, a dense matrix of `needed` bytes
/// that would not fit in the available memory.
pub fn check_fits(needed: u64) -> Result<(), SolverError> {
    match available_memory() {
        Some(available) if needed > available => Err(SolverError::OutOfMemory {
            needed_bytes: needed,
            available_bytes: available,
        }),
        _ => Ok(()),
    }
}

impl DenseLu {
    /// Factors the column-major `dim × dim` matrix in `data` in place, with
    /// the threads of the current rayon pool, the work cut a fixed number
    /// of ways ([`dense_parallelism`]). A matrix singular to working
    /// precision, a pivot `|u_kk| ≤ dim · ε · max_k |u_kk|` (or a
    /// non-finite entry), is refused: its solutions would be noise.
    pub fn factor(mut data: Vec<f64>, dim: usize) -> Result<Self, SolverError> {
        assert_eq!(data.len(), dim * dim, "matrix size");
        let par = dense_parallelism();
        let mut perm_forward = vec![0usize; dim];
        let mut perm_inverse = vec![0usize; dim];
        let mut scratch = MemBuffer::new(factor::lu_in_place_scratch::<usize, f64>(
            dim,
            dim,
            par,
            Default::default(),
        ));
        factor::lu_in_place(
            MatMut::from_column_major_slice_mut(&mut data, dim, dim),
            &mut perm_forward,
            &mut perm_inverse,
            par,
            MemStack::new(&mut scratch),
            Default::default(),
        );
        let pivots: Vec<f64> = (0..dim).map(|k| data[k * dim + k].abs()).collect();
        let largest = pivots.iter().copied().fold(0.0, f64::max);
        let floor = dim as f64 * f64::EPSILON * largest;
        if let Some(pivot) = pivots.iter().position(|&u| !(u.is_finite() && u > floor)) {
            return Err(SolverError::Singular { pivot, dim });
        }
        Ok(Self {
            dim,
            factors: data,
            perm_forward,
            perm_inverse,
        })
    }

    /// Rows (= columns).
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Solves `A x = b`.
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        assert_eq!(b.len(), self.dim, "right-hand side length");
        let par = dense_parallelism();
        let mut x = b.to_vec();
        let lu = MatRef::from_column_major_slice(&self.factors, self.dim, self.dim);
        // SAFETY of indices: the permutation came from `lu_in_place` on this matrix.
        let perm = PermRef::new_checked(&self.perm_forward, &self.perm_inverse, self.dim);
        let mut scratch = MemBuffer::new(solve::solve_in_place_scratch::<usize, f64>(
            self.dim, 1, par,
        ));
        solve::solve_in_place(
            lu,
            lu,
            perm,
            MatMut::from_column_major_slice_mut(&mut x, self.dim, 1),
            par,
            MemStack::new(&mut scratch),
        );
        x
    }
}
