//! A sphere near the floor (docs/MODEL.md §11; docs/VALIDATION.md, "The
//! floor"): the exact solutions the RPY–Blake model is measured against,
//! and the model's own single-sphere mobilities and approach.

use super::trajectories;
use crate::domain::Domain;
use crate::error::Error;
use crate::operator::{Blocks, DenseMobility};
use crate::particles::Particles;
use crate::problem::{SolveOptions, solve};
use crate::scene::Scene;
use std::path::Path;

/// The exact mobility of a sphere moving normal to a no-slip plane (force
/// along the normal, torque-free by symmetry), centre at `h_over_a` radii,
/// as a fraction of its free mobility: Brenner (1961, Chem. Eng. Sci. 16,
/// 242), in the form of Happel & Brenner, *Low Reynolds Number
/// Hydrodynamics* §7.4:
///
/// ```text
/// μ⊥/μ₀ = 1/λ,  λ = (4/3) sinh α Σₙ n(n+1)/((2n−1)(2n+3))
///                 · [(2 sinh(2n+1)α + (2n+1) sinh 2α) / (4 sinh²(n+½)α − (2n+1)² sinh²α) − 1],
/// cosh α = h/a.
/// ```
///
/// Terms fall as e^{−(2n+1)α}: the sum stops at (2n+1)α > 40, where they
/// are below 1e-17 relative (20/α terms, 2·10⁴ at a gap of 10⁻⁶ a).
pub fn brenner_normal_mobility(h_over_a: f64) -> f64 {
    assert!(
        h_over_a > 1.0,
        "the sphere must not touch the wall (h/a = {h_over_a})"
    );
    let alpha = h_over_a.acosh();
    let mut sum = 0.0;
    let mut n = 1.0f64;
    while (2.0 * n + 1.0) * alpha <= 40.0 {
        let top = 2.0 * ((2.0 * n + 1.0) * alpha).sinh() + (2.0 * n + 1.0) * (2.0 * alpha).sinh();
        // 4 sinh²((n+½)α) = 2 cosh((2n+1)α) − 2, without the cancellation.
        let bottom = 4.0 * ((n + 0.5) * alpha).sinh().powi(2)
            - (2.0 * n + 1.0).powi(2) * alpha.sinh().powi(2);
        sum += n * (n + 1.0) / ((2.0 * n - 1.0) * (2.0 * n + 3.0)) * (top / bottom - 1.0);
        n += 1.0;
    }
    1.0 / (4.0 / 3.0 * alpha.sinh() * sum)
}

/// The far-field series of a sphere's mobility near a plane, as fractions
/// of its free mobility, `ξ = a/h`: normal, Lorentz (1907), exact through
/// ξ³, `1 − 9ξ/8 + ξ³/2`; parallel, Faxén (1923), exact through ξ⁵,
/// `1 − 9ξ/16 + ξ³/8 − 45ξ⁴/256 − ξ⁵/16` (Happel & Brenner §7.4). The
/// RPY–Blake self terms agree with both through ξ³.
pub fn far_series(xi: f64) -> (f64, f64) {
    let normal = 1.0 - 9.0 * xi / 8.0 + xi.powi(3) / 2.0;
    let parallel =
        1.0 - 9.0 * xi / 16.0 + xi.powi(3) / 8.0 - 45.0 * xi.powi(4) / 256.0 - xi.powi(5) / 16.0;
    (normal, parallel)
}

/// The model's mobilities of one sphere of radius `a` with its centre `h`
/// above the floor, normal and parallel, as fractions of its free
/// mobility `1/a`, from the dense grand mobility (translation; the
/// parallel one torque-free, as Faxén's series and O'Neill's solution are
/// quoted for a freely rotating sphere when rotation is not asked).
pub fn model_mobilities(h: f64, a: f64) -> (f64, f64) {
    let p = Particles::from_spheres([([0.0, 0.0, h], a)]).in_domain(Domain::Floor { z: 0.0 });
    let m = DenseMobility::assemble(&p, Blocks::Translation);
    (a * m.get(2, 2), a * m.get(0, 0))
}

