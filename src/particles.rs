//! Sphere centres and radii as contiguous arrays (structure of arrays), and
//! the fluid they are in.

use crate::domain::{Domain, wall_height_and_damping};
use nalgebra::Vector3;

/// Centres and radii of N spheres, in scene units (docs/MODEL.md §2), and
/// the domain of the fluid around them (unbounded or above a floor).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Particles {
    /// Centres' x coordinates.
    pub x: Vec<f64>,
    /// Centres' y coordinates.
    pub y: Vec<f64>,
    /// Centres' z coordinates.
    pub z: Vec<f64>,
    /// Radii, each > 0.
    pub radius: Vec<f64>,
    /// Unbounded fluid, or a floor below every sphere.
    pub domain: Domain,
}

impl Particles {
    /// Spheres from `(centre, radius)` pairs.
    pub fn from_spheres(spheres: impl IntoIterator<Item = ([f64; 3], f64)>) -> Self {
        let mut p = Self::default();
        for (c, a) in spheres {
            p.push(c, a);
        }
        p
    }

    /// The same spheres in `domain`.
    pub fn in_domain(mut self, domain: Domain) -> Self {
        self.domain = domain;
        self
    }

    /// The spheres `members`, in that order, in the same domain.
    pub fn subset(&self, members: &[usize]) -> Self {
        Self::from_spheres(
            members
                .iter()
                .map(|&k| ([self.x[k], self.y[k], self.z[k]], self.radius[k])),
        )
        .in_domain(self.domain)
    }

    /// With a floor, every sphere's height for its wall terms and the
    /// damping of its rows and columns ([`wall_height_and_damping`]);
    /// `None` in unbounded fluid.
    pub fn wall_heights(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        let floor = self.domain.floor()?;
        Some(
            self.z
                .iter()
                .zip(&self.radius)
                .map(|(z, &a)| wall_height_and_damping(z - floor, a))
                .unzip(),
        )
    }

    /// Adds a sphere.
    pub fn push(&mut self, centre: [f64; 3], radius: f64) {
        self.x.push(centre[0]);
        self.y.push(centre[1]);
        self.z.push(centre[2]);
        self.radius.push(radius);
    }

    /// Number of spheres.
    pub fn len(&self) -> usize {
        self.radius.len()
    }

    /// Whether there are no spheres.
    pub fn is_empty(&self) -> bool {
        self.radius.is_empty()
    }

    /// Every centre as one 3N vector `[x_0, y_0, z_0, x_1, …]`, the layout
    /// of the integrators and of force and velocity vectors.
    pub fn positions(&self) -> Vec<f64> {
        (0..self.len())
            .flat_map(|k| [self.x[k], self.y[k], self.z[k]])
            .collect()
    }

    /// Centre of sphere `i`.
    pub fn centre(&self, i: usize) -> Vector3<f64> {
        Vector3::new(self.x[i], self.y[i], self.z[i])
    }

    /// The largest radius (0 for no spheres).
    pub fn max_radius(&self) -> f64 {
        self.radius.iter().copied().fold(0.0, f64::max)
    }
}
