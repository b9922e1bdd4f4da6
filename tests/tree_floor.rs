//! The octree above a floor (docs/MODEL.md §11) against the exact direct
//! sum with the floor's image terms: exact when nothing is expanded (also
//! for spheres overlapping the floor, whose rows and columns are damped),
//! converging as θ → 0 and as the order grows (the images' part alone
//! too), within the asked accuracy for clouds landing on the floor, far
//! above it and polydisperse, for settling and random loads, with and
//! without rotation; refits keep the floor.

mod common;

use sediment::Particles;
use sediment::domain::Domain;
use sediment::operator::far_field::tree_for_accuracy;
use sediment::operator::{Blocks, DirectMobility, TreeMobility, TreeParams};
use sediment::solver::LinearOperator;

const BOTH: [Blocks; 2] = [Blocks::Translation, Blocks::TranslationRotation];

fn product(op: &impl LinearOperator, v: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; v.len()];
    op.apply(v, &mut out);
    out
}

fn relative_error(a: &[f64], exact: &[f64]) -> f64 {
    common::relative_difference(a, exact)
}

/// `n` random spheres of radii `radii` in a box of side `side` whose
/// lowest sphere is `gap` above a floor at z = −7.
fn above_floor(seed: u64, n: usize, radii: (f64, f64), side: f64, gap: f64) -> Particles {
    let floor = -7.0;
    let box_ = common::random_spheres(seed, n, radii.0, radii.1, side);
    let low = box_.z.iter().copied().fold(f64::INFINITY, f64::min);
    Particles::from_spheres((0..box_.len()).map(|k| {
        let a = box_.radius[k];
        let z = floor + gap + a + (box_.z[k] - low);
        ([box_.x[k], box_.y[k], z], a)
    }))
    .in_domain(Domain::Floor { z: floor })
}

/// Weights plus a sideways part (a settling cloud's load, not exactly
/// vertical) and, with rotation, small torques.
fn settling(p: &Particles, blocks: Blocks) -> Vec<f64> {
    let n = p.len();
    let noise = common::random_vector(9, blocks.dim(n));
    (0..blocks.dim(n))
        .map(|i| match i {
            i if i >= 3 * n => 0.1 * noise[i],
            i if i % 3 == 2 => -p.radius[i / 3].powi(3),
            i => 0.1 * p.radius[i / 3].powi(3) * noise[i],
        })
        .collect()
}

/// Pseudo-random forces and torques: the load of a Krylov vector.
fn random(p: &Particles, blocks: Blocks) -> Vec<f64> {
    common::random_vector(17, blocks.dim(p.len()))
}

#[test]
fn nothing_expanded_is_the_direct_sum_with_the_floor() {
    // Dense spheres touching the floor, some sunk into it (damped).
    let mut p = above_floor(4, 400, (0.5, 2.0), 12.0, 0.0);
    for k in (0..p.len()).step_by(7) {
        p.z[k] -= 0.3 * p.radius[k];
    }
    let params = TreeParams {
        theta: 0.0,
        leaf_size: 8,
        ..TreeParams::default()
    };
    for blocks in BOTH {
        let v = random(&p, blocks);
        let exact = product(&DirectMobility::new(&p, blocks), &v);
        let e = relative_error(&product(&TreeMobility::new(&p, blocks, params), &v), &exact);
        // The same terms in another order (single-sphere leaves expanded at
        // their own centres, which is exact at order 4): rounding, 1e-13.
        assert!(e < 1e-13, "{blocks:?}: {e}");
    }
}

#[test]
fn error_falls_as_theta_shrinks_and_the_order_grows() {
    let p = above_floor(5, 3000, (0.5, 1.5), 60.0, 1.0);
    for blocks in BOTH {
        let v = random(&p, blocks);
        let exact = product(&DirectMobility::new(&p, blocks), &v);
        let error = |theta, order| {
            let params = TreeParams {
                theta,
                order,
                ..TreeParams::default()
            };
            relative_error(&product(&TreeMobility::new(&p, blocks, params), &v), &exact)
        };
        let mut last = f64::INFINITY;
        for theta in [0.8, 0.6, 0.4, 0.2] {
            let e = error(theta, 4);
            // Order 4: the error falls about as θ⁵; each step at least halves it.
            assert!(e < 0.5 * last, "{blocks:?} θ = {theta}: {e} after {last}");
            last = e;
        }
        let mut last = f64::INFINITY;
        for order in [2, 4, 6, 8, 10, 12] {
            let e = error(0.6, order);
            // At θ = 0.6 two more orders gain about 0.6² ≈ 1/3 at least.
            assert!(e < last / 2.5, "{blocks:?} order {order}: {e} after {last}");
            last = e;
        }
    }
}

