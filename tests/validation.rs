//! The quantitative results of docs/VALIDATION.md, pinned: the exact
//! two-sphere speeds against RPY, the 3.7° tilt, and the rotation periods of
//! the vertical square and the cube with their fitted exponents.

use sediment::validation::twin_multipole::{Coefficients, TERMS};
use sediment::validation::{lattice_scene, orbit_period, pair, power_fit, stimson_jeffery_speed};

#[test]
fn stimson_jeffery_has_its_known_limits_and_rpy_errs_at_order_l_to_the_minus_4() {
    // Touching spheres fall at 1/λ with λ = 0.645, Stimson & Jeffery's
    // touching value to the three digits usually quoted.
    let touching = stimson_jeffery_speed(2.0 + 1e-6);
    assert!((touching - 1.0 / 0.645).abs() < 2e-3, "{touching}");
    for l in [8.0, 12.0, 16.0] {
        let exact = stimson_jeffery_speed(l);
        let rpy = pair(l, 0.0).unwrap().fall;
        // RPY is exact to O(l⁻³): 1 + 3/(2l) − 1/l³. The exact solution's
        // next term is −15/(4 l⁴) from the method of reflections, so RPY
        // falls too fast by 15/(4 l⁴) up to O(l⁻⁵): within 20% of it at
        // l ≥ 8.
        let next = 15.0 / (4.0 * l.powi(4));
        assert!(
            ((rpy - exact) / next - 1.0).abs() < 0.2,
            "l = {l}: {rpy} vs {exact}"
        );
    }
}

#[test]
fn twin_multipole_reproduces_jeffrey_onishis_coefficients() {
    // Jeffrey & Onishi (1984) tabulate f_k(λ) of Y^A as polynomials in λ;
    // at λ = 1 the sums of their coefficients (k = 3 … 6):
    // 2 + 27/8 + 2, 6 + 81/16 + 18, 63/2 + 243/32 + 63/2,
    // 4 + 54 + 1241/64 + 81 + 72. A few rational terms of size ≤ 10³:
    // equal to rounding, 1e-13 relative.
    let c = Coefficients::new(8);
    let published = [7.375, 29.0625, 70.59375, 230.390625];
    for (k, want) in (3..7).zip(published) {
        let got = c.ya()[k];
        assert!(
            (got / want - 1.0).abs() < 1e-13,
            "f_{k} = {got}, want {want}"
        );
    }
}

#[test]
fn side_by_side_pair_approaches_rpy_as_the_exact_far_field_says() {
    let exact = Coefficients::new(TERMS);
    for l in [8.0f64, 16.0] {
        let pair_exact = exact.side_by_side(l);
        let rpy = pair(l, 90.0).unwrap();
        // RPY's broadside speed 1 + 3/(4l) + 1/(2l³) is the exact mobility
        // y^a_11 + y^a_12 but for y^a_11's −17/(16 l⁶) (Jeffrey & Onishi
        // 1984, mobility series); the next term is O(l⁻⁸), a relative
        // 1/l² = 2% at l = 8 of the l⁻⁶ one: within 3%.
        let defect = (pair_exact.speed - rpy.fall) * l.powi(6);
        assert!(
            (defect / (-17.0 / 16.0) - 1.0).abs() < 0.03,
            "l = {l}: defect·l⁶ = {defect}"
        );
        // The spin is RPY's 3/(4l²) to leading order, same sense (the
        // facing sides move down); its correction is O(l⁻⁵): relative
        // 1/l³ < 2e-3 at l ≥ 8.
        assert!(pair_exact.spin > 0.0);
        assert!((pair_exact.spin / rpy.spin - 1.0).abs() < 2e-3, "l = {l}");
    }
}

#[test]
fn side_by_side_series_has_converged_where_it_is_tabulated() {
    // Terms fall as (2/l)^k: at l = 2.5, 0.8^100 ≈ 2e-10 of the leading
    // term. 100 and TERMS = 150 terms must then agree to 1e-9.
    let (few, many) = (Coefficients::new(100), Coefficients::new(TERMS));
    for l in [2.5, 3.0, 4.0] {
        let (a, b) = (few.side_by_side(l), many.side_by_side(l));
        assert!((a.speed - b.speed).abs() < 1e-9, "l = {l}");
        assert!((a.spin - b.spin).abs() < 1e-9, "l = {l}");
    }
    // RPY overestimates the broadside speed, by less than the 4.8% of the
    // line-of-centres case (RPY's broadside error is O(l⁻⁶), not O(l⁻⁴)).
    let rpy = pair(2.5, 90.0).unwrap().fall;
    let exact = many.side_by_side(2.5).speed;
    assert!(rpy > exact && rpy / exact - 1.0 < 0.01, "{rpy} vs {exact}");
}

#[test]
fn pair_at_45_degrees_and_distance_4_tilts_3_67_degrees() {
    let p = pair(4.0, 45.0).unwrap();
    // docs/MODEL.md §9 gives 3.67° to two decimals.
    assert!((p.tilt - 3.67).abs() < 0.005, "{}", p.tilt);
    // and the analytic speeds of §9 to rounding.
    let (r, c2) = (4.0f64, 0.5f64);
    let fall = 1.0
        + 3.0 / (4.0 * r) * (1.0 + 2.0 / (3.0 * r * r))
        + 3.0 / (4.0 * r) * (1.0 - 2.0 / (r * r)) * c2;
    assert!((p.fall - fall).abs() < 1e-12);
}

