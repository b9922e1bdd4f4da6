//! The floor's mobility (docs/MODEL.md §11) against numerical surface
//! quadrature of Blake's (1971) image tensor, block by block, for unequal
//! radii; and the grand mobility with a floor symmetric positive definite.
//!
//! For a sphere wholly in the fluid the Faxén operators are surface
//! averages of the half-space solution (the image field is a Stokes flow
//! regular inside the sphere): translation is the mean of the velocity
//! over the sphere, angular velocity `3/(2a)` times the mean of `n × u`
//! (the vorticity is harmonic, so its volume mean is its centre value),
//! and a torque `T` is the surface traction `3/(8π a³) T × n`. So every
//! block is a double surface integral of `G^im` alone, evaluated here with
//! Gauss–Legendre nodes in `cos θ` and the trapezoid rule in `φ`, both
//! spectrally accurate for this smooth integrand.

mod common;

use nalgebra::DMatrix;
use sediment::Particles;
use sediment::domain::Domain;
use sediment::kernel::wall::{WallPair, wall_blocks};
use sediment::operator::{Blocks, DenseMobility, DirectMobility};
use sediment::solver::LinearOperator;

/// Blake's image tensor in scene units (1/(8πμ) = 3/4), floor at z = 0:
/// the velocity at `x` from a unit force at `y` is
/// `G_S(x − y) + G^im(x, y)`, with `R = x − ȳ`, `ȳ = (y₁, y₂, −y₃)`, `h = y₃`:
///
/// `G^im_ij = −(δ_ij/ρ + R_iR_j/ρ³) + 2h M_jk ∂_k [h R_i/ρ³ − δ_i3/ρ − R_iR_3/ρ³]`,
/// `M = diag(1, 1, −1)`.
fn blake_image(x: [f64; 3], y: [f64; 3]) -> [[f64; 3]; 3] {
    let h = y[2];
    let r = [x[0] - y[0], x[1] - y[1], x[2] + y[2]];
    let rho2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
    let rho = rho2.sqrt();
    let (p1, p3, p5) = (1.0 / rho, 1.0 / (rho * rho2), 1.0 / (rho * rho2 * rho2));
    let delta = |i: usize, j: usize| if i == j { 1.0 } else { 0.0 };
    let mirror = [1.0, 1.0, -1.0];
    let mut g = [[0.0; 3]; 3];
    for (i, row) in g.iter_mut().enumerate() {
        for (j, entry) in row.iter_mut().enumerate() {
            // ∂_k of the bracket, at k = j (M is diagonal).
            let k = j;
            let d_ri_rho3 = delta(i, k) * p3 - 3.0 * r[i] * r[k] * p5;
            let d_inv_rho = -r[k] * p3;
            let d_rir3 =
                (delta(i, k) * r[2] + r[i] * delta(2, k)) * p3 - 3.0 * r[i] * r[2] * r[k] * p5;
            let bracket = h * d_ri_rho3 - delta(i, 2) * d_inv_rho - d_rir3;
            *entry =
                0.75 * (-(delta(i, j) * p1 + r[i] * r[j] * p3) + 2.0 * h * mirror[j] * bracket);
        }
    }
    g
}

/// The free-space Oseen tensor in scene units.
fn oseen(d: [f64; 3]) -> [[f64; 3]; 3] {
    let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let r = r2.sqrt();
    let mut g = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            g[i][j] = 0.75 * ((if i == j { 1.0 } else { 0.0 }) / r + d[i] * d[j] / (r * r2));
        }
    }
    g
}

/// Gauss–Legendre nodes and weights on [−1, 1] (Newton on the
/// three-term recurrence).
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|k| {
            let mut x = (std::f64::consts::PI * (k as f64 + 0.75) / (n as f64 + 0.5)).cos();
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, x);
                for m in 2..=n {
                    let p2 = ((2 * m - 1) as f64 * x * p1 - (m - 1) as f64 * p0) / m as f64;
                    p0 = p1;
                    p1 = p2;
                }
                let dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let step = p1 / dp;
                x -= step;
                if step.abs() < 1e-16 {
                    let w = 2.0 / ((1.0 - x * x) * dp * dp);
                    return (x, w);
                }
            }
            panic!("Gauss–Legendre node {k} of {n} did not converge")
        })
        .collect()
}

