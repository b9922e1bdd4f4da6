//! Time integrators (docs/MODEL.md §6), each a single step of a given size with
//! an error estimate; [`Controller`] turns estimates into step sizes.
//!
//! * Dormand–Prince 5(4) (Dormand & Prince 1980; Hairer, Nørsett & Wanner,
//!   *Solving ODEs I*, §II.5): the default for the overdamped model.
//! * Bogacki–Shampine 3(2) (Bogacki & Shampine 1989), first same as last:
//!   three products a step, for products that carry the tree's error.
//! * Rosenbrock–W ROS34PW2 3(2) ([`super::rosenbrock`]): contacts
//!   linearly implicit, so that their stiffness does not set the step.
//! * Runge–Kutta–Gill 4 with step doubling (thesis §3.3.1–3.3.2; Press et
//!   al., *Numerical Recipes* §16.2): kept to reproduce the thesis.
//! * Implicit drag (docs/MODEL.md §5), extrapolated to fourth order: the
//!   inertial model, stable for steps far larger than the Stokes number.

use super::system::{System, WorkStats};
use crate::error::Error;
use crate::operator::{Blocks, DenseMobility, Operator, TreeMobility};
use crate::scene::Method;
use crate::solver::{self, Diagonal, GmresParams, LinearOperator, lu};
use serde::{Deserialize, Serialize};

/// The integrator of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// Dormand–Prince 5(4), embedded error estimate (overdamped).
    DormandPrince,
    /// Bogacki–Shampine 3(2), embedded error estimate (overdamped).
    BogackiShampine,
    /// Rosenbrock–W ROS34PW2 3(2), contacts linearly implicit (overdamped).
    RosenbrockW,

    /// Runge–Kutta–Gill 4 with step doubling, as in the thesis (overdamped).
    RungeKuttaGill,
    /// Implicit drag, first order, extrapolated to fourth order (inertial).
    ImplicitDrag,
}

impl Scheme {
    /// Exponents of the step-size controller: `h ← h · S · err^(−e)`, growing
    /// and shrinking (1/(order + 1) of the error estimate, docs/MODEL.md §6
    /// for the thesis's 0.20 / 0.25).
    fn exponents(self) -> (f64, f64) {
        match self {
            Self::DormandPrince => (0.2, 0.2),
            // Second-order error estimates: 1/3.
            Self::BogackiShampine | Self::RosenbrockW => (1.0 / 3.0, 1.0 / 3.0),
            Self::RungeKuttaGill => (0.2, 0.25),
            // Not used: the extrapolation chooses its own steps and orders
            // (`choose_columns`); 1/(order 4) for completeness.
            Self::ImplicitDrag => (0.25, 0.25),
        }
    }
}

impl Scheme {
    /// Where the explicit schemes' stability region meets the negative
    /// real axis, `h λ` (Hairer & Wanner, *Solving ODEs II*, §IV.2:
    /// Dormand–Prince 5(4) about 3.31, Bogacki–Shampine 3(2) about 2.51);
    /// unbounded for the implicit ones.
    pub fn stability_limit(self) -> f64 {
        match self {
            Self::DormandPrince => 3.31,
            Self::BogackiShampine => 2.51,
            Self::RungeKuttaGill => 2.78,
            Self::RosenbrockW | Self::ImplicitDrag => f64::INFINITY,
        }
    }
}

/// The step-size controller: safety factor 0.9 (the thesis's S "slightly
/// below 1"), growth at most 5× and shrinkage at most 10× per step.
#[derive(Clone, Copy, Debug)]
pub struct Controller {
    /// The scheme whose exponents the controller uses.
    pub scheme: Scheme,
}

impl Controller {
    const SAFETY: f64 = 0.9;
    const MAX_GROWTH: f64 = 5.0;
    const MAX_SHRINK: f64 = 0.1;

    /// The scaled error for which [`Self::next`] shrinks a step by
    /// `factor` (< 1): `SAFETY · err^(−shrink) = factor`.
    pub fn error_shrinking_by(&self, factor: f64) -> f64 {
        let (_, shrink) = self.scheme.exponents();
        (Self::SAFETY / factor).powf(1.0 / shrink)
    }

    /// The next step after a step of size `h` with scaled error `err`
    /// (accepted when `err ≤ 1`).
    pub fn next(&self, h: f64, err: f64) -> f64 {
        let (grow, shrink) = self.scheme.exponents();
        if err <= 1.0 {
            let factor = if err == 0.0 {
                Self::MAX_GROWTH
            } else {
                Self::SAFETY * err.powf(-grow)
            };
            h * factor.min(Self::MAX_GROWTH)
        } else {
            h * (Self::SAFETY * err.powf(-shrink)).max(Self::MAX_SHRINK)
        }
    }
}

