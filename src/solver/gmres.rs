//! Restarted GMRES(m) with modified Gram–Schmidt and Givens rotations
//! (Saad & Schultz 1986; Saad, *Iterative Methods for Sparse Linear Systems*,
//! 2nd ed., §6.5), right-preconditioned so that the residual it monitors is
//! the true residual of `A x = b`.
//!
//! The thesis's resistance matrix is not symmetric once radii differ
//! (docs/MODEL.md §4), and CG on the normal equations squares its condition
//! number: GMRES needs neither symmetry nor normal equations.

use super::{LinearOperator, Preconditioner, SolverError};
use rayon::prelude::*;

/// Parameters of [`gmres`].
#[derive(Clone, Debug, PartialEq)]
pub struct GmresParams {
    /// Stop when `‖b − A x‖ / ‖b‖ ≤ tolerance` (checked on the true residual).
    /// Default `1e-10`, the scene format's default (docs/SCENES.md).
    pub tolerance: f64,
    /// Krylov vectors kept before a restart. Default 50: the mobility of a
    /// dilute cloud is well conditioned (eigenvalues of the scaled operator
    /// cluster near 1), so most solves converge within one cycle, and 50
    /// vectors of 6N doubles stay small beside the operator.
    pub restart: usize,
    /// Total iterations (operator products inside cycles) before giving up.
    /// Default 1000.
    pub max_iterations: usize,
}

impl Default for GmresParams {
    fn default() -> Self {
        Self {
            tolerance: 1e-10,
            restart: 50,
            max_iterations: 1000,
        }
    }
}

/// What a converged solve did.
#[derive(Clone, Debug, PartialEq)]
pub struct GmresInfo {
    /// Krylov iterations (one operator product each).
    pub iterations: usize,
    /// Restart cycles begun.
    pub cycles: usize,
    /// Operator products: one per iteration and one per true residual
    /// (none for a zero initial guess, whose residual is `b`).
    pub products: usize,
    /// True relative residual `‖b − A x‖ / ‖b‖` of the returned `x`.
    pub residual: f64,
    /// The true residual `b − A x` itself, from the last product (with the
    /// accurate operator of a relaxed solve), so that a caller that needs
    /// it does not pay that product again.
    pub residual_vector: Vec<f64>,
    /// Relative residuals as the solve went: the true residual at the start
    /// of every cycle (first of all, the initial guess's), and the Givens
    /// estimate after every iteration within a cycle.
    pub history: Vec<f64>,
    /// Estimates of the largest and smallest singular values of the
    /// preconditioned operator `A P`, from the Arnoldi relation
    /// `A P V_k = V_{k+1} H̄_k`: the extreme singular values of every cycle's
    /// Hessenberg matrix `H̄_k` ((k+1) × k), the largest and the smallest
    /// over the cycles. They bound the true ones from inside (σ_max(H̄) ≤
    /// σ_max(A P), σ_min(H̄) ≥ σ_min(A P)) and approach them as the Krylov
    /// space grows (Saad, §6.5.7). `None` when no iteration ran.
    pub singular_values: Option<SingularValues>,
}

/// The extreme singular values of a preconditioned operator, as
/// [`GmresInfo::singular_values`] estimates them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SingularValues {
    /// Largest.
    pub max: f64,
    /// Smallest.
    pub min: f64,
}

impl SingularValues {
    /// `σ_max / σ_min`: the 2-norm condition number estimate. The relative
    /// error of the preconditioned unknowns is at most this times the
    /// relative residual (that of `x = P u` may be larger, by up to `κ(P)`).
    pub fn condition(&self) -> f64 {
        self.max / self.min
    }

    /// The extremes of `self` and `other` together.
    fn widen(self, other: Self) -> Self {
        Self {
            max: self.max.max(other.max),
            min: self.min.min(other.min),
        }
    }

    /// The extreme singular values of the (k+1) × k Hessenberg matrix whose
    /// columns are `columns[j][0..=j+1]`.
    fn of_hessenberg(columns: &[Vec<f64>]) -> Option<Self> {
        let k = columns.len();
        if k == 0 {
            return None;
        }
        let h = nalgebra::DMatrix::from_fn(
            k + 1,
            k,
            |i, j| {
                if i <= j + 1 { columns[j][i] } else { 0.0 }
            },
        );
        let sigma = h.singular_values();
        let max = sigma.max();
        let min = sigma.min();
        (min > 0.0 && max.is_finite()).then_some(Self { max, min })
    }
}

