//! The hard cases ([`sediment::validation::hard_cases`]) as report rows: GMRES against LU
//! on each resistance case, the tight cluster in a sparse cloud with the
//! tree, and the inertial pair over Stokes numbers.

use super::{relative_error, rigid_motion, timed};
use sediment::dynamics::model::Model;
use sediment::dynamics::simulation::{RunOptions, Simulation};
use sediment::operator::Blocks;
use sediment::operator::far_field::{sampled_error, tree_for_accuracy};
use sediment::problem::{Problem, SolveOptions, solve};
use sediment::scene::{Method, Scene};
use sediment::solver::LinearOperator;
use sediment::validation::hard_cases::{inertial_pair, resistance_cases};
use std::path::Path;

fn scene(text: &str) -> Scene {
    Scene::parse(text, Path::new("<hard case>")).expect("the hard cases are valid scenes")
}

#[derive(Clone, Debug)]
pub struct ResistanceCase {
    pub name: String,
    pub particles: usize,
    pub iterations: usize,
    pub residual: f64,
    pub gmres_seconds: f64,
    pub lu_seconds: f64,
    pub gmres_vs_lu: f64,
}

/// Each resistance case (6N, rigid motion) by GMRES at 1e-10 and by LU.
pub fn resistance_rows() -> Vec<ResistanceCase> {
    resistance_cases()
        .into_iter()
        .filter_map(|case| {
            let mut s = scene(&case.text);
            rigid_motion(&mut s);
            let mut options = SolveOptions::from_scene(&s);
            options.problem = Problem::Resistance;
            let (gmres, gmres_seconds) = timed(|| solve(&s, &options));
            options.solver.method = Method::Lu;
            let (lu, lu_seconds) = timed(|| solve(&s, &options));
            let (gmres, lu) = (gmres.ok()?, lu.ok()?);
            Some(ResistanceCase {
                name: case.name,
                particles: s.len(),
                iterations: gmres.stats.iterations,
                residual: gmres.stats.residual,
                gmres_seconds,
                lu_seconds,
                gmres_vs_lu: relative_error(&gmres.loads, &lu.loads),
            })
        })
        .collect()
}

#[derive(Clone, Debug)]
pub struct ClusterCase {
    pub particles: usize,
    pub theta: f64,
    pub build_and_check_seconds: f64,
    pub product_seconds: f64,
    pub sampled_error: f64,
}

/// 1000 spheres at volume fraction 20% inside a sparse cloud of
/// `sparse` others, the tree at accuracy 1e-3.
pub fn cluster_row(sparse: usize) -> ClusterCase {
    let radius = 900.0 * (sparse as f64 / 99_000.0).cbrt();
    let s = scene(&format!(
        "[physics]\nallow_overlap = true\n\
         [[cloud]]\ncount = {sparse}\ncloud_radius = {radius:?}\nseed = 21\n\
         [[cloud]]\ncount = 1000\ncloud_radius = 17.0\ncenter = [200.0, 0.0, 0.0]\nseed = 22\n"
    ));
    let loads = s.weights();
    let ((tree, report), build_and_check_seconds) = timed(|| {
        tree_for_accuracy(
            &s.particles,
            Blocks::Translation,
            1e-3,
            &[&loads],
            String::new(),
        )
    });
    let mut u = vec![0.0; loads.len()];
    let ((), product_seconds) = timed(|| tree.apply(&loads, &mut u));
    ClusterCase {
        particles: s.len(),
        theta: report.theta.unwrap_or(f64::NAN),
        build_and_check_seconds,
        product_seconds,
        sampled_error: sampled_error(Blocks::Translation, &tree, &loads),
    }
}

#[derive(Clone, Debug)]
pub struct StokesCase {
    pub stokes: f64,
    pub t_end: f64,
    pub steps: u64,
    pub rejected: u64,
    pub products: u64,
    pub gmres_iterations: u64,
    pub seconds: f64,
}

/// A vertical pair from rest, inertial, for 30 Stokes times (at least 1).
pub fn stokes_rows(stokes_numbers: &[f64]) -> Vec<StokesCase> {
    stokes_numbers
        .iter()
        .filter_map(|&st| {
            let t_end = (30.0 * st).max(1.0);
            let s = scene(&inertial_pair(st, t_end));
            let sim = Simulation::new(&s, Model::choose(&s), RunOptions::from_scene(&s)).ok()?;
            let mut progress = sim.start();
            let (result, seconds) = timed(|| sim.advance(&mut progress, |_, _| Ok(()), || false));
            result.ok()?;
            Some(StokesCase {
                stokes: st,
                t_end,
                steps: progress.steps.accepted,
                rejected: progress.steps.rejected,
                products: progress.work.products,
                gmres_iterations: progress.work.gmres_iterations,
                seconds,
            })
        })
        .collect()
}