/// `y + Σ c_k v_k`.
fn combine(y: &[f64], terms: &[(f64, &[f64])]) -> Vec<f64> {
    let mut out = y.to_vec();
    for (c, v) in terms {
        if *c != 0.0 {
            for (o, x) in out.iter_mut().zip(v.iter()) {
                *o += c * x;
            }
        }
    }
    out
}

/// Largest component of `e`, scaled by the absolute tolerance.
fn scaled_max(e: impl Iterator<Item = f64>, tolerance: f64) -> f64 {
    e.fold(0.0f64, |m, x| m.max(x.abs())) / tolerance
}

/// A trial step: the new state, its scaled error estimate (accepted when
/// ≤ 1) and, when the scheme computed it anyway, the derivative at the new
/// state (Dormand–Prince's "first same as last").
pub struct Trial {
    /// The state after the step.
    pub y: Vec<f64>,
    /// The error estimate scaled by the tolerance (≤ 1: accept).
    pub error: f64,
    /// The derivative at the new state, when the scheme has it (first same as last).
    pub derivative: Option<Vec<f64>>,
}

/// One Dormand–Prince 5(4) step of size `h` from `y` with `k1 = f(y)`:
/// the fifth-order solution, with `y5 − y4` as the error estimate.
pub fn dormand_prince<F>(
    f: &mut F,
    y: &[f64],
    k1: &[f64],
    h: f64,
    tolerance: f64,
) -> Result<Trial, Error>
where
    F: FnMut(&[f64]) -> Result<Vec<f64>, Error>,
{
    let k2 = f(&combine(y, &[(h / 5.0, k1)]))?;
    let k3 = f(&combine(y, &[(h * 3.0 / 40.0, k1), (h * 9.0 / 40.0, &k2)]))?;
    let k4 = f(&combine(
        y,
        &[
            (h * 44.0 / 45.0, k1),
            (-h * 56.0 / 15.0, &k2),
            (h * 32.0 / 9.0, &k3),
        ],
    ))?;
    let k5 = f(&combine(
        y,
        &[
            (h * 19372.0 / 6561.0, k1),
            (-h * 25360.0 / 2187.0, &k2),
            (h * 64448.0 / 6561.0, &k3),
            (-h * 212.0 / 729.0, &k4),
        ],
    ))?;
    let k6 = f(&combine(
        y,
        &[
            (h * 9017.0 / 3168.0, k1),
            (-h * 355.0 / 33.0, &k2),
            (h * 46732.0 / 5247.0, &k3),
            (h * 49.0 / 176.0, &k4),
            (-h * 5103.0 / 18656.0, &k5),
        ],
    ))?;
    let y5 = combine(
        y,
        &[
            (h * 35.0 / 384.0, k1),
            (h * 500.0 / 1113.0, &k3),
            (h * 125.0 / 192.0, &k4),
            (-h * 2187.0 / 6784.0, &k5),
            (h * 11.0 / 84.0, &k6),
        ],
    );
    let k7 = f(&y5)?;
    // y5 − y4 = h Σ (b_k − b*_k) k_k.
    let e = [
        71.0 / 57600.0,
        -71.0 / 16695.0,
        71.0 / 1920.0,
        -17253.0 / 339200.0,
        22.0 / 525.0,
        -1.0 / 40.0,
    ];
    let ks = [k1, &k3[..], &k4[..], &k5[..], &k6[..], &k7[..]];
    let error = scaled_max(
        (0..y.len()).map(|i| h * (0..6).map(|s| e[s] * ks[s][i]).sum::<f64>()),
        tolerance,
    );
    Ok(Trial {
        y: y5,
        error,
        derivative: Some(k7),
    })
}

/// One Bogacki–Shampine 3(2) step of size `h` from `y` with `k1 = f(y)`
/// (Bogacki & Shampine, *Appl. Math. Lett.* 2, 321–325, 1989): the
/// third-order solution, `y₃ − y₂` as the error estimate, and `f(y₃)`
/// handed on as the next step's `k1` (three new products a step).
pub fn bogacki_shampine<F>(
    f: &mut F,
    y: &[f64],
    k1: &[f64],
    h: f64,
    tolerance: f64,
) -> Result<Trial, Error>
where
    F: FnMut(&[f64]) -> Result<Vec<f64>, Error>,
{
    let k2 = f(&combine(y, &[(h / 2.0, k1)]))?;
    let k3 = f(&combine(y, &[(h * 3.0 / 4.0, &k2)]))?;
    let y3 = combine(
        y,
        &[(h * 2.0 / 9.0, k1), (h / 3.0, &k2), (h * 4.0 / 9.0, &k3)],
    );
    let k4 = f(&y3)?;
    // y₃ − y₂ = h (−5/72 k1 + 1/12 k2 + 1/9 k3 − 1/8 k4).
    let error = scaled_max(
        (0..y.len()).map(|i| h * (-5.0 / 72.0 * k1[i] + k2[i] / 12.0 + k3[i] / 9.0 - k4[i] / 8.0)),
        tolerance,
    );
    Ok(Trial {
        y: y3,
        error,
        derivative: Some(k4),
    })
}

