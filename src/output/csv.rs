//! CSV tables with the fixed headers of docs/SCENES.md, numbers in shortest
//! round-trip form (Rust's `{:?}` for f64: parsing it back gives the same bits).

use crate::problem::Solution;
use crate::scene::Scene;
use std::io::{self, Write};

/// Header of `sediment solve` output (docs/SCENES.md; fixed).
pub const SOLVE_HEADER: &str = "id,x,y,z,radius,vx,vy,vz,wx,wy,wz,fx,fy,fz,tx,ty,tz";

/// Writes one row per sphere of an instant: position, radius, velocity,
/// angular velocity (0 unless rotation is modelled), force and torque on the
/// fluid (torques 0 unless rotation is modelled).
pub fn write_solution(out: &mut impl Write, scene: &Scene, solution: &Solution) -> io::Result<()> {
    writeln!(out, "{SOLVE_HEADER}")?;
    let n = scene.len();
    let p = &scene.particles;
    let rotation = solution.blocks.rotation();
    let triple = |v: &[f64], k: usize, lower: bool| -> [f64; 3] {
        if !lower {
            [v[3 * k], v[3 * k + 1], v[3 * k + 2]]
        } else if rotation {
            [v[3 * n + 3 * k], v[3 * n + 3 * k + 1], v[3 * n + 3 * k + 2]]
        } else {
            [0.0; 3]
        }
    };
    for k in 0..n {
        let (u, w) = (
            triple(&solution.velocities, k, false),
            triple(&solution.velocities, k, true),
        );
        let (f, t) = (
            triple(&solution.loads, k, false),
            triple(&solution.loads, k, true),
        );
        write!(
            out,
            "{k},{:?},{:?},{:?},{:?}",
            p.x[k], p.y[k], p.z[k], p.radius[k]
        )?;
        for v in u.iter().chain(&w).chain(&f).chain(&t) {
            write!(out, ",{v:?}")?;
        }
        writeln!(out)?;
    }
    Ok(())
}
