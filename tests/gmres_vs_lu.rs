//! GMRES against the dense LU reference on the resistance problem,
//! GMRES's own contract (non-convergence, warm start, non-symmetric systems),
//! and the independence of the thread count of the two-level solve, the
//! dense LU and the dense product.

mod common;

use sediment::Particles;
use sediment::operator::{Blocks, DenseMobility, DirectMobility};
use sediment::precondition::{CoarseParams, TwoLevel, self_resistance};
use sediment::scene::Scene;
use sediment::solver::{self, DenseLu, GmresParams, Identity, LinearOperator, SolverError, gmres};
use std::path::Path;

#[test]
fn gmres_equals_lu_on_a_500_sphere_polydisperse_cloud_with_rotation() {
    let p = common::random_spheres(31, 500, 0.5, 2.0, 45.0);
    let blocks = Blocks::TranslationRotation;
    let u = common::random_vector(32, blocks.dim(p.len()));

    let dense = DenseMobility::assemble(&p, blocks);
    let dim = dense.dim();
    let lu =
        DenseLu::factor(dense.into_column_major(), dim).expect("the mobility is positive definite");
    let f_lu = lu.solve(&u);

    let op = DirectMobility::new(&p, blocks);
    let params = GmresParams {
        tolerance: 1e-12,
        ..Default::default()
    };
    let mut f = vec![0.0; dim];
    let info =
        gmres(&op, &self_resistance(&p, blocks), &u, &mut f, &params).expect("GMRES converges");
    assert!(info.residual <= 1e-12);

    // ‖F − F_lu‖/‖F_lu‖ ≤ κ(M) · (residual + operator mismatch). The scaled
    // mobility of a dilute cloud has κ ≈ 10 (eigenvalues in about [0.3, 3]),
    // GMRES stops at 1e-12 and the two operators agree to ~1e-14, so the
    // error is ~1e-11: 1e-9 is the bound with a wide margin.
    let diff: Vec<f64> = f.iter().zip(&f_lu).map(|(a, b)| a - b).collect();
    let rel = solver::norm(&diff) / solver::norm(&f_lu);
    assert!(
        rel < 1e-9,
        "GMRES vs LU: {rel:e} after {} iterations",
        info.iterations
    );
    assert!(
        solver::relative_residual(&op, &f_lu, &u) < 1e-12,
        "LU residual"
    );
}

#[test]
fn gmres_reports_non_convergence_with_the_residual_reached() {
    let p = common::random_spheres(33, 200, 0.5, 2.0, 20.0);
    let op = DirectMobility::new(&p, Blocks::Translation);
    let u = common::random_vector(34, op.dim());
    let params = GmresParams {
        tolerance: 1e-12,
        restart: 3,
        max_iterations: 3,
    };
    let mut f = vec![0.0; op.dim()];
    match gmres(&op, &Identity, &u, &mut f, &params) {
        Err(SolverError::NoConvergence {
            iterations,
            residual,
            tolerance,
        }) => {
            assert_eq!(iterations, 3);
            assert_eq!(tolerance, 1e-12);
            // Three Krylov steps reduce the residual but nowhere near 1e-12.
            assert!(residual > 1e-12 && residual < 1.0, "residual {residual}");
            // The reported residual is the true one of the returned iterate.
            let true_residual = solver::relative_residual(&op, &f, &u);
            assert!((true_residual - residual).abs() <= 1e-12 * residual.max(1.0));
        }
        other => panic!("expected NoConvergence, got {other:?}"),
    }
}

#[test]
fn warm_start_from_the_solution_needs_no_iterations() {
    let p = common::random_spheres(35, 100, 0.5, 2.0, 15.0);
    let op = DirectMobility::new(&p, Blocks::TranslationRotation);
    let u = common::random_vector(36, op.dim());
    let pre = self_resistance(&p, Blocks::TranslationRotation);
    let params = GmresParams::default();
    let mut f = vec![0.0; op.dim()];
    let cold = gmres(&op, &pre, &u, &mut f, &params).unwrap();
    assert!(cold.iterations > 0);
    let warm = gmres(&op, &pre, &u, &mut f, &params).unwrap();
    assert_eq!(warm.iterations, 0);
    // A nearby right-hand side: a warm start saves iterations.
    let u2: Vec<f64> = u.iter().map(|v| v * 1.001).collect();
    let mut f2 = f.clone();
    let nearby = gmres(&op, &pre, &u2, &mut f2, &params).unwrap();
    assert!(
        nearby.iterations < cold.iterations,
        "{} vs {}",
        nearby.iterations,
        cold.iterations
    );
}

/// A dense non-symmetric matrix as an operator.
struct Dense {
    n: usize,
    rows: Vec<Vec<f64>>,
}

impl LinearOperator for Dense {
    fn dim(&self) -> usize {
        self.n
    }
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        for (y, row) in y.iter_mut().zip(&self.rows) {
            *y = row.iter().zip(x).map(|(a, b)| a * b).sum();
        }
    }
}

