//! Linear solvers for the resistance problem `M F = U` (docs/MODEL.md §4):
//! restarted GMRES (matrix-free) and dense LU (the reference). They know
//! nothing about particles: GMRES takes any [`LinearOperator`].

pub mod gmres;
pub mod lu;

pub use gmres::{GmresInfo, GmresParams, SingularValues, gmres, gmres_relaxed};
pub use lu::DenseLu;

/// A square linear map applied without forming its matrix.
pub trait LinearOperator: Sync {
    /// Number of rows (= columns).
    fn dim(&self) -> usize;
    /// `y = A x`; `y` is overwritten.
    fn apply(&self, x: &[f64], y: &mut [f64]);
    /// `y ≈ A x` with relative error up to `accuracy`, for operators that
    /// are approximations to begin with and can be made cheaper (the tree):
    /// an inexact Krylov method ([`gmres::gmres_relaxed`]) asks for less as
    /// its residual falls. By default, the operator as it is.
    fn apply_within(&self, x: &[f64], y: &mut [f64], accuracy: f64) {
        let _ = accuracy;
        self.apply(x, y);
    }
}

/// A right preconditioner `P ≈ A⁻¹`: GMRES solves `A P u = b`, `x = P u`, so
/// the residual it monitors is the true residual of `A x = b`.
pub trait Preconditioner: Sync {
    /// `z = P v`; `z` is overwritten.
    fn apply(&self, v: &[f64], z: &mut [f64]);
}

/// No preconditioning.
pub struct Identity;

impl Preconditioner for Identity {
    fn apply(&self, v: &[f64], z: &mut [f64]) {
        z.copy_from_slice(v);
    }
}

/// Diagonal scaling `P = diag(d)`.
pub struct Diagonal(pub Vec<f64>);

impl Preconditioner for Diagonal {
    fn apply(&self, v: &[f64], z: &mut [f64]) {
        for ((z, v), d) in z.iter_mut().zip(v).zip(&self.0) {
            *z = v * d;
        }
    }
}

/// A solver failed.
#[derive(Clone, Debug, PartialEq)]
pub enum SolverError {
    /// GMRES stopped at its iteration cap before reaching its tolerance.
    NoConvergence {
        /// Iterations done.
        iterations: usize,
        /// True relative residual reached.
        residual: f64,
        /// The tolerance asked for.
        tolerance: f64,
    },
    /// The dense matrix would not fit in the memory available.
    OutOfMemory {
        /// Bytes the matrix needs.
        needed_bytes: u64,
        /// Bytes the system reports as available.
        available_bytes: u64,
    },
    /// A non-finite number appeared (a singular or corrupted system).
    NotFinite {
        /// Iterations done before it.
        iterations: usize,
    },
    /// Dense LU met a pivot that is zero (or non-finite) to working
    /// precision: the matrix is singular.
    Singular {
        /// The pivot's index.
        pivot: usize,
        /// Rows of the matrix.
        dim: usize,
    },
}

impl std::fmt::Display for SolverError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoConvergence {
                iterations,
                residual,
                tolerance,
            } => write!(
                f,
                "GMRES did not converge: relative residual {residual:.3e} after {iterations} iterations, \
                 tolerance {tolerance:.1e} (raise the iteration cap, loosen the tolerance, or use --method lu)"
            ),
            Self::OutOfMemory {
                needed_bytes,
                available_bytes,
            } => write!(
                f,
                "the dense matrix needs {:.2} GiB but only {:.2} GiB of memory is available: \
                 use --method gmres, which needs no matrix",
                *needed_bytes as f64 / GIB,
                *available_bytes as f64 / GIB
            ),
            Self::Singular { pivot, dim } => write!(
                f,
                "the {dim} × {dim} matrix is singular to working precision (pivot {pivot} of the LU \
                 factorisation is zero or not finite): coincident spheres, or non-finite input"
            ),
            Self::NotFinite { iterations } => {
                write!(
                    f,
                    "the solver produced a non-finite number after {iterations} iterations"
                )
            }
        }
    }
}

impl std::error::Error for SolverError {}

const GIB: f64 = (1u64 << 30) as f64;

/// Euclidean norm.
pub fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// `b − A x`, with one product.
pub fn residual(op: &impl LinearOperator, x: &[f64], b: &[f64]) -> Vec<f64> {
    let mut ax = vec![0.0; b.len()];
    op.apply(x, &mut ax);
    b.iter().zip(&ax).map(|(b, ax)| b - ax).collect()
}

/// `‖b − A x‖ / ‖b‖` (0 when `b = 0` and `A x = 0`), with one product.
pub fn relative_residual(op: &impl LinearOperator, x: &[f64], b: &[f64]) -> f64 {
    let r = residual(op, x, b);
    let nb = norm(b);
    if nb == 0.0 { norm(&r) } else { norm(&r) / nb }
}