/// The time a unit sphere under its unit weight takes to settle from
/// height `from` to height `to` (`from > to ≥ 1`) in the model,
/// `t = ∫ dh / μ⊥(h)` with `μ⊥ = 1 − 9ξ/8 + ξ³/2 − ξ⁵/8` (docs/MODEL.md
/// §11), by composite Gauss–Legendre quadrature on panels of width 1/64
/// (the integrand is smooth on [1, ∞): 5 nodes a panel integrate it to
/// round-off).
pub fn model_approach_time(from: f64, to: f64) -> f64 {
    let nodes = [
        (0.0, 128.0 / 225.0),
        (-0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
        (0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
        (-0.906_179_845_938_664, 0.236_926_885_056_189_1),
        (0.906_179_845_938_664, 0.236_926_885_056_189_1),
    ];
    let mobility = |h: f64| {
        let xi = 1.0 / h;
        1.0 - 9.0 * xi / 8.0 + xi.powi(3) / 2.0 - xi.powi(5) / 8.0
    };
    let panels = ((from - to) * 64.0).ceil().max(1.0) as usize;
    let width = (from - to) / panels as f64;
    (0..panels)
        .map(|k| {
            let mid = to + (k as f64 + 0.5) * width;
            nodes
                .iter()
                .map(|(x, w)| w * 0.5 * width / mobility(mid + 0.5 * width * x))
                .sum::<f64>()
        })
        .sum()
}

/// The height at which a unit sphere released at `from` under its unit
/// weight is at time `t` in the model, inverting [`model_approach_time`] by
/// bisection (to 1e-12); `None` once it has reached `h = 1`.
pub fn model_approach_height(from: f64, t: f64) -> Option<f64> {
    if t >= model_approach_time(from, 1.0) {
        return None;
    }
    let (mut lo, mut hi) = (1.0, from);
    while hi - lo > 1e-12 {
        let mid = 0.5 * (lo + hi);
        if model_approach_time(from, mid) > t {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// A unit sphere's run onto the floor against the model's exact approach:
/// `(t, h run, h exact)` for every frame before it touches.
pub fn approach_against_exact(scene: &Scene) -> Result<Vec<(f64, f64, f64)>, Error> {
    let floor = scene
        .particles
        .domain
        .floor()
        .ok_or_else(|| Error::InvalidArgument {
            name: "scene".into(),
            expected: "a scene with a floor".into(),
            found: "unbounded fluid".into(),
        })?;
    let from = scene.particles.z[0] - floor;
    Ok(trajectories(scene)?
        .iter()
        .filter_map(|frame| {
            let (t, x) = frame[0];
            model_approach_height(from, t).map(|exact| (t, x[2] - floor, exact))
        })
        .collect())
}

/// Angular velocity ω_y of the left sphere of a pair of unit spheres side by
/// side at centre distance `l`, both at height `h` above the floor (or in
/// unbounded fluid with `h = None`), settling under their weights: free,
/// the pair turns as its fig.-9 sense (ω_y > 0 for the left sphere); near
/// the floor the image terms reverse it (docs/VALIDATION.md, "The floor").
/// Returns `(ω_y, v_x)` of the left sphere.
pub fn side_by_side_near_floor(l: f64, h: Option<f64>) -> Result<(f64, f64), Error> {
    let z = h.unwrap_or(0.0);
    let domain = h.map_or(String::new(), |_| "[domain]\nfloor = 0.0\n".to_owned());
    let text = format!(
        "[physics]\nrotation = true\n{domain}[[particle]]\nposition = [{}, 0.0, {z}]\n\
         [[particle]]\nposition = [{}, 0.0, {z}]\n",
        -l / 2.0,
        l / 2.0
    );
    let scene = Scene::parse(&text, Path::new("pair_near_floor.toml"))?;
    let mut options = SolveOptions::from_scene(&scene);
    options.rotation = true;
    let solution = solve(&scene, &options)?;
    let n = scene.len();
    Ok((solution.velocities[3 * n + 1], solution.velocities[0]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brenner's series against its far-field limit: at h = 100 a the
    /// exact mobility is Lorentz's 1 − 9ξ/8 + ξ³/2 to O(ξ⁴) = 1e-8.
    #[test]
    fn brenner_tends_to_the_lorentz_series() {
        let h = 100.0;
        let (series, _) = far_series(1.0 / h);
        assert!((brenner_normal_mobility(h) - series).abs() < 1e-8);
    }

    /// The model's self terms against docs/MODEL.md §11's overestimates of
    /// the exact normal mobility: +19% at h/a = 1.543, +5.4% at 2, +0.34%
    /// at 3.76, each quoted to two digits.
    #[test]
    fn the_model_overestimates_brenner_as_documented() {
        for (h, excess) in [(1.543, 0.19), (2.0, 0.054), (3.7622, 0.0034)] {
            let (normal, _) = model_mobilities(h, 1.0);
            let measured = normal / brenner_normal_mobility(h) - 1.0;
            assert!(
                (measured - excess).abs() < 0.05 * excess,
                "h/a = {h}: {measured}"
            );
        }
    }

    /// The approach time against its expansion far from the floor,
    /// `1/μ⊥ = 1 + 9ξ/8 + 81ξ²/64 + O(ξ³)`: from h = 1000 to 900 it is
    /// 100 + 9/8 ln(10/9) + 81/64 (1/900 − 1/1000), to O(ξ³·100) = 1e-7.
    /// The side-by-side pair at h = 2, distance 6: the floor reverses the
    /// sense the pair turns in (a sign check of the couplings).
    #[test]
    fn the_floor_reverses_the_pair_s_rotation_at_height_two() {
        let (free, _) = side_by_side_near_floor(6.0, None).unwrap();
        let (near, spread) = side_by_side_near_floor(6.0, Some(2.0)).unwrap();
        let (high, _) = side_by_side_near_floor(6.0, Some(50.0)).unwrap();
        assert!(
            free > 0.0 && near < 0.0,
            "free {free}, near the floor {near}"
        );
        assert!(
            high > 0.0 && (high - free).abs() < 0.01 * free,
            "far above: {high}"
        );
        assert!(
            spread < 0.0,
            "the pair spreads apart near the floor: v_x = {spread}"
        );
    }

    #[test]
    fn approach_time_far_from_the_floor() {
        let t = model_approach_time(1000.0, 900.0);
        let expansion =
            100.0 + 9.0 / 8.0 * (1000.0f64 / 900.0).ln() + 81.0 / 64.0 * (1.0 / 900.0 - 1e-3);
        assert!((t - expansion).abs() < 1e-6, "{t} vs {expansion}");
    }
}
