//! The JSON summaries of `sediment solve` and `sediment run` (docs/SCENES.md:
//! at least its keys, more after them).

use crate::dynamics::integrate::Scheme;
use crate::dynamics::model::Dynamics;
use crate::dynamics::simulation::{Progress, Simulation};
use crate::operator::FarFieldReport;
use crate::problem::{Problem, Solution, SolveOptions};
use crate::ranks::RanksReport;
use crate::resistance::ForceAccuracy;
use crate::scene::{FarField, Method, Scene};
use serde::Serialize;

/// The `--summary FILE` JSON of `sediment solve` (docs/SCENES.md).
#[derive(Serialize)]
pub struct SolveSummary<'a> {
    /// Mobility or resistance.
    pub problem: Problem,
    /// GMRES or dense LU.
    pub method: Method,
    /// The far field used.
    pub far_field: FarField,
    /// Number of spheres.
    pub particles: usize,
    /// 3N or 6N.
    pub unknowns: usize,
    /// GMRES iterations (0 for LU or a product).
    pub iterations: usize,
    /// True relative residual of the solved system (0 for a product).
    pub residual: f64,
    /// Operator set-up: assembly, tree build and its accuracy check.
    pub setup_seconds: f64,
    /// The product, the factorisation and solve, or the iterations.
    pub solve_seconds: f64,
    /// Worker threads used (per rank).
    pub threads: usize,
    /// The ranks of `mpirun` that shared the products.
    pub ranks: RanksReport,
    /// The scene file.
    pub scene: String,
    /// Whether rotation was modelled.
    pub rotation: bool,
    /// GMRES tolerance: the one asked for, or for a resistance solve on the
    /// tree, the one chosen from the accuracy (`force_accuracy`).
    pub tolerance: f64,
    /// GMRES restart length.
    pub restart: usize,
    /// GMRES iteration cap.
    pub max_iterations: usize,
    /// GMRES restart cycles.
    pub cycles: usize,
    /// GMRES relative residuals as the solve went.
    pub residual_history: &'a [f64],
    /// Overlapping pairs.
    pub contact_pairs: usize,
    /// Largest contact overlap δ, a_ref.
    pub max_overlap: f64,
    /// Height of the no-slip floor, if the scene has one.
    pub floor: Option<f64>,
    /// Largest overlap of a sphere with the floor, as a share of its radius.
    pub max_floor_overlap: f64,
    /// Why that far field.
    pub far_field_reason: String,
    /// The tree's opening angle, expansion order and sampled relative error.
    pub theta: Option<f64>,
    /// The tree's expansion order.
    pub order: Option<u8>,
    /// The tree's sampled relative error.
    pub estimated_error: Option<f64>,
    /// The accuracy the tree was asked for.
    pub accuracy: f64,
    /// The GMRES preconditioner used.
    pub preconditioner: &'a str,
    /// Re · U_c · R_c / a_ref of the scene's cloud settling under its
    /// weights (mobility problems without `--loads`).
    pub cloud_reynolds: Option<f64>,
    /// A resistance solve on the tree: how the asked accuracy of the forces
    /// was met (the GMRES tolerance and the tree's accuracy chosen, the
    /// measured amplifications and the error estimate).
    pub force_accuracy: Option<&'a ForceAccuracy>,
}

impl<'a> SolveSummary<'a> {
    /// The summary of `solution`, solved as `options` say.
    pub fn new(
        scene: &Scene,
        options: &SolveOptions,
        solution: &'a Solution,
        threads: usize,
    ) -> Self {
        let s = &solution.stats;
        let (iterations, residual) = match options.problem {
            Problem::Mobility => (0, 0.0),
            Problem::Resistance => (s.iterations, s.residual),
        };
        let far = s
            .far_field
            .clone()
            .unwrap_or_else(|| FarFieldReport::exact("exact pair sums"));
        Self {
            problem: options.problem,
            method: options.solver.method,
            far_field: far.used,
            particles: scene.len(),
            unknowns: solution.velocities.len(),
            iterations,
            residual,
            setup_seconds: s.setup_seconds,
            solve_seconds: s.solve_seconds,
            threads,
            ranks: RanksReport::now(),
            scene: scene.path.display().to_string(),
            rotation: options.rotation,
            tolerance: s
                .force_accuracy
                .as_ref()
                .map_or(options.solver.gmres.tolerance, |f| f.tolerance),
            restart: options.solver.gmres.restart,
            max_iterations: options.solver.gmres.max_iterations,
            cycles: s.cycles,
            residual_history: &s.residual_history,
            contact_pairs: s.contact_pairs,
            max_overlap: s.max_overlap,
            floor: scene.particles.domain.floor(),
            max_floor_overlap: s.max_floor_overlap,
            preconditioner: &s.preconditioner,
            far_field_reason: far.reason,
            theta: far.theta,
            order: far.order,
            estimated_error: far.estimated_error,
            accuracy: options.solver.accuracy,
            cloud_reynolds: None,
            force_accuracy: s.force_accuracy.as_ref(),
        }
    }
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    /// Every frame written.
    Finished,
    /// Stopped on request, resumable.
    Interrupted,
    /// Stopped by an error, which the summary gives.
    Failed,
}