/// One classical Runge–Kutta–Gill step (thesis §3.3.1) of size `h` from `y`
/// with `k1 = f(y)`.
pub fn runge_kutta_gill<F>(f: &mut F, y: &[f64], k1: &[f64], h: f64) -> Result<Vec<f64>, Error>
where
    F: FnMut(&[f64]) -> Result<Vec<f64>, Error>,
{
    let r = std::f64::consts::FRAC_1_SQRT_2;
    let k2 = f(&combine(y, &[(h / 2.0, k1)]))?;
    let k3 = f(&combine(y, &[(h * (r - 0.5), k1), (h * (1.0 - r), &k2)]))?;
    let k4 = f(&combine(y, &[(-h * r, &k2), (h * (1.0 + r), &k3)]))?;
    Ok(combine(
        y,
        &[
            (h / 6.0, k1),
            (h * (2.0 - 2.0 * r) / 6.0, &k2),
            (h * (2.0 + 2.0 * r) / 6.0, &k3),
            (h / 6.0, &k4),
        ],
    ))
}

/// Runge–Kutta–Gill with step doubling (thesis §3.3.2): one step of `h`
/// against two of `h/2`; their difference Δ in the first `measured`
/// components (the positions) estimates the error, and the result is
/// extrapolated, `y_{h/2} + Δ/15` (fifth order).
pub fn runge_kutta_gill_doubled<F>(
    f: &mut F,
    y: &[f64],
    k1: &[f64],
    h: f64,
    tolerance: f64,
    measured: usize,
) -> Result<Trial, Error>
where
    F: FnMut(&[f64]) -> Result<Vec<f64>, Error>,
{
    let big = runge_kutta_gill(f, y, k1, h)?;
    let mid = runge_kutta_gill(f, y, k1, h / 2.0)?;
    let k_mid = f(&mid)?;
    let small = runge_kutta_gill(f, &mid, &k_mid, h / 2.0)?;
    let error = scaled_max(
        small[..measured].iter().zip(&big).map(|(s, b)| s - b),
        tolerance,
    );
    let y = small
        .iter()
        .zip(&big)
        .map(|(s, b)| s + (s - b) / 15.0)
        .collect();
    Ok(Trial {
        y,
        error,
        derivative: None,
    })
}

/// The mobility of one configuration, frozen for an implicit-drag step:
/// always the matrix-free operator (for GMRES), the assembled matrix too
/// when the scene asks for dense LU, and the overdamped velocities
/// `U = M [F_ext; 0]` of the configuration's forces.
pub struct FrozenMobility {
    direct: Operator,
    dense: Option<DenseMobility>,
    overdamped: Vec<f64>,
}

impl FrozenMobility {
    /// Builds the operators at `x` (the step's tree `step` refitted to `x`,
    /// or exact sums) and takes the product with its forces.
    pub fn new(
        system: &System,
        x: &[f64],
        step: Option<&TreeMobility>,
        blocks: Blocks,
        method: Method,
        work: &mut WorkStats,
    ) -> Result<Self, Error> {
        let p = system.particles(x);
        let dense = match method {
            Method::Gmres => None,
            Method::Lu => {
                lu::check_fits(2 * DenseMobility::required_bytes(p.len(), blocks))?;
                Some(DenseMobility::assemble(&p, blocks))
            }
        };
        let direct = system.far_field().stage_operator(step, &p, blocks);
        let mut load = system.external_forces(&p);
        load.resize(blocks.dim(p.len()), 0.0);
        let mut overdamped = vec![0.0; load.len()];
        direct.apply(&load, &mut overdamped);
        work.operators += 1;
        work.products += 1;
        Ok(Self {
            direct,
            dense,
            overdamped,
        })
    }
}

/// `A v = v + M (S v) / h`, the matrix of the implicit drag step
/// (docs/MODEL.md §5), applied matrix-free.
struct ImplicitDragOperator<'a> {
    mobility: &'a Operator,
    /// `S / h`: Stokes numbers (and rotational inertias) over the step.
    inertia_over_h: Vec<f64>,
}

impl LinearOperator for ImplicitDragOperator<'_> {
    fn dim(&self) -> usize {
        self.mobility.dim()
    }

    fn apply(&self, x: &[f64], y: &mut [f64]) {
        let sx: Vec<f64> = x
            .iter()
            .zip(&self.inertia_over_h)
            .map(|(x, s)| x * s)
            .collect();
        self.mobility.apply(&sx, y);
        for (y, x) in y.iter_mut().zip(x) {
            *y += x;
        }
    }
}

/// The inertial state at one instant: positions (3N) and the generalised
/// velocity (3N, or 6N `[V, Ω]` with rotation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InertialState {
    /// Positions, 3N.
    pub x: Vec<f64>,
    /// Velocities, 3N, then angular velocities with rotation.
    pub v: Vec<f64>,
    /// The mean acceleration `δ/dt` of `v` over the implicit-drag substep
    /// that ended here (zeros at the start): where the next solve starts,
    /// since along a smooth trajectory the change of the velocity over a
    /// substep is nearly its size times this.
    pub acceleration: Vec<f64>,
}

