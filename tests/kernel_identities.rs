//! Physics identities of the RPY kernel and the grand mobility
//! (docs/MODEL.md §3, §9; docs/MODEL.md §3.1).

mod common;

use nalgebra::DMatrix;
use sediment::Particles;
use sediment::kernel::rpy::{far, nested, pair, partial_overlap};
use sediment::operator::{Blocks, DenseMobility, DirectMobility};
use sediment::solver::LinearOperator;

/// Velocities (6N layout) of spheres each pushed by a unit weight −ẑ.
fn settle(p: &Particles) -> Vec<f64> {
    let op = DirectMobility::new(p, Blocks::TranslationRotation);
    let mut f = vec![0.0; 6 * p.len()];
    for k in 0..p.len() {
        f[3 * k + 2] = -1.0;
    }
    let mut u = vec![0.0; f.len()];
    op.apply(&f, &mut u);
    u
}

/// Two unit spheres at distance r, the second at angle θ from the vertical.
fn pair_at(r: f64, theta: f64) -> Particles {
    Particles::from_spheres([
        ([0.0; 3], 1.0),
        ([r * theta.sin(), 0.0, r * theta.cos()], 1.0),
    ])
}

/// The analytic table of docs/MODEL.md §9. Each value is a few roundings of O(1)
/// numbers on both sides, so agreement to 1e-14 (≈ 50 ulp) is "to rounding".
const ROUNDING: f64 = 1e-14;

#[test]
fn one_sphere_falls_at_unit_speed() {
    let u = settle(&Particles::from_spheres([([3.0, -2.0, 7.0], 1.0)]));
    assert!((u[2] + 1.0).abs() < ROUNDING && u[0] == 0.0 && u[1] == 0.0);
}

#[test]
fn pair_speeds_match_the_analytic_table() {
    for r in [2.0, 2.5, 4.0, 8.0, 16.0] {
        for theta_deg in [0.0f64, 30.0, 45.0, 60.0, 90.0] {
            let theta = theta_deg.to_radians();
            let u = settle(&pair_at(r, theta));
            let (c, s) = (theta.cos(), theta.sin());
            let vertical = 1.0
                + 0.75 / r * (1.0 + 2.0 / (3.0 * r * r))
                + 0.75 / r * (1.0 - 2.0 / (r * r)) * c * c;
            let horizontal = 0.75 / r * (1.0 - 2.0 / (r * r)) * c * s;
            let omega = 3.0 * s / (4.0 * r * r);
            for k in 0..2 {
                // Both spheres move identically: the separation is constant.
                assert!(
                    (u[3 * k + 2] + vertical).abs() < ROUNDING,
                    "r={r} θ={theta_deg}: vz {}",
                    u[3 * k + 2]
                );
                assert!(
                    (u[3 * k].abs() - horizontal).abs() < ROUNDING,
                    "r={r} θ={theta_deg}: vx"
                );
                assert!(u[3 * k + 1].abs() < ROUNDING);
                assert!(
                    (u[6 + 3 * k + 1].abs() - omega).abs() < ROUNDING,
                    "r={r} θ={theta_deg}: ω"
                );
            }
        }
    }
}

#[test]
fn touching_pair_values_of_the_table() {
    let vertical = settle(&pair_at(2.0, 0.0));
    assert!((vertical[2] + 1.625).abs() < ROUNDING);
    let side = settle(&pair_at(2.0, std::f64::consts::FRAC_PI_2));
    assert!((side[2] + 1.4375).abs() < ROUNDING);
    assert!((side[6 + 1].abs() - 0.1875).abs() < ROUNDING);
}

#[test]
fn inclined_pair_tilts_by_3_67_degrees() {
    let u = settle(&pair_at(4.0, 45f64.to_radians()));
    let tilt = (u[0].abs() / u[2].abs()).atan().to_degrees();
    // docs/MODEL.md §9 gives 3.67° (thesis: "about 3.7°"); the exact value is
    // 3.6696°, so ±0.005° pins the second decimal.
    assert!((tilt - 3.67).abs() < 0.005, "tilt {tilt}");
    // The pair drifts along its line of centres, downwards: towards −x for a
    // partner up and to the right.
    assert!(u[0] < 0.0 && u[3] < 0.0);
}

#[test]
fn side_by_side_spheres_turn_their_facing_sides_down() {
    // Thesis fig. 9: sphere 1 at +x; the side of each facing the other moves
    // down with the partner. Surface velocity of sphere k at the point facing
    // the partner: ω × (direction to partner).
    let u = settle(&pair_at(4.0, std::f64::consts::FRAC_PI_2));
    let omega_y = |k: usize| u[6 + 3 * k + 1];
    // Sphere 0 faces +x: (ω_y ŷ) × x̂ = −ω_y ẑ must point down: ω_y > 0.
    assert!(omega_y(0) > 0.0);
    // Sphere 1 faces −x: (ω_y ŷ) × (−x̂) = ω_y ẑ must point down: ω_y < 0.
    assert!(omega_y(1) < 0.0);
}

/// The six coefficients as an array, for comparisons.
fn coefficients(c: sediment::kernel::PairCoefficients) -> [f64; 6] {
    [
        c.tt_iso, c.tt_dyad, c.rt_cross, c.tr_cross, c.rr_iso, c.rr_dyad,
    ]
}