/// `DIR/summary.json` of `sediment run` (docs/SCENES.md: the model chosen and
/// why, integrator, tolerance, step counts, solver iterations, largest
/// contact overlap, wall time).
#[derive(Serialize)]
pub struct RunSummary<'a> {
    /// The scene file.
    pub scene: String,
    /// How the run ended.
    pub status: RunStatus,
    /// The error that ended a failed run.
    pub error: Option<String>,
    /// Number of spheres.
    pub particles: usize,
    /// The dynamics chosen.
    pub inertia: Dynamics,
    /// Whether rotation was modelled.
    pub rotation: bool,
    /// Why that model.
    pub model_reason: &'a str,
    /// Largest Stokes number of any sphere.
    pub max_stokes_number: f64,
    /// The far field used.
    pub far_field: FarField,
    /// Why that far field.
    pub far_field_reason: &'a str,
    /// The tree's opening angle.
    pub theta: Option<f64>,
    /// The tree's expansion order.
    pub order: Option<u8>,
    /// The tree's sampled relative error at the start.
    pub estimated_error: Option<f64>,
    /// The integrator used.
    pub integrator: Scheme,
    /// Why that integrator.
    pub integrator_reason: &'a str,
    /// Largest estimated position error per step, in a_ref.
    pub tolerance: f64,
    /// GMRES or dense LU for the inertial solves.
    pub method: Method,
    /// GMRES tolerance of those solves.
    pub gmres_tolerance: f64,
    /// End time asked for.
    pub t_end: f64,
    /// Time reached.
    pub t_reached: f64,
    /// Frames written.
    pub frames: u64,
    /// Steps accepted.
    pub steps_accepted: u64,
    /// Steps rejected.
    pub steps_rejected: u64,
    /// Of them, steps within their error tolerance rejected for going too
    /// far past a contact's onset (docs/MODEL.md §6).
    pub onset_rejections: u64,
    /// Smallest accepted step.
    pub smallest_step: f64,
    /// Largest accepted step.
    pub largest_step: f64,
    /// Steps the Rosenbrock–W method took (all of them when asked for; with
    /// `auto`, those over which the touching pairs stayed the same).
    pub rosenbrock_steps: u64,
    /// Steps Bogacki–Shampine took (with `auto` and contacts, those with
    /// spheres touching at the start).
    pub bogacki_shampine_steps: u64,
    /// Mobility operators built.
    pub operators_built: u64,
    /// Mobility products.
    pub mobility_products: u64,
    /// GMRES iterations, summed.
    pub gmres_iterations: u64,
    /// Most GMRES iterations of one solve.
    pub gmres_max_iterations: u64,
    /// Largest contact overlap δ reached, in a_ref.
    pub max_overlap: f64,
    /// The most overlapping pairs at any accepted state.
    pub max_contact_pairs: u64,
    /// Height of the no-slip floor, if the scene has one.
    pub floor: Option<f64>,
    /// Largest overlap of a sphere with the floor at any accepted state, as
    /// a share of its radius.
    pub max_floor_overlap: f64,
    /// Trees built after the first: a tree serves the steps while its
    /// refit meets the asked accuracy (0 with exact sums).
    pub trees_rebuilt: u64,
    /// Contact spring constant k.
    pub contact_stiffness: f64,
    /// Wall time of the run, over all its resumes.
    pub wall_seconds: f64,
    /// Worker threads (per rank).
    pub threads: usize,
    /// The ranks of `mpirun` that shared the products.
    pub ranks: RanksReport,
    /// The process's peak resident memory (VmHWM), MiB; `None` where
    /// /proc/self/status cannot be read.
    pub peak_memory_mib: Option<f64>,
    /// Re · U_c · R_c / a_ref of the cloud at the start, U_c the centroid's
    /// settling speed (docs/SCENES.md): set by the runner, which computes it
    /// once per run ([`Simulation::cloud_reynolds`]).
    pub cloud_reynolds: Option<f64>,
}

impl<'a> RunSummary<'a> {
    /// The summary of `simulation` at `progress`, ended as `status` says.
    pub fn new(
        simulation: &'a Simulation,
        progress: &Progress,
        status: RunStatus,
        wall_seconds: f64,
        threads: usize,
    ) -> Self {
        let scene = simulation.scene();
        let m = &simulation.model;
        let o = &simulation.options;
        Self {
            scene: scene.path.display().to_string(),
            status,
            error: None,
            particles: scene.len(),
            inertia: m.dynamics,
            rotation: m.rotation,
            model_reason: &m.reason,
            max_stokes_number: m.max_stokes,
            far_field: simulation.far_field.used,
            far_field_reason: &simulation.far_field.reason,
            theta: simulation.far_field.theta,
            order: simulation.far_field.order,
            estimated_error: simulation.far_field.estimated_error,
            integrator: simulation.scheme,
            integrator_reason: &simulation.scheme_reason,
            tolerance: o.tolerance,
            method: o.solver.method,
            gmres_tolerance: o.solver.gmres.tolerance,
            t_end: o.t_end,
            t_reached: progress.t,
            frames: progress.next_frame,
            steps_accepted: progress.steps.accepted,
            steps_rejected: progress.steps.rejected,
            onset_rejections: progress.work.onset_rejections,
            smallest_step: progress.steps.smallest,
            largest_step: progress.steps.largest,
            rosenbrock_steps: progress.steps.rosenbrock,
            bogacki_shampine_steps: progress.steps.bogacki_shampine,
            operators_built: progress.work.operators,
            mobility_products: progress.work.products,
            gmres_iterations: progress.work.gmres_iterations,
            gmres_max_iterations: progress.work.gmres_max_iterations,
            max_overlap: progress.work.max_overlap,
            max_contact_pairs: progress.work.max_contact_pairs,
            floor: scene.particles.domain.floor(),
            max_floor_overlap: progress.work.max_floor_overlap,
            trees_rebuilt: progress.work.trees_rebuilt,
            contact_stiffness: scene.physics.stiffness,
            wall_seconds,
            threads,
            ranks: RanksReport::now(),
            peak_memory_mib: crate::memory::peak_mib(),
            cloud_reynolds: None,
        }
    }
}
