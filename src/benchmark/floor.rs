//! The floor's cost (issue 16): one direct-sum product above a floor
//! against the same product in unbounded fluid, side by side in one run;
//! and the tree above the floor against the exact sum with it.

use super::cloud;
use sediment::Particles;
use sediment::domain::Domain;
use sediment::operator::far_field::tree_for_accuracy;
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
    let above = landing(&p);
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

/// The tree above the floor at one asked accuracy.
pub struct FloorTreeRow {
    pub n: usize,
    pub blocks: Blocks,
    pub accuracy: f64,
    /// Seconds of the accuracy control's choice (builds and checks).
    pub choose_seconds: f64,
    /// Median seconds of one product of the tree above the floor, of the
    /// tree the control chooses in unbounded fluid, and of the exact sum
    /// above the floor.
    pub tree_seconds: f64,
    pub free_tree_seconds: f64,
    pub exact_seconds: f64,
    /// The tree's relative 2-norm error against the exact sum, every sphere.
    pub error: f64,
    pub theta: f64,
    pub order: u8,
}

/// The bench cloud of `n` unit spheres (volume fraction 5%) with its lowest
/// sphere one radius above a floor, weights for loads (and, with rotation,
/// torques of a tenth of a weight's size): the tree the accuracy control
/// chooses above the floor and in unbounded fluid, and the exact sum above
/// the floor, each product timed alternately (medians of 3).
pub fn floor_tree(n: usize, accuracy: f64, blocks: Blocks) -> FloorTreeRow {
    let free = cloud(n, 0.05, 3).particles;
    let above = landing(&free);
    let weights: Vec<f64> = (0..blocks.dim(n))
        .map(|k| match k {
            k if k >= 3 * n => ((k * 7919) % 1000) as f64 / 5000.0 - 0.1,
            k if k % 3 == 2 => -1.0,
            _ => 0.0,
        })
        .collect();
    let clock = Instant::now();
    let (tree, report) = tree_for_accuracy(&above, blocks, accuracy, &[&weights], String::new());
    let choose_seconds = clock.elapsed().as_secs_f64();
    let (free_tree, _) = tree_for_accuracy(&free, blocks, accuracy, &[&weights], String::new());
    let exact = DirectMobility::new(&above, blocks);
    let ops: [&dyn LinearOperator; 3] = [&tree, &free_tree, &exact];
    let mut times = [Vec::new(), Vec::new(), Vec::new()];
    let mut results = vec![vec![0.0; weights.len()]; 3];
    for _ in 0..3 {
        for ((op, t), y) in ops.iter().zip(&mut times).zip(&mut results) {
            let clock = Instant::now();
            op.apply(&weights, y);
            t.push(clock.elapsed().as_secs_f64());
        }
    }
    let [tree_seconds, free_tree_seconds, exact_seconds] = times.map(median);
    let squared = |v: &mut dyn Iterator<Item = f64>| v.map(|x| x * x).sum::<f64>();
    let error = (squared(&mut results[0].iter().zip(&results[2]).map(|(a, b)| a - b))
        / squared(&mut results[2].iter().copied()))
    .sqrt();
    FloorTreeRow {
        n,
        blocks,
        accuracy,
        choose_seconds,
        tree_seconds,
        free_tree_seconds,
        exact_seconds,
        error,
        theta: report.theta.unwrap_or(f64::NAN),
        order: report.order.unwrap_or(0),
    }
}

/// `p` above a floor one radius below its lowest sphere: a cloud landing.
fn landing(p: &Particles) -> Particles {
    let lowest = p.z.iter().fold(f64::MAX, |m, &z| m.min(z)) - 2.0;
    p.clone().in_domain(Domain::Floor { z: lowest })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
