//! A settling cloud at t = 0 against the theory of point-like clouds
//! (docs/VALIDATION.md, "A cloud at the start"; Nitsche & Batchelor, *J.
//! Fluid Mech.* 340, 1997): N spheres of radius a with centres uniform in a
//! ball of radius R, each pulling with its weight, in units where an
//! isolated sphere falls at 1.
//!
//! **Mean field.** The pair term that survives averaging is the Oseen part
//! `O = (3a/4r)(I + r̂ r̂)` (the RPY `a²/r³` part is traceless and averages
//! to zero over a ball about an interior point). Averaged over a partner
//! uniform in the ball, with `φ(x) = ∫ dy/|x−y| = 2π(R² − ρ²/3)` and
//! `ψ(x) = ∫ |x−y| dy`, `∂_z∂_z ψ = 4πR²/3 − (π/15)(4ρ² + 8z²)`, it gives
//! the velocity field `m(x)` of a sphere's partners, per partner:
//!
//! ```text
//! m_z = (a/R) [3/2 − (3/5)(x² + y²)/R² − (3/10) z²/R²],
//! m_x = (3/10)(a/R) x z/R²,  m_y = (3/10)(a/R) y z/R²,
//! ```
//!
//! whose mean over the ball is 1.2 a/R: the cloud falls at
//! `U_c = 1 + 1.2 (N − 1) a/R`, and the horizontal field is `¼ (U_c − 1) x z/R²`
//! (the Hadamard–Rybczynski field inside a drop of the fluid's own
//! viscosity, relative to its speed).
//!
//! **Excluded volume.** Spheres that may not overlap keep their partners
//! farther than `d = 2a + gap`: the partner is uniform in the ball less the
//! ball of radius d about the sphere, which removes `∫_{r<d} O_zz dV = 2π a d²`
//! and the volume `(4π/3) d³`, so (away from the cloud's surface)
//!
//! ```text
//! U_c = 1 + (N − 1) a (1.2/R − 1.5 d²/R³) / (1 − d³/R³),
//! ```
//!
//! a correction of −6φ (N − 1)/N at φ = N a³/R³ and contact (d = 2a).
//!
//! **Fluctuations** about the mean field: each partner adds a velocity of
//! variance `E[O_zz²] − E[m_z²]`, `E[O_zz²] = (9a²/16)(28/15) E[1/r²]` with
//! `E[1/r²] = 9/(4R²)` for two points uniform in a ball, less the part
//! within d (`(21/20) a² · 3d/R³`), and `E[m_z²] = 1.460571… a²/R²`. So
//! `σ_z² = (N − 1) a²/R² (0.901929 − 3.15 d/R)`: for point-like spheres
//! `σ_z = 0.7914 (U_c − 1)/√(N − 1)`; the spheres' size lowers it at O(d/R).

use crate::error::Error;
use crate::operator::{Blocks, DirectMobility};
use crate::particles::Particles;
use crate::scene::Scene;
use crate::solver::LinearOperator;
use std::path::Path;

/// What theory says of the cloud at the start.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartTheory {
    /// Point-like spheres: `1 + 1.2 (N − 1) a/R`.
    pub point_speed: f64,
    /// With the excluded volume of spheres kept `d` apart.
    pub speed: f64,
    /// Standard deviation of the vertical velocities about the mean field.
    pub vertical_fluctuation: f64,
    /// The horizontal field's coefficient over (U_c − 1): 1/4.
    pub horizontal_coefficient: f64,
}

/// E[m_z²] R²/a² for a point uniform in the ball (module docs), from the
/// ball's moments E[x²] = 1/5, E[x⁴] = 3/35, E[x²y²] = 1/35.
fn mean_field_square() -> f64 {
    let (h, z2, h2, z4, hz2) = (0.4, 0.2, 8.0 / 35.0, 3.0 / 35.0, 2.0 / 35.0);
    2.25 + 0.36 * h2 + 0.09 * z4 - 1.8 * h - 0.9 * z2 + 0.36 * hz2
}

