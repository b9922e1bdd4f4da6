//! The octree operator against the exact direct sum (docs/MODEL.md §8):
//! exact when nothing is expanded, converging as θ → 0 and as the order
//! grows, within the asked accuracy on uniform, clustered, polydisperse and
//! planar clouds, for settling and random loads, with and without rotation,
//! translation invariant, and independent of threads.

mod common;

use sediment::Particles;
use sediment::operator::far_field::tree_for_accuracy;
use sediment::operator::{Blocks, DirectMobility, TreeMobility, TreeParams};
use sediment::scene::Scene;
use sediment::solver::LinearOperator;
use std::path::Path;

fn cloud(text: &str) -> Particles {
    Scene::parse(text, Path::new("test.toml"))
        .expect("a valid cloud")
        .particles
}

/// Weights (−ẑ, scaled by volume) plus a sideways part and, with rotation,
/// torques: a load like a settling cloud's but not exactly parallel.
fn loads(p: &Particles, blocks: Blocks) -> Vec<f64> {
    let n = p.len();
    let noise = common::random_vector(9, blocks.dim(n));
    let mut v = vec![0.0; blocks.dim(n)];
    for k in 0..n {
        let a3 = p.radius[k].powi(3);
        v[3 * k] = 0.1 * a3 * noise[3 * k];
        v[3 * k + 1] = 0.1 * a3 * noise[3 * k + 1];
        v[3 * k + 2] = -a3;
    }
    for (t, r) in v[3 * n..].iter_mut().zip(&noise[3 * n..]) {
        *t = 0.1 * r;
    }
    v
}

fn product(op: &impl LinearOperator, v: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; v.len()];
    op.apply(v, &mut out);
    out
}

fn relative_error(a: &[f64], exact: &[f64]) -> f64 {
    let d: f64 = a.iter().zip(exact).map(|(x, y)| (x - y) * (x - y)).sum();
    let e: f64 = exact.iter().map(|y| y * y).sum();
    (d / e).sqrt()
}

fn tree_error(p: &Particles, blocks: Blocks, params: TreeParams) -> f64 {
    let v = loads(p, blocks);
    let exact = product(&DirectMobility::new(p, blocks), &v);
    relative_error(&product(&TreeMobility::new(p, blocks, params), &v), &exact)
}

const UNIFORM: &str = "[[cloud]]\ncount = 3000\ncloud_radius = 36.0\nseed = 1\n";

#[test]
fn nothing_expanded_is_the_direct_sum_even_for_overlapping_and_nested_spheres() {
    // Dense random spheres: overlapping and nested pairs abound.
    let p = common::random_spheres(4, 400, 0.5, 2.0, 12.0);
    for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
        let params = TreeParams {
            theta: 0.0,
            leaf_size: 8,
            ..TreeParams::default()
        };
        // Only summation order differs from the direct sum: a few hundred
        // terms of O(1), so 1e-13 relative is some 500 ulp of headroom.
        let e = tree_error(&p, blocks, params);
        assert!(e < 1e-13, "{blocks:?}: {e}");
    }
}

/// Pseudo-random forces and torques: the load of a Krylov vector.
fn random_loads(p: &Particles, blocks: Blocks) -> Vec<f64> {
    common::random_vector(17, blocks.dim(p.len()))
}

#[test]
fn error_falls_as_theta_shrinks() {
    let p = cloud(UNIFORM);
    let mut last = f64::INFINITY;
    for theta in [0.8, 0.6, 0.4, 0.2] {
        let e = tree_error(
            &p,
            Blocks::Translation,
            TreeParams {
                theta,
                ..TreeParams::default()
            },
        );
        // Order 4: the error falls about as θ⁵, so each step of the
        // sequence must at least halve it.
        assert!(e < 0.5 * last, "θ = {theta}: {e} after {last}");
        last = e;
    }
    assert!(last < 1e-6, "θ = 0.2: {last}");
}

