//! The measurements behind docs/PERFORMANCE.md, run by `sediment bench`
//! (`crate::cli`): GMRES against dense LU, speed against error (far field,
//! GMRES tolerance), `sediment run` scaling, hard cases, and what a user
//! would pick instead (scipy, numpy). Each function measures and returns
//! rows; the report module turns them into tables and plots.

pub mod accuracy;
pub mod floor;
pub mod hard;
pub mod long_runs;
pub mod python;
pub mod ranks;
pub mod report;
pub mod resistance;
pub mod scaling;

pub use crate::heap::HeapProbe;
use sediment::memory::meminfo_bytes;
use sediment::problem::{Problem, SolveOptions};
use sediment::scene::{FarField, Method, Scene};
use std::path::Path;
use std::time::Instant;

/// What the report says about the machine it ran on.
#[derive(Clone, Debug)]
pub struct Machine {
    /// `model name` of /proc/cpuinfo.
    pub cpu: String,
    /// Logical CPUs of the machine (`nproc`), not the threads used.
    pub cpus: usize,
    /// MemTotal of /proc/meminfo, bytes.
    pub memory: u64,
    pub threads: usize,
    /// UTC date of the run, YYYY-MM-DD.
    pub date: String,
}

impl Machine {
    pub fn read(threads: usize) -> Self {
        let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let cpu = cpuinfo
            .lines()
            .find(|l| l.starts_with("model name"))
            .and_then(|l| l.split(':').nth(1))
            .map_or("unknown CPU".into(), |s| s.trim().to_string());
        Self {
            cpu,
            cpus: std::thread::available_parallelism().map_or(0, |n| n.get()),
            memory: meminfo_bytes("MemTotal:").unwrap_or(0),
            threads,
            date: utc_date(),
        }
    }

    /// The line each table carries: machine, the kernels' vector path
    /// ([`sediment::simd::Path::current`]), threads, date.
    pub fn stamp(&self) -> String {
        format!(
            "{} ({} CPUs, {:.0} GiB, {} kernels), {} threads, {}",
            self.cpu,
            self.cpus,
            self.memory as f64 / (1u64 << 30) as f64,
            sediment::simd::Path::current().name(),
            self.threads,
            self.date
        )
    }
}

/// Today's UTC date, YYYY-MM-DD.
fn utc_date() -> String {
    time::OffsetDateTime::now_utc().date().to_string()
}

/// Seconds taken by `f`, with its result.
pub fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let clock = Instant::now();
    let out = f();
    (out, clock.elapsed().as_secs_f64())
}

/// ‖a − b‖ / ‖b‖.
pub fn relative_error(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    (d / b.iter().map(|y| y * y).sum::<f64>()).sqrt()
}

/// `n` unit spheres at random in a ball at volume fraction `fraction`
/// (random sequential addition, jams near 38%), surface gaps ≥ 0.01 so that
/// no pair overlaps.
pub fn cloud(n: usize, fraction: f64, seed: u64) -> Scene {
    let radius = (n as f64 / fraction).cbrt() + 1.0;
    let text =
        format!("[[cloud]]\ncount = {n}\ncloud_radius = {radius}\nmin_gap = 0.01\nseed = {seed}\n");
    Scene::parse(&text, Path::new("<bench cloud>")).expect("bench clouds are valid scenes")
}

/// The resistance problem of the comparisons: the cloud of `n` at
/// `fraction` in rigid motion, and options for its dense-LU reference.
pub fn rigid_motion_problem(n: usize, fraction: f64, rotation: bool) -> (Scene, SolveOptions) {
    let mut scene = cloud(n, fraction, 7);
    rigid_motion(&mut scene);
    let mut options = SolveOptions::from_scene(&scene);
    options.problem = Problem::Resistance;
    options.rotation = rotation;
    options.solver.far_field = FarField::Exact;
    options.solver.method = Method::Lu;
    (scene, options)
}

/// The resistance problem's right-hand side: every sphere moves down at unit
/// speed and (with rotation) spins at 0.1 about x.
pub fn rigid_motion(scene: &mut Scene) {
    for k in 0..scene.len() {
        scene.velocity[k] = [0.0, 0.0, -1.0];
        scene.angular_velocity[k] = [0.1, 0.0, 0.0];
    }
}