impl InertialState {
    /// At rest-or-moving `v`, with no acceleration known yet.
    pub fn new(x: Vec<f64>, v: Vec<f64>) -> Self {
        let acceleration = vec![0.0; v.len()];
        Self { x, v, acceleration }
    }
}

/// What the inertial equations need besides the state.
pub struct InertialParams<'a> {
    /// Translation alone, or translation and rotation.
    pub blocks: Blocks,
    /// GMRES on the matrix-free operator, or dense LU.
    pub method: Method,
    /// Diagonal inertia `S`: `St_k` on translation rows, `J_k` on rotation rows.
    pub inertia: &'a [f64],
    /// The GMRES parameters of every implicit solve.
    pub gmres: &'a GmresParams,
    /// Largest estimated position error per step, a_ref.
    pub tolerance: f64,
}

/// One implicit-drag step (docs/MODEL.md §5) of size `h`, the mobility frozen at
/// the step's start: `(I + M S/h) V⁺ = M (F_ext + S V/h)`, `x⁺ = x + h V⁺`.
/// Written for the change `δ = V⁺ − V`, the system is
/// `(I + M S/h) δ = U − V` with `U = M F_ext` the overdamped velocity, whose
/// right-hand side costs no product and is small once the spheres have
/// relaxed to their terminal motion. GMRES is right-preconditioned by the
/// inverse of the diagonal of `I + M S/h`; with dense LU, `I + M S/h` is
/// assembled and factored instead.
///
/// GMRES starts from `δ = h · acceleration` and stops once the residual's
/// 2-norm is below `residual_allowance` (see [`drag_residual_allowance`]) or
/// the [solver] tolerance relative to the velocities, whichever is looser.
pub fn implicit_drag(
    system: &System,
    frozen: &FrozenMobility,
    state: &InertialState,
    h: f64,
    params: &InertialParams,
    residual_allowance: f64,
    work: &mut WorkStats,
) -> Result<InertialState, Error> {
    let n = system.len();
    let inertia_over_h: Vec<f64> = params.inertia.iter().map(|s| s / h).collect();
    let rhs: Vec<f64> = frozen
        .overdamped
        .iter()
        .zip(&state.v)
        .map(|(u, v)| u - v)
        .collect();
    let delta = match &frozen.dense {
        Some(dense) => solve_dense(dense, 1.0, &inertia_over_h, &rhs)?,
        None => {
            let solve = DragSolve {
                inertia_over_h,
                rhs: &rhs,
                start: state.acceleration.iter().map(|a| a * h).collect(),
                residual_allowance,
            };
            solve_gmres(system, frozen, solve, state, params, work)?
        }
    };
    let mut v: Vec<f64> = state.v.iter().zip(&delta).map(|(v, d)| v + d).collect();
    system.confine(&mut v[..3 * n], true);
    if params.blocks.rotation() {
        system.confine(&mut v[3 * n..], false);
    }
    let x = state
        .x
        .iter()
        .zip(&v[..3 * n])
        .map(|(x, v)| x + h * v)
        .collect();
    let acceleration = delta.iter().map(|d| d / h).collect();
    Ok(InertialState { x, v, acceleration })
}

/// The diagonal of the mobility, `dim` rows (translation, then rotation):
/// the radii do not move, so the scene's serve every configuration.
fn self_mobility(system: &System, dim: usize) -> Vec<f64> {
    let n = system.len();
    let radius = &system.scene.particles.radius;
    (0..dim)
        .map(|r| {
            let a = radius[(r % (3 * n)) / 3];
            if r < 3 * n {
                crate::kernel::self_translation(a)
            } else {
                crate::kernel::self_rotation(a)
            }
        })
        .collect()
}