#[test]
fn every_block_is_continuous_where_the_regime_changes() {
    let mut rng = common::rng(11);
    for _ in 0..200 {
        let ai = common::uniform(&mut rng, 0.2, 3.0);
        let aj = common::uniform(&mut rng, 0.2, 3.0);
        // At contact, r = a_i + a_j: overlap form = far form. Both are
        // polynomials in r and the radii of size O(1/a³) evaluated with a few
        // dozen roundings; 1e-12 relative to the largest coefficient leaves a
        // margin of ~100× over rounding and catches any wrong term.
        let contact = ai + aj;
        let (a, b) = (
            coefficients(partial_overlap(contact, ai, aj)),
            coefficients(far(1.0 / contact, ai * ai + aj * aj)),
        );
        let scale = a.iter().chain(&b).fold(0.0f64, |m, x| m.max(x.abs()));
        for k in 0..6 {
            assert!(
                (a[k] - b[k]).abs() <= 1e-12 * scale,
                "contact, block {k}: {} vs {} (a={ai}, {aj})",
                a[k],
                b[k]
            );
        }
        // At r = |a_i − a_j| (one sphere just inside the other): partial
        // overlap form = nested form.
        let inner = (ai - aj).abs();
        if inner > 1e-3 {
            let (a, b) = (
                coefficients(partial_overlap(inner, ai, aj)),
                coefficients(nested(inner, ai, aj)),
            );
            let scale = a.iter().chain(&b).fold(0.0f64, |m, x| m.max(x.abs()));
            for k in 0..6 {
                assert!(
                    (a[k] - b[k]).abs() <= 1e-12 * scale,
                    "nesting, block {k}: {} vs {} (a={ai}, {aj})",
                    a[k],
                    b[k]
                );
            }
        }
    }
}

#[test]
fn pair_chooses_the_regime_by_distance() {
    assert_eq!(pair(5.0, 1.0, 2.0), far(0.2, 5.0));
    assert_eq!(pair(2.0, 1.0, 2.0), partial_overlap(2.0, 1.0, 2.0));
    assert_eq!(pair(0.5, 1.0, 2.0), nested(0.5, 1.0, 2.0));
}

#[test]
fn overlap_documented_eigenvalues() {
    // docs/MODEL.md §3.1: the lowest eigenvalue of the equal-pair
    // translational mobility (× a) is 0.1875 at r = a and stays positive as
    // r → 0 (at r = 0 exactly the two spheres coincide and it is 0); the far
    // form would give −0.25 at r = a.
    let lowest = |r: f64| {
        let p = Particles::from_spheres([([0.0; 3], 1.0), ([r, 0.0, 0.0], 1.0)]);
        let m = DenseMobility::assemble(&p, Blocks::Translation);
        let m = DMatrix::from_fn(6, 6, |i, j| m.get(i, j));
        m.symmetric_eigenvalues().min()
    };
    assert!((lowest(1.0) - 0.1875).abs() < ROUNDING);
    for k in 1..=20 {
        let r = 2.0 * k as f64 / 20.0;
        assert!(lowest(r) > 0.0, "r = {r}: {}", lowest(r));
    }
    assert!(lowest(0.0).abs() < ROUNDING);
}

/// The dense grand mobility as a nalgebra matrix.
fn grand_mobility(p: &Particles) -> DMatrix<f64> {
    let m = DenseMobility::assemble(p, Blocks::TranslationRotation);
    DMatrix::from_fn(6 * p.len(), 6 * p.len(), |i, j| m.get(i, j))
}

#[test]
fn grand_mobility_is_symmetric_positive_definite_with_overlaps_and_nesting() {
    // Polydisperse clouds packed so tightly that most pairs overlap and some
    // nest: radii 0.2–2 in boxes of side 3–6.
    for (seed, n, side) in [
        (1, 3, 1.5),
        (2, 8, 3.0),
        (3, 12, 4.0),
        (4, 20, 6.0),
        (5, 6, 2.0),
    ] {
        let p = common::random_spheres(seed, n, 0.2, 2.0, side);
        let overlaps = sediment::neighbors::overlapping_pairs(&p, 1.0).len();
        assert!(
            overlaps > 0,
            "seed {seed}: the test needs overlapping pairs"
        );
        let m = grand_mobility(&p);
        // Symmetry: M_ij and M_ji are built from different coefficient
        // formulas (e.g. rt_cross of (i,j) against tr_cross of (j,i)); they
        // agree to rounding of entries of size ≤ 1/a³ ≈ 125: 1e-12 absolute.
        let asym = (&m - m.transpose()).abs().max();
        assert!(asym < 1e-12, "seed {seed}: asymmetry {asym}");
        let lowest = m.symmetric_eigenvalues().min();
        assert!(lowest > 0.0, "seed {seed}: smallest eigenvalue {lowest}");
    }
}

#[test]
fn a_nested_pair_has_no_off_diagonal_force_coupling_to_the_small_sphere() {
    // A small sphere wholly inside a big one, concentric: both move as the big
    // sphere, M^tt = I / a_big, and no rotation couplings (r = 0).
    let c = pair(0.0, 0.5, 2.0);
    assert_eq!(coefficients(c), [0.5, 0.0, 0.0, 0.0, 0.75 / 8.0, 0.0]);
}
