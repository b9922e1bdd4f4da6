//! Which mobility operator a scene gets (docs/MODEL.md §8), and the tree's
//! accuracy control: θ is chosen for the asked accuracy, then checked
//! against the exact sum on a sample of targets, and tightened until the
//! sampled error meets it.

use super::tree::{TreeMobility, TreeParams};
use super::{Blocks, DirectMobility};
use crate::kernel;
use crate::particles::Particles;
use crate::settings::{FarField, SolverSettings};
use crate::solver::LinearOperator;
use serde::Serialize;

/// `far_field = "auto"` takes the tree from this many spheres on. Measured
/// (docs/PERFORMANCE_HISTORY.md and `sediment bench`): at 2·10³ spheres the
/// direct sum is several times faster than the tree, at 5·10⁴ the tree is
/// ten times faster; the two cross between 10⁴ and 2·10⁴.
pub const TREE_FROM: usize = 20_000;

/// Targets whose exact velocities check the tree's error.
const SAMPLE_TARGETS: usize = 64;

/// Expansion order used by the accuracy control: second order for the
/// forces (error falling as θ³), first for their rotational couplings.
const ORDER: u8 = 2;

/// `θ = (ε / C)^(1/3)`, the first guess of the accuracy control, with `C`
/// from the measured error of second-order expansions on random clouds
/// (about 4e-3 θ³ for weights, ten times more for arbitrary loads); the
/// sampled check then corrects it.
const ERROR_PER_THETA_CUBED: f64 = 4e-3;

/// A retry aims at this fraction of the asked accuracy, predicting the new
/// θ from the sampled error by the θ³ law; it shrinks θ by at least
/// [`SMALLEST_SHRINK`] and at most halves it.
const AIM: f64 = 0.85;
const SMALLEST_SHRINK: f64 = 0.9;

/// Below this θ the tree does no better than the direct sum.
const SMALLEST_THETA: f64 = 0.05;

/// The operator of one configuration.
pub enum Operator {
    /// Every pair summed exactly.
    Direct(DirectMobility),
    /// The Barnes–Hut octree.
    Tree(TreeMobility),
}

impl LinearOperator for Operator {
    fn dim(&self) -> usize {
        match self {
            Self::Direct(d) => d.dim(),
            Self::Tree(t) => t.dim(),
        }
    }

    fn apply(&self, x: &[f64], y: &mut [f64]) {
        match self {
            Self::Direct(d) => d.apply(x, y),
            Self::Tree(t) => t.apply(x, y),
        }
    }
}

/// What the far-field choice decided, for summaries.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FarFieldReport {
    /// "exact" or "tree".
    pub used: FarField,
    /// Why it was chosen.
    pub reason: String,
    /// The tree's opening angle and expansion order (absent for exact sums).
    pub theta: Option<f64>,
    /// The tree's expansion order (absent for exact sums).
    pub order: Option<u8>,
    /// Relative 2-norm error of the sampled targets' velocities against the
    /// exact sum, for the checked loads.
    pub estimated_error: Option<f64>,
}

impl FarFieldReport {
    /// A report of exact sums, chosen for `reason`.
    pub fn exact(reason: impl Into<String>) -> Self {
        Self {
            used: FarField::Exact,
            reason: reason.into(),
            theta: None,
            order: None,
            estimated_error: None,
        }
    }

    /// The tree parameters chosen, if the tree is used.
    pub fn tree_params(&self) -> Option<TreeParams> {
        self.theta.map(|theta| TreeParams {
            theta,
            order: self.order.unwrap_or(ORDER),
            ..TreeParams::default()
        })
    }
}

/// Whether to use the tree: asked for, or `auto` and large enough.
pub fn wants_tree(asked: FarField, n: usize) -> (bool, String) {
    match asked {
        FarField::Exact => (false, "asked for: exact pair sums".into()),
        FarField::Tree => (true, "asked for: Barnes–Hut tree".into()),
        FarField::Auto if n >= TREE_FROM => (
            true,
            format!("auto: Barnes–Hut tree, since {n} spheres ≥ {TREE_FROM}, where it is faster"),
        ),
        FarField::Auto => (
            false,
            format!(
                "auto: exact pair sums, since {n} spheres < {TREE_FROM}, where they are faster"
            ),
        ),
    }
}

/// The far field of a problem or a run, once chosen: exact pair sums, or
/// the tree with the opening angle the accuracy control settled on. The one
/// place that decides and builds the matrix-free mobility, for the instant
/// problems ([`crate::problem`]) and the time loop ([`crate::dynamics`]).
#[derive(Clone, Debug)]
pub struct FarFieldChoice {
    /// What was chosen and why, for summaries.
    pub report: FarFieldReport,
    tree: Option<TreeParams>,
}

impl FarFieldChoice {
    /// Chooses the far field of the spheres `p` as `settings` ask, the tree's
    /// θ checked on every vector of `checks` (generalised loads of
    /// `blocks.dim(n)` entries); returns the choice with the operator it
    /// built for `p`, so that no tree is built only to be checked.
    pub fn choose(
        p: &Particles,
        blocks: Blocks,
        settings: &SolverSettings,
        checks: &[&[f64]],
    ) -> (Self, Operator) {
        let (tree, reason) = wants_tree(settings.far_field, p.len());
        if tree {
            let (tree, report) = tree_for_accuracy(p, blocks, settings.accuracy, checks, reason);
            let choice = Self {
                tree: report.tree_params(),
                report,
            };
            (choice, Operator::Tree(tree))
        } else {
            let choice = Self {
                report: FarFieldReport::exact(reason),
                tree: None,
            };
            (choice, Operator::Direct(DirectMobility::new(p, blocks)))
        }
    }

