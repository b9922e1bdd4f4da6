//! The resistance problem `M F = U` on the tree, solved to an asked
//! accuracy of the forces and torques (docs/MODEL.md §4 and §8).
//!
//! GMRES on the tree solves `M̃ F̃ = U` to a relative residual `τ`, and the
//! accuracy control makes `M̃` agree with `M` to a relative error `ε_op` on
//! any load. The true residual is then
//!
//! ```text
//! ‖U − M F̃‖ ≤ ‖U − M̃ F̃‖ + ‖(M̃ − M) F̃‖ ≤ (τ + ε_op) ‖U‖,
//! ```
//!
//! and the relative error of the solution of a system is at most its
//! condition number times its relative residual (Golub & Van Loan, §2.6):
//! with `A = M P` the right-preconditioned operator GMRES works on,
//!
//! ```text
//! ‖F̃ − F‖ / ‖F‖ ≲ κ(A) (τ + ε_op),    κ(A) = σ_max(A) / σ_min(A).
//! ```
//!
//! Both terms are amplified, but not alike, and the solve measures them:
//!
//! * **The residual** GMRES leaves lies mostly along the slow modes of `A`,
//!   and where the two-level preconditioner scales the collective modes
//!   down (they carry most of the force of a settling cloud), the forces'
//!   relative error is larger than that of the preconditioned unknowns
//!   which `κ(A)` bounds: on random clouds at volume fraction 10% it is
//!   about 90 times the relative residual at 4000 spheres, 190 at 2·10⁴,
//!   420 at 10⁵, where `κ(A)` is 22–28, 87 and 640 (docs/PERFORMANCE.md
//!   and docs/PERFORMANCE_HISTORY.md, "The resistance preconditioner's
//!   coarse matrix; one correction").
//! * **The operator's error** on the forces is measured on the operator's
//!   own error: the tree of order `p + 2` ([`REFERENCE_ORDER_STEP`]),
//!   whose error is several times smaller, gives `e = (M̃_p − M̃_{p+2}) F̃
//!   ≈ (M̃_p − M) F̃`. The accuracy control bounds the operator's error by
//!   its sampled error `ε_p` on the worst of the loads it checks
//!   (pseudo-random ones: on the smooth loads of a resistance solve the
//!   error is far smaller).
//!
//! With `r = U − M̃_p F̃` the residual of the forces GMRES returned, `r + e`
//! is what the forces leave of `U` under the finer operator, and the solve
//! solves the correction equation `M̃ δ = r + e` to
//! [`CORRECTION_TOLERANCE`] `c`, which gives the error `δ ≈ F − F̃` to
//! about that fraction, and adds it to the forces (one step of iterative
//! refinement, Higham, *Accuracy and Stability of Numerical Algorithms*,
//! ch. 12, toward the solution of the order-`p + 2` tree; one correction
//! for both parts, as the refinement is linear in its right-hand side:
//! two, one each, cost twice the iterations for the same forces). It takes
//! `a = (‖δ‖ / ‖F̃‖) / (‖r + e‖ / ‖U‖)` as the amplification of what GMRES
//! and the tree leave, and `b = a (‖e‖ / ‖U‖) / ε_p` as the forces' error
//! per unit of the accuracy asked of the tree, the tree's error being
//! amplified as the rest (measured at 2·10⁴ spheres: 5.5, where its own
//! correction solve gave 6.7). `κ(A)`, which GMRES's Arnoldi process
//! estimates as it goes ([`crate::solver::GmresInfo::singular_values`]),
//! is reported beside them.
//!
//! The error estimate of the refined forces is `c ‖δ‖ / ‖F̃‖ + b ε_{p+2}`,
//! `ε_{p+2}` the sampled error of the order-`p + 2` tree. The solve runs in
//! stages. Each gives half the asked accuracy `ε` to each term for the
//! amplifications known so far (the priors
//! [`residual_amplification_prior`] and [`OPERATOR_AMPLIFICATION_PRIOR`]
//! for the first): `τ = ε / (2 a c)` and `ε_op = ε / (2b)`, raises the
//! tree's order to meet `ε_op` (same cells and lists), continues GMRES from
//! the forces of the stage before, refines and measures; it stops when the
//! estimate is at most `ε`.

