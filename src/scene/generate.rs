//! Sphere generators: regular lattices and seeded random clouds.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use rstar::RTree;
use rstar::primitives::GeomWithData;

/// Centres of a `counts[0] × counts[1] × counts[2]` cubic lattice of the given
/// spacing centred on `centre`, x index fastest, then y, then z (docs/SCENES.md).
pub fn lattice(counts: [u32; 3], spacing: f64, centre: [f64; 3]) -> Vec<[f64; 3]> {
    let offset = |k: u32, n: u32| (k as f64 - (n as f64 - 1.0) / 2.0) * spacing;
    let mut out = Vec::with_capacity(counts.iter().map(|&c| c as usize).product());
    for iz in 0..counts[2] {
        for iy in 0..counts[1] {
            for ix in 0..counts[0] {
                out.push([
                    centre[0] + offset(ix, counts[0]),
                    centre[1] + offset(iy, counts[1]),
                    centre[2] + offset(iz, counts[2]),
                ]);
            }
        }
    }
    out
}

/// A `[[cloud]]`: `count` spheres, each wholly inside the ball of radius
/// `cloud_radius` about `centre` (or the disc in the x–z plane through
/// `centre` when `planar`, for two-dimensional scenes), radii uniform in
/// `radii`, surface gaps at least `min_gap`.
pub struct CloudSpec {
    pub count: usize,
    pub cloud_radius: f64,
    pub centre: [f64; 3],
    pub radii: (f64, f64),
    pub min_gap: f64,
    pub seed: u64,
    pub planar: bool,
}

/// Candidate positions tried for one sphere before the generator gives up.
const ATTEMPTS_PER_SPHERE: usize = 100_000;

/// A uniform number in [0, 1) from the top 53 bits of a 64-bit draw: the same
/// sequence on every machine for the same seed.
fn uniform(rng: &mut ChaCha8Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Random sequential addition: each sphere draws a radius, then centres
/// uniform in the ball until one keeps its gaps to every sphere placed
/// before (neighbours found with an R*-tree).
pub fn cloud(spec: &CloudSpec) -> Result<Vec<([f64; 3], f64)>, String> {
    let (lo, hi) = spec.radii;
    if hi >= spec.cloud_radius {
        return Err(format!(
            "cloud_radius {} must exceed the largest sphere radius {hi}",
            spec.cloud_radius
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let mut tree: RTree<GeomWithData<[f64; 3], f64>> = RTree::new();
    let mut out = Vec::with_capacity(spec.count);
    let mut volume = 0.0;
    for k in 0..spec.count {
        let a = lo + (hi - lo) * uniform(&mut rng);
        let reach = spec.cloud_radius - a;
        let mut placed = false;
        for _ in 0..ATTEMPTS_PER_SPHERE {
            let mut u = [
                2.0 * uniform(&mut rng) - 1.0,
                2.0 * uniform(&mut rng) - 1.0,
                2.0 * uniform(&mut rng) - 1.0,
            ];
            if spec.planar {
                u[1] = 0.0;
            }
            if u[0] * u[0] + u[1] * u[1] + u[2] * u[2] > 1.0 {
                continue;
            }
            let p = [
                spec.centre[0] + reach * u[0],
                spec.centre[1] + reach * u[1],
                spec.centre[2] + reach * u[2],
            ];
            let search = a + hi + spec.min_gap;
            let clear = tree.locate_within_distance(p, search * search).all(|q| {
                let d = [p[0] - q.geom()[0], p[1] - q.geom()[1], p[2] - q.geom()[2]];
                let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                r >= a + q.data + spec.min_gap
            });
            if clear {
                tree.insert(GeomWithData::new(p, a));
                out.push((p, a));
                volume += if spec.planar {
                    (a / spec.cloud_radius).powi(2)
                } else {
                    (a / spec.cloud_radius).powi(3)
                };
                placed = true;
                break;
            }
        }
        if !placed {
            return Err(format!(
                "could not place sphere {} of {} after {ATTEMPTS_PER_SPHERE} attempts: the spheres placed \
                 already fill {:.1}% of the {} (random placement jams near {}%); make cloud_radius larger, \
                 or count, radius or min_gap smaller",
                k + 1,
                spec.count,
                100.0 * volume,
                if spec.planar { "disc" } else { "ball" },
                if spec.planar { 55 } else { 38 },
            ));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lattice_orders_x_fastest_and_is_centred() {
        let p = lattice([2, 1, 2], 5.0, [1.0, 0.0, 0.0]);
        assert_eq!(
            p,
            vec![
                [-1.5, 0.0, -2.5],
                [3.5, 0.0, -2.5],
                [-1.5, 0.0, 2.5],
                [3.5, 0.0, 2.5]
            ]
        );
    }

    #[test]
    fn cloud_is_reproducible_and_keeps_its_gaps() {
        let spec = CloudSpec {
            count: 300,
            cloud_radius: 20.0,
            centre: [0.0; 3],
            radii: (0.5, 2.0),
            min_gap: 0.1,
            seed: 7,
            planar: false,
        };
        let a = cloud(&spec).unwrap();
        assert_eq!(a, cloud(&spec).unwrap());
        for (i, (p, ra)) in a.iter().enumerate() {
            let norm = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            assert!(norm + ra <= 20.0 + 1e-12);
            for (q, rb) in &a[i + 1..] {
                let d =
                    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                assert!(d >= ra + rb + 0.1);
            }
        }
        let other = cloud(&CloudSpec { seed: 8, ..spec }).unwrap();
        assert_ne!(a, other);
    }

    #[test]
    fn impossible_cloud_is_an_error() {
        let spec = CloudSpec {
            count: 200,
            cloud_radius: 5.0,
            centre: [0.0; 3],
            radii: (1.0, 1.0),
            min_gap: 0.0,
            seed: 1,
            planar: false,
        };
        assert!(cloud(&spec).unwrap_err().contains("could not place"));
    }
}
