//! The resistance problem on the tree meets the asked accuracy in the
//! forces (src/resistance.rs): `accuracy ε` is the relative 2-norm error of
//! the forces and torques against dense LU (and, at 2·10⁴ spheres, against
//! GMRES on the direct sum), for uniform, dense, polydisperse and chain
//! configurations, with and without rotation, at ε = 1e-3 and 1e-6.

mod common;

use sediment::Particles;
use sediment::error::Error;
use sediment::operator::Blocks;
use sediment::problem::solve_resistance;
use sediment::scene::{FarField, Method, Scene};
use sediment::settings::SolverSettings;
use sediment::solver::SolverError;
use std::path::Path;

fn spheres(text: &str) -> Particles {
    Scene::parse(text, Path::new("<test>"))
        .expect("a valid scene")
        .particles
}

/// Every sphere moving down at unit speed and, with rotation, spinning at
/// 0.1 about x, plus a pseudo-random part of a tenth of it: a
/// right-hand side with fine structure, not only the rigid motion.
fn velocities(n: usize, blocks: Blocks) -> Vec<f64> {
    let mut state = 11u64;
    let mut v = vec![0.0; blocks.dim(n)];
    for (k, v) in v.iter_mut().enumerate() {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let noise = 0.1 * ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
        let rigid = match (k < 3 * n, k % 3) {
            (true, 2) => -1.0,
            (false, 0) => 0.1,
            _ => 0.0,
        };
        *v = rigid + noise;
    }
    v
}

fn settings(method: Method, far_field: FarField, accuracy: f64, tolerance: f64) -> SolverSettings {
    let mut s = SolverSettings {
        method,
        far_field,
        accuracy,
        ..SolverSettings::default()
    };
    s.gmres.tolerance = tolerance;
    s
}

/// The tree's forces at 1e-3 and 1e-6 against `reference` (LU's or the
/// direct sum's, themselves good to 1e-9 or better: far below 1e-6).
fn check_tree_against(p: &Particles, blocks: Blocks, u: &[f64], reference: &[f64], case: &str) {
    for accuracy in [1e-3, 1e-6] {
        let (f, stats) = solve_resistance(
            p,
            blocks,
            &settings(Method::Gmres, FarField::Tree, accuracy, 1e-10),
            u,
        )
        .expect("the tree solve converges");
        let error = common::relative_difference(&f, reference);
        let report = stats
            .force_accuracy
            .expect("a tree solve reports its accuracy");
        eprintln!(
            "{case}, {blocks:?}, asked {accuracy:e}: error {error:.2e}, estimate {:.2e}, {} iterations, {} stages",
            report.error_estimate, stats.iterations, report.stages
        );
        assert!(
            error <= accuracy,
            "{case}, {blocks:?}, asked {accuracy:e}: error {error:e} (estimate {:e}, {report:?})",
            report.error_estimate
        );
        // The estimate is an estimate of this error, not a bound far off:
        // its larger term takes the correction's error as its tolerance c
        // times its size, which holds to about that fraction (measured:
        // 0.91 to 3.4 times the error), and it stays within a factor 30 of
        // the asked accuracy.
        assert!(
            report.error_estimate >= 0.5 * error && report.error_estimate <= 30.0 * accuracy,
            "{case}, {blocks:?}, asked {accuracy:e}: error {error:e}, {report:?}"
        );
    }
}

fn check_against_lu(p: &Particles, case: &str) {
    for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
        let u = velocities(p.len(), blocks);
        let (lu, _) = solve_resistance(
            p,
            blocks,
            &settings(Method::Lu, FarField::Exact, 1e-3, 1e-10),
            &u,
        )
        .expect("LU solves a positive definite mobility");
        check_tree_against(p, blocks, &u, &lu, case);
    }
}

#[test]
fn uniform_cloud_forces_meet_the_asked_accuracy() {
    let p = spheres("[[cloud]]\ncount = 1500\ncloud_radius = 26\nmin_gap = 0.01\nseed = 3\n");
    check_against_lu(&p, "uniform φ = 0.09");
}

#[test]
fn dense_cloud_forces_meet_the_asked_accuracy() {
    // φ = 0.3: neighbours a few hundredths of a radius apart.
    let p = spheres("[[cloud]]\ncount = 1000\ncloud_radius = 15\nmin_gap = 0.01\nseed = 5\n");
    check_against_lu(&p, "dense φ = 0.3");
}

#[test]
fn polydisperse_cloud_forces_meet_the_asked_accuracy() {
    // Radii 1:10, the torque rows then span three decades of resistance.
    let p = spheres(
        "[[cloud]]\ncount = 800\ncloud_radius = 60\nradius_range = [0.3, 3.0]\nmin_gap = 0.01\nseed = 7\n",
    );
    check_against_lu(&p, "polydisperse 1:10");
}

#[test]
fn chain_forces_meet_the_asked_accuracy() {
    // 400 spheres in a line, gaps of 0.05 radii: the most elongated case,
    // and one of strong lubrication-free pair coupling.
    let p = spheres("[[lattice]]\ncounts = [400, 1, 1]\nspacing = 2.05\ncenter = [0, 0, 0]\n");
    check_against_lu(&p, "chain");
}

/// At 2·10⁴ spheres (LU's matrix would take 29 GiB) the reference is GMRES
/// on the direct sum to 1e-10, whose forces' error is about 200 × 1e-10.
#[test]
fn forces_of_twenty_thousand_spheres_meet_the_asked_accuracy() {
    let p = spheres("[[cloud]]\ncount = 20000\ncloud_radius = 59.5\nmin_gap = 0.01\nseed = 9\n");
    let blocks = Blocks::Translation;
    let u = velocities(p.len(), blocks);
    let (direct, _) = solve_resistance(
        &p,
        blocks,
        &settings(Method::Gmres, FarField::Exact, 1e-3, 1e-10),
        &u,
    )
    .expect("GMRES on the direct sum converges");
    check_tree_against(&p, blocks, &u, &direct, "2·10⁴ spheres");
}

#[test]
fn a_tree_solve_that_cannot_converge_fails_with_the_residual_reached() {
    let p = spheres("[[cloud]]\ncount = 500\ncloud_radius = 18\nmin_gap = 0.01\nseed = 3\n");
    let blocks = Blocks::Translation;
    let u = velocities(p.len(), blocks);
    let mut s = settings(Method::Gmres, FarField::Tree, 1e-6, 1e-10);
    s.gmres.max_iterations = 3;
    match solve_resistance(&p, blocks, &s, &u) {
        Err(Error::Solver(SolverError::NoConvergence {
            iterations,
            residual,
            tolerance,
        })) => {
            assert_eq!(iterations, 3);
            assert!(residual > tolerance && residual.is_finite(), "{residual:e}");
        }
        other => panic!("expected non-convergence, got {:?}", other.map(|_| ())),
    }
}