use crate::error::Error;
use crate::operator::far_field::{AccuracyControl, FarFieldReport, tree_params_for};
use crate::operator::{Blocks, TreeMobility};
use crate::particles::Particles;
use crate::precondition::ResistancePreconditioner;
use crate::solver::{self, GmresInfo, GmresParams, LinearOperator};
use serde::Serialize;
use std::time::Instant;

/// The residual's amplification `a` the first stage assumes at up to
/// [`PRIOR_SIZE`] spheres; above, it grows as the square root of their
/// number ([`residual_amplification_prior`]).
pub const RESIDUAL_AMPLIFICATION_PRIOR: f64 = 100.0;

/// The size of [`RESIDUAL_AMPLIFICATION_PRIOR`].
pub const PRIOR_SIZE: f64 = 4000.0;

/// The residual's amplification `a` the first stage assumes for `n`
/// spheres: `100 √(n / 4000)`, at least 100. Measured in random clouds at
/// volume fraction 10% (docs/PERFORMANCE_HISTORY.md, "The resistance
/// preconditioner's coarse matrix; one correction"): 76–98 at 4000 spheres,
/// 187 at 2·10⁴, 420 at 10⁵, growing like `N^0.47–0.5` as the slowest
/// collective modes the coarse space leaves slow down; a prior below the
/// measured value costs a second stage when the first one's estimate misses
/// the asked accuracy, as it did at 10⁵ with the constant 100.
pub fn residual_amplification_prior(n: usize) -> f64 {
    RESIDUAL_AMPLIFICATION_PRIOR * (n as f64 / PRIOR_SIZE).sqrt().max(1.0)
}

/// The operator error's amplification `b` the first stage assumes (module
/// documentation): measured about 1 in random clouds at volume fraction
/// 10%, so the first stage is rarely repeated for it.
pub const OPERATOR_AMPLIFICATION_PRIOR: f64 = 10.0;

/// The order of the tree that measures the operator's error is that of
/// the solve's tree plus this: its error is then smaller by the square of
/// the error's decay per order (0.26 to 0.52 by θ, src/operator/far_field.rs).
pub const REFERENCE_ORDER_STEP: u8 = 2;

/// The relative residual the correction equation is solved to: the
/// measured error is then good to about this fraction, which is all an
/// estimate needs, in a few iterations.
pub const CORRECTION_TOLERANCE: f64 = 0.1;

/// The accuracy asked of the tree in the correction solves' true
/// residuals: with the forces' error per unit of it about 1 to 10 (`b`,
/// module documentation), the corrections are then good to about 1%, well
/// within their tolerance [`CORRECTION_TOLERANCE`]. Their iterations relax
/// from that tolerance (`solve_on_tree`), so they take the loosest tree.
const CORRECTION_OPERATOR_ACCURACY: f64 = 1e-3;

/// The order the looser trees of a [`Ladder`] start their search from.
const LOWEST_ORDER: u8 = 1;

/// A [`Ladder`]'s accuracies step by this factor.
const RUNG_FACTOR: f64 = 10.0;

/// The loosest accuracy of a [`Ladder`]'s trees.
const LOOSEST_RUNG: f64 = 1e-2;

/// Stages at most; a stage after the first is needed only when the
/// measured amplifications exceed the assumed ones, and each stage assumes
/// what the last measured.
const MAX_STAGES: usize = 5;

/// The amplifications a later stage assumes are the measured ones times
/// this, for the spread of the measurement from stage to stage.
const AMPLIFICATION_MARGIN: f64 = 1.25;

