//! The two linear problems of one instant (docs/MODEL.md §4): the mobility
//! problem `U = M F` (one product) and the resistance problem `M F = U`
//! (a solve by GMRES or dense LU).

use crate::error::Error;
use crate::forces::{ContactStats, ExternalForces, Loads};
use crate::operator::far_field::{FarFieldChoice, FarFieldReport, Operator, wants_tree};
use crate::operator::{Blocks, DenseMobility, DirectMobility};
use crate::particles::Particles;
use crate::precondition::ResistancePreconditioner;
use crate::resistance::{self, ForceAccuracy};
use crate::scene::Scene;
use crate::settings::{FarField, Method, SolverSettings};
use crate::solver::{self, LinearOperator, lu};
use std::time::Instant;

/// Which linear problem to solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Problem {
    /// Velocities from the known forces (weights and contacts).
    Mobility,
    /// Forces and torques on the fluid that give the scene's velocities.
    Resistance,
}

/// How to solve one instant; [`SolveOptions::from_scene`] takes the scene's
/// `[solver]` and `[physics]` keys, which command-line flags then override.
#[derive(Clone, Debug, PartialEq)]
pub struct SolveOptions {
    /// Mobility (one product) or resistance (a solve).
    pub problem: Problem,
    /// Whether torques and angular velocities are part of the problem.
    pub rotation: bool,
    /// Method, far field, accuracy and GMRES parameters.
    pub solver: SolverSettings,
    /// Loads that replace the weights and contacts of the mobility problem
    /// (`sediment solve --loads`).
    pub loads: Option<Loads>,
}

impl SolveOptions {
    /// The mobility problem with the scene's `[solver]` settings and
    /// `[physics] rotation`.
    pub fn from_scene(scene: &Scene) -> Self {
        Self {
            problem: Problem::Mobility,
            rotation: scene.physics.rotation,
            solver: scene.solver.clone(),
            loads: None,
        }
    }
}

/// What the solve did, for the summary.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct SolveStats {
    /// GMRES iterations (0 for LU or a product).
    pub iterations: usize,
    /// GMRES restart cycles.
    pub cycles: usize,
    /// True relative residual of the solved system (0 for a product).
    pub residual: f64,
    /// GMRES residual history.
    pub residual_history: Vec<f64>,
    /// Operator set-up: dense assembly, or building the direct operator.
    pub setup_seconds: f64,
    /// The product, the factorisation and solve, or the GMRES iterations.
    pub solve_seconds: f64,
    /// Overlapping pairs (mobility problem).
    pub contact_pairs: usize,
    /// Largest contact overlap δ, a_ref.
    pub max_overlap: f64,
    /// Largest overlap of a sphere with the floor, as a share of its radius.
    pub max_floor_overlap: f64,
    /// The GMRES preconditioner used (empty for LU or a product).
    pub preconditioner: String,
    /// The far field used, why, and (for the tree) its parameters and error.
    pub far_field: Option<FarFieldReport>,
    /// For a resistance solve on the tree: the measured amplifications, the
    /// tolerance and tree accuracy chosen from them, and the error estimate.
    pub force_accuracy: Option<ForceAccuracy>,
}

/// One instant: velocities and the forces on the fluid, both in the
/// generalised layout of [`crate::operator`] (3N, or 6N with rotation).
pub struct Solution {
    /// Translation alone, or translation and rotation.
    pub blocks: Blocks,
    /// Velocities (and angular velocities).
    pub velocities: Vec<f64>,
    /// Forces (and torques) on the fluid.
    pub loads: Vec<f64>,
    /// What the solve did.
    pub stats: SolveStats,
}

/// Solves the scene's instant as `options` say, in the current rayon pool:
/// the mobility problem with the scene's weights and contacts, or the
/// resistance problem with its velocities.
pub fn solve(scene: &Scene, options: &SolveOptions) -> Result<Solution, Error> {
    let blocks = Blocks::from_rotation(options.rotation);
    let n = scene.len();
    let dim = blocks.dim(n);
    match options.problem {
        Problem::Mobility => {
            let (loads, contacts) = match &options.loads {
                Some(given) => (
                    given.generalised(blocks.rotation()),
                    ContactStats::default(),
                ),
                None => {
                    let mut loads = vec![0.0; dim];
                    let (forces, stats) = ExternalForces::of_scene(scene).at(&scene.particles);
                    loads[..3 * n].copy_from_slice(&forces);
                    (loads, stats)
                }
            };
            let (velocities, mut stats) =
                apply_mobility(&scene.particles, blocks, &options.solver, &loads)?;
            (
                stats.contact_pairs,
                stats.max_overlap,
                stats.max_floor_overlap,
            ) = (
                contacts.pairs,
                contacts.max_overlap,
                contacts.max_floor_overlap,
            );
            Ok(Solution {
                blocks,
                velocities,
                loads,
                stats,
            })
        }
        Problem::Resistance => {
            let mut velocities = vec![0.0; dim];
            for k in 0..n {
                velocities[3 * k..3 * k + 3].copy_from_slice(&scene.velocity[k]);
                if blocks.rotation() {
                    velocities[3 * n + 3 * k..3 * n + 3 * k + 3]
                        .copy_from_slice(&scene.angular_velocity[k]);
                }
            }
            let (loads, stats) =
                solve_resistance(&scene.particles, blocks, &options.solver, &velocities)?;
            Ok(Solution {
                blocks,
                velocities,
                loads,
                stats,
            })
        }
    }
}