/// Points and weights (summing to 1) on the unit sphere: the outward
/// normals.
fn sphere_rule(n: usize) -> Vec<([f64; 3], f64)> {
    let phis = 2 * n;
    let mut out = Vec::new();
    for (mu, w) in gauss_legendre(n) {
        let s = (1.0 - mu * mu).sqrt();
        for k in 0..phis {
            let phi = 2.0 * std::f64::consts::PI * k as f64 / phis as f64;
            out.push(([s * phi.cos(), s * phi.sin(), mu], w / (2.0 * phis as f64)));
        }
    }
    out
}

/// `[n]×`, the matrix of `v ↦ n × v`.
fn cross_matrix(n: [f64; 3]) -> [[f64; 3]; 3] {
    [[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]]
}

fn mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

/// `[tt, tr, rt, rr]` of target (centre `xi`, radius `ai`) and source
/// (`xj`, `aj`) by double surface quadrature of `G^im` (floor at 0).
fn quadrature_blocks(xi: [f64; 3], ai: f64, xj: [f64; 3], aj: f64, n: usize) -> [[[f64; 3]; 3]; 4] {
    let rule = sphere_rule(n);
    let mut out = [[[0.0; 3]; 3]; 4];
    for (ni, wi) in &rule {
        let x = [0, 1, 2].map(|k| xi[k] + ai * ni[k]);
        let spin_i = cross_matrix(*ni).map(|row| row.map(|v| 1.5 / ai * v));
        for (nj, wj) in &rule {
            let y = [0, 1, 2].map(|k| xj[k] + aj * nj[k]);
            let g = blake_image(x, y);
            // T × n = −[n]× T on the source.
            let torque_j = cross_matrix(*nj).map(|row| row.map(|v| -1.5 / aj * v));
            let gt = mul(&g, &torque_j);
            let blocks = [g, gt, mul(&spin_i, &g), mul(&spin_i, &gt)];
            for (acc, b) in out.iter_mut().zip(&blocks) {
                for r in 0..3 {
                    for c in 0..3 {
                        acc[r][c] += wi * wj * b[r][c];
                    }
                }
            }
        }
    }
    out
}

fn kernel_blocks(xi: [f64; 3], ai: f64, xj: [f64; 3], aj: f64) -> [[[f64; 3]; 3]; 4] {
    let (rx, ry) = (xi[0] - xj[0], xi[1] - xj[1]);
    let g = WallPair {
        rx,
        ry,
        hi: xi[2],
        hj: xj[2],
        ai2: ai * ai,
        aj2: aj * aj,
    };
    wall_blocks::<f64, true, false>(&g).matrices(rx, ry)
}

/// The test's Blake tensor satisfies no slip: `G_S + G^im = 0` on the
/// plane, for sources at several heights. Sums of O(1) terms: 1e-14.
#[test]
fn blake_image_cancels_the_stokeslet_on_the_floor() {
    for y in [[0.3, -0.2, 1.0], [2.0, 1.0, 0.4], [-1.0, 0.0, 5.0]] {
        for x in [[0.0, 0.0, 0.0], [1.5, -2.0, 0.0], [-0.3, 0.7, 0.0]] {
            let (s, im) = (
                oseen([x[0] - y[0], x[1] - y[1], x[2] - y[2]]),
                blake_image(x, y),
            );
            for i in 0..3 {
                for j in 0..3 {
                    assert!((s[i][j] + im[i][j]).abs() < 1e-14, "{x:?} {y:?}");
                }
            }
        }
    }
}