/// The smallest accuracy asked of the operator: below it the tree's sums
/// lose more to rounding than they gain
/// ([`crate::operator::tree::MAX_ORDER`]).
const SMALLEST_SHARE: f64 = 1e-12;

/// How the solve met the asked accuracy of the forces, for the summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ForceAccuracy {
    /// The asked relative error of the forces and torques.
    pub asked: f64,
    /// `κ(A)` estimated by the Arnoldi process over every stage.
    pub condition_estimate: f64,
    /// The measured amplification `a` of what GMRES's residual and the
    /// tree's error leave of the velocities (relative) into the forces'
    /// relative error (the largest of the stages).
    pub amplification: f64,
    /// The forces' error `b` per unit of the tree's sampled error, the
    /// tree's share of what is left amplified by `a` (the largest of the
    /// stages).
    pub operator_amplification: f64,
    /// The GMRES tolerance (relative residual) of the last stage.
    pub tolerance: f64,
    /// The relative error the tree was made to meet in the last stage.
    pub operator_accuracy: f64,
    /// `c (‖δ‖ + ‖δ_e‖) / ‖F̃‖ + b ε_{p+2}`: the estimate of the forces'
    /// relative error.
    pub error_estimate: f64,
    /// Stages run.
    pub stages: usize,
}

/// What [`solve_on_tree`] returns: the forces, the tree of the last stage
/// (the operator of the reported residual), its report and the GMRES
/// totals over the stages.
pub struct TreeSolve {
    /// Forces and torques on the fluid.
    pub loads: Vec<f64>,
    /// The tree as the last stage used it.
    pub tree: TreeMobility,
    /// θ, order and sampled error of the last stage's tree.
    pub report: FarFieldReport,
    /// How the accuracy was met.
    pub accuracy: ForceAccuracy,
    /// Building the tree and its accuracy control's exact sums.
    pub setup_seconds: f64,
    /// Iterations over all stages, corrections included.
    pub iterations: usize,
    /// Restart cycles over all stages.
    pub cycles: usize,
    /// The residual history of every stage, one after the other.
    pub history: Vec<f64>,
}

/// The tree of a stage at its accuracy and at looser ones (factors of
/// [`RUNG_FACTOR`] up to [`LOOSEST_RUNG`]): the products of an inexact
/// Krylov solve ([`solver::gmres_relaxed`]) and of the corrections. Each
/// looser tree takes the opening angle [`tree_params_for`] gives its
/// accuracy where that is wider than the one before (its own lists on the
/// same cells, [`TreeMobility::with_angle`]: fewer pairs summed one by one,
/// the larger part of a product's time), or the lists of the one before
/// ([`TreeMobility::with_order`]), and the lowest order the accuracy
/// control finds to meet it. A rung is kept if its angle is wider or its
/// order lower than the one before's.
struct Ladder {
    /// (accuracy met, tree), from the most accurate.
    rungs: Vec<(f64, TreeMobility)>,
}

impl Ladder {
    fn new(tree: &TreeMobility, control: &AccuracyControl, accuracy: f64) -> Self {
        let mut rungs = vec![(accuracy, tree.with_order(tree.params().order))];
        let mut level = accuracy * RUNG_FACTOR;
        while level <= LOOSEST_RUNG {
            let last = &rungs[rungs.len() - 1].1;
            let (angle, theta) = (last.params().theta, tree_params_for(level).theta);
            let mut looser = if theta > angle {
                last.with_angle(theta, LOWEST_ORDER)
            } else {
                last.with_order(LOWEST_ORDER)
            };
            control.meet(&mut looser, level, String::new());
            if looser.params().theta > angle || looser.params().order < last.params().order {
                rungs.push((level, looser));
            }
            level *= RUNG_FACTOR;
        }
        Self { rungs }
    }

    /// Every rung: the operator of a stage's solve.
    fn all(&self) -> Rungs<'_> {
        Rungs(&self.rungs)
    }
}