/// The right-hand side of the inertial equations for an explicit scheme
/// (docs/MODEL.md §5; thesis eqs. 27–29), `y = [x, V]`:
/// `dx/dt = V` (translation) and `S dV/dt = F_ext − M⁻¹ V = M⁻¹ (U − V)`,
/// `U = M [F_ext; 0]` the overdamped velocities: one resistance solve per
/// evaluation, by dense LU or by GMRES at the [solver] tolerance
/// (relative to `‖U − V‖`), preconditioned by the inverse self mobility.
pub fn inertial_derivative(
    system: &System,
    y: &[f64],
    step: Option<&TreeMobility>,
    params: &InertialParams,
    work: &mut WorkStats,
) -> Result<Vec<f64>, Error> {
    let positions = 3 * system.len();
    let (x, v) = y.split_at(positions);
    let frozen = FrozenMobility::new(system, x, step, params.blocks, params.method, work)?;
    let rhs: Vec<f64> = frozen
        .overdamped
        .iter()
        .zip(v)
        .map(|(u, v)| u - v)
        .collect();
    let excess = match &frozen.dense {
        Some(dense) => solve_dense(dense, 0.0, &vec![1.0; rhs.len()], &rhs)?,
        None => {
            let precondition = Diagonal(
                self_mobility(system, rhs.len())
                    .iter()
                    .map(|m| 1.0 / m)
                    .collect(),
            );
            let mut force = vec![0.0; rhs.len()];
            let info = solver::gmres(
                &frozen.direct,
                &precondition,
                &rhs,
                &mut force,
                params.gmres,
            )?;
            work.products += info.products as u64;
            work.gmres_iterations += info.iterations as u64;
            work.gmres_max_iterations = work.gmres_max_iterations.max(info.iterations as u64);
            force
        }
    };
    let mut acceleration: Vec<f64> = excess
        .iter()
        .zip(params.inertia)
        .map(|(g, s)| g / s)
        .collect();
    system.confine(&mut acceleration[..positions], true);
    if params.blocks.rotation() {
        system.confine(&mut acceleration[positions..], false);
    }
    let mut derivative = v[..positions].to_vec();
    derivative.extend(acceleration);
    Ok(derivative)
}

/// Solves `(c I + M D) u = rhs`, `D = diag(scale)`, by assembling the
/// matrix column by column, `A_rc = c δ_rc + M_rc d_c`, and factoring it
/// (the dense reference): `(I + M S/h) δ = U − V` for an implicit-drag
/// step, `M g = U − V` (c = 0, D = I) for the explicit inertial equations.
fn solve_dense(
    dense: &DenseMobility,
    identity: f64,
    scale: &[f64],
    rhs: &[f64],
) -> Result<Vec<f64>, Error> {
    let dim = dense.dim();
    let m = dense.as_faer();
    let mut a = vec![0.0; dim * dim];
    for (c, (column, d)) in a.chunks_exact_mut(dim).zip(scale).enumerate() {
        for (r, entry) in column.iter_mut().enumerate() {
            *entry = m[(r, c)] * d;
        }
        column[c] += identity;
    }
    Ok(lu::DenseLu::factor(a, dim)?.solve(rhs))
}

/// The share of a step's position tolerance that its implicit-drag solves
/// may spend (the rest is the integrator's own truncation error).
pub const DRAG_SOLVE_SHARE: f64 = 0.1;

/// The 2-norm of the implicit-drag residual below which the solves of one
/// extrapolated step of size `h` over `columns` columns cannot move the
/// positions by more than [`DRAG_SOLVE_SHARE`] of the step tolerance (r.m.s.
/// over the 3N coordinates).
///
/// A residual `r` of `(I + M S/dt) δ = U − V` makes the computed `V⁺` the
/// exact implicit-drag velocity for the overdamped velocity `U + r`: a
/// velocity forcing that the drag passes on with unit gain at zero
/// frequency, so the displacement it causes, now and in the steps after,
/// is at most `dt r`. The `n` substeps of a column add up to `h r`, and the
/// extrapolation combines the columns with weights whose absolute sum is
/// the Lebesgue constant Λ ([`lebesgue_constant`]): the step's position
/// error from its solves is at most `Λ h r`. Asking for an r.m.s. share `s`
/// of the tolerance `tol` over the `3N` coordinates gives
/// `‖r‖₂ ≤ s tol √(3N) / (Λ h)`.
pub fn drag_residual_allowance(tolerance: f64, coordinates: usize, h: f64, columns: usize) -> f64 {
    DRAG_SOLVE_SHARE * tolerance * (coordinates as f64).sqrt() / (lebesgue_constant(columns) * h)
}

/// The absolute sum of the weights with which the Aitken–Neville scheme over
/// the first `columns` counts of [`EXTRAPOLATION_SUBSTEPS`] combines the
/// columns' first entries (polynomial extrapolation in `h/n_j` to 0):
/// `Σ_j |Π_{i≠j} n_j / (n_j − n_i)|`; 3, 9 and 28⅓ for 2, 3 and 4 columns.
pub fn lebesgue_constant(columns: usize) -> f64 {
    let n = &EXTRAPOLATION_SUBSTEPS[..columns.clamp(1, EXTRAPOLATION_SUBSTEPS.len())];
    n.iter()
        .map(|&nj| {
            n.iter()
                .filter(|&&ni| ni != nj)
                .map(|&ni| nj as f64 / (nj as f64 - ni as f64))
                .product::<f64>()
                .abs()
        })
        .sum()
}

/// One implicit-drag system to solve, where its solve starts and where it
/// may stop.
struct DragSolve<'a> {
    /// `S/h`, the diagonal.
    inertia_over_h: Vec<f64>,
    /// `U − V`.
    rhs: &'a [f64],
    /// The starting `δ`.
    start: Vec<f64>,
    /// [`drag_residual_allowance`].
    residual_allowance: f64,
}