/// The theory for `n` spheres of radius `a` with centres uniform in a ball
/// of radius `ball`, kept at least `d` apart (module docs).
pub fn start_theory(n: usize, a: f64, ball: f64, d: f64) -> StartTheory {
    let partners = n as f64 - 1.0;
    let oseen_square = (9.0 / 16.0) * (28.0 / 15.0) * (9.0 / 4.0) - (21.0 / 20.0) * 3.0 * d / ball;
    StartTheory {
        point_speed: 1.0 + 1.2 * partners * a / ball,
        speed: 1.0
            + partners * a * (1.2 / ball - 1.5 * d * d / ball.powi(3)) / (1.0 - (d / ball).powi(3)),
        vertical_fluctuation: (partners * (oseen_square - mean_field_square())).sqrt() * a / ball,
        horizontal_coefficient: 0.25,
    }
}

/// The point-cloud mean field (module docs) at `x` relative to the ball's
/// centre, for `partners` partners pulling down (−z): the velocity a sphere
/// there has on average, its own 1 included. The horizontal part draws the
/// spheres at the cloud's back (z > 0) toward the axis and pushes those at
/// its front outward, the circulation inside a falling drop.
pub fn mean_field(x: [f64; 3], partners: f64, a: f64, ball: f64) -> [f64; 3] {
    let s = partners * a / ball;
    let (u, v, w) = (x[0] / ball, x[1] / ball, x[2] / ball);
    [
        -0.3 * s * u * w,
        -0.3 * s * v * w,
        -(1.0 + s * (1.5 - 0.6 * (u * u + v * v) - 0.3 * w * w)),
    ]
}

/// What one cloud's velocities show at the start.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartMeasurement {
    /// The centroid's fall speed, the mean of −v_z.
    pub speed: f64,
    /// R.m.s. of v_z about the mean field scaled to the measured speed.
    pub vertical_fluctuation: f64,
    /// Least-squares coefficient c of v_x = −c (U_c − 1) x z/R² (and the
    /// same in y), the horizontal field over the cloud's own speed.
    pub horizontal_coefficient: f64,
}

/// The measurement of the spheres `p`, centred in a ball of radius `ball`
/// at `centre`, with velocities `v` (3N).
pub fn measure_start(p: &Particles, v: &[f64], centre: [f64; 3], ball: f64) -> StartMeasurement {
    let n = p.len();
    let speed = -v.chunks_exact(3).map(|c| c[2]).sum::<f64>() / n as f64;
    let a = p.radius[0];
    // The mean field whose partners' sum gives the measured speed.
    let partners = (speed - 1.0) / (1.2 * a / ball);
    let (mut square, mut along, mut norm) = (0.0, 0.0, 0.0);
    for k in 0..n {
        let x = [p.x[k] - centre[0], p.y[k] - centre[1], p.z[k] - centre[2]];
        let m = mean_field(x, partners, a, ball);
        square += (v[3 * k + 2] - m[2]).powi(2);
        for c in 0..2 {
            // The shape x z / R² (and y z / R²) of the horizontal field.
            let shape = x[c] * x[2] / (ball * ball);
            along += v[3 * k + c] * shape;
            norm += shape * shape;
        }
    }
    StartMeasurement {
        speed,
        vertical_fluctuation: (square / n as f64).sqrt(),
        horizontal_coefficient: -along / norm / (speed - 1.0),
    }
}

/// A mean over an ensemble and its standard error.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// The ensemble's mean.
    pub mean: f64,
    /// Standard deviation over the ensemble over √(members).
    pub error: f64,
}

impl Estimate {
    fn of(values: &[f64]) -> Self {
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
        Self {
            mean,
            error: (var / n).sqrt(),
        }
    }