/// Consecutive rungs of a [`Ladder`], as one operator: the first for the
/// accurate products, the cheapest within the accuracy asked for the others.
#[derive(Clone, Copy)]
struct Rungs<'a>(&'a [(f64, TreeMobility)]);

impl<'a> Rungs<'a> {
    /// The most accurate tree.
    fn first(&self) -> &'a TreeMobility {
        &self.0[0].1
    }

    /// The rungs from the cheapest within relative error `accuracy` on (the
    /// first if none is): the operator of a solve that needs no more than
    /// `accuracy`.
    fn from(self, accuracy: f64) -> Self {
        let first = self.0.iter().rposition(|(met, _)| *met <= accuracy);
        Self(&self.0[first.unwrap_or(0)..])
    }

    /// The cheapest tree within relative error `accuracy` (the first if
    /// none is).
    fn within(&self, accuracy: f64) -> &'a TreeMobility {
        self.from(accuracy).first()
    }
}

impl LinearOperator for Rungs<'_> {
    fn dim(&self) -> usize {
        self.first().dim()
    }

    fn apply(&self, x: &[f64], y: &mut [f64]) {
        self.first().apply(x, y);
    }

    fn apply_within(&self, x: &[f64], y: &mut [f64], accuracy: f64) {
        self.within(accuracy).apply(x, y);
    }
}

/// GMRES's work over the stages and corrections.
#[derive(Default)]
struct Work {
    iterations: usize,
    cycles: usize,
    history: Vec<f64>,
}

impl Work {
    fn add(&mut self, info: &GmresInfo) {
        self.iterations += info.iterations;
        self.cycles += info.cycles;
    }
}

