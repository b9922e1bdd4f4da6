//! The JSON summaries of `sediment solve` and `sediment run` (docs/SCENES.md:
//! at least its keys, more after them).

use crate::dynamics::integrate::Scheme;
use crate::dynamics::model::Dynamics;
use crate::dynamics::simulation::{Progress, Simulation};
use crate::operator::FarFieldReport;
use crate::problem::{Problem, Solution, SolveOptions};
use crate::scene::{FarField, Method, Scene};
use serde::Serialize;

#[derive(Serialize)]
pub struct SolveSummary<'a> {
    pub problem: Problem,
    pub method: Method,
    pub far_field: FarField,
    pub particles: usize,
    pub unknowns: usize,
    pub iterations: usize,
    pub residual: f64,
    pub setup_seconds: f64,
    pub solve_seconds: f64,
    pub threads: usize,
    pub scene: String,
    pub rotation: bool,
    pub tolerance: f64,
    pub restart: usize,
    pub max_iterations: usize,
    pub cycles: usize,
    pub residual_history: &'a [f64],
    pub contact_pairs: usize,
    pub max_overlap: f64,
    pub far_field_reason: String,
    /// The tree's opening angle, expansion order and sampled relative error.
    pub theta: Option<f64>,
    pub order: Option<u8>,
    pub estimated_error: Option<f64>,
    pub accuracy: f64,
    pub preconditioner: &'a str,
}

impl<'a> SolveSummary<'a> {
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
            scene: scene.path.display().to_string(),
            rotation: options.rotation,
            tolerance: options.solver.gmres.tolerance,
            restart: options.solver.gmres.restart,
            max_iterations: options.solver.gmres.max_iterations,
            cycles: s.cycles,
            residual_history: &s.residual_history,
            contact_pairs: s.contact_pairs,
            max_overlap: s.max_overlap,
            preconditioner: &s.preconditioner,
            far_field_reason: far.reason,
            theta: far.theta,
            order: far.order,
            estimated_error: far.estimated_error,
            accuracy: options.solver.accuracy,
        }
    }
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    Finished,
    Interrupted,
    Failed,
}

/// `DIR/summary.json` of `sediment run` (docs/SCENES.md: the model chosen and
/// why, integrator, tolerance, step counts, solver iterations, largest
/// contact overlap, wall time).
#[derive(Serialize)]
pub struct RunSummary<'a> {
    pub scene: String,
    pub status: RunStatus,
    /// The error that ended a failed run.
    pub error: Option<String>,
    pub particles: usize,
    pub inertia: Dynamics,
    pub rotation: bool,
    pub model_reason: &'a str,
    pub max_stokes_number: f64,
    pub far_field: FarField,
    pub far_field_reason: &'a str,
    pub theta: Option<f64>,
    pub order: Option<u8>,
    pub estimated_error: Option<f64>,
    pub integrator: Scheme,
    pub integrator_reason: &'a str,
    /// Largest estimated position error per step, in a_ref.
    pub tolerance: f64,
    pub method: Method,
    pub gmres_tolerance: f64,
    pub t_end: f64,
    pub t_reached: f64,
    pub frames: u64,
    pub steps_accepted: u64,
    pub steps_rejected: u64,
    pub smallest_step: f64,
    pub largest_step: f64,
    pub operators_built: u64,
    pub mobility_products: u64,
    pub gmres_iterations: u64,
    pub gmres_max_iterations: u64,
    /// Largest contact overlap δ reached, in a_ref.
    pub max_overlap: f64,
    pub contact_stiffness: f64,
    pub wall_seconds: f64,
    pub threads: usize,
    /// The process's peak resident memory (VmHWM), MiB; `None` where
    /// /proc/self/status cannot be read.
    pub peak_memory_mib: Option<f64>,
}

impl<'a> RunSummary<'a> {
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
            smallest_step: progress.steps.smallest,
            largest_step: progress.steps.largest,
            operators_built: progress.work.operators,
            mobility_products: progress.work.products,
            gmres_iterations: progress.work.gmres_iterations,
            gmres_max_iterations: progress.work.gmres_max_iterations,
            max_overlap: progress.work.max_overlap,
            contact_stiffness: scene.physics.stiffness,
            wall_seconds,
            threads,
            peak_memory_mib: crate::memory::peak_mib(),
        }
    }
}
