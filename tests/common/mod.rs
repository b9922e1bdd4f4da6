//! Helpers shared by the integration tests: seeded random configurations.

#![allow(dead_code)]

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use sediment::Particles;

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Uniform in [lo, hi).
pub fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * ((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
}

/// `n` spheres, radii uniform in [a_lo, a_hi], centres uniform in a cube of
/// side `box_side`: at small sides they overlap and nest freely.
pub fn random_spheres(seed: u64, n: usize, a_lo: f64, a_hi: f64, box_side: f64) -> Particles {
    let mut r = rng(seed);
    Particles::from_spheres((0..n).map(|_| {
        let c = [0, 1, 2].map(|_| uniform(&mut r, 0.0, box_side));
        (c, uniform(&mut r, a_lo, a_hi))
    }))
}

/// A random vector of length `n`, entries in [−1, 1).
pub fn random_vector(seed: u64, n: usize) -> Vec<f64> {
    let mut r = rng(seed);
    (0..n).map(|_| uniform(&mut r, -1.0, 1.0)).collect()
}

pub fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// `‖a − b‖₂ / ‖b‖₂`.
pub fn relative_difference(a: &[f64], b: &[f64]) -> f64 {
    let diff: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    sediment::solver::norm(&diff) / sediment::solver::norm(b)
}

/// The octree of `p` with opening angle `theta` and order `order`, leaves
/// of the default size.
pub fn tree(
    p: &Particles,
    blocks: sediment::operator::Blocks,
    theta: f64,
    order: u8,
) -> sediment::operator::TreeMobility {
    let params = sediment::operator::TreeParams {
        theta,
        order,
        ..sediment::operator::TreeParams::default()
    };
    sediment::operator::TreeMobility::new(p, blocks, params)
}

/// `f` run in a rayon pool of its own with `threads` workers.
pub fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a pool of a few threads")
        .install(f)
}

/// Whether `a` and `b` hold the same numbers to the bit.
pub fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}
