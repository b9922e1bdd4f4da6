//! Which mobility operator a scene gets (docs/MODEL.md §8), and the tree's
//! accuracy control: the expansion order is chosen for the asked accuracy,
//! then checked against the exact sum on a sample of targets, for the
//! scene's loads and for pseudo-random ones, and raised until the sampled
//! error meets it.

use super::tree::{MAX_ORDER, TreeMobility, TreeParams};
use super::{Blocks, DirectMobility};
use crate::particles::Particles;
use crate::settings::{FarField, SolverSettings};
use crate::solver::LinearOperator;
use serde::Serialize;

/// `far_field = "auto"` takes the tree from this many spheres on, by asked
/// accuracy: where the tree (accuracy control with its build, and one
/// product) is faster than one exact product. Measured with 2 threads on
/// clouds at volume fraction 5% with settling loads, translation (3N): the
/// ratio crosses 1 near 4.8·10³–5.5·10³ at 1e-2, 7.8·10³–8·10³ at 1e-3,
/// 1.2·10⁴ at 1e-4, 1.9·10⁴ at 1e-5, 2.7·10⁴–4.3·10⁴ at 1e-6 and,
/// between the table's 6.4·10⁴ (ratio 0.65–0.7) and the accuracy table's
/// 10⁵ (1.3–1.7), near 8·10⁴ at 1e-8 (three runs, AMD EPYC, 2 threads,
/// 2026-12-20, the direct sum taking each pair both ways; docs/MODEL.md
/// §8); `sediment bench` measures the same ratios in its section "Where
/// the tree overtakes the direct sum". Below 1e-8 the size is
/// extrapolated (at 1e-10 and 10⁵ the ratio is 0.65–0.9, growing about as
/// N).
const TREE_FROM: [(f64, usize); 7] = [
    (1e-2, 5_000),
    (1e-3, 8_000),
    (1e-4, 12_000),
    (1e-5, 19_000),
    (1e-6, 27_000),
    (1e-8, 80_000),
    (0.0, 150_000),
];

/// The size from which `far_field = "auto"` takes the tree at `accuracy`.
pub fn tree_from(accuracy: f64) -> usize {
    TREE_FROM
        .iter()
        .find(|(from, _)| accuracy >= *from)
        .map_or(TREE_FROM[TREE_FROM.len() - 1].1, |&(_, n)| n)
}

/// Targets whose exact velocities check the tree's error, [`SAMPLE_LEAVES`]
/// leaves of eight; [`SAMPLE_MARGIN`] covers the spread of their estimate:
/// with it the error over every sphere stays below the asked accuracy in
/// every case of tests/tree.rs (four kinds of cloud, settling and random
/// loads, with and without rotation, 1e-3 to 1e-9).
const SAMPLE_TARGETS: usize = 256;

/// The sampled targets lie in this many leaves, spread over the tree:
/// the tree's sums at them then cost the local expansions and near sums of
/// a few leaves, not of the whole product, while the error's variation from
/// leaf to leaf (how far a target sits from its cells' centres) is sampled
/// by 32 independent draws.
const SAMPLE_LEAVES: usize = 32;

/// The sampled error must be at most this fraction of the asked accuracy,
/// the margin for the sample's spread.
const SAMPLE_MARGIN: f64 = 0.7;

/// The opening angle and the error law of its expansions, by asked
/// accuracy: from the widest angle that reaches it at a moderate order
/// down. Measured on 10⁵ spheres at volume fraction 5%, radii 0.5–2,
/// random loads, θ = 0.3 … 0.8 and p = 3 … 16 (AMD EPYC, 2 threads,
/// 2026-12-17, by a scan that is not committed; docs/PERFORMANCE.md's
/// tables at asked accuracies show the laws' outcome): the relative error
/// of order `p` is about `a · b^p`, and at equal error the wider angle
/// with the higher order is the faster down to the accuracy in the first
/// column.
const ANGLES: [AngleLaw; 5] = [
    AngleLaw {
        from_accuracy: 3e-3,
        theta: 0.7,
        error_at_zero: 0.15,
        error_per_order: 0.52,
    },
    AngleLaw {
        from_accuracy: 3e-4,
        theta: 0.6,
        error_at_zero: 0.05,
        error_per_order: 0.51,
    },
    AngleLaw {
        from_accuracy: 1e-5,
        theta: 0.5,
        error_at_zero: 0.037,
        error_per_order: 0.44,
    },
    AngleLaw {
        from_accuracy: 1e-7,
        theta: 0.4,
        error_at_zero: 0.051,
        error_per_order: 0.34,
    },
    AngleLaw {
        from_accuracy: 0.0,
        theta: 0.3,
        error_at_zero: 0.047,
        error_per_order: 0.26,
    },
];

