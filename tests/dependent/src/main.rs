//! A program built on the sediment library with its own global allocator:
//! two spheres side by side, their settling speed printed.

use sediment::Particles;
use sediment::operator::{Blocks, DirectMobility};
use sediment::solver::LinearOperator;
use std::alloc::System;

#[global_allocator]
static ALLOCATOR: System = System;

fn main() {
    let spheres = Particles::from_spheres([([0.0, 0.0, 0.0], 1.0), ([4.0, 0.0, 0.0], 1.0)]);
    let mobility = DirectMobility::new(&spheres, Blocks::Translation);
    let weights = [0.0, 0.0, -1.0, 0.0, 0.0, -1.0];
    let mut velocities = [0.0; 6];
    mobility.apply(&weights, &mut velocities);
    println!("{}", velocities[2]);
}
