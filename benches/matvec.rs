//! The matrix-free direct product `U = M F` for N = 1000, 5000, 20000, with
//! translation only (3N) and with rotation (6N), on 2 threads, with every
//! vector path this processor runs (AVX-512, AVX2, portable) side by side.
//!
//! `cargo bench --bench matvec`; pair interactions per second = N² / time.

mod common;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use sediment::operator::{Blocks, DirectMobility};
use sediment::simd::Path;
use sediment::solver::LinearOperator;
use std::hint::black_box;

fn direct_product(c: &mut Criterion) {
    common::init_threads();
    let mut group = c.benchmark_group("direct_product");
    group.sample_size(10);
    for n in [1000, 5000, 20000] {
        let particles = common::particles(n);
        for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
            let op = DirectMobility::new(&particles, blocks);
            let x: Vec<f64> = (0..op.dim())
                .map(|k| ((k * 7919) % 1000) as f64 / 1000.0 - 0.5)
                .collect();
            let mut y = vec![0.0; op.dim()];
            group.throughput(Throughput::Elements((n * n) as u64));
            for asked in [Path::Avx512, Path::Avx2, Path::Portable] {
                if Path::select(asked) != asked {
                    continue;
                }
                let label = format!("{}/{asked:?}", if blocks.rotation() { "6N" } else { "3N" });
                group.bench_with_input(BenchmarkId::new(label, n), &n, |b, _| {
                    b.iter(|| op.apply(black_box(&x), black_box(&mut y)))
                });
            }
        }
    }
    group.finish();
}

criterion_group!(benches, direct_product);
criterion_main!(benches);
