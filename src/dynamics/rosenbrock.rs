//! The Rosenbrock–W method ROS34PW2 (Rang & Angermann, *BIT* 45, 761–787,
//! 2005): four stages, order 3 with an embedded order-2 solution, L-stable
//! and stiffly accurate, and a **W-method**: its order holds for any
//! approximation `J` of the Jacobian, which only decides how stiff a
//! component may be before the step must shrink (docs/MODEL.md §6).
//!
//! In the form of Hairer & Wanner (*Solving ODEs II*, §IV.7, eq. 7.25 for
//! an autonomous `y' = f(y)`) with `Γ = (γ_ij)`, `γ_ii = γ`:
//!
//! ```text
//! (I − hγ J) k_i = h f(y + Σ_{j<i} α_ij k_j) + h J Σ_{j<i} γ_ij k_j,
//! y₁ = y + Σ b_i k_i,   ŷ₁ = y + Σ b̂_i k_i.
//! ```
//!
//! It is applied in the variables `u_i = Σ_{j≤i} γ_ij k_j` (`U = Γ K`,
//! Hairer & Wanner eq. 7.27), which need no product with `J`:
//!
//! ```text
//! (I/(hγ) − J) u_i = f(y + Σ_{j<i} a_ij u_j) + Σ_{j<i} (c_ij / h) u_j,
//! A = α Γ⁻¹,  C = diag(1/γ) − Γ⁻¹,  m = b Γ⁻¹,  m̂ = b̂ Γ⁻¹.
//! ```

use super::integrate::Trial;
use crate::error::Error;

/// Stages.
const STAGES: usize = 4;

/// γ, the diagonal of Γ.
const GAMMA: f64 = 0.435_866_521_508_459;