#[test]
fn gmres_solves_a_non_symmetric_system_with_restarts() {
    // I + a strongly non-symmetric random part: CG would not apply.
    let n = 120;
    let mut rng = common::rng(37);
    let rows: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| {
                    if i == j {
                        2.0
                    } else {
                        common::uniform(&mut rng, -0.1, 0.1) * if j > i { 2.0 } else { 0.5 }
                    }
                })
                .collect()
        })
        .collect();
    let a = Dense { n, rows };
    let b = common::random_vector(38, n);
    let params = GmresParams {
        tolerance: 1e-11,
        restart: 10,
        max_iterations: 500,
    };
    let mut x = vec![0.0; n];
    let info = gmres(&a, &Identity, &b, &mut x, &params).unwrap();
    assert!(info.cycles > 1, "the test should exercise restarts");
    assert!(solver::relative_residual(&a, &x, &b) <= 1e-11);
    // The history starts at the initial residual (x = 0: exactly 1).
    assert_eq!(info.history[0], 1.0);
}

#[test]
fn zero_right_hand_side_gives_zero() {
    let p = common::random_spheres(39, 10, 0.5, 1.0, 10.0);
    let op = DirectMobility::new(&p, Blocks::Translation);
    let mut x = vec![1.0; op.dim()];
    let info = gmres(
        &op,
        &Identity,
        &vec![0.0; op.dim()],
        &mut x,
        &GmresParams::default(),
    )
    .unwrap();
    assert_eq!(info.iterations, 0);
    assert!(x.iter().all(|&v| v == 0.0));
}

/// The spheres of a scene holding the one `[[cloud]]` table `cloud`.
fn cloud(cloud: &str) -> Particles {
    let text = format!("[[cloud]]\n{cloud}");
    Scene::parse(&text, Path::new("<test>"))
        .expect("a valid cloud")
        .particles
}

#[test]
fn two_level_preconditioner_halves_iterations_and_keeps_the_answer() {
    // A dilute random cloud in a ball: its collective modes make the plain
    // scaled system need many iterations.
    let p = &cloud("count = 600\ncloud_radius = 30.0\nradius_range = [0.5, 1.5]\nseed = 3\n");
    let blocks = Blocks::TranslationRotation;
    let op = DirectMobility::new(p, blocks);
    let u = common::random_vector(40, op.dim());
    let params = GmresParams {
        tolerance: 1e-10,
        restart: 100,
        ..Default::default()
    };
    let (mut f1, mut f2) = (vec![0.0; op.dim()], vec![0.0; op.dim()]);
    let plain = gmres(&op, &self_resistance(p, blocks), &u, &mut f1, &params).unwrap();
    let two_level = TwoLevel::new(p, blocks, &CoarseParams::default());
    assert!(two_level.groups() > 50);
    let better = gmres(&op, &two_level, &u, &mut f2, &params).unwrap();
    assert!(
        (better.iterations as f64) < 0.75 * plain.iterations as f64,
        "two-level {} vs plain {} iterations",
        better.iterations,
        plain.iterations
    );
    // Both meet 1e-10 on a system with κ ≈ 10–100: they agree to ~1e-9.
    let diff: Vec<f64> = f1.iter().zip(&f2).map(|(a, b)| a - b).collect();
    assert!(solver::norm(&diff) / solver::norm(&f1) < 1e-8);
}

#[test]
fn two_level_solve_is_bit_identical_for_any_thread_count() {
    // Enough groups that the coarse matrix (hundreds of rows) is factored
    // in blocks, which faer would otherwise cut by the thread count.
    let p = &cloud("count = 2000\ncloud_radius = 28.0\nseed = 5\n");
    let blocks = Blocks::Translation;
    let op = DirectMobility::new(p, blocks);
    let u = common::random_vector(41, op.dim());
    let params = GmresParams::default();
    let solve = |threads: usize| {
        common::in_pool(threads, || {
            let two_level = TwoLevel::new(p, blocks, &CoarseParams::default());
            assert!(two_level.groups() > 200);
            let mut f = vec![0.0; op.dim()];
            gmres(&op, &two_level, &u, &mut f, &params).unwrap();
            f
        })
    };
    let one = solve(1);
    for threads in [2, 3] {
        assert!(
            common::same_bits(&solve(threads), &one),
            "{threads} threads"
        );
    }
}

#[test]
fn dense_lu_and_product_are_bit_identical_for_any_thread_count() {
    // Large enough (3000 rows) that faer factors and multiplies in blocks.
    let p = common::random_spheres(43, 1000, 0.5, 1.5, 40.0);
    let blocks = Blocks::Translation;
    let u = common::random_vector(44, blocks.dim(p.len()));
    let solve = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let dense = DenseMobility::assemble(&p, blocks);
            let mut product = vec![0.0; u.len()];
            dense.apply(&u, &mut product);
            let dim = dense.dim();
            let lu = DenseLu::factor(dense.into_column_major(), dim).unwrap();
            (lu.solve(&u), product)
        })
    };
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let (one_solution, one_product) = solve(1);
    for threads in [2, 3] {
        let (solution, product) = solve(threads);
        assert!(
            bits(&solution) == bits(&one_solution),
            "LU, {threads} threads"
        );
        assert!(
            bits(&product) == bits(&one_product),
            "product, {threads} threads"
        );
    }
}
