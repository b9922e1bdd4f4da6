//! Soft contacts (docs/MODEL.md §7; thesis §2.8): every overlapping pair pushes
//! apart with a Hookean force `k δ r̂`, `δ = a_i + a_j − r`, along the line of
//! centres. Pairs come from [`crate::neighbors`] (an R*-tree).

use crate::neighbors::overlapping_pairs;
use crate::particles::Particles;

/// What the contacts of one configuration did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactStats {
    /// Overlapping pairs.
    pub pairs: usize,
    /// Largest overlap δ, in units of a_ref.
    pub max_overlap: f64,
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
    stats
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
}
