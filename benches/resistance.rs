//! The resistance problem `M F = U` with rotation (6N unknowns), relative
//! residual 1e-10, by GMRES (direct operator) and by dense LU (assembly +
//! factorisation + solve), for N = 250, 500, 1000, 1500 on 2 threads.
//!
//! `cargo bench --bench resistance`. Each iteration is the whole solve, set-up
//! included, so the two times compare directly.

mod common;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use sediment::problem::{Problem, SolveOptions, solve};
use sediment::scene::Method;
use std::hint::black_box;

fn resistance(c: &mut Criterion) {
    common::init_threads();
    let mut group = c.benchmark_group("resistance_6N");
    group.sample_size(10);
    for n in [250, 500, 1000, 1500] {
        let mut scene = common::cloud(n);
        // A rigid-body-like motion: every sphere moves down and spins.
        for k in 0..n {
            scene.velocity[k] = [0.0, 0.0, -1.0];
            scene.angular_velocity[k] = [0.1, 0.0, 0.0];
        }
        report_preconditioners(&scene);
        for method in [Method::Gmres, Method::Lu] {
            let mut options = SolveOptions::from_scene(&scene);
            options.problem = Problem::Resistance;
            options.rotation = true;
            options.solver.method = method;
            let solution = solve(&scene, &options).expect("bench solve");
            eprintln!(
                "resistance N={n} method={method:?}: iterations {} residual {:.2e}",
                solution.stats.iterations, solution.stats.residual
            );
            group.bench_with_input(BenchmarkId::new(format!("{method:?}"), n), &n, |b, _| {
                b.iter(|| solve(black_box(&scene), &options).expect("bench solve"))
            });
        }
    }
    group.finish();
}

/// Prints the GMRES iterations with each preconditioner (not timed).
fn report_preconditioners(scene: &sediment::scene::Scene) {
    use sediment::operator::{Blocks, DirectMobility};
    use sediment::precondition::{CoarseParams, TwoLevel, self_resistance};
    use sediment::solver::{GmresParams, gmres};
    let (p, blocks) = (&scene.particles, Blocks::TranslationRotation);
    let op = DirectMobility::new(p, blocks);
    let n = p.len();
    let mut u = vec![0.0; 6 * n];
    for k in 0..n {
        u[3 * k..3 * k + 3].copy_from_slice(&scene.velocity[k]);
        u[3 * n + 3 * k..3 * n + 3 * k + 3].copy_from_slice(&scene.angular_velocity[k]);
    }
    let params = GmresParams {
        restart: 200,
        ..Default::default()
    };
    let mut f = vec![0.0; 6 * n];
    let plain = gmres(&op, &self_resistance(p, blocks), &u, &mut f, &params)
        .expect("converges")
        .iterations;
    f.fill(0.0);
    let two_level = TwoLevel::new(p, blocks, &CoarseParams::default());
    let coarse = gmres(&op, &two_level, &u, &mut f, &params)
        .expect("converges")
        .iterations;
    eprintln!(
        "preconditioners N={n}: self-resistance {plain} iterations, two-level ({} groups) {coarse} iterations",
        two_level.groups()
    );
}

criterion_group!(benches, resistance);
criterion_main!(benches);