/// Every block of the wall correction, self and pair, equal and unequal
/// radii, spheres apart, overlapping each other and nested, against the
/// quadrature. The quadrature converges geometrically with the distance
/// of each sphere from the other's image (here ≥ 0.6 of the larger
/// radius): measured, the worst entry over these cases differs from the
/// kernel by 5e-13 of the largest entry with 24 nodes in cos θ, and by
/// 0.5–4e-12 with 32–48 (the round-off of summing ~10⁶–10⁷ terms). The
/// tolerance, 1e-11 of the largest entry, is the accuracy docs/MODEL.md
/// §11 asks of an implementation; a coefficient off by 1% fails it by
/// orders of magnitude.
#[test]
fn every_block_matches_surface_quadrature_of_blakes_tensor() {
    let cases: [([f64; 3], f64, [f64; 3], f64); 7] = [
        // Self terms: i = j.
        ([0.0, 0.0, 2.2], 1.3, [0.0, 0.0, 2.2], 1.3),
        ([0.4, -0.3, 1.2], 0.8, [0.4, -0.3, 1.2], 0.8),
        // Apart, unequal radii, off every axis.
        ([1.1, -0.8, 2.5], 0.7, [-1.5, 0.9, 1.9], 1.6),
        ([0.3, 0.2, 1.4], 1.0, [3.3, -1.7, 4.0], 0.5),
        // Stacked vertically (r_h = 0).
        ([0.0, 0.0, 5.0], 1.2, [0.0, 0.0, 2.0], 0.9),
        // Overlapping each other.
        ([0.5, 0.4, 2.0], 1.0, [-0.3, -0.2, 2.4], 1.4),
        // One inside the other.
        ([0.1, 0.0, 3.0], 0.4, [0.0, 0.2, 3.1], 1.5),
    ];
    for (xi, ai, xj, aj) in cases {
        let exact = quadrature_blocks(xi, ai, xj, aj, 24);
        let kernel = kernel_blocks(xi, ai, xj, aj);
        let scale = exact
            .iter()
            .flatten()
            .flatten()
            .fold(0.0_f64, |m, v| m.max(v.abs()));
        for (b, name) in ["tt", "tr", "rt", "rr"].iter().enumerate() {
            for r in 0..3 {
                for c in 0..3 {
                    let (q, k) = (exact[b][r][c], kernel[b][r][c]);
                    assert!(
                        (q - k).abs() <= 1e-11 * scale,
                        "{name}[{r}][{c}] at {xi:?} a={ai}, {xj:?} a={aj}: quadrature {q:e}, kernel {k:e}"
                    );
                }
            }
        }
    }
}

/// `n` spheres of radii in [0.4, 1.8] above a floor at `floor`, centres in
/// a box of side `side` with every lowest point at least `clearance` above
/// the floor: at small sides they overlap and nest each other freely.
fn spheres_above_floor(seed: u64, n: usize, side: f64, floor: f64, clearance: f64) -> Particles {
    let mut r = common::rng(seed);
    Particles::from_spheres((0..n).map(|_| {
        let a = common::uniform(&mut r, 0.4, 1.8);
        let x = common::uniform(&mut r, 0.0, side);
        let y = common::uniform(&mut r, 0.0, side);
        let z = floor + a + clearance + common::uniform(&mut r, 0.0, side);
        ([x, y, z], a)
    }))
    .in_domain(Domain::Floor { z: floor })
}

/// A monolayer of touching unit spheres resting on the floor (h = a), the
/// hard case of issue 16: `side × side` on a square lattice of spacing 2.
fn monolayer(side: usize) -> Particles {
    Particles::from_spheres(
        (0..side * side).map(|k| ([2.0 * (k % side) as f64, 2.0 * (k / side) as f64, 1.0], 1.0)),
    )
    .in_domain(Domain::Floor { z: 0.0 })
}

fn dense_matrix(p: &Particles, blocks: Blocks) -> DMatrix<f64> {
    let m = DenseMobility::assemble(p, blocks);
    DMatrix::from_fn(m.dim(), m.dim(), |r, c| m.get(r, c))
}