/// Solves `(I + M S/h) δ = rhs` by GMRES from `solve.start`.
///
/// The residual of the δ-system is that of the system for `V⁺` itself, so
/// the [solver] tolerance is applied as it would be there: relative to the
/// size of the velocities, `max(‖U‖, ‖V‖)`, not to `‖rhs‖ = ‖U − V‖`, which
/// is O(St) once the spheres have relaxed. GMRES stops at the looser of that
/// and the step's allowance: digits beyond it no step can use.
fn solve_gmres(
    system: &System,
    frozen: &FrozenMobility,
    solve: DragSolve,
    state: &InertialState,
    params: &InertialParams,
    work: &mut WorkStats,
) -> Result<Vec<f64>, Error> {
    let DragSolve {
        inertia_over_h,
        rhs,
        start: mut delta,
        residual_allowance,
    } = solve;
    let self_mobility = self_mobility(system, rhs.len());
    let precondition = Diagonal(
        inertia_over_h
            .iter()
            .zip(&self_mobility)
            .map(|(s, m)| 1.0 / (1.0 + m * s))
            .collect(),
    );
    let op = ImplicitDragOperator {
        mobility: &frozen.direct,
        inertia_over_h,
    };
    let scale = solver::norm(&frozen.overdamped).max(solver::norm(&state.v));
    let stop = (params.gmres.tolerance * scale).max(residual_allowance);
    let gmres = GmresParams {
        tolerance: (stop / solver::norm(rhs)).min(1.0),
        ..*params.gmres
    };
    let info = solver::gmres(&op, &precondition, rhs, &mut delta, &gmres)?;
    work.products += info.products as u64;
    work.gmres_iterations += info.iterations as u64;
    work.gmres_max_iterations = work.gmres_max_iterations.max(info.iterations as u64);
    Ok(delta)
}

/// Substep counts of the implicit-drag extrapolation (the harmonic
/// sequence of Deuflhard's linearly implicit Euler extrapolation; Hairer &
/// Wanner, *Solving ODEs II*, §IV.9). `k` columns cost 1 + 2 + … + k
/// solves per step and give order `k`; [`choose_columns`] picks `k` step by
/// step.
pub const EXTRAPOLATION_SUBSTEPS: [usize; 4] = [1, 2, 3, 4];

/// Columns a run starts with (the most, and the most accurate).
pub const START_COLUMNS: usize = EXTRAPOLATION_SUBSTEPS.len();

/// Implicit drag with extrapolation over `columns` (2 to 4) columns: the
/// step `h` taken as `n_j` implicit substeps for each of the first
/// `columns` counts of [`EXTRAPOLATION_SUBSTEPS`] (the mobility rebuilt at
/// every substep), combined by the Aitken–Neville scheme for an error
/// expansion in powers of `h`,
/// `T_{j,k+1} = T_{j,k} + (T_{j,k} − T_{j−1,k}) / (n_j / n_{j−k} − 1)`.
/// Returns the highest diagonal entry and, for every row `j ≥ 1`, the
/// scaled position difference `T_{j,j} − T_{j,j−1}`: the error estimate of
/// order `j + 1` in `h` of stopping at row `j − 1`.
pub fn implicit_drag_extrapolated(
    system: &System,
    state: &InertialState,
    h: f64,
    columns: usize,
    params: &InertialParams,
    tree_anchor: &mut Option<Vec<f64>>,
    work: &mut WorkStats,
) -> Result<(InertialState, Vec<f64>), Error> {
    let tolerance = params.tolerance;
    let columns = columns.clamp(2, EXTRAPOLATION_SUBSTEPS.len());
    // One tree per step (kept over steps while accurate), refitted at every
    // substep, as the overdamped stages do: the substeps then see one
    // smooth velocity field.
    let step = system
        .step_tree(&state.x, params.blocks, tree_anchor)
        .map(|(tree, rebuilt)| {
            work.trees_rebuilt += u64::from(rebuilt);
            tree
        });
    let step = step.as_ref();
    let mobility = FrozenMobility::new(system, &state.x, step, params.blocks, params.method, work)?;
    let positions = state.x.len();
    let allowance = drag_residual_allowance(tolerance, positions, h, columns);
    let mut latest_acceleration = state.acceleration.clone();

    // Row j of the table: the flat [x, v] of T_{j,1}, …, T_{j,j}.
    let mut table: Vec<Vec<Vec<f64>>> = Vec::new();
    let mut errors = Vec::new();
    for (j, &substeps) in EXTRAPOLATION_SUBSTEPS[..columns].iter().enumerate() {
        let dt = h / substeps as f64;
        let mut s = state.clone();
        // Every solve starts from the latest acceleration, the last column's.
        s.acceleration = latest_acceleration.clone();
        for substep in 0..substeps {
            let m = if substep == 0 {
                None
            } else {
                Some(FrozenMobility::new(
                    system,
                    &s.x,
                    step,
                    params.blocks,
                    params.method,
                    work,
                )?)
            };
            let frozen = m.as_ref().unwrap_or(&mobility);
            s = implicit_drag(system, frozen, &s, dt, params, allowance, work)?;
        }
        latest_acceleration.clone_from(&s.acceleration);
        let mut row = vec![[s.x, s.v].concat()];
        for k in 0..j {
            let ratio = substeps as f64 / EXTRAPOLATION_SUBSTEPS[j - k - 1] as f64 - 1.0;
            let next = row[k]
                .iter()
                .zip(&table[j - 1][k])
                .map(|(t, below)| t + (t - below) / ratio)
                .collect();
            row.push(next);
        }
        if j >= 1 {
            let (best, previous) = (&row[j], &row[j - 1]);
            errors.push(scaled_max(
                best[..positions]
                    .iter()
                    .zip(&previous[..positions])
                    .map(|(a, b)| a - b),
                tolerance,
            ));
        }
        table.push(row);
    }
    let best = table
        .pop()
        .and_then(|mut row| row.pop())
        .expect("two columns or more");
    Ok((
        InertialState {
            x: best[..positions].to_vec(),
            v: best[positions..].to_vec(),
            acceleration: latest_acceleration,
        },
        errors,
    ))
}