/// An opening angle and the measured error of its expansions of order `p`,
/// `error_at_zero · error_per_order^p`, for accuracies from
/// `from_accuracy` on.
struct AngleLaw {
    from_accuracy: f64,
    theta: f64,
    error_at_zero: f64,
    error_per_order: f64,
}

/// The seed of the accuracy control's pseudo-random load.
const CHECK_SEED: u64 = 0x9e37_79b9_7f4a_7c15;

/// A retry raises the order by this much.
const ORDER_STEP: u8 = 2;

/// The operator of one configuration.
pub enum Operator {
    /// Every pair summed exactly.
    Direct(DirectMobility),
    /// The octree with cell–cell expansions.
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
            order: self.order.unwrap_or(TreeParams::default().order),
            ..TreeParams::default()
        })
    }
}

/// Whether to use the tree for the spheres `p`: asked for, or `auto` and
/// large enough for `accuracy` ([`tree_from`]; above a floor too, where
/// the tree carries the floor's images, docs/MODEL.md §11).
pub fn wants_tree(asked: FarField, p: &Particles, accuracy: f64) -> (bool, String) {
    let n = p.len();
    let from = tree_from(accuracy);
    match asked {
        FarField::Exact => (false, "asked for: exact pair sums".into()),
        FarField::Tree => (true, "asked for: the octree".into()),
        FarField::Auto if n >= from => (
            true,
            format!(
                "auto: the octree, since {n} spheres ≥ {from}, from where it is faster \
                 at accuracy {accuracy:e}"
            ),
        ),
        FarField::Auto => (
            false,
            format!(
                "auto: exact pair sums, since {n} spheres < {from}, below which they are \
                 faster at accuracy {accuracy:e}"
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
    /// The accuracy asked of the tree.
    accuracy: f64,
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
        let (tree, reason) = wants_tree(settings.far_field, p, settings.accuracy);
        if tree {
            let (tree, report) = tree_for_accuracy(p, blocks, settings.accuracy, checks, reason);
            let choice = Self {
                tree: report.tree_params(),
                report,
                accuracy: settings.accuracy,
            };
            (choice, Operator::Tree(tree))
        } else {
            let choice = Self {
                report: FarFieldReport::exact(reason),
                tree: None,
                accuracy: settings.accuracy,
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

    /// Whether `tree`, built earlier and refitted to the spheres `p`, still
    /// meets the asked accuracy: its sampled error on pseudo-random loads
    /// (the harder check: weights alone are smooth) is at most the
    /// accuracy. A tree is built with the margin [`SAMPLE_MARGIN`] below
    /// it, which the spheres' relative motion uses up.
    pub fn still_accurate(&self, tree: &TreeMobility, p: &Particles) -> bool {
        let refit = tree.refit(p);
        let load = random_load(tree.blocks().dim(p.len()), CHECK_SEED);
        sampled_error(tree.blocks(), &refit, &load) <= self.accuracy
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

/// The opening angle and first guess of the expansion order for
/// `accuracy`: the angle of [`ANGLES`], and the smallest `p` its law
/// predicts within [`SAMPLE_MARGIN`] of the accuracy.
pub fn tree_params_for(accuracy: f64) -> TreeParams {
    let law = ANGLES
        .iter()
        .find(|law| accuracy >= law.from_accuracy)
        .unwrap_or(&ANGLES[ANGLES.len() - 1]);
    let wanted = (SAMPLE_MARGIN * accuracy / law.error_at_zero).ln() / law.error_per_order.ln();
    TreeParams {
        theta: law.theta,
        order: wanted.ceil().clamp(1.0, f64::from(MAX_ORDER)) as u8,
        ..TreeParams::default()
    }
}

/// Builds the tree for `p` whose sampled error on every vector of `checks`
/// and on pseudo-random forces (and torques, with rotation) is at most
/// [`SAMPLE_MARGIN`] times `accuracy`, and reports it: θ and the first
/// order come from [`tree_params_for`], then [`AccuracyControl::meet`]
/// raises the order.
pub fn tree_for_accuracy(
    p: &Particles,
    blocks: Blocks,
    accuracy: f64,
    checks: &[&[f64]],
    reason: String,
) -> (TreeMobility, FarFieldReport) {
    let (mut tree, control) = AccuracyControl::build(p, blocks, accuracy, checks);
    let report = control.meet(&mut tree, accuracy, reason);
    (tree, report)
}

/// The accuracy control of one tree: the sampled targets and their exact
/// velocities for the checked loads, kept so that the same tree can be
/// brought to a smaller accuracy later (a resistance solve does, once it
/// has measured how much its operator's error is amplified).
pub struct AccuracyControl {
    blocks: Blocks,
    loads: Vec<Vec<f64>>,
    targets: Vec<usize>,
    exact: Vec<Vec<[f64; 6]>>,
}

impl AccuracyControl {
    /// The tree of [`tree_params_for`] `accuracy` for `p`, and its control
    /// on `checks` and a pseudo-random load.
    pub fn build(
        p: &Particles,
        blocks: Blocks,
        accuracy: f64,
        checks: &[&[f64]],
    ) -> (TreeMobility, Self) {
        let tree = TreeMobility::new(p, blocks, tree_params_for(accuracy));
        let loads: Vec<Vec<f64>> = checks
            .iter()
            .map(|v| v.to_vec())
            .chain([random_load(blocks.dim(p.len()), CHECK_SEED)])
            .collect();
        let targets = tree.sample_targets(SAMPLE_LEAVES, SAMPLE_TARGETS);
        let checked: Vec<&[f64]> = loads.iter().map(Vec::as_slice).collect();
        let exact = tree.exact_at_each(&checked, &targets);
        let control = Self {
            blocks,
            loads,
            targets,
            exact,
        };
        (tree, control)
    }

    /// The largest sampled error of `tree` over the checked loads.
    pub fn sampled_error(&self, tree: &TreeMobility) -> f64 {
        let checked: Vec<&[f64]> = self.loads.iter().map(Vec::as_slice).collect();
        tree.apply_at_each(&checked, &self.targets)
            .iter()
            .zip(&self.exact)
            .map(|(sums, e)| relative_error(self.blocks, sums, e))
            .fold(0.0, f64::max)
    }

    /// Raises the order of `tree` by [`ORDER_STEP`] until its sampled error
    /// is at most [`SAMPLE_MARGIN`] times `accuracy` (or the order reaches
    /// [`MAX_ORDER`]), keeping its cells and lists, and reports it.
    pub fn meet(&self, tree: &mut TreeMobility, accuracy: f64, reason: String) -> FarFieldReport {
        loop {
            let error = self.sampled_error(tree);
            let order = tree.params().order;
            if error <= SAMPLE_MARGIN * accuracy || order >= MAX_ORDER {
                return FarFieldReport {
                    used: FarField::Tree,
                    reason,
                    theta: Some(tree.params().theta),
                    order: Some(order),
                    estimated_error: Some(error),
                };
            }
            tree.set_order(order.saturating_add(ORDER_STEP));
        }
    }
}

/// Pseudo-random forces and torques in `[−½, ½)`, the same for the same
/// `seed` on every run: the check of loads that are not weights (every
/// Krylov vector of a resistance solve is one).
pub fn random_load(dim: usize, seed: u64) -> Vec<f64> {
    let mut state = seed;
    (0..dim)
        .map(|_| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        })
        .collect()
}

/// `‖U_tree − U_exact‖ / ‖U_exact‖` over the sampled targets for loads `v`
/// (the tree evaluated at those targets alone, [`TreeMobility::apply_at`]).
pub fn sampled_error(blocks: Blocks, tree: &TreeMobility, v: &[f64]) -> f64 {
    let targets = tree.sample_targets(SAMPLE_LEAVES, SAMPLE_TARGETS);
    relative_error(
        blocks,
        &tree.apply_at(v, &targets),
        &tree.exact_at(v, &targets),
    )
}

/// The relative 2-norm difference of `approx` from `exact`, translation
/// (and rotation) components.
fn relative_error(blocks: Blocks, approx: &[[f64; 6]], exact: &[[f64; 6]]) -> f64 {
    let components = if blocks.rotation() { 6 } else { 3 };
    let (mut diff, mut size) = (0.0, 0.0);
    for (a, e) in approx.iter().zip(exact) {
        for c in 0..components {
            diff += (a[c] - e[c]) * (a[c] - e[c]);
            size += e[c] * e[c];
        }
    }
    if size == 0.0 {
        0.0
    } else {
        (diff / size).sqrt()
    }
}
