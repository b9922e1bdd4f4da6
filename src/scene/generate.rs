//! Sphere generators: regular lattices and seeded random clouds.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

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

/// The spheres placed so far, binned in cubic cells of side `side` (at least
/// the largest distance at which two spheres can come closer than the gap),
/// so that a candidate's possible neighbours lie in its cell and the 26
/// around it. Random sequential addition inserts and queries once per
/// attempt: a hash of cells does both in O(1), where an R*-tree's insertion
/// made a cloud of 10⁷ spheres take five minutes.
struct Placed {
    side: f64,
    cells: Cells,
}

/// The centres and radii placed in each cell, by [`Placed::key`].
type Cells = HashMap<u64, Vec<([f64; 3], f64)>, BuildHasherDefault<CellHasher>>;

/// The hash of a cell key: the SplitMix64 finaliser (Steele, Lea & Flood
/// 2014), every key bit reaching every hash bit, at a fraction of the
/// default SipHash's cost, which made the look-ups most of a cloud's
/// generation time.
#[derive(Default)]
struct CellHasher(u64);

impl Hasher for CellHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }

    fn write_u64(&mut self, key: u64) {
        let mut z = (self.0 ^ key).wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        self.0 = z ^ (z >> 31);
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

impl Placed {
    fn new(side: f64) -> Self {
        Self {
            side,
            cells: HashMap::default(),
        }
    }

    /// The integer coordinates of the cell holding `p`.
    fn cell(&self, p: [f64; 3]) -> [i64; 3] {
        p.map(|x| (x / self.side).floor() as i64)
    }

    /// One key per cell: 21 bits per coordinate, offset to be positive
    /// (cells from −2²⁰ to 2²⁰ along each axis, far more than any cloud that
    /// fits in memory spans).
    fn key(c: [i64; 3]) -> u64 {
        c.iter().fold(0, |key, &x| {
            (key << 21) | ((x + (1 << 20)) as u64 & ((1 << 21) - 1))
        })
    }

    fn insert(&mut self, p: [f64; 3], a: f64) {
        let key = Self::key(self.cell(p));
        self.cells.entry(key).or_default().push((p, a));
    }

    /// Whether a sphere of radius `a` at `p` keeps a surface gap of at
    /// least `gap` to every sphere placed.
    fn clear(&self, p: [f64; 3], a: f64, gap: f64) -> bool {
        let c = self.cell(p);
        (-1..=1).all(|dx| {
            (-1..=1).all(|dy| {
                (-1..=1).all(|dz| {
                    self.cells
                        .get(&Self::key([c[0] + dx, c[1] + dy, c[2] + dz]))
                        .is_none_or(|spheres| {
                            spheres.iter().all(|(q, b)| {
                                let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
                                (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() >= a + b + gap
                            })
                        })
                })
            })
        })
    }
}

/// Random sequential addition: each sphere draws a radius, then centres
/// uniform in the ball until one keeps its gaps to every sphere placed
/// before (neighbours found in a grid of cells, [`Placed`]).
pub fn cloud(spec: &CloudSpec) -> Result<Vec<([f64; 3], f64)>, String> {
    let (lo, hi) = spec.radii;
    if hi >= spec.cloud_radius {
        return Err(format!(
            "cloud_radius {} must exceed the largest sphere radius {hi}",
            spec.cloud_radius
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let mut placed_so_far = Placed::new(2.0 * hi + spec.min_gap);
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
            if placed_so_far.clear(p, a, spec.min_gap) {
                placed_so_far.insert(p, a);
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
