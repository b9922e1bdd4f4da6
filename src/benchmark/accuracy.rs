//! Speed against error: the tree over θ and expansion order against the
//! direct sum, the tree at the accuracy control's choice from 10³ spheres
//! up, and GMRES over its tolerance against dense LU.

use super::{HeapProbe, cloud, relative_error, rigid_motion_problem, timed};
use sediment::operator::far_field::{random_load, tree_for_accuracy};
use sediment::operator::{
    Blocks, DirectMobility, StageSeconds, TreeCounts, TreeMobility, TreeParams,
};
use sediment::problem::solve;
use sediment::resistance::ForceAccuracy;
use sediment::scene::{FarField, Method};
use sediment::solver::LinearOperator;

/// Volume fraction of the far-field clouds (a dilute cloud, where the far
/// field is most of the work).
pub const TREE_FRACTION: f64 = 0.05;

/// Weights plus a 10% pseudo-random sideways part, so that the tree's
/// sideways error is measured too.
pub fn settling_loads(n: usize) -> Vec<f64> {
    let mut v = vec![0.0; 3 * n];
    for k in 0..n {
        let h =
            |m: usize| ((k * 2_654_435_761 + m * 40_503) % 1_000_003) as f64 / 1_000_003.0 - 0.5;
        v[3 * k] = 0.2 * h(1);
        v[3 * k + 1] = 0.2 * h(2);
        v[3 * k + 2] = -1.0;
    }
    v
}

fn product(op: &impl LinearOperator, v: &[f64]) -> (Vec<f64>, f64) {
    let mut out = vec![0.0; v.len()];
    let ((), seconds) = timed(|| op.apply(v, &mut out));
    (out, seconds)
}

/// One point of the tree's error–time plane.
#[derive(Clone, Debug)]
pub struct TreePoint {
    pub order: u8,
    pub theta: f64,
    pub build_seconds: f64,
    pub product_seconds: f64,
    pub direct_seconds: f64,
    /// Relative 2-norm error of all velocities against the direct sum.
    pub error: f64,
}

/// The tree at every (order, θ) on a cloud of `n` (translation, 3N).
pub fn tree_pareto(n: usize, orders: &[u8], thetas: &[f64]) -> Vec<TreePoint> {
    let p = cloud(n, TREE_FRACTION, 1).particles;
    let v = settling_loads(n);
    let (exact, direct_seconds) = product(&DirectMobility::new(&p, Blocks::Translation), &v);
    let mut points = Vec::new();
    for &order in orders {
        for &theta in thetas {
            let params = TreeParams {
                theta,
                order,
                ..TreeParams::default()
            };
            let (tree, build_seconds) =
                timed(|| TreeMobility::new(&p, Blocks::Translation, params));
            let (u, product_seconds) = product(&tree, &v);
            points.push(TreePoint {
                order,
                theta,
                build_seconds,
                product_seconds,
                direct_seconds,
                error: relative_error(&u, &exact),
            });
        }
    }
    points
}

/// The tree as the accuracy control chooses it, at one size.
#[derive(Clone, Debug)]
pub struct TreeScale {
    pub n: usize,
    pub theta: f64,
    /// The accuracy control: θ and the order from the measured error laws
    /// and sampled checks.
    pub choose_seconds: f64,
    /// Building the chosen tree alone.
    pub build_seconds: f64,
    pub product_seconds: f64,
    pub direct_seconds: Option<f64>,
    /// Against the direct sum where it ran, else the control's estimate
    /// from 64 sampled spheres.
    pub error: f64,
    pub error_exact: bool,
    pub peak_mib: f64,
}

pub fn tree_scaling(n: usize, accuracy: f64, direct: bool) -> TreeScale {
    let p = cloud(n, TREE_FRACTION, 1).particles;
    let v = settling_loads(n);
    let probe = HeapProbe::start();
    let ((tree, report), choose_seconds) =
        timed(|| tree_for_accuracy(&p, Blocks::Translation, accuracy, &[&v], String::new()));
    let (rebuilt, build_seconds) =
        timed(|| TreeMobility::new(&p, Blocks::Translation, tree.params()));
    drop(rebuilt);
    let (u, product_seconds) = product(&tree, &v);
    let peak_mib = probe.peak_mib();
    let (error, error_exact, direct_seconds) = if direct {
        let (exact, seconds) = product(&DirectMobility::new(&p, Blocks::Translation), &v);
        (relative_error(&u, &exact), true, Some(seconds))
    } else {
        (report.estimated_error.unwrap_or(f64::NAN), false, None)
    };
    TreeScale {
        n,
        theta: report.theta.unwrap_or(f64::NAN),
        choose_seconds,
        build_seconds,
        product_seconds,
        direct_seconds,
        error,
        error_exact,
        peak_mib,
    }
}

/// The tree as the accuracy control builds it for one asked accuracy.
#[derive(Clone, Debug)]
pub struct AccuracyPoint {
    pub accuracy: f64,
    pub theta: f64,
    pub order: u8,
    /// The accuracy control, the tree's build included.
    pub control_seconds: f64,
    pub build_seconds: f64,
    pub product_seconds: f64,
    /// Relative 2-norm error of every velocity against the direct sum, for
    /// the settling loads and for pseudo-random forces (and torques).
    pub error_settling: f64,
    pub error_random: f64,
    /// The control's own sampled estimate.
    pub sampled: f64,
    pub counts: TreeCounts,
    pub stages: StageSeconds,
}