/// The grand mobility with a floor is symmetric and positive definite for
/// every configuration with all spheres in the fluid, spheres overlapping
/// and nesting each other included (docs/MODEL.md §11), and for a
/// monolayer touching the floor. Symmetry: the two triangles are computed
/// by the same formulas with the roles exchanged, a few roundings apart
/// (1e-14 of the largest entry). Definiteness: Cholesky succeeds and the
/// smallest eigenvalue is positive, beyond its rounding (1e-12 of the
/// largest).
#[test]
fn grand_mobility_with_a_floor_is_symmetric_positive_definite() {
    let configurations = [
        spheres_above_floor(1, 40, 12.0, 0.0, 0.0),
        spheres_above_floor(2, 60, 5.0, -3.0, 0.0),
        spheres_above_floor(3, 30, 30.0, 2.0, 0.5),
        monolayer(6),
    ];
    for (k, p) in configurations.iter().enumerate() {
        for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
            let m = dense_matrix(p, blocks);
            let largest = m.amax();
            let asymmetry = (&m - m.transpose()).amax();
            assert!(
                asymmetry <= 1e-14 * largest,
                "case {k} {blocks:?}: asymmetry {asymmetry:e}"
            );
            let eigen = m.clone().symmetric_eigenvalues();
            let smallest = eigen.min();
            assert!(
                smallest > 1e-12 * largest && m.cholesky().is_some(),
                "case {k} {blocks:?}: smallest eigenvalue {smallest:e} of {largest:e}"
            );
        }
    }
    let overlaps = sediment::neighbors::overlapping_pairs(&configurations[1], 1.0).len();
    assert!(overlaps > 30, "case 1 should overlap: {overlaps} pairs");
}

/// `n` unit spheres above a floor at 0, as [`spheres_above_floor`] places
/// them: one radius, so the direct sum takes the shorter equal-radii form
/// of the floor's blocks (src/kernel/wall.rs), against the dense matrix's
/// general one.
fn unit_spheres_above_floor(seed: u64, n: usize, side: f64) -> Particles {
    let p = spheres_above_floor(seed, n, side, 0.0, 0.0);
    Particles::from_spheres((0..n).map(|k| ([p.x[k], p.y[k], p.z[k] - p.radius[k] + 1.0], 1.0)))
        .in_domain(Domain::Floor { z: 0.0 })
}

/// `p` with its first `count` spheres lowered into the floor by 30% of
/// their radius.
fn sunk(mut p: Particles, count: usize) -> Particles {
    let floor = p.domain.floor().expect("a floor");
    for k in 0..count {
        p.z[k] = floor + 0.7 * p.radius[k];
    }
    p
}

/// The direct sum's vectorised image terms against the dense matrix,
/// translation and rotation, spheres apart, overlapping each other, and
/// overlapping the floor (damped: docs/MODEL.md §11), in clouds of one
/// strip and of several (the direct sum evaluates the pairs of two strips
/// of 128 spheres both ways at once, src/operator/mutual.rs), with radii
/// unequal and equal (the monolayer, and the last case: the shorter form
/// of the blocks). The two add the same
/// terms in different orders, N terms of relative rounding ~1e-16 each:
/// 1e-12 as for free space (tests/operator_consistency.rs).
#[test]
fn direct_sum_with_a_floor_matches_the_dense_matrix() {
    let cases = [
        spheres_above_floor(4, 300, 40.0, 0.0, 0.0),
        spheres_above_floor(5, 80, 6.0, 1.0, 0.0),
        sunk(spheres_above_floor(6, 50, 10.0, 0.0, 0.0), 5),
        monolayer(5),
        sunk(spheres_above_floor(8, 300, 20.0, 0.0, 0.0), 40),
        sunk(unit_spheres_above_floor(9, 300, 20.0), 40),
    ];
    for case in [2, 4, 5] {
        let damped = cases[case].wall_heights().expect("floor").1;
        assert!(
            damped.iter().any(|&d| d < 1.0),
            "case {case} should overlap the floor"
        );
    }
    for (k, p) in cases.iter().enumerate() {
        for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
            let dense = DenseMobility::assemble(p, blocks);
            let direct = DirectMobility::new(p, blocks);
            let x = common::random_vector(7 + k as u64, direct.dim());
            let (mut yd, mut yf) = (vec![0.0; x.len()], vec![0.0; x.len()]);
            dense.apply(&x, &mut yd);
            direct.apply(&x, &mut yf);
            let diff = common::relative_difference(&yf, &yd);
            assert!(diff < 1e-12, "case {k} {blocks:?}: {diff:e}");
        }
    }
}