/// The mobility problem `U = M F` of the spheres `p` for the generalised
/// loads `loads` (forces, then torques with rotation; the layout of
/// [`crate::operator`]), as `settings` say: one product of the direct sum
/// or the tree, or of the dense matrix for [`Method::Lu`].
pub fn apply_mobility(
    p: &Particles,
    blocks: Blocks,
    settings: &SolverSettings,
    loads: &[f64],
) -> Result<(Vec<f64>, SolveStats), Error> {
    refuse_tree_where_unsupported(settings)?;
    let n = p.len();
    let mut stats = SolveStats::default();
    let mut velocities = vec![0.0; blocks.dim(n)];
    let start = Instant::now();
    match settings.method {
        Method::Gmres => {
            let (choice, op) = FarFieldChoice::choose(p, blocks, settings, &[loads]);
            stats.far_field = Some(choice.report);
            stats.setup_seconds = start.elapsed().as_secs_f64();
            let start = Instant::now();
            op.apply(loads, &mut velocities);
            stats.solve_seconds = start.elapsed().as_secs_f64();
        }
        Method::Lu => {
            lu::check_fits(DenseMobility::required_bytes(n, blocks))?;
            stats.far_field = Some(FarFieldReport::exact("dense matrix: exact pair sums"));
            let dense = DenseMobility::assemble(p, blocks);
            stats.setup_seconds = start.elapsed().as_secs_f64();
            let start = Instant::now();
            dense.apply(loads, &mut velocities);
            stats.solve_seconds = start.elapsed().as_secs_f64();
        }
    }
    require_finite(&velocities, "velocities")?;
    Ok((velocities, stats))
}

/// The resistance problem `M F = U` of the spheres `p` for the generalised
/// velocities `velocities`: the forces and torques on the fluid, by GMRES
/// (right-preconditioned, [`ResistancePreconditioner`]) on the direct sum
/// to the tolerance of `settings`, or on the tree to the relative force
/// error `settings.accuracy` ([`resistance::solve_on_tree`]), or by dense
/// LU. The stats carry the relative residual of the operator used.
pub fn solve_resistance(
    p: &Particles,
    blocks: Blocks,
    settings: &SolverSettings,
    velocities: &[f64],
) -> Result<(Vec<f64>, SolveStats), Error> {
    refuse_tree_where_unsupported(settings)?;
    let n = p.len();
    let dim = blocks.dim(n);
    let mut stats = SolveStats::default();
    let mut loads = vec![0.0; dim];
    let start = Instant::now();
    // The operator whose relative residual the stats report, where the
    // solver has not measured it (GMRES on the direct sum ends with it).
    let residual_op;
    match settings.method {
        Method::Gmres => {
            let (tree, reason) = wants_tree(settings.far_field, p, settings.accuracy);
            let pre = ResistancePreconditioner::choose(p, blocks);
            stats.preconditioner = pre.to_string();
            if tree {
                // The tree's accuracy is the forces' (crate::resistance):
                // the tolerance and the operator's accuracy are chosen.
                stats.setup_seconds = start.elapsed().as_secs_f64();
                let start = Instant::now();
                let solve = resistance::solve_on_tree(
                    p,
                    blocks,
                    settings.accuracy,
                    &settings.gmres,
                    &pre,
                    velocities,
                    reason,
                )?;
                // The tree's build and control count as set-up.
                stats.solve_seconds = start.elapsed().as_secs_f64() - solve.setup_seconds;
                stats.setup_seconds += solve.setup_seconds;
                (stats.iterations, stats.cycles, stats.residual_history) =
                    (solve.iterations, solve.cycles, solve.history);
                stats.far_field = Some(solve.report);
                stats.force_accuracy = Some(solve.accuracy);
                loads = solve.loads;
                residual_op = Some(Operator::Tree(solve.tree));
            } else {
                let op = Operator::Direct(DirectMobility::new(p, blocks));
                stats.far_field = Some(FarFieldReport::exact(reason));
                stats.setup_seconds = start.elapsed().as_secs_f64();
                let start = Instant::now();
                let info = solver::gmres(&op, &pre, velocities, &mut loads, &settings.gmres)?;
                stats.solve_seconds = start.elapsed().as_secs_f64();
                (
                    stats.iterations,
                    stats.cycles,
                    stats.residual_history,
                    stats.residual,
                ) = (info.iterations, info.cycles, info.history, info.residual);
                residual_op = None;
            }
        }
        Method::Lu => {
            lu::check_fits(DenseMobility::required_bytes(n, blocks))?;
            let dense = DenseMobility::assemble(p, blocks);
            stats.setup_seconds = start.elapsed().as_secs_f64();
            let start = Instant::now();
            let factors = solver::DenseLu::factor(dense.into_column_major(), dim)?;
            loads = factors.solve(velocities);
            stats.solve_seconds = start.elapsed().as_secs_f64();
            stats.far_field = Some(FarFieldReport::exact("dense matrix: exact pair sums"));
            residual_op = Some(Operator::Direct(DirectMobility::new(p, blocks)));
        }
    }
    require_finite(&loads, "forces and torques")?;
    if let Some(op) = residual_op {
        stats.residual = solver::relative_residual(&op, &loads, velocities);
    }
    Ok((loads, stats))
}

/// Refuses the tree where it cannot serve: with dense LU.
fn refuse_tree_where_unsupported(settings: &SolverSettings) -> Result<(), Error> {
    if settings.far_field == FarField::Tree && settings.method == Method::Lu {
        return Err(Error::TreeWithLu);
    }
    Ok(())
}

/// Refuses an answer with a NaN or an infinity in it: printed, it would
/// look like a result.
fn require_finite(v: &[f64], quantity: &'static str) -> Result<(), Error> {
    match v.iter().all(|x| x.is_finite()) {
        true => Ok(()),
        false => Err(Error::NonFinite { quantity }),
    }
}