    /// Whether the tree was chosen.
    pub fn is_tree(&self) -> bool {
        self.tree.is_some()
    }

    /// The operator of the spheres `p`: exact sums, or a new tree with the
    /// chosen parameters.
    pub fn operator(&self, p: &Particles, blocks: Blocks) -> Operator {
        match self.tree {
            Some(params) => Operator::Tree(TreeMobility::new(p, blocks, params)),
            None => Operator::Direct(DirectMobility::new(p, blocks)),
        }
    }

    /// The tree of one time step, built at its starting spheres `p`, which
    /// every stage of the step refits ([`Self::stage_operator`]); `None`
    /// with exact sums.
    pub fn step_tree(&self, p: &Particles, blocks: Blocks) -> Option<TreeMobility> {
        self.tree.map(|params| TreeMobility::new(p, blocks, params))
    }

    /// The operator of a stage at spheres `p`: the step's tree refitted to
    /// them ([`TreeMobility::refit`]), so that the stages see one smooth
    /// velocity field, or exact sums.
    pub fn stage_operator(
        &self,
        step: Option<&TreeMobility>,
        p: &Particles,
        blocks: Blocks,
    ) -> Operator {
        match step {
            Some(tree) => Operator::Tree(tree.refit(p)),
            None => self.operator(p, blocks),
        }
    }
}

/// Builds the tree for `p` whose sampled error on every vector of `checks`
/// is at most `accuracy`, and reports it.
pub fn tree_for_accuracy(
    p: &Particles,
    blocks: Blocks,
    accuracy: f64,
    checks: &[&[f64]],
    reason: String,
) -> (TreeMobility, FarFieldReport) {
    let mut theta = (accuracy / ERROR_PER_THETA_CUBED)
        .cbrt()
        .clamp(SMALLEST_THETA, 0.8);
    loop {
        let params = TreeParams {
            theta,
            order: ORDER,
            ..TreeParams::default()
        };
        let tree = TreeMobility::new(p, blocks, params);
        let error = checks
            .iter()
            .map(|v| sampled_error(p, blocks, &tree, v))
            .fold(0.0, f64::max);
        if error <= accuracy || theta <= SMALLEST_THETA {
            let report = FarFieldReport {
                used: FarField::Tree,
                reason,
                theta: Some(theta),
                order: Some(ORDER),
                estimated_error: Some(error),
            };
            return (tree, report);
        }
        let predicted = (AIM * accuracy / error).cbrt().clamp(0.5, SMALLEST_SHRINK);
        theta = (theta * predicted).max(SMALLEST_THETA);
    }
}

/// Sample targets: spread over the id range by a fixed stride, the same on
/// every run.
fn sample(n: usize) -> Vec<usize> {
    let count = SAMPLE_TARGETS.min(n);
    (0..count).map(|k| (k * n) / count).collect()
}

/// `‖U_tree − U_exact‖ / ‖U_exact‖` over the sampled targets for loads `v`
/// (the tree evaluated at those targets alone, [`TreeMobility::apply_at`]).
pub fn sampled_error(p: &Particles, blocks: Blocks, tree: &TreeMobility, v: &[f64]) -> f64 {
    let targets = sample(p.len());
    let approx = tree.apply_at(v, &targets);
    let components = if blocks.rotation() { 6 } else { 3 };
    let (mut diff, mut size) = (0.0, 0.0);
    for (&i, a) in targets.iter().zip(&approx) {
        let exact = exact_velocity(p, blocks, v, i);
        for c in 0..components {
            diff += (a[c] - exact[c]) * (a[c] - exact[c]);
            size += exact[c] * exact[c];
        }
    }
    if size == 0.0 {
        0.0
    } else {
        (diff / size).sqrt()
    }
}

/// The exact velocity and angular velocity of target `i` (the latter zero
/// without rotation) by the direct pair sum.
fn exact_velocity(p: &Particles, blocks: Blocks, v: &[f64], i: usize) -> [f64; 6] {
    let n = p.len();
    let rotation = blocks.rotation();
    let ai = p.radius[i];
    let mut out = [0.0; 6];
    let load = |j: usize, offset: usize| {
        [
            v[offset + 3 * j],
            v[offset + 3 * j + 1],
            v[offset + 3 * j + 2],
        ]
    };
    for k in 0..3 {
        out[k] = kernel::self_translation(ai) * v[3 * i + k];
        if rotation {
            out[3 + k] = kernel::self_rotation(ai) * v[3 * n + 3 * i + k];
        }
    }
    let (mut u, mut w) = ([0.0; 3], [0.0; 3]);
    for j in (0..n).filter(|&j| j != i) {
        let d = [p.x[i] - p.x[j], p.y[i] - p.y[j], p.z[i] - p.z[j]];
        let t = rotation.then(|| load(j, 3 * n));
        kernel::add_pair_velocity(d, ai, p.radius[j], load(j, 0), t, &mut u, &mut w);
    }
    for k in 0..3 {
        out[k] += u[k];
        out[3 + k] += w[k];
    }
    out
}