/// Sums over fixed chunks, so the result does not depend on the number of
/// threads (rayon's own reductions may split differently from run to run).
const REDUCTION_CHUNK: usize = 4096;

fn dot(a: &[f64], b: &[f64]) -> f64 {
    let partial: Vec<f64> = a
        .par_chunks(REDUCTION_CHUNK)
        .zip(b.par_chunks(REDUCTION_CHUNK))
        .map(|(a, b)| a.iter().zip(b).map(|(a, b)| a * b).sum::<f64>())
        .collect();
    partial.iter().sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// `y += alpha x`.
fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    y.par_chunks_mut(REDUCTION_CHUNK)
        .zip(x.par_chunks(REDUCTION_CHUNK))
        .for_each(|(y, x)| {
            for (y, x) in y.iter_mut().zip(x) {
                *y += alpha * x;
            }
        });
}

/// Solves `A x = b` with right preconditioner `P`; `x` holds the initial
/// guess on entry (a warm start; zeros for none) and the solution on return.
///
/// Returns [`SolverError::NoConvergence`] with the residual reached when
/// `max_iterations` is exhausted, and [`SolverError::NotFinite`] when the
/// iteration produces a NaN or infinity.
pub fn gmres<A: LinearOperator, P: Preconditioner>(
    a: &A,
    p: &P,
    b: &[f64],
    x: &mut [f64],
    params: &GmresParams,
) -> Result<GmresInfo, SolverError> {
    solve(a, p, b, x, params, None)
}

/// The relative error a relaxed product may have at most.
const RELAXATION_CAP: f64 = 1e-2;

/// [`gmres`] as an inexact Krylov method: the product of an iteration whose
/// relative residual estimate is `ρ` may have relative error
/// `η = max(ε, min(ε / ρ, 10⁻²))` ([`LinearOperator::apply_within`]), `ε`
/// = `accuracy`. The later a Krylov vector, the less it weighs in the
/// solution (its coefficient is of the order of the residual when it
/// entered), so its product may be as much less accurate: with `ε` the
/// tolerance, the gap between the residual GMRES estimates and the true
/// one stays of the order of the tolerance (Bouras & Frayssé, SIAM J.
/// Matrix Anal. Appl. 26, 2005; Simoncini & Szyld, SIAM J. Sci. Comput.
/// 25, 2003). Every cycle still begins, and the solve still ends, with the
/// true residual of the accurate operator, so a solve that relaxed too much
/// runs another cycle rather than stop short.
pub fn gmres_relaxed<A: LinearOperator, P: Preconditioner>(
    a: &A,
    p: &P,
    b: &[f64],
    x: &mut [f64],
    params: &GmresParams,
    accuracy: f64,
) -> Result<GmresInfo, SolverError> {
    solve(a, p, b, x, params, Some(accuracy))
}

