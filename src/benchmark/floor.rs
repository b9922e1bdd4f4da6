//! The floor's cost (issue 16): one direct-sum product above a floor
//! against the same product in unbounded fluid, side by side in one run.

use super::cloud;
use sediment::domain::Domain;
use sediment::operator::{Blocks, DirectMobility};
use sediment::solver::LinearOperator;
use std::time::Instant;

/// Products timed per operator; the median is reported.
const REPEATS: usize = 7;

/// One size's timings.
pub struct FloorRow {
    pub n: usize,
    pub blocks: Blocks,
    /// Median seconds of one product, unbounded fluid.
    pub free_seconds: f64,
    /// Median seconds of one product above the floor.
    pub floor_seconds: f64,
}

/// The direct-sum product of `n` unit spheres at volume fraction 5% (the
/// bench cloud), in unbounded fluid and with a floor one radius below the
/// lowest sphere, timed alternately so that the machine's noise falls on
/// both.
pub fn floor_products(n: usize, blocks: Blocks) -> FloorRow {
    let p = cloud(n, 0.05, 3).particles;
    let lowest = p.z.iter().fold(f64::MAX, |m, &z| m.min(z)) - 2.0;
    let above = p.clone().in_domain(Domain::Floor { z: lowest });
    let (free, floor) = (
        DirectMobility::new(&p, blocks),
        DirectMobility::new(&above, blocks),
    );
    let x: Vec<f64> = (0..free.dim())
        .map(|k| ((k * 7919) % 1000) as f64 / 500.0 - 1.0)
        .collect();
    let mut y = vec![0.0; x.len()];
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for _ in 0..REPEATS {
        for (op, times) in [(&free, &mut a), (&floor, &mut b)] {
            let clock = Instant::now();
            op.apply(&x, &mut y);
            times.push(clock.elapsed().as_secs_f64());
        }
    }
    FloorRow {
        n,
        blocks,
        free_seconds: median(a),
        floor_seconds: median(b),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
