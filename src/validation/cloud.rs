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

/// A sphere farther than this many cloud radii R_c from the centroid of
/// the cloud has left it (docs/MODEL.md §1, "What the cloud does").
pub const LEFT_AT_CLOUD_RADII: f64 = 2.0;

/// What a cloud is doing at one instant (docs/MODEL.md §1): the spheres
/// that still form it, their centroid and its velocity, their spread and
/// shape, and how many have left.
#[derive(Clone, Debug, PartialEq)]
pub struct CloudShape {
    /// Centroid of the cloud's spheres.
    pub centroid: [f64; 3],
    /// Mean velocity of the cloud's spheres (the centroid's velocity).
    pub velocity: [f64; 3],
    /// Radius of gyration about the centroid, √(mean |x − c|²).
    pub gyration_radius: f64,
    /// The cloud radius R_c = √(5/3) × `gyration_radius`.
    pub cloud_radius: f64,
    /// √(⟨(x−c_x)² + (y−c_y)²⟩ / (2 ⟨(z−c_z)²⟩)): 1 for a sphere, above 1
    /// for a cloud flattened into a disc or a torus, below 1 for one drawn
    /// out vertically.
    pub aspect_ratio: f64,
    /// Spheres in the cloud.
    pub members: usize,
    /// Spheres that have left it.
    pub left: usize,
    /// The share of the cloud's spheres within R_c/2 of its centroid, over
    /// that of a uniform ball (1/8): about 1 for a ball, 0 for a torus whose
    /// hole is wider than R_c/2.
    pub core: f64,
}

impl CloudShape {
    /// The cloud among the spheres at `x` with velocities `v` (3N each): a
    /// sphere has left when it is farther than [`LEFT_AT_CLOUD_RADII`] R_c
    /// from the centroid, centroid and R_c being those of the spheres that
    /// remain; found by dropping the far spheres and recomputing until no
    /// more leave (each pass only removes, so it ends).
    pub fn of(x: &[f64], v: &[f64]) -> Self {
        let n = x.len() / 3;
        let mut member = vec![true; n];
        loop {
            let shape = Self::of_members(x, v, &member);
            let reach = LEFT_AT_CLOUD_RADII * shape.cloud_radius;
            let mut dropped = false;
            for (k, m) in member.iter_mut().enumerate() {
                let d2: f64 = (0..3)
                    .map(|c| (x[3 * k + c] - shape.centroid[c]).powi(2))
                    .sum();
                if *m && d2 > reach * reach {
                    *m = false;
                    dropped = true;
                }
            }
            if !dropped || shape.members <= 1 {
                return shape;
            }
        }
    }

    fn of_members(x: &[f64], v: &[f64], member: &[bool]) -> Self {
        let members = member.iter().filter(|&&m| m).count();
        let count = members.max(1) as f64;
        let (mut c, mut u) = ([0.0; 3], [0.0; 3]);
        for k in (0..member.len()).filter(|&k| member[k]) {
            for d in 0..3 {
                c[d] += x[3 * k + d];
                u[d] += v[3 * k + d];
            }
        }
        c.iter_mut().chain(u.iter_mut()).for_each(|s| *s /= count);
        let mut second = [0.0; 3];
        for k in (0..member.len()).filter(|&k| member[k]) {
            for d in 0..3 {
                second[d] += (x[3 * k + d] - c[d]).powi(2);
            }
        }
        second.iter_mut().for_each(|s| *s /= count);
        let gyration_radius = (second[0] + second[1] + second[2]).sqrt();
        let aspect_ratio = ((second[0] + second[1]) / (2.0 * second[2])).sqrt();
        let cloud_radius = (5.0f64 / 3.0).sqrt() * gyration_radius;
        let core_reach2 = (0.5 * cloud_radius).powi(2);
        let in_core = (0..member.len())
            .filter(|&k| member[k])
            .filter(|&k| (0..3).map(|d| (x[3 * k + d] - c[d]).powi(2)).sum::<f64>() < core_reach2)
            .count();
        Self {
            centroid: c,
            velocity: u,
            gyration_radius,
            cloud_radius,
            aspect_ratio,
            members,
            left: member.len() - members,
            core: 8.0 * in_core as f64 / count,
        }
    }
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

    /// A ball of lattice points with 3 spheres put far below: those 3
    /// have left, and the cloud's centroid, spread and shape are those of
    /// the ball alone (a cube lattice's second moments are equal, so its
    /// aspect ratio is 1).
    #[test]
    fn far_spheres_have_left_and_do_not_bias_the_cloud() {
        let mut x = Vec::new();
        for i in -4i32..=4 {
            for j in -4i32..=4 {
                for k in -4i32..=4 {
                    if i * i + j * j + k * k <= 16 {
                        x.extend([f64::from(i), f64::from(j), f64::from(k) + 10.0]);
                    }
                }
            }
        }
        let ball = x.len() / 3;
        for depth in [40.0, 60.0, 80.0] {
            x.extend([0.0, 0.0, 10.0 - depth]);
        }
        let v = vec![-1.0; x.len()];
        let shape = CloudShape::of(&x, &v);
        assert_eq!((shape.members, shape.left), (ball, 3));
        assert!(
            shape
                .centroid
                .iter()
                .zip([0.0, 0.0, 10.0])
                .all(|(a, b)| (a - b).abs() < 1e-12)
        );
        assert!(shape.velocity.iter().all(|u| (u + 1.0).abs() < 1e-14));
        assert!((shape.aspect_ratio - 1.0).abs() < 1e-12);
        // A lattice ball's core holds about its volume share (1/8 of the
        // points, to the lattice's graininess at radius 2.6 spacings).
        assert!((shape.core - 1.0).abs() < 0.3, "core {}", shape.core);
        let alone = CloudShape::of(&x[..3 * ball], &v[..3 * ball]);
        assert!((alone.gyration_radius - shape.gyration_radius).abs() < 1e-12);
        assert_eq!(alone.left, 0);
    }

    /// A ring of 200 spheres (a torus of no thickness) has nothing in its
    /// core: its R_c = √(5/3) × its radius, so its hole of that radius is
    /// wider than R_c/2.
    #[test]
    fn a_ring_has_an_empty_core() {
        let x: Vec<f64> = (0..200)
            .flat_map(|k| {
                let phi = f64::from(k) * std::f64::consts::TAU / 200.0;
                [20.0 * phi.cos(), 20.0 * phi.sin(), 0.0]
            })
            .collect();
        let shape = CloudShape::of(&x, &vec![0.0; x.len()]);
        assert_eq!(shape.core, 0.0);
        assert!(shape.aspect_ratio > 1e6);
    }
}
