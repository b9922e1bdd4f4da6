//! Numerical stability on hard cases (issue 7): near contact, heavy
//! overlap and nesting, radii 1:50, dense packings, chains of touching
//! spheres, a tight cluster in a sparse cloud (tree), Stokes numbers from
//! 1e-6 to 10, very stiff springs. GMRES converges and agrees with LU, the
//! tree meets its accuracy, runs stay finite.

mod common;

use sediment::dynamics::model::Model;
use sediment::dynamics::simulation::{RunOptions, Simulation};
use sediment::operator::far_field::tree_for_accuracy;
use sediment::operator::{Blocks, DirectMobility};
use sediment::problem::{Problem, SolveOptions, solve};
use sediment::scene::{Method, Scene};
use sediment::solver::{self, LinearOperator};
use sediment::validation::hard_cases::{self, resistance_cases};
use std::path::Path;

fn scene(text: &str) -> Scene {
    Scene::parse(text, Path::new("hard.toml")).expect("a valid hard case")
}

#[test]
fn gmres_converges_and_agrees_with_lu_on_every_hard_case() {
    for case in resistance_cases() {
        let mut s = scene(&case.text);
        for k in 0..s.len() {
            s.velocity[k] = [0.0, 0.0, -1.0];
            s.angular_velocity[k] = [0.1, 0.0, 0.0];
        }
        let mut options = SolveOptions::from_scene(&s);
        options.problem = Problem::Resistance;
        let gmres = solve(&s, &options).unwrap_or_else(|e| panic!("{}: {e}", case.name));
        options.solver.method = Method::Lu;
        let lu = solve(&s, &options).unwrap_or_else(|e| panic!("{}: {e}", case.name));
        assert!(gmres.loads.iter().all(|f| f.is_finite()), "{}", case.name);
        // Well below the ~100 at which the issue asks for a stronger
        // preconditioner.
        assert!(
            gmres.stats.iterations <= 100,
            "{}: {} iterations",
            case.name,
            gmres.stats.iterations
        );
        // GMRES stops at a relative residual of 1e-10; the forces then differ
        // from LU's by at most κ · 1e-10, with κ the condition number of the
        // self-resistance-scaled mobility. For these cases κ stays below
        // 10⁴ (dense packings and touching chains are the worst), so 1e-6.
        let diff: Vec<f64> = gmres
            .loads
            .iter()
            .zip(&lu.loads)
            .map(|(a, b)| a - b)
            .collect();
        let rel = solver::norm(&diff) / solver::norm(&lu.loads);
        assert!(rel < 1e-6, "{}: GMRES vs LU {rel:e}", case.name);
    }
}

#[test]
fn tree_meets_its_accuracy_on_a_tight_cluster_inside_a_sparse_cloud() {
    let s = scene(
        "[physics]\nallow_overlap = true\n\
         [[cloud]]\ncount = 19000\ncloud_radius = 400.0\nseed = 21\n\
         [[cloud]]\ncount = 1000\ncloud_radius = 17.0\ncenter = [100.0, 0.0, 0.0]\nseed = 22\n",
    );
    let blocks = Blocks::Translation;
    let loads = s.weights();
    let (tree, report) = tree_for_accuracy(&s.particles, blocks, 1e-3, &[&loads], String::new());
    let mut exact = vec![0.0; loads.len()];
    DirectMobility::new(&s.particles, blocks).apply(&loads, &mut exact);
    let mut approx = vec![0.0; loads.len()];
    tree.apply(&loads, &mut approx);
    let diff: Vec<f64> = approx.iter().zip(&exact).map(|(a, b)| a - b).collect();
    let rel = solver::norm(&diff) / solver::norm(&exact);
    assert!(rel <= 1e-3, "error {rel:e}, θ {:?}", report.theta);
}

/// A vertical pair from rest for `t_end` at Stokes number `st`.
fn inertial_pair(st: f64, t_end: f64) -> Vec<f64> {
    let s = scene(&hard_cases::inertial_pair(st, t_end));
    let sim = Simulation::new(&s, Model::choose(&s), RunOptions::from_scene(&s)).unwrap();
    let mut progress = sim.start();
    let mut last = Vec::new();
    sim.advance(
        &mut progress,
        |f, _| {
            last = f.v.to_vec();
            Ok(())
        },
        || false,
    )
    .unwrap_or_else(|e| panic!("St = {st}: {e}"));
    last
}

#[test]
fn inertial_runs_stay_finite_and_settle_for_stokes_numbers_from_1e_6_to_10() {
    // A vertical pair at l = 4 settles at 1 + 3/(2·4) − 1/4³ (docs/MODEL.md §9).
    let terminal = 1.0 + 3.0 / 8.0 - 1.0 / 64.0;
    for st in [1e-6, 1e-3, 1e-1, 1.0, 10.0] {
        // Long enough for e^{−t/St} to vanish: 30 Stokes times, and at least 1.
        let v = inertial_pair(st, (30.0 * st).max(1.0));
        assert!(v.iter().all(|x| x.is_finite()), "St = {st}");
        for k in 0..2 {
            // Relaxed to e^{−30} ≈ 1e-13; the integration tolerance (1e-6 per
            // step in position, about 1e-4 in velocity over steps ~St) bounds
            // the rest.
            assert!((v[3 * k + 2] + terminal).abs() < 1e-3, "St = {st}: {v:?}");
        }
    }
}

#[test]
fn very_stiff_springs_push_an_overlap_apart_and_stay_finite() {
    let s = scene(
        "[physics]\ninertia = \"overdamped\"\nallow_overlap = true\nstiffness = 1e6\n\
         [run]\nt_end = 0.01\noutput_interval = 0.01\n\
         [[particle]]\nposition = [0.0, 0.0, 0.0]\n[[particle]]\nposition = [1.8, 0.0, 0.0]\n\
         [[particle]]\nposition = [0.9, 0.0, 1.7]\n",
    );
    let sim = Simulation::new(&s, Model::choose(&s), RunOptions::from_scene(&s)).unwrap();
    let mut progress = sim.start();
    let mut last = Vec::new();
    sim.advance(
        &mut progress,
        |f, _| {
            last = f.x.to_vec();
            Ok(())
        },
        || false,
    )
    .expect("a stiff run completes");
    assert!(last.iter().all(|x| x.is_finite()));
    let d =
        ((last[3] - last[0]).powi(2) + (last[4] - last[1]).powi(2) + (last[5] - last[2]).powi(2))
            .sqrt();
    // The spring relaxes on a time 1/k = 1e-6 to where it balances the
    // weights: an overlap of order weight/k = 1e-6, far below the 0.2 it
    // started with.
    assert!(d > 2.0 - 1e-4, "separation {d}");
    assert!(
        progress.steps.accepted > 100,
        "a stiff spring takes many steps"
    );
}