/// Solves `M F = velocities` for the spheres `p` with GMRES on the tree
/// to relative force error `accuracy` (module documentation), with the
/// preconditioner `pre` and the restart length and iteration cap of
/// `gmres` (its tolerance is chosen here). `reason` is the far-field
/// choice's, for the report.
pub fn solve_on_tree(
    p: &Particles,
    blocks: Blocks,
    accuracy: f64,
    gmres: &GmresParams,
    pre: &ResistancePreconditioner,
    velocities: &[f64],
    reason: String,
) -> Result<TreeSolve, Error> {
    let operator_share =
        |amplification: f64| (accuracy / (2.0 * amplification)).max(SMALLEST_SHARE);
    let residual_share =
        |amplification: f64| accuracy / (2.0 * amplification * CORRECTION_TOLERANCE);
    let (mut assumed_operator, mut assumed_residual) = (
        OPERATOR_AMPLIFICATION_PRIOR,
        residual_amplification_prior(p.len()),
    );
    // GMRES multiplies arbitrary Krylov vectors: the control checks a
    // pseudo-random load as well as the velocities.
    let start = Instant::now();
    let (mut tree, control) =
        AccuracyControl::build(p, blocks, operator_share(assumed_operator), &[velocities]);
    let setup_seconds = start.elapsed().as_secs_f64();
    let mut loads = vec![0.0; velocities.len()];
    let mut work = Work::default();
    let (mut arnoldi, mut residual_amplification, mut operator_amplification) =
        (1.0f64, 0.0f64, 0.0f64);
    let u_norm = solver::norm(velocities);
    // The correction `M̃ δ = rhs` to the tolerance c.
    let correction = GmresParams {
        tolerance: CORRECTION_TOLERANCE,
        ..gmres.clone()
    };
    // Inexact Krylov keeps the gap between GMRES's residual estimate and
    // the true residual within the tolerance when a product at relative
    // residual ρ errs by up to about the tolerance over ρ (Simoncini &
    // Szyld 2003): for c = 0.1, the loosest rung throughout, every cycle's
    // true residual still from the rung of CORRECTION_OPERATOR_ACCURACY.
    let correct = |rungs: Rungs, rhs: &[f64], work: &mut Work| -> Result<Vec<f64>, Error> {
        let mut delta = vec![0.0; rhs.len()];
        let info = solver::gmres_relaxed(
            &rungs,
            pre,
            rhs,
            &mut delta,
            &correction,
            CORRECTION_TOLERANCE,
        )?;
        work.add(&info);
        Ok(delta)
    };
    let mut stage = 0;
    loop {
        stage += 1;
        let share = operator_share(assumed_operator);
        let report = control.meet(&mut tree, share, reason.clone());
        let tolerance = residual_share(assumed_residual);
        let params = GmresParams {
            tolerance,
            ..gmres.clone()
        };
        let ladder = Ladder::new(&tree, &control, share);
        // Products relaxed from the tolerance, as the corrections' are.
        let info = solver::gmres_relaxed(
            &ladder.all(),
            pre,
            velocities,
            &mut loads,
            &params,
            tolerance,
        )?;
        work.add(&info);
        work.history.extend_from_slice(&info.history);
        if let Some(s) = info.singular_values {
            arnoldi = arnoldi.max(s.condition());
        }
        // What the forces leave of U under the finer tree, r + e, and the
        // tree's part of it, e = (M̃_p − M̃_{p+2}) F̃ (r is GMRES's last
        // residual, from the stage's tree).
        let residual = &info.residual_vector;
        let finer = tree.with_order(tree.params().order.saturating_add(REFERENCE_ORDER_STEP));
        let reference_error = control.sampled_error(&finer);
        let left = solver::residual(&finer, &loads, velocities);
        let operator_error = solver::norm(
            &left
                .iter()
                .zip(residual)
                .map(|(h, l)| h - l)
                .collect::<Vec<_>>(),
        );
        // Sizes relative to the forces (zero forces, from zero velocities,
        // are exact).
        let f_norm = solver::norm(&loads);
        let relative = |x: f64| if f_norm > 0.0 { x / f_norm } else { 0.0 };
        // One correction for both parts (the refinement is linear in its
        // right-hand side), which needs a tenth of its size: cheaper trees
        // do.
        let delta = correct(
            ladder.all().from(CORRECTION_OPERATOR_ACCURACY),
            &left,
            &mut work,
        )?;
        let delta_norm = solver::norm(&delta);
        let relative_left = solver::norm(&left) / u_norm;
        if relative_left > 0.0 {
            let amplification = relative(delta_norm) / relative_left;
            residual_amplification = residual_amplification.max(amplification);
            // Per unit of the control's sampled error, the accuracy it is
            // asked: the operator's error amplified as what is left is.
            let sampled = report
                .estimated_error
                .unwrap_or(share)
                .max(f64::MIN_POSITIVE);
            let operator_part = operator_error / u_norm;
            operator_amplification =
                operator_amplification.max(amplification * operator_part / sampled);
        }
        for (f, d) in loads.iter_mut().zip(&delta) {
            *f += d;
        }
        let error_estimate =
            CORRECTION_TOLERANCE * relative(delta_norm) + operator_amplification * reference_error;
        if error_estimate <= accuracy || stage == MAX_STAGES || share == SMALLEST_SHARE {
            return Ok(TreeSolve {
                loads,
                tree,
                report,
                accuracy: ForceAccuracy {
                    asked: accuracy,
                    condition_estimate: arnoldi,
                    amplification: residual_amplification,
                    operator_amplification,
                    tolerance,
                    operator_accuracy: share,
                    error_estimate,
                    stages: stage,
                },
                setup_seconds,
                iterations: work.iterations,
                cycles: work.cycles,
                history: work.history,
            });
        }
        assumed_operator = assumed_operator.max(AMPLIFICATION_MARGIN * operator_amplification);
        assumed_residual = assumed_residual.max(AMPLIFICATION_MARGIN * residual_amplification);
    }
}
