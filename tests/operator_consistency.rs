//! The fast operator against the dense reference, and its independence of
//! the thread count.

mod common;

use sediment::Particles;
use sediment::operator::{Blocks, DenseMobility, DirectMobility};
use sediment::solver::LinearOperator;

fn products(p: &Particles, blocks: Blocks, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let dense = DenseMobility::assemble(p, blocks);
    let direct = DirectMobility::new(p, blocks);
    let x = common::random_vector(seed, direct.dim());
    let (mut yd, mut yf) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    dense.apply(&x, &mut yd);
    direct.apply(&x, &mut yf);
    (yf, yd)
}

/// The direct sum and the dense product add the same terms in different
/// orders (and the direct sum with FMA): each of N terms carries a relative
/// rounding error ~1e-16, so the sums agree to ~N·1e-16 in the worst case
/// and ~√N·1e-16 typically; for N ≤ 600 that is ≤ 6e-14. 1e-12 leaves a
/// margin and still catches any wrong block (an error of one pair's term in
/// a sum over hundreds is ≥ 1e-4 relative).
const DENSE_AGREEMENT: f64 = 1e-12;

#[test]
fn direct_product_equals_dense_product_for_a_dilute_polydisperse_cloud() {
    let p = common::random_spheres(21, 600, 0.3, 2.5, 60.0);
    for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
        let (direct, dense) = products(&p, blocks, 5);
        let diff = common::relative_difference(&direct, &dense);
        assert!(diff < DENSE_AGREEMENT, "{blocks:?}: {diff}");
    }
}

#[test]
fn direct_product_equals_dense_product_with_overlapping_and_nested_spheres() {
    // Tightly packed: hundreds of overlapping pairs, some nested.
    let p = common::random_spheres(22, 150, 0.2, 2.0, 10.0);
    let pairs = sediment::neighbors::overlapping_pairs(&p, 1.0).len();
    assert!(pairs > 100, "only {pairs} overlapping pairs");
    for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
        let (direct, dense) = products(&p, blocks, 6);
        let diff = common::relative_difference(&direct, &dense);
        assert!(diff < DENSE_AGREEMENT, "{blocks:?}: {diff}");
    }
}

#[test]
fn sizes_that_do_not_fill_the_last_vector_block() {
    for n in [1, 2, 3, 5, 17, 33] {
        let p = common::random_spheres(n as u64, n, 0.5, 1.5, 3.0 * n as f64);
        let (direct, dense) = products(&p, Blocks::TranslationRotation, 7);
        assert!(
            common::relative_difference(&direct, &dense) < DENSE_AGREEMENT,
            "n = {n}"
        );
    }
}

/// The direct sum evaluates each far pair once for both directions, in
/// tiles of two strips of 128 spheres (src/operator/mutual.rs): one strip
/// alone, full or not, two with the second part-filled, and odd and even
/// counts of strips (an odd count leaves one strip out of each round) all
/// give the dense product.
#[test]
fn every_count_of_strips_gives_the_dense_product() {
    for n in [100, 128, 129, 300, 385, 520] {
        let p = common::random_spheres(n as u64, n, 0.5, 1.5, 4.0 * (n as f64).cbrt());
        for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
            let (direct, dense) = products(&p, blocks, 8);
            let diff = common::relative_difference(&direct, &dense);
            assert!(diff < DENSE_AGREEMENT, "n = {n}, {blocks:?}: {diff}");
        }
    }
}

fn product_with_threads(op: &DirectMobility, x: &[f64], threads: usize) -> Vec<f64> {
    let mut y = vec![0.0; x.len()];
    common::in_pool(threads, || op.apply(x, &mut y));
    y
}

#[test]
fn direct_product_is_bit_identical_for_any_thread_count() {
    let p = common::random_spheres(23, 2000, 0.5, 1.5, 40.0);
    for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
        let op = DirectMobility::new(&p, blocks);
        let x = common::random_vector(8, op.dim());
        let one = product_with_threads(&op, &x, 1);
        for threads in [2, 3] {
            let many = product_with_threads(&op, &x, threads);
            assert!(
                common::same_bits(&many, &one),
                "{blocks:?}, {threads} threads"
            );
        }
    }
}

#[test]
fn translation_operator_is_the_torque_free_part_of_the_full_one() {
    let p = common::random_spheres(24, 100, 0.5, 1.5, 20.0);
    let n = p.len();
    let mut x = common::random_vector(9, 6 * n);
    x[3 * n..].fill(0.0);
    let full = DirectMobility::new(&p, Blocks::TranslationRotation);
    let part = DirectMobility::new(&p, Blocks::Translation);
    let (mut y6, mut y3) = (vec![0.0; 6 * n], vec![0.0; 3 * n]);
    full.apply(&x, &mut y6);
    part.apply(&x[..3 * n], &mut y3);
    // The same sums in the same order: exactly equal.
    assert_eq!(&y6[..3 * n], &y3[..]);
}
