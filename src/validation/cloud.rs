//! What a cloud of spheres is as a whole (docs/MODEL.md §1): its centroid,
//! its size, and the Reynolds number of the cloud, which tells whether
//! Stokes flow is still the physics at the cloud's scale.

use crate::particles::Particles;

/// Above this cloud Reynolds number the fluid's inertia at the cloud's scale
/// (the wake of the cloud as a whole) matters, and the Stokes model, which
/// neglects it, is not the physics: runs and solves warn.
pub const CLOUD_REYNOLDS_WARNING: f64 = 0.1;

/// The cloud's radius R_c = √(5/3) × the r.m.s. distance of the centres from
/// their centroid: the radius of the uniform ball with that r.m.s. distance.
pub fn cloud_radius(p: &Particles) -> f64 {
    let n = p.len() as f64;
    let mean = |v: &[f64]| v.iter().sum::<f64>() / n;
    let c = [mean(&p.x), mean(&p.y), mean(&p.z)];
    let msd = (0..p.len())
        .map(|k| (p.x[k] - c[0]).powi(2) + (p.y[k] - c[1]).powi(2) + (p.z[k] - c[2]).powi(2))
        .sum::<f64>()
        / n;
    (5.0 / 3.0 * msd).sqrt()
}

/// The cloud Reynolds number Re · U_c · R_c / a_ref (docs/SCENES.md,
/// `cloud_reynolds`): `reynolds` the scene's diameter-based Re of the
/// reference sphere, U_c the speed of the centroid (the mean of the 3N
/// `velocities`, in U0), R_c [`cloud_radius`] in a_ref. A dilute cloud of N
/// spheres of radius a falls at U_c ≈ 1.2 N a / R_c, so its Reynolds number
/// is about 1.2 N Re: 46 for 10⁴ spheres at the thesis's Re = 0.0038.
pub fn cloud_reynolds(p: &Particles, velocities: &[f64], reynolds: f64) -> f64 {
    let n = p.len() as f64;
    let mut u = [0.0; 3];
    for v in velocities.chunks_exact(3) {
        for c in 0..3 {
            u[c] += v[c] / n;
        }
    }
    let speed = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    reynolds * speed * cloud_radius(p)
}

/// The warning a run or a solve prints for a cloud Reynolds number above
/// [`CLOUD_REYNOLDS_WARNING`], or `None`.
pub fn cloud_reynolds_warning(value: f64) -> Option<String> {
    (value > CLOUD_REYNOLDS_WARNING).then(|| {
        format!(
            "the cloud's Reynolds number is {value:.3} (above {CLOUD_REYNOLDS_WARNING}): fluid \
             inertia at the cloud's scale is not modelled, so Stokes flow is not the physics of \
             the cloud as a whole"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two spheres at x = ±1: r.m.s. distance 1, so R_c = √(5/3); both
    /// falling at 2: Re_c = Re · 2 · √(5/3), to rounding.
    #[test]
    fn cloud_reynolds_is_re_times_centroid_speed_times_cloud_radius() {
        let p = Particles::from_spheres([([-1.0, 5.0, 0.0], 1.0), ([1.0, 5.0, 0.0], 1.0)]);
        let v = [0.0, 0.0, -2.0, 0.0, 0.0, -2.0];
        let expected = 0.5 * 2.0 * (5.0f64 / 3.0).sqrt();
        assert!((cloud_reynolds(&p, &v, 0.5) - expected).abs() < 1e-15);
        assert!(cloud_reynolds_warning(0.09).is_none());
        assert!(cloud_reynolds_warning(0.11).unwrap().contains("0.110"));
    }
}