/// Step and order control of the extrapolation (after Hairer & Wanner,
/// *Solving ODEs II*, §IV.9, simplified): from the error estimates of a
/// step of size `h` with `columns` columns, the step each order would take
/// next, `h_j = h · 0.9 · err_j^(−1/(j+1))` (growth ≤ 5×, shrinkage ≤ 10×),
/// and the work of reaching it, `W_j = n_1 + … + n_{j+1}` solves. The next
/// step takes the order with the least work per unit time; when that is the
/// highest one tried and its error was well inside the tolerance, one more
/// column is tried. When a step is stability-bound (contacts, steps of the
/// order of the Stokes time) the low orders take the same steps for a
/// third of the work; when it is accuracy-bound the high ones win.
pub fn choose_columns(h: f64, errors: &[f64], columns: usize) -> (f64, usize) {
    let (mut best, mut best_rate) = (0, f64::INFINITY);
    let mut proposals = Vec::with_capacity(errors.len());
    for (k, &err) in errors.iter().enumerate() {
        let order = (k + 2) as f64;
        let factor = if err == 0.0 {
            5.0
        } else if err.is_finite() {
            (0.9 * err.powf(-1.0 / order)).clamp(0.1, 5.0)
        } else {
            0.1
        };
        let step = h * factor;
        let work: usize = EXTRAPOLATION_SUBSTEPS[..k + 2].iter().sum();
        let rate = work as f64 / step;
        proposals.push(step);
        if rate < best_rate {
            (best, best_rate) = (k, rate);
        }
    }
    let top = errors.len() - 1;
    let last_ok = errors[top] <= 1.0;
    let next_columns = if best == top && last_ok && errors[top] < 0.5 {
        (columns + 1).min(EXTRAPOLATION_SUBSTEPS.len())
    } else if last_ok {
        best + 2
    } else {
        // Rejected: retry with the same columns, a smaller step.
        columns
    };
    let next_step = if last_ok {
        proposals[best]
    } else {
        proposals[top]
    };
    (next_step, next_columns)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y' = −y, y(0) = 1: errors after integrating to t = 1 with fixed steps
    /// fall as h^p. Halving h must divide the error by about 2^p (within a
    /// factor 1.5 either way, for the asymptotic regime at these steps).
    fn observed_order(step: impl Fn(&[f64], f64) -> Vec<f64>) -> f64 {
        let error = |n: usize| {
            let h = 1.0 / n as f64;
            let mut y = vec![1.0];
            for _ in 0..n {
                y = step(&y, h);
            }
            (y[0] - (-1.0f64).exp()).abs()
        };
        (error(8) / error(16)).log2()
    }

    fn decay(y: &[f64]) -> Result<Vec<f64>, Error> {
        Ok(y.iter().map(|v| -v).collect())
    }

    #[test]
    fn dormand_prince_is_fifth_order() {
        let p = observed_order(|y, h| {
            dormand_prince(&mut decay, y, &decay(y).unwrap(), h, 1.0)
                .unwrap()
                .y
        });
        assert!((p - 5.0).abs() < 0.6, "order {p}");
    }

    #[test]
    fn bogacki_shampine_is_third_order_with_a_second_order_estimate() {
        let p = observed_order(|y, h| {
            bogacki_shampine(&mut decay, y, &decay(y).unwrap(), h, 1.0)
                .unwrap()
                .y
        });
        assert!((p - 3.0).abs() < 0.6, "order {p}");
        // The estimate of one step falls as h³ (local error of order 2).
        let estimate = |h: f64| {
            bogacki_shampine(&mut decay, &[1.0], &[-1.0], h, 1.0)
                .unwrap()
                .error
        };
        let q = (estimate(0.1) / estimate(0.05)).log2();
        assert!((q - 3.0).abs() < 0.3, "estimate order {q}");
    }

    #[test]
    fn runge_kutta_gill_is_fourth_order() {
        let p =
            observed_order(|y, h| runge_kutta_gill(&mut decay, y, &decay(y).unwrap(), h).unwrap());
        assert!((p - 4.0).abs() < 0.6, "order {p}");
    }

    #[test]
    fn step_doubling_with_extrapolation_is_fifth_order() {
        let p = observed_order(|y, h| {
            runge_kutta_gill_doubled(&mut decay, y, &decay(y).unwrap(), h, 1.0, y.len())
                .unwrap()
                .y
        });
        assert!((p - 5.0).abs() < 0.6, "order {p}");
    }

    #[test]
    fn implicit_drag_extrapolation_is_fourth_order() {
        // One sphere from rest with St = 1 (Re = 9/1.7): St dV/dt = −1 − V,
        // so z(1) = −1 + (1 − e^{−1}). Fixed steps, no error control.
        let scene = crate::scene::Scene::parse(
            "[fluid]\nreynolds = 5.294117647058823\n[physics]\ninertia = \"inertial\"\n\
             [[particle]]\nposition = [0.0, 0.0, 0.0]\n",
            std::path::Path::new("test.toml"),
        )
        .unwrap();
        let (far_field, first) = crate::operator::far_field::FarFieldChoice::choose(
            &scene.particles,
            Blocks::Translation,
            &scene.solver,
            &[],
        );
        let system = System::new(&scene, far_field, first);
        let st = crate::dynamics::model::stokes_numbers(&scene)[0];
        assert!((st - 1.0).abs() < 1e-15);
        let gmres = GmresParams::default();
        let params = InertialParams {
            blocks: Blocks::Translation,
            method: Method::Gmres,
            inertia: &[st; 3],
            gmres: &gmres,
            // No error control here, but the solves' stop follows the
            // tolerance: tight enough for the errors measured.
            tolerance: 1e-12,
        };
        let error = |n: usize| {
            let mut s = InertialState::new(vec![0.0; 3], vec![0.0; 3]);
            let mut work = WorkStats::default();
            for _ in 0..n {
                s = implicit_drag_extrapolated(
                    &system,
                    &s,
                    1.0 / n as f64,
                    START_COLUMNS,
                    &params,
                    &mut None,
                    &mut work,
                )
                .unwrap()
                .0;
            }
            (s.x[2] - (-1.0 + (1.0 - (-1.0f64).exp()))).abs()
        };
        let p = (error(4) / error(8)).log2();
        assert!((p - 4.0).abs() < 0.6, "order {p}");
    }

    #[test]
    fn lebesgue_constants_of_the_harmonic_extrapolation() {
        // Weights of polynomial extrapolation to 0 from h, h/2, h/3, h/4:
        // (−1, 2); (1/2, −4, 9/2); (−1/6, 4, −27/2, 32/3).
        for (columns, sum) in [(2, 3.0), (3, 9.0), (4, 85.0 / 3.0)] {
            assert!((lebesgue_constant(columns) - sum).abs() < 1e-12 * sum);
        }
    }

    /// The stated stability limits are where one step of `y' = λ y` stops
    /// damping: |R(hλ)| < 1 just inside, > 1 just outside (1% either way).
    #[test]
    fn stability_limits_are_where_the_explicit_steps_stop_damping() {
        type Step = fn(f64) -> f64;
        let cases: [(Scheme, Step); 3] = [
            (Scheme::DormandPrince, |z| {
                let mut f = |y: &[f64]| Ok(vec![z * y[0]]);
                dormand_prince(&mut f, &[1.0], &[z], 1.0, 1.0).unwrap().y[0]
            }),
            (Scheme::BogackiShampine, |z| {
                let mut f = |y: &[f64]| Ok(vec![z * y[0]]);
                bogacki_shampine(&mut f, &[1.0], &[z], 1.0, 1.0).unwrap().y[0]
            }),
            (Scheme::RungeKuttaGill, |z| {
                let mut f = |y: &[f64]| Ok(vec![z * y[0]]);
                runge_kutta_gill(&mut f, &[1.0], &[z], 1.0).unwrap()[0]
            }),
        ];
        for (scheme, amplification) in cases {
            let limit = scheme.stability_limit();
            assert!(
                amplification(-0.99 * limit).abs() < 1.0,
                "{scheme:?} inside"
            );
            assert!(
                amplification(-1.01 * limit).abs() > 1.0,
                "{scheme:?} outside"
            );
        }
    }

    #[test]
    fn controller_grows_and_shrinks_within_bounds() {
        let c = Controller {
            scheme: Scheme::DormandPrince,
        };
        assert_eq!(c.next(1.0, 0.0), 5.0);
        assert!((c.next(1.0, 1.0) - 0.9).abs() < 1e-15);
        assert_eq!(c.next(1.0, 1e12), 0.1);
    }
}
