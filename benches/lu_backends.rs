//! Dense LU backends on the same well-conditioned n × n system with 2
//! threads: faer's parallel partial-pivoting LU (our reference solver) against
//! nalgebra's LU. One timed factorisation each (nalgebra's takes over a
//! minute at n = 6000, too long for repeated criterion samples).
//!
//! `cargo bench --bench lu_backends [-- N ...]` (default N = 3000 6000).

use nalgebra::DMatrix;
use sediment::solver::DenseLu;
use std::time::Instant;

fn main() {
    rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build_global()
        .expect("thread pool");
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sizes = if sizes.is_empty() {
        vec![3000, 6000]
    } else {
        sizes
    };
    println!("n,backend,seconds,gflops,relative_residual");
    for n in sizes {
        // Diagonally dominant with pseudo-random off-diagonal entries.
        let entry = |i: usize, j: usize| {
            let h = (i * 2_654_435_761 + j * 40_503) % 1_000_003;
            (h as f64 / 1_000_003.0 - 0.5) + if i == j { n as f64 / 4.0 } else { 0.0 }
        };
        let data: Vec<f64> = (0..n * n).map(|k| entry(k % n, k / n)).collect();
        let b: Vec<f64> = (0..n).map(|i| (i % 7) as f64 - 3.0).collect();
        let flops = 2.0 / 3.0 * (n as f64).powi(3);
        let residual = |x: &[f64]| {
            let mut r2 = 0.0;
            for i in 0..n {
                let ax: f64 = (0..n).map(|j| data[j * n + i] * x[j]).sum();
                r2 += (b[i] - ax).powi(2);
            }
            r2.sqrt() / b.iter().map(|v| v * v).sum::<f64>().sqrt()
        };

        let start = Instant::now();
        let lu = DenseLu::factor(data.clone(), n).expect("the matrix is regular");
        let seconds = start.elapsed().as_secs_f64();
        let x = lu.solve(&b);
        println!(
            "{n},faer,{seconds:.3},{:.1},{:.1e}",
            flops / seconds / 1e9,
            residual(&x)
        );

        let matrix = DMatrix::from_column_slice(n, n, &data);
        let start = Instant::now();
        let lu = matrix.lu();
        let seconds = start.elapsed().as_secs_f64();
        let x = lu
            .solve(&nalgebra::DVector::from_column_slice(&b))
            .expect("nonsingular");
        println!(
            "{n},nalgebra,{seconds:.3},{:.1},{:.1e}",
            flops / seconds / 1e9,
            residual(x.as_slice())
        );
    }
}