    /// How many standard errors `value` lies from the mean.
    pub fn sigmas(&self, value: f64) -> f64 {
        (value - self.mean).abs() / self.error
    }
}

/// An ensemble of clouds at the start, measured and predicted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartEnsemble {
    /// Spheres per cloud.
    pub spheres: usize,
    /// Volume fraction of the ball.
    pub fraction: f64,
    /// Clouds measured.
    pub clouds: usize,
    /// The centroid's fall speed.
    pub speed: Estimate,
    /// R.m.s. vertical velocity about the mean field.
    pub vertical_fluctuation: Estimate,
    /// The horizontal field's coefficient over (U_c − 1).
    pub horizontal_coefficient: Estimate,
    /// What the point-cloud theory says.
    pub theory: StartTheory,
}

/// `seeds` clouds (seeds 1, 2, …) of `n` unit spheres at volume fraction
/// `fraction` in a ball, gaps ≥ `gap`, their velocities under their weights
/// by exact sums, against the theory for the ball their centres fill
/// (radius R − 1) and exclusion d = 2 + `gap`.
pub fn start_ensemble(
    n: usize,
    fraction: f64,
    gap: f64,
    seeds: u64,
) -> Result<StartEnsemble, Error> {
    let radius = (n as f64 / fraction).cbrt();
    let ball = radius - 1.0;
    let measured = (1..=seeds)
        .map(|seed| {
            let text = format!(
                "[[cloud]]\ncount = {n}\ncloud_radius = {radius:?}\nmin_gap = {gap:?}\nseed = {seed}\n"
            );
            let scene = Scene::parse(&text, Path::new("<validation cloud>"))?;
            let op = DirectMobility::new(&scene.particles, Blocks::Translation);
            let f = scene.weights();
            let mut v = vec![0.0; f.len()];
            op.apply(&f, &mut v);
            Ok(measure_start(&scene.particles, &v, [0.0; 3], ball))
        })
        .collect::<Result<Vec<_>, Error>>()?;
    let column =
        |f: fn(&StartMeasurement) -> f64| Estimate::of(&measured.iter().map(f).collect::<Vec<_>>());
    Ok(StartEnsemble {
        spheres: n,
        fraction,
        clouds: measured.len(),
        speed: column(|m| m.speed),
        vertical_fluctuation: column(|m| m.vertical_fluctuation),
        horizontal_coefficient: column(|m| m.horizontal_coefficient),
        theory: start_theory(n, 1.0, ball, 2.0 + gap),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The mean field averages to 1.2 a/R per partner over the ball, by
    /// quadrature on a fine grid (the module's integrals done numerically).
    #[test]
    fn mean_field_averages_to_the_cloud_speed() {
        let (steps, mut sum, mut square, mut count) = (60, 0.0, 0.0, 0.0);
        for i in 0..steps {
            for j in 0..steps {
                for k in 0..steps {
                    let at = |i: usize| -1.0 + (i as f64 + 0.5) * 2.0 / steps as f64;
                    let x = [at(i), at(j), at(k)];
                    if x.iter().map(|c| c * c).sum::<f64>() <= 1.0 {
                        let m = -mean_field(x, 1.0, 1.0, 1.0)[2] - 1.0;
                        sum += m;
                        square += m * m;
                        count += 1.0;
                    }
                }
            }
        }
        // A grid of spacing 1/30 over the ball: the ball's edge cells err
        // at about the spacing's square.
        assert!((sum / count - 1.2).abs() < 2e-3, "{}", sum / count);
        assert!((square / count - mean_field_square()).abs() < 5e-3);
    }

    #[test]
    fn point_like_fluctuation_coefficient_is_0_79() {
        let t = start_theory(1001, 1.0, 1e6, 0.0);
        let relative = t.vertical_fluctuation / (t.point_speed - 1.0) * 1000f64.sqrt();
        assert!((relative - 0.7914).abs() < 1e-4, "{relative}");
    }
}