/// Far from the floor the correction fades as 1/h (docs/MODEL.md §11):
/// the floor's share of a sphere's settling speed at height h is 9/(8h)
/// to O(h⁻³), and a far floor leaves a pair's velocities to within that.
#[test]
fn a_distant_floor_fades_like_one_over_the_height() {
    for h in [50.0, 200.0, 1000.0] {
        let p = Particles::from_spheres([([0.0, 0.0, h], 1.0)]).in_domain(Domain::Floor { z: 0.0 });
        let m = dense_matrix(&p, Blocks::Translation);
        let share = 1.0 - m[(2, 2)];
        let leading = 9.0 / (8.0 * h);
        assert!(
            (share - leading).abs() <= 0.6 / (h * h * h),
            "h = {h}: {share} vs {leading}"
        );
    }
}

/// scenarios/floor_sphere_approach.toml, run by the integrator, against the
/// model's exact approach (t = ∫ dh/μ⊥): each step errs by at most its
/// tolerance 1e-6, and the ~60 steps to contact by at most ~6e-5 together;
/// 1e-4 bounds it. The sphere then rests on the floor, overlapping it by its
/// weight over the spring, 1/k = 1e-3 of its radius.
#[test]
fn a_sphere_settling_onto_the_floor_follows_the_exact_approach() {
    let text = include_str!("../scenarios/floor_sphere_approach.toml");
    let scene = sediment::scene::Scene::parse(text, std::path::Path::new("approach.toml")).unwrap();
    let frames = sediment::validation::floor::approach_against_exact(&scene).unwrap();
    assert!(
        frames.len() >= 8,
        "only {} frames before contact",
        frames.len()
    );
    for (t, run, exact) in &frames {
        assert!(
            (run - exact).abs() < 1e-4,
            "t = {t}: run {run}, exact {exact}"
        );
    }
    let rest = sediment::validation::trajectories(&scene).unwrap();
    let last = rest.last().unwrap()[0].1[2];
    assert!((last - (1.0 - 1e-3)).abs() < 1e-5, "at rest h = {last}");
}

/// The hard case of a monolayer of touching spheres resting on the floor
/// (scenarios/floor_monolayer.toml, 100 spheres sliding along x): GMRES
/// reaches its 1e-10 tolerance on the resistance problem and gives dense
/// LU's forces and torques. The layer's grand mobility has eigenvalues from
/// the wall-hindered self terms (~0.1) to the collective mode (~10), so a
/// residual of 1e-10 leaves the forces within κ·1e-10 ≲ 1e-7 of LU's.
#[test]
fn a_monolayer_on_the_floor_resists_by_gmres_as_by_lu() {
    use sediment::problem::{Problem, SolveOptions, solve};
    use sediment::settings::Method;
    let path = std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/floor_monolayer.toml"
    ));
    let scene = sediment::scene::Scene::load(path).unwrap();
    let mut options = SolveOptions::from_scene(&scene);
    options.problem = Problem::Resistance;
    let gmres = solve(&scene, &options).unwrap();
    assert!(
        gmres.stats.residual <= 1e-10,
        "residual {}",
        gmres.stats.residual
    );
    options.solver.method = Method::Lu;
    let lu = solve(&scene, &options).unwrap();
    let diff = common::relative_difference(&gmres.loads, &lu.loads);
    assert!(diff < 1e-7, "GMRES against LU: {diff:e}");
}