#[test]
fn error_falls_as_the_order_grows() {
    let p = cloud(UNIFORM);
    for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
        let v = random_loads(&p, blocks);
        let exact = product(&DirectMobility::new(&p, blocks), &v);
        let mut last = f64::INFINITY;
        for order in [2, 4, 6, 8, 10, 12] {
            let params = TreeParams {
                theta: 0.6,
                order,
                ..TreeParams::default()
            };
            let e = relative_error(&product(&TreeMobility::new(&p, blocks, params), &v), &exact);
            // At θ = 0.6 two more orders gain about 0.6² ≈ 1/3 at least.
            assert!(e < last / 2.5, "{blocks:?} order {order}: {e} after {last}");
            last = e;
        }
        // θ^(p+1) = 0.6¹³ ≈ 1.3e-3 times a constant measured at about 0.05
        // (docs/PERFORMANCE.md): 6.5e-5.
        assert!(last < 1e-4, "{blocks:?} order 12: {last}");
    }
}

#[test]
fn asked_accuracy_is_met_on_every_kind_of_cloud_and_load() {
    let clouds = [
        ("uniform", UNIFORM.to_string()),
        (
            "clustered",
            "[physics]\nallow_overlap = true\n\
             [[cloud]]\ncount = 1500\ncloud_radius = 60.0\nseed = 2\n\
             [[cloud]]\ncount = 1500\ncloud_radius = 20.0\ncenter = [30.0, 0.0, 0.0]\nseed = 3\n"
                .to_string(),
        ),
        (
            "polydisperse 1:10",
            "[[cloud]]\ncount = 2000\ncloud_radius = 70.0\nradius_range = [0.3, 3.0]\nseed = 4\n"
                .to_string(),
        ),
        (
            "planar",
            "[physics]\ntwo_dimensional = true\n\
             [[cloud]]\ncount = 1500\ncloud_radius = 80.0\nseed = 5\n"
                .to_string(),
        ),
    ];
    for (name, text) in &clouds {
        let p = cloud(text);
        for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
            let exact_of = |v: &[f64]| product(&DirectMobility::new(&p, blocks), v);
            for (load, v) in [
                ("settling", loads(&p, blocks)),
                ("random", random_loads(&p, blocks)),
            ] {
                let exact = exact_of(&v);
                for accuracy in [1e-3, 1e-6, 1e-9] {
                    let (tree, report) =
                        tree_for_accuracy(&p, blocks, accuracy, &[&v], String::new());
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
fn translated_cloud_has_the_same_velocities() {
    let p = cloud(UNIFORM);
    let shifted = Particles::from_spheres(
        (0..p.len()).map(|k| ([p.x[k] + 1000.0, p.y[k] - 250.0, p.z[k] + 3.5], p.radius[k])),
    );
    let blocks = Blocks::TranslationRotation;
    let v = loads(&p, blocks);
    let params = TreeParams::default();
    let a = product(&TreeMobility::new(&p, blocks, params), &v);
    let b = product(&TreeMobility::new(&shifted, blocks, params), &v);
    // Same tree, same sums; only the rounding of coordinates near 1000
    // (ulp 1e-13) differs.
    assert!(relative_error(&b, &a) < 1e-10);
}

#[test]
fn one_and_two_threads_give_identical_bits() {
    let p = cloud(UNIFORM);
    let blocks = Blocks::TranslationRotation;
    let v = loads(&p, blocks);
    let run = |threads| {
        common::in_pool(threads, || {
            product(&TreeMobility::new(&p, blocks, TreeParams::default()), &v)
        })
    };
    assert_eq!(run(1), run(2));
}

/// A tree given another opening angle draws its lists on the same cells
/// (the cells do not depend on the angle): it is the tree built with that
/// angle, to the bit, wider or narrower.
#[test]
fn a_tree_given_another_angle_is_the_tree_built_with_it() {
    let p = cloud(UNIFORM);
    let blocks = Blocks::TranslationRotation;
    let v = loads(&p, blocks);
    let built = |theta| common::tree(&p, blocks, theta, 5);
    let base = built(0.5);
    for theta in [0.3, 0.7] {
        let given = base.with_angle(theta, 5);
        assert_eq!(given.params(), built(theta).params());
        assert_eq!(
            product(&given, &v),
            product(&built(theta), &v),
            "θ = {theta}"
        );
    }
}

#[test]
fn refitted_tree_equals_a_tree_built_for_the_moved_spheres_when_nothing_is_expanded() {
    // θ = 0 expands nothing: both are the exact sum, whatever the cells.
    let p = cloud("[[cloud]]\ncount = 300\ncloud_radius = 20.0\nseed = 4\n");
    let moved = Particles::from_spheres((0..p.len()).map(|k| {
        (
            [p.x[k] + 0.3, p.y[k] - 0.2 * p.z[k] / 20.0, p.z[k]],
            p.radius[k],
        )
    }));
    let params = TreeParams {
        theta: 0.0,
        ..TreeParams::default()
    };
    let refit = TreeMobility::new(&p, Blocks::TranslationRotation, params).refit(&moved);
    let direct = DirectMobility::new(&moved, Blocks::TranslationRotation);
    let v = loads(&moved, Blocks::TranslationRotation);
    let (mut a, mut b) = (vec![0.0; v.len()], vec![0.0; v.len()]);
    refit.apply(&v, &mut a);
    direct.apply(&v, &mut b);
    // Pair sums in another order: rounding only, 1e-13 relative.
    let err = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
        / b.iter().map(|y| y * y).sum::<f64>().sqrt();
    assert!(err < 1e-13, "{err}");
}

#[test]
fn runs_with_the_tree_take_the_steps_of_runs_with_exact_sums() {
    use sediment::dynamics::model::Model;
    use sediment::dynamics::simulation::{RunOptions, Simulation};
    use sediment::scene::FarField;
    // A settling cloud of 3000 for 0.05 time units. A tree rebuilt at every
    // stage makes the velocity jump by ~ε|U| (|U| ≈ 30 here) wherever a
    // sphere changes cell, far above the step tolerance 1e-6 × h, and the
    // step control shrinks the steps to nothing; one refitted tree per step
    // is smooth within it. Steps within 1.5× of the exact run's.
    let scene = Scene::parse(
        "[fluid]\ndensity_ratio = 1.2\nreynolds = 0.0038\n\
         [run]\nt_end = 0.05\noutput_interval = 0.05\n\
         [[cloud]]\ncount = 3000\ncloud_radius = 36.0\nmin_gap = 0.1\nseed = 1\n",
        Path::new("test.toml"),
    )
    .unwrap();
    let steps = |far_field| {
        let mut options = RunOptions::from_scene(&scene);
        options.solver.far_field = far_field;
        let sim = Simulation::new(&scene, Model::choose(&scene), options).unwrap();
        let mut progress = sim.start();
        sim.advance(&mut progress, |_, _| Ok(()), || false).unwrap();
        progress.steps.accepted + progress.steps.rejected
    };
    let (exact, tree) = (steps(FarField::Exact), steps(FarField::Tree));
    assert!(
        tree as f64 <= 1.5 * exact as f64,
        "tree {tree} steps, exact {exact}"
    );
}

#[test]
fn tree_at_chosen_targets_gives_the_products_numbers() {
    let p = cloud("[[cloud]]\ncount = 2000\ncloud_radius = 30.0\nseed = 6\n");
    for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
        let tree = TreeMobility::new(&p, blocks, TreeParams::default());
        let v = loads(&p, blocks);
        let mut all = vec![0.0; v.len()];
        tree.apply(&v, &mut all);
        let targets = [0, 1, 777, 1999, 1000, 1];
        let n = p.len();
        // Several loads at once (in pairs, in one expansion, where the
        // tree can): the same bits as one at a time.
        let others = [random_loads(&p, blocks), v.clone()];
        let each = tree.apply_at_each(&[&v, &others[0], &others[1]], &targets);
        for (w, sums) in [&v, &others[0], &others[1]].iter().zip(&each) {
            assert_eq!(sums, &tree.apply_at(w, &targets), "{blocks:?}");
        }
        for (&k, got) in targets.iter().zip(tree.apply_at(&v, &targets)) {
            // The same terms: the product sums the near pairs of leaves
            // both ways at once (src/operator/tree/near.rs), the targets
            // one way, so the sums differ in their order alone, a few
            // hundred roundings of terms no larger than the sum's scale.
            let close = |a: &[f64], b: &[f64]| {
                let scale = b.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
                a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-13 * scale)
            };
            assert!(close(&got[..3], &all[3 * k..3 * k + 3]), "u of {k}");
            if blocks.rotation() {
                let w = &all[3 * n + 3 * k..3 * n + 3 * k + 3];
                assert!(close(&got[3..], w), "ω of {k}");
            } else {
                assert_eq!(got[3..], [0.0; 3]);
            }
        }
    }
}

/// The product sums the near pairs of leaves both ways at once where each
/// leaf is in the other's near list, in rounds (src/operator/tree/near.rs);
/// the sums at chosen targets take every near leaf one way. The same terms
/// in another order, at every target of clouds whose leaves differ in size
/// and depth (clustered, polydisperse 1:10, small leaves): rounding, 1e-13.
#[test]
fn near_pairs_summed_both_ways_are_the_one_way_sums() {
    let clouds = [
        "[physics]\nallow_overlap = true\n\
         [[cloud]]\ncount = 1200\ncloud_radius = 50.0\nseed = 2\n\
         [[cloud]]\ncount = 600\ncloud_radius = 16.0\ncenter = [30.0, 0.0, 0.0]\nseed = 3\n",
        "[[cloud]]\ncount = 2000\ncloud_radius = 70.0\nradius_range = [0.3, 3.0]\nseed = 4\n",
    ];
    for text in clouds {
        let p = cloud(text);
        let everyone: Vec<usize> = (0..p.len()).collect();
        let n = p.len();
        for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
            for leaf_size in [16, 128] {
                let params = TreeParams {
                    theta: 0.5,
                    order: 6,
                    leaf_size,
                };
                let tree = TreeMobility::new(&p, blocks, params);
                let v = random_loads(&p, blocks);
                let both_ways = product(&tree, &v);
                let mut one_way = vec![0.0; v.len()];
                for (&k, sums) in everyone.iter().zip(tree.apply_at(&v, &everyone)) {
                    one_way[3 * k..3 * k + 3].copy_from_slice(&sums[..3]);
                    if blocks.rotation() {
                        one_way[3 * n + 3 * k..3 * n + 3 * k + 3].copy_from_slice(&sums[3..]);
                    }
                }
                let e = relative_error(&both_ways, &one_way);
                assert!(e < 1e-13, "{blocks:?}, leaves of {leaf_size}: {e:e}");
            }
        }
    }
}

/// The accuracy control's reference: the exact sums at chosen targets, for
/// two or three loads at once (the pairs' geometry shared), are the direct
/// sum's numbers for each load, and the same bits as one load at a time.
#[test]
fn exact_sums_at_chosen_targets_are_the_direct_sums() {
    let p = cloud("[[cloud]]\ncount = 2000\ncloud_radius = 30.0\nseed = 6\n");
    let n = p.len();
    for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
        let tree = TreeMobility::new(&p, blocks, TreeParams::default());
        let direct = DirectMobility::new(&p, blocks);
        let inputs = [
            loads(&p, blocks),
            random_loads(&p, blocks),
            loads(&p, blocks),
        ];
        let refs: Vec<&[f64]> = inputs.iter().map(Vec::as_slice).collect();
        let targets = [0, 1, 777, 1999, 1000, 1];
        let each = tree.exact_at_each(&refs, &targets);
        for (v, sums) in inputs.iter().zip(&each) {
            assert_eq!(sums, &tree.exact_at(v, &targets), "{blocks:?}");
            let all = product(&direct, v);
            for (&k, got) in targets.iter().zip(sums) {
                let mut exact = all[3 * k..3 * k + 3].to_vec();
                if blocks.rotation() {
                    exact.extend_from_slice(&all[3 * n + 3 * k..3 * n + 3 * k + 3]);
                }
                // The same pairs summed in another order: rounding only.
                let e = relative_error(&got[..exact.len()], &exact);
                assert!(e < 1e-13, "{blocks:?} target {k}: {e}");
            }
        }
    }
}