/// The floor's part alone (the product above the floor minus the one in
/// unbounded fluid, both trees having the same cells and lists for the
/// spheres among themselves) converges with the order: the images'
/// expansions are tested on their own, not hidden below the free part.
#[test]
fn the_images_part_converges_with_the_order() {
    for (name, gap) in [("landing", 0.05), ("far above", 80.0)] {
        let p = above_floor(10, 2000, (0.5, 1.5), 40.0, gap);
        let free = Particles {
            domain: Domain::Unbounded,
            ..p.clone()
        };
        for blocks in BOTH {
            let v = random(&p, blocks);
            let wall_part = |a: Vec<f64>, b: Vec<f64>| -> Vec<f64> {
                a.iter().zip(&b).map(|(x, y)| x - y).collect()
            };
            let exact = wall_part(
                product(&DirectMobility::new(&p, blocks), &v),
                product(&DirectMobility::new(&free, blocks), &v),
            );
            let mut last = f64::INFINITY;
            for order in [2, 4, 6, 8, 10, 12] {
                let params = TreeParams {
                    theta: 0.6,
                    order,
                    ..TreeParams::default()
                };
                let tree = wall_part(
                    product(&TreeMobility::new(&p, blocks, params), &v),
                    product(&TreeMobility::new(&free, blocks, params), &v),
                );
                let e = relative_error(&tree, &exact);
                assert!(
                    e < last / 2.5,
                    "{name} {blocks:?} order {order}: {e} after {last}"
                );
                last = e;
            }
            // The truncation bound θ^(p+1) = 0.6¹³ ≈ 1.3e-3 (measured, 3N:
            // 1.5e-4 landing, where the images of the lowest cells are
            // nearest, 3e-7 far above).
            assert!(last < 1.3e-3, "{name} {blocks:?} order 12: {last}");
        }
    }
}

#[test]
fn asked_accuracy_is_met_above_the_floor() {
    let clouds = [
        ("landing", above_floor(6, 3000, (0.5, 1.5), 50.0, 0.05)),
        ("far above", above_floor(7, 2000, (0.5, 1.5), 30.0, 80.0)),
        (
            "polydisperse 1:10",
            above_floor(8, 2000, (0.3, 3.0), 70.0, 0.0),
        ),
    ];
    for (name, p) in &clouds {
        for blocks in BOTH {
            let exact_of = |v: &[f64]| product(&DirectMobility::new(p, blocks), v);
            for (load, v) in [
                ("settling", settling(p, blocks)),
                ("random", random(p, blocks)),
            ] {
                let exact = exact_of(&v);
                for accuracy in [1e-3, 1e-6, 1e-9] {
                    let (tree, report) =
                        tree_for_accuracy(p, blocks, accuracy, &[&v], String::new());
                    // The true error over every sphere, not only the sampled ones.
                    let e = relative_error(&product(&tree, &v), &exact);
                    assert!(
                        e <= accuracy,
                        "{name} {blocks:?} {load} ε = {accuracy}: error {e}, θ = {:?}, \
                         order {:?}, sampled {:?}",
                        report.theta,
                        report.order,
                        report.estimated_error
                    );
                }
            }
        }
    }
}

#[test]
fn refitted_tree_keeps_the_floor() {
    // θ = 0 expands nothing: both are the exact sum, whatever the cells.
    let p = above_floor(9, 300, (0.5, 1.5), 20.0, 0.5);
    let moved = Particles::from_spheres(
        (0..p.len()).map(|k| ([p.x[k] + 0.3, p.y[k], p.z[k] - 0.4], p.radius[k])),
    )
    .in_domain(p.domain);
    let params = TreeParams {
        theta: 0.0,
        ..TreeParams::default()
    };
    for blocks in BOTH {
        let refit = TreeMobility::new(&p, blocks, params).refit(&moved);
        let v = settling(&moved, blocks);
        let exact = product(&DirectMobility::new(&moved, blocks), &v);
        let e = relative_error(&product(&refit, &v), &exact);
        assert!(e < 1e-13, "{blocks:?}: {e}");
    }
}

/// Above the floor too, a tree given another opening angle (the images'
/// lists drawn anew with the spheres') is the tree built with it.
#[test]
fn a_tree_given_another_angle_keeps_the_floor() {
    let p = above_floor(5, 2000, (0.5, 1.5), 60.0, 0.5);
    for blocks in BOTH {
        let v = settling(&p, blocks);
        let given = common::tree(&p, blocks, 0.5, 5).with_angle(0.7, 5);
        let built = common::tree(&p, blocks, 0.7, 5);
        assert_eq!(product(&given, &v), product(&built, &v), "{blocks:?}");
    }
}