/// The direct sum's product time and the tree at every asked accuracy on a
/// cloud of `n`, settling and random loads checked against the direct sum.
pub fn far_field_at_accuracies(
    n: usize,
    accuracies: &[f64],
    blocks: Blocks,
) -> (f64, Vec<AccuracyPoint>) {
    let p = cloud(n, TREE_FRACTION, 1).particles;
    let mut settling = settling_loads(n);
    settling.resize(blocks.dim(n), 0.0);
    // Another seed than the control's own check, so that the error is
    // measured on a load the control did not see.
    let random = random_load(blocks.dim(n), 7);
    let direct = DirectMobility::new(&p, blocks);
    let (exact_settling, direct_seconds) = product(&direct, &settling);
    let (exact_random, _) = product(&direct, &random);
    drop(direct);
    let points = accuracies
        .iter()
        .map(|&accuracy| {
            let ((tree, report), control_seconds) =
                timed(|| tree_for_accuracy(&p, blocks, accuracy, &[&settling], String::new()));
            let (rebuilt, build_seconds) = timed(|| TreeMobility::new(&p, blocks, tree.params()));
            drop(rebuilt);
            let (u, product_seconds) = product(&tree, &settling);
            let (w, _) = product(&tree, &random);
            AccuracyPoint {
                accuracy,
                theta: tree.params().theta,
                order: tree.params().order,
                control_seconds,
                build_seconds,
                product_seconds,
                error_settling: relative_error(&u, &exact_settling),
                error_random: relative_error(&w, &exact_random),
                sampled: report.estimated_error.unwrap_or(f64::NAN),
                counts: tree.counts(),
                stages: tree.stage_seconds(&settling),
            }
        })
        .collect();
    (direct_seconds, points)
}

/// The tree against the direct sum at one size: what `far_field = "auto"`
/// weighs.
#[derive(Clone, Debug)]
pub struct CrossoverPoint {
    pub n: usize,
    /// One direct product, the operator's set-up included.
    pub direct_seconds: f64,
    /// Per asked accuracy: the accuracy control (with its build) plus one
    /// product.
    pub tree_seconds: Vec<f64>,
}

/// The tree at every asked accuracy and the direct sum on clouds of every
/// size of `sizes` (3N, settling loads).
pub fn tree_against_direct(sizes: &[usize], accuracies: &[f64]) -> Vec<CrossoverPoint> {
    sizes
        .iter()
        .map(|&n| {
            let p = cloud(n, TREE_FRACTION, 1).particles;
            let v = settling_loads(n);
            let (_, direct_seconds) =
                timed(|| product(&DirectMobility::new(&p, Blocks::Translation), &v));
            let tree_seconds = accuracies
                .iter()
                .map(|&accuracy| {
                    let ((tree, _), control) = timed(|| {
                        tree_for_accuracy(&p, Blocks::Translation, accuracy, &[&v], String::new())
                    });
                    control + product(&tree, &v).1
                })
                .collect();
            CrossoverPoint {
                n,
                direct_seconds,
                tree_seconds,
            }
        })
        .collect()
}

/// One GMRES tolerance on the resistance problem.
#[derive(Clone, Debug)]
pub struct TolerancePoint {
    pub tolerance: f64,
    pub iterations: usize,
    pub seconds: f64,
    /// ‖F − F_LU‖/‖F_LU‖.
    pub error: f64,
}

/// GMRES (direct sum) at each tolerance against LU's forces, 6N.
pub fn gmres_tolerance(n: usize, fraction: f64, tolerances: &[f64]) -> Vec<TolerancePoint> {
    let (scene, mut options) = rigid_motion_problem(n, fraction, true);
    let Ok(reference) = solve(&scene, &options) else {
        return Vec::new();
    };
    options.solver.method = Method::Gmres;
    tolerances
        .iter()
        .filter_map(|&tolerance| {
            options.solver.gmres.tolerance = tolerance;
            let (solution, seconds) = timed(|| solve(&scene, &options));
            let solution = solution.ok()?;
            Some(TolerancePoint {
                tolerance,
                iterations: solution.stats.iterations,
                seconds,
                error: relative_error(&solution.loads, &reference.loads),
            })
        })
        .collect()
}

/// GMRES with the tree on the resistance problem at one accuracy.
#[derive(Clone, Debug)]
pub struct TreeSolvePoint {
    pub accuracy: f64,
    pub theta: f64,
    pub order: u8,
    pub iterations: usize,
    pub seconds: f64,
    /// How the solve met the accuracy: tolerance and tree accuracy chosen,
    /// amplifications, estimate.
    pub force_accuracy: ForceAccuracy,
    /// ‖F − F_LU‖/‖F_LU‖.
    pub error: f64,
}

/// The resistance problem (3N) by GMRES with the tree at each accuracy of
/// the forces, against LU's forces: whether the forces meet it, and how
/// the solve chose its tolerance and the tree's accuracy.
pub fn tree_resistance(n: usize, fraction: f64, accuracies: &[f64]) -> (f64, Vec<TreeSolvePoint>) {
    let (scene, mut options) = rigid_motion_problem(n, fraction, false);
    let (reference, lu_seconds) = timed(|| solve(&scene, &options));
    let Ok(reference) = reference else {
        return (f64::NAN, Vec::new());
    };
    options.solver.method = Method::Gmres;
    options.solver.far_field = FarField::Tree;
    let points = accuracies
        .iter()
        .filter_map(|&accuracy| {
            options.solver.accuracy = accuracy;
            let (solution, seconds) = timed(|| solve(&scene, &options));
            let solution = solution.ok()?;
            let far = solution.stats.far_field.as_ref();
            Some(TreeSolvePoint {
                accuracy,
                theta: far.and_then(|f| f.theta).unwrap_or(f64::NAN),
                order: far.and_then(|f| f.order).unwrap_or(0),
                force_accuracy: solution.stats.force_accuracy.clone()?,
                iterations: solution.stats.iterations,
                seconds,
                error: relative_error(&solution.loads, &reference.loads),
            })
        })
        .collect();
    (lu_seconds, points)
}