/// α_ij (strictly lower; row i, column j < i).
const ALPHA: [[f64; STAGES]; STAGES] = [
    [0.0; STAGES],
    [0.871_733_043_016_918, 0.0, 0.0, 0.0],
    [0.844_570_600_153_694_2, -0.112_990_642_364_841_85, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
];

/// γ_ij below the diagonal.
const GAMMA_LOWER: [[f64; STAGES]; STAGES] = [
    [0.0; STAGES],
    [-0.871_733_043_016_918, 0.0, 0.0, 0.0],
    [
        -0.903_380_570_130_440_8,
        0.054_180_672_388_095_326,
        0.0,
        0.0,
    ],
    [
        0.242_123_807_060_953_46,
        -1.223_250_583_904_514_7,
        0.545_260_255_335_102_1,
        0.0,
    ],
];

/// Weights of the third-order solution: `b_j = α_4j + γ_4j` (stiffly
/// accurate: y₁ is the last stage's argument plus its own increment).
const B: [f64; STAGES] = [
    0.242_123_807_060_953_46,
    -1.223_250_583_904_514_7,
    1.0 + 0.545_260_255_335_102_1,
    GAMMA,
];

/// Weights of the embedded second-order solution.
const B_HAT: [f64; STAGES] = [
    0.378_109_031_458_193_7,
    -0.096_042_292_212_423_18,
    0.5,
    0.217_933_260_754_229_5,
];

/// The coefficients of the transformed form (module docs).
struct Transformed {
    a: [[f64; STAGES]; STAGES],
    c: [[f64; STAGES]; STAGES],
    m: [f64; STAGES],
    m_hat: [f64; STAGES],
}

impl Transformed {
    // The loops' indices are the tableau's subscripts.
    #[allow(clippy::needless_range_loop)]
    fn new() -> Self {
        // Γ⁻¹ of the lower-triangular Γ by forward substitution.
        let mut gamma = GAMMA_LOWER;
        for (i, row) in gamma.iter_mut().enumerate() {
            row[i] = GAMMA;
        }
        let mut inverse = [[0.0; STAGES]; STAGES];
        for col in 0..STAGES {
            for row in col..STAGES {
                let known: f64 = (col..row).map(|k| gamma[row][k] * inverse[k][col]).sum();
                let identity = if row == col { 1.0 } else { 0.0 };
                inverse[row][col] = (identity - known) / gamma[row][row];
            }
        }
        let times = |v: &[f64; STAGES], col: usize| -> f64 {
            (0..STAGES).map(|k| v[k] * inverse[k][col]).sum()
        };
        let mut out = Self {
            a: [[0.0; STAGES]; STAGES],
            c: [[0.0; STAGES]; STAGES],
            m: [0.0; STAGES],
            m_hat: [0.0; STAGES],
        };
        for i in 0..STAGES {
            for j in 0..i {
                out.a[i][j] = times(&ALPHA[i], j);
                out.c[i][j] = -inverse[i][j];
            }
            out.m[i] = times(&B, i);
            out.m_hat[i] = times(&B_HAT, i);
        }
        out
    }
}

/// The step size scaled by the diagonal coefficient: the linear systems of
/// a step are `(I/(hγ) − J) u = r`.
pub fn diagonal_step(h: f64) -> f64 {
    h * GAMMA
}

/// One ROS34PW2 step of size `h` from `y` with `k1 = f(y)`; `solve(r)`
/// returns `u` with `(I/(hγ) − J) u = r` for the step's `J`. The error
/// estimate is `y₁ − ŷ₁` (second order), scaled by `tolerance` as
/// [`super::integrate::dormand_prince`]'s is.
// The loops' indices are the tableau's subscripts.
#[allow(clippy::needless_range_loop)]
pub fn ros34pw2<F, S>(
    f: &mut F,
    solve: &mut S,
    y: &[f64],
    k1: &[f64],
    h: f64,
    tolerance: f64,
) -> Result<Trial, Error>
where
    F: FnMut(&[f64]) -> Result<Vec<f64>, Error>,
    S: FnMut(&[f64]) -> Result<Vec<f64>, Error>,
{
    let t = Transformed::new();
    let mut u: Vec<Vec<f64>> = Vec::with_capacity(STAGES);
    for i in 0..STAGES {
        let mut rhs = if i == 0 {
            k1.to_vec()
        } else {
            let mut stage = y.to_vec();
            for (j, uj) in u.iter().enumerate() {
                let a = t.a[i][j];
                if a != 0.0 {
                    stage.iter_mut().zip(uj).for_each(|(s, v)| *s += a * v);
                }
            }
            f(&stage)?
        };
        for (j, uj) in u.iter().enumerate() {
            let c = t.c[i][j] / h;
            rhs.iter_mut().zip(uj).for_each(|(r, v)| *r += c * v);
        }
        u.push(solve(&rhs)?);
    }
    let mut y1 = y.to_vec();
    let mut error = 0.0f64;
    for (k, y1k) in y1.iter_mut().enumerate() {
        let (mut step, mut difference) = (0.0, 0.0);
        for i in 0..STAGES {
            step += t.m[i] * u[i][k];
            difference += (t.m[i] - t.m_hat[i]) * u[i][k];
        }
        *y1k += step;
        error = error.max(difference.abs());
    }

    Ok(Trial {
        y: y1,
        error: error / tolerance,
        derivative: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The classical order conditions up to order 3 in the α, β = α + Γ
    /// form (Hairer & Wanner, *Solving ODEs II*, Table IV.7.1), and order 2
    /// of the embedded weights. With `β'_i = Σ_{j<i} β_ij` and
    /// `α_i = Σ_j α_ij`: Σb = 1, Σ b β' = 1/2 − γ, Σ b α² = 1/3,
    /// Σ b_i β_ij β'_j = 1/6 − γ + γ².
    #[test]
    fn coefficients_satisfy_the_order_conditions() {
        let beta = |i: usize, j: usize| ALPHA[i][j] + GAMMA_LOWER[i][j];
        let beta_row = |i: usize| (0..i).map(|j| beta(i, j)).sum::<f64>();
        let alpha_row = |i: usize| ALPHA[i].iter().sum::<f64>();
        for (w, order) in [(&B, 3), (&B_HAT, 2)] {
            let sum: f64 = w.iter().sum();
            assert!((sum - 1.0).abs() < 1e-14, "Σb = {sum}");
            let second: f64 = (0..STAGES).map(|i| w[i] * beta_row(i)).sum();
            assert!((second - (0.5 - GAMMA)).abs() < 1e-14, "order 2: {second}");
            if order == 3 {
                let third_a: f64 = (0..STAGES).map(|i| w[i] * alpha_row(i).powi(2)).sum();
                assert!((third_a - 1.0 / 3.0).abs() < 1e-14, "Σbα² = {third_a}");
                let third_b: f64 = (0..STAGES)
                    .map(|i| w[i] * (0..i).map(|j| beta(i, j) * beta_row(j)).sum::<f64>())
                    .sum();
                let expected = 1.0 / 6.0 - GAMMA + GAMMA * GAMMA;
                assert!((third_b - expected).abs() < 1e-14, "Σbββ = {third_b}");
            }
        }
    }

    /// y' = −y − y³/2, y(0) = 1 (nonlinear), with three Jacobians: the
    /// exact one, none (J = 0) and a wrong one (J = −5): a W-method keeps
    /// its order 3 with each. Halving h divides the error at t = 1 by
    /// about 8 (within a factor 1.5 either way, the asymptotic regime at
    /// these steps).
    #[test]
    fn order_three_with_any_jacobian() {
        fn f(y: &[f64]) -> Result<Vec<f64>, Error> {
            Ok(vec![-y[0] - 0.5 * y[0].powi(3)])
        }
        let exact = {
            // y(t) = 1/√(e^{2t}(1 + 1/2) − 1/2): from the Bernoulli form.
            let e = (2.0f64).exp();
            1.0 / (1.5 * e - 0.5).sqrt()
        };
        for jacobian in ["exact", "none", "wrong"] {
            let error = |n: usize| {
                let h = 1.0 / n as f64;
                let mut y = vec![1.0];
                for _ in 0..n {
                    let j = match jacobian {
                        "exact" => -1.0 - 1.5 * y[0] * y[0],
                        "none" => 0.0,
                        _ => -5.0,
                    };
                    let hg = diagonal_step(h);
                    let mut solve = |r: &[f64]| Ok(vec![r[0] / (1.0 / hg - j)]);
                    let k1 = f(&y).unwrap();
                    y = ros34pw2(&mut f, &mut solve, &y, &k1, h, 1.0).unwrap().y;
                }
                (y[0] - exact).abs()
            };
            let p = (error(16) / error(32)).log2();
            assert!((p - 3.0).abs() < 0.6, "{jacobian} Jacobian: order {p}");
        }
    }

    /// y' = λ y with λ h = −10⁶ and the exact Jacobian: L-stability damps
    /// the stiff component to (nearly) nothing in one step, where an
    /// explicit method would multiply it by 10⁶.
    #[test]
    fn stiff_component_is_damped() {
        let lambda = -1e6;
        let mut f = |y: &[f64]| -> Result<Vec<f64>, Error> { Ok(vec![lambda * y[0]]) };
        let h = 1.0;
        let hg = diagonal_step(h);
        let mut solve = |r: &[f64]| Ok(vec![r[0] / (1.0 / hg - lambda)]);
        let trial = ros34pw2(&mut f, &mut solve, &[1.0], &[lambda], h, 1.0).unwrap();
        assert!(trial.y[0].abs() < 1e-5, "R(−10⁶) = {}", trial.y[0]);
    }
}