fn solve<A: LinearOperator, P: Preconditioner>(
    a: &A,
    p: &P,
    b: &[f64],
    x: &mut [f64],
    params: &GmresParams,
    relaxation: Option<f64>,
) -> Result<GmresInfo, SolverError> {
    let n = a.dim();
    assert_eq!(b.len(), n, "right-hand side length");
    assert_eq!(x.len(), n, "initial guess length");
    let m = params.restart.max(1);
    let b_norm = norm(b);
    if b_norm == 0.0 {
        x.fill(0.0);
        return Ok(GmresInfo {
            iterations: 0,
            cycles: 0,
            products: 0,
            residual: 0.0,
            residual_vector: vec![0.0; n],
            history: vec![0.0],
            singular_values: None,
        });
    }

    let mut basis: Vec<Vec<f64>> = (0..=m).map(|_| vec![0.0; n]).collect();
    let mut hessenberg = vec![vec![0.0; m]; m + 1];
    let (mut cos, mut sin) = (vec![0.0; m], vec![0.0; m]);
    let mut g = vec![0.0; m + 1];
    let mut z = vec![0.0; n];
    let mut w = vec![0.0; n];
    let mut history = Vec::new();
    let mut singular_values: Option<SingularValues> = None;
    // The Hessenberg columns of the current cycle before the Givens
    // rotations act on them, for the singular value estimates.
    let mut arnoldi: Vec<Vec<f64>> = Vec::with_capacity(m);
    let mut iterations = 0;
    let mut cycles = 0;
    let mut products = 0;

    loop {
        // True residual of the current iterate.
        if cycles == 0 && x.iter().all(|&v| v == 0.0) {
            w.fill(0.0);
        } else {
            a.apply(x, &mut w);
            products += 1;
        }
        let r = &mut basis[0];
        for ((r, b), w) in r.iter_mut().zip(b).zip(&w) {
            *r = b - w;
        }
        let beta = norm(r);
        let residual = beta / b_norm;
        if !residual.is_finite() {
            return Err(SolverError::NotFinite { iterations });
        }
        history.push(residual);
        if residual <= params.tolerance {
            return Ok(GmresInfo {
                iterations,
                cycles,
                products,
                residual,
                residual_vector: basis.swap_remove(0),
                history,
                singular_values,
            });
        }
        if iterations >= params.max_iterations {
            return Err(SolverError::NoConvergence {
                iterations,
                residual,
                tolerance: params.tolerance,
            });
        }
        cycles += 1;
        r.iter_mut().for_each(|v| *v /= beta);
        g.fill(0.0);
        g[0] = beta;

        let mut k_used = 0;
        arnoldi.clear();
        for k in 0..m {
            if iterations >= params.max_iterations {
                break;
            }
            p.apply(&basis[k], &mut z);
            match relaxation {
                None => a.apply(&z, &mut w),
                Some(base) => {
                    let rho = g[k].abs() / b_norm;
                    a.apply_within(&z, &mut w, (base / rho).min(RELAXATION_CAP).max(base));
                }
            }
            for i in 0..=k {
                let h = dot(&w, &basis[i]);
                hessenberg[i][k] = h;
                axpy(-h, &basis[i], &mut w);
            }
            let h_next = norm(&w);
            hessenberg[k + 1][k] = h_next;
            arnoldi.push((0..=k + 1).map(|i| hessenberg[i][k]).collect());
            for i in 0..k {
                let (hi, hi1) = (hessenberg[i][k], hessenberg[i + 1][k]);
                hessenberg[i][k] = cos[i] * hi + sin[i] * hi1;
                hessenberg[i + 1][k] = -sin[i] * hi + cos[i] * hi1;
            }
            let (hk, hk1) = (hessenberg[k][k], hessenberg[k + 1][k]);
            let rho = hk.hypot(hk1);
            if !rho.is_finite() {
                return Err(SolverError::NotFinite { iterations });
            }
            (cos[k], sin[k]) = if rho == 0.0 {
                (1.0, 0.0)
            } else {
                (hk / rho, hk1 / rho)
            };
            hessenberg[k][k] = rho;
            hessenberg[k + 1][k] = 0.0;
            g[k + 1] = -sin[k] * g[k];
            g[k] *= cos[k];
            iterations += 1;
            products += 1;
            k_used = k + 1;
            history.push(g[k + 1].abs() / b_norm);
            if h_next == 0.0 || g[k + 1].abs() / b_norm <= params.tolerance {
                break;
            }
            for (v, w) in basis[k + 1].iter_mut().zip(&w) {
                *v = w / h_next;
            }
        }

        if let Some(cycle) = SingularValues::of_hessenberg(&arnoldi) {
            singular_values = Some(singular_values.map_or(cycle, |s| s.widen(cycle)));
        }
        // y = H⁻¹ g (upper triangular), then x += P V y.
        let mut y = vec![0.0; k_used];
        for i in (0..k_used).rev() {
            let s: f64 = (i + 1..k_used).map(|j| hessenberg[i][j] * y[j]).sum();
            y[i] = (g[i] - s) / hessenberg[i][i];
        }
        w.fill(0.0);
        for (yi, v) in y.iter().zip(&basis) {
            axpy(*yi, v, &mut w);
        }
        p.apply(&w, &mut z);
        axpy(1.0, &z, x);
    }
}