#[test]
fn rotation_periods_grow_as_the_thesis_found() {
    let periods = |counts: [u32; 3], t_end: fn(f64) -> f64| -> Vec<(f64, f64)> {
        [3.0, 4.0, 5.0, 6.0]
            .iter()
            .map(|&d| {
                let scene = lattice_scene(counts, d, t_end(d)).unwrap();
                (d, orbit_period(&scene).unwrap().expect("a period"))
            })
            .collect()
    };
    let square = periods([2, 1, 2], |d| 4.0 * d * d * d + 200.0);
    let cube = periods([2, 2, 2], |d| d * d * d + 200.0);
    // Pinned to the frame spacing (0.5): the vertical square at d = 4
    // returns after 209.5 time units, the cube after 62.
    assert!((square[1].1 - 209.5).abs() <= 0.5, "{square:?}");
    assert!((cube[1].1 - 62.0).abs() <= 0.5, "{cube:?}");
    // The thesis read "about d^2.8" (square) and "about d²" (cube) off a
    // plot of a few spacings; our fits over d = 3…6 must agree within 0.3,
    // the spread of the local exponent between neighbouring spacings.
    let (b_square, _) = power_fit(&square);
    let (b_cube, _) = power_fit(&cube);
    assert!((b_square - 2.8).abs() < 0.3, "square d^{b_square}");
    assert!((b_cube - 2.0).abs() < 0.3, "cube d^{b_cube}");
    // The cube turns faster than the square at every spacing.
    assert!(cube.iter().zip(&square).all(|(c, s)| c.1 < s.1));
}

#[test]
fn denser_lattices_fall_faster() {
    use sediment::validation::lattice_fall_speed;
    let speeds: Vec<f64> = [0.5, 1.0, 4.0]
        .iter()
        .map(|&d| lattice_fall_speed(d, 5.0).unwrap().1)
        .collect();
    assert!(speeds.windows(2).all(|w| w[1] > w[0]), "{speeds:?}");
    // Pinned: the spacing-5 lattice falls at 4.44 times a single sphere's
    // speed at t = 5 (the step tolerance, 1e-6 per step, moves this by far
    // less than the 0.01 allowed).
    assert!((speeds[1] - 4.4377).abs() < 0.01, "{speeds:?}");
}

#[test]
fn planar_clouds_forget_their_initial_arrangement() {
    use sediment::scene::Scene;
    use sediment::validation::{fit_profile, height_profile, trajectories};
    let decay = |text: &str| {
        let scene = Scene::parse(text, std::path::Path::new("planar.toml")).unwrap();
        let last = trajectories(&scene).unwrap().pop().unwrap();
        let (lo, hi) = last.iter().fold((f64::MAX, f64::MIN), |(l, h), (_, p)| {
            (l.min(p[2]), h.max(p[2]))
        });
        fit_profile(&height_profile(&last, (hi - lo) / 12.0))
            .unwrap()
            .2
    };
    let regular = decay(include_str!("../scenarios/planar_regular.toml"));
    let random = decay(include_str!("../scenarios/planar_random.toml"));
    // Thesis §4.6: by t = 40 the regular and the random cloud have nearly
    // the same profile. The decay lengths of the fitted A z^b e^(−z/c)
    // agree within 25% (measured: 59 and 52), where a cloud that kept its
    // arrangement would keep its uniform profile (no decay at all).
    assert!(regular > 0.0 && random > 0.0);
    assert!(
        (regular / random - 1.0).abs() < 0.25,
        "{regular} vs {random}"
    );
}

/// Issue 15, a cloud at the start (docs/VALIDATION.md): over 16 clouds
/// each, the mean fall speed is the point-cloud speed corrected for the
/// spheres' excluded volume, 1 + (N − 1)(1.2/R − 1.5 d²/R³)/(1 − d³/R³),
/// within 3 standard errors of the ensemble (and at φ = 5% it is not the
/// uncorrected 1 + 1.2 (N − 1)/R, more than 3 standard errors off), and the
/// horizontal velocity is the drop field ¼ (U_c − 1) x z/R² to 3 standard
/// errors.
#[test]
fn a_cloud_at_the_start_falls_as_the_point_cloud_theory_says() {
    use sediment::validation::cloud_start::start_ensemble;
    for (n, fraction) in [(1000, 0.01), (1000, 0.05), (2000, 0.05)] {
        let e = start_ensemble(n, fraction, 0.01, 16).unwrap();
        let t = e.theory;
        assert!(e.speed.sigmas(t.speed) < 3.0, "N {n} φ {fraction}: {e:?}");
        assert!(
            e.horizontal_coefficient.sigmas(t.horizontal_coefficient) < 3.0,
            "N {n} φ {fraction}: {e:?}"
        );
        if fraction >= 0.05 {
            assert!(
                e.speed.sigmas(t.point_speed) > 3.0,
                "N {n} φ {fraction}: {e:?}"
            );
        }
    }
}
