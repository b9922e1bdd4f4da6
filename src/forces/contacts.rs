//! Soft contacts (docs/MODEL.md §7; thesis §2.8): every overlapping pair pushes
//! apart with a Hookean force `k δ r̂`, `δ = a_i + a_j − r`, along the line of
//! centres. Pairs come from [`crate::neighbors`] (a grid of cells). Above a
//! floor, a sphere that overlaps it is pushed up by the same spring on its
//! overlap with the plane, `k (a − h) ẑ` (docs/MODEL.md §11).

use crate::neighbors::overlapping_pairs;
use crate::particles::Particles;

/// What the contacts of one configuration did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactStats {
    /// Overlapping pairs.
    pub pairs: usize,
    /// Largest overlap δ, in units of a_ref.
    pub max_overlap: f64,
    /// Spheres overlapping the floor.
    pub floor_contacts: usize,
    /// Largest overlap with the floor as a share of the sphere's radius,
    /// `(a − h)/a`.
    pub max_floor_overlap: f64,
}

/// Adds the contact forces of stiffness `k` to the 3N force vector `forces`
/// (the force each sphere exerts on the fluid equals the external force on it).
/// Concentric spheres (r = 0) have no line of centres and get no force.
pub fn add_contact_forces(p: &Particles, k: f64, forces: &mut [f64]) -> ContactStats {
    let mut stats = ContactStats::default();
    for o in overlapping_pairs(p, 1.0) {
        let delta = p.radius[o.i] + p.radius[o.j] - o.distance;
        stats.pairs += 1;
        stats.max_overlap = stats.max_overlap.max(delta);
        if o.distance == 0.0 {
            continue;
        }
        let d = p.centre(o.i) - p.centre(o.j);
        let push = d * (k * delta / o.distance);
        for c in 0..3 {
            forces[3 * o.i + c] += push[c];
            forces[3 * o.j + c] -= push[c];
        }
    }
    for (i, delta) in floor_overlaps(p) {
        stats.floor_contacts += 1;
        stats.max_floor_overlap = stats.max_floor_overlap.max(delta / p.radius[i]);
        forces[3 * i + 2] += k * delta;
    }
    stats
}

/// The spheres that overlap the floor and by how much, `a − h` (none in
/// unbounded fluid).
pub fn floor_overlaps(p: &Particles) -> impl Iterator<Item = (usize, f64)> + '_ {
    let floor = p.domain.floor();
    (0..p.len()).filter_map(move |i| {
        let delta = p.radius[i] - (p.z[i] - floor?);
        (delta > 0.0).then_some((i, delta))
    })
}

/// One overlapping pair's spring linearised along its line of centres:
/// `∂F_i/∂x_i = ∂F_j/∂x_j = G`, `∂F_i/∂x_j = ∂F_j/∂x_i = −G`, with
/// `G = −k r̂ r̂ᵀ` (symmetric, negative semidefinite). The exact derivative
/// of `k δ r̂` adds `k (δ/r)(I − r̂ r̂ᵀ)` across the line, which is small
/// (δ ≪ r) and indefinite; it is left out so that the linearisation damps
/// and never amplifies (docs/MODEL.md §6). A sphere on the floor has
/// `∂F_i/∂x_i = G = −k ẑẑᵀ`, exactly, and no partner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearisedContact {
    /// The lower index.
    pub i: usize,
    /// The higher index, or `None` for the floor.
    pub j: Option<usize>,
    /// `G` (row-major 3 × 3).
    pub stiffness: [[f64; 3]; 3],
}

/// The linearised springs of every overlapping pair of `p` with stiffness
/// `k` (concentric pairs, which have no line of centres, excepted), then of
/// every sphere overlapping the floor.
pub fn linearised_contacts(p: &Particles, k: f64) -> Vec<LinearisedContact> {
    overlapping_pairs(p, 1.0)
        .into_iter()
        .filter(|o| o.distance > 0.0)
        .map(|o| {
            let n = (p.centre(o.i) - p.centre(o.j)) / o.distance;
            let mut g = [[0.0; 3]; 3];
            for (r, row) in g.iter_mut().enumerate() {
                for (c, entry) in row.iter_mut().enumerate() {
                    *entry = -k * n[r] * n[c];
                }
            }
            LinearisedContact {
                i: o.i,
                j: Some(o.j),
                stiffness: g,
            }
        })
        .chain(floor_overlaps(p).map(|(i, _)| {
            let mut g = [[0.0; 3]; 3];
            g[2][2] = -k;
            LinearisedContact {
                i,
                j: None,
                stiffness: g,
            }
        }))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlapping_pair_is_pushed_apart_and_forces_balance() {
        let p = Particles::from_spheres([
            ([0.0, 0.0, 0.0], 1.0),
            ([0.0, 0.0, 1.9], 1.0),
            ([10.0, 0.0, 0.0], 1.0),
        ]);
        let mut f = vec![0.0; 9];
        let stats = add_contact_forces(&p, 100.0, &mut f);
        assert_eq!(stats.pairs, 1);
        // δ = 0.1 exactly up to the rounding of 2 − 1.9.
        assert!((stats.max_overlap - 0.1).abs() < 1e-15);
        assert!((f[2] + 10.0).abs() < 1e-12 && (f[5] - 10.0).abs() < 1e-12);
        assert_eq!(&f[6..], &[0.0; 3]);
    }

    /// G is the derivative of the force along the line of centres: moving
    /// sphere 1 by a small ε along it changes F_0 by G ε to O(ε²).
    #[test]
    fn linearisation_is_the_derivative_along_the_line_of_centres() {
        let spheres = |z: f64| Particles::from_spheres([([0.0; 3], 1.0), ([0.3, 0.2, z], 1.0)]);
        let k = 100.0;
        let g = linearised_contacts(&spheres(1.9), k)[0].stiffness;
        let r = (0.3f64 * 0.3 + 0.2 * 0.2 + 1.9 * 1.9).sqrt();
        let n = [0.3 / r, 0.2 / r, 1.9 / r];
        let eps = 1e-6;
        let moved = Particles::from_spheres([
            ([0.0; 3], 1.0),
            ([0.3 + eps * n[0], 0.2 + eps * n[1], 1.9 + eps * n[2]], 1.0),
        ]);
        let (mut f0, mut f1) = (vec![0.0; 6], vec![0.0; 6]);
        add_contact_forces(&spheres(1.9), k, &mut f0);
        add_contact_forces(&moved, k, &mut f1);
        for row in 0..3 {
            // ∂F_0/∂x_1 = −G.
            let expected = -(0..3).map(|c| g[row][c] * n[c]).sum::<f64>() * eps;
            let change = f1[row] - f0[row];
            assert!(
                (change - expected).abs() < 1e-9 * k * eps + 1e-12,
                "{change} vs {expected}"
            );
        }
    }
}
