//! Time to science (issue 15): settling clouds followed over a fall of
//! initial cloud radii R₀, with each integrator and step tolerance, the
//! cost per R₀ stated in wall seconds and in exact direct products of the
//! same cloud measured in the same run (so the ratio carries no machine
//! noise between runs of different days).

use super::scaling::{CloudPhysics, MAGMA, RUN_FRACTION, RunPoint, run_cloud, scene_text};
use super::timed;
use sediment::error::Error;
use sediment::operator::{Blocks, DirectMobility};
use sediment::solver::LinearOperator;
use std::path::Path;

/// One integrator and step tolerance to run.
#[derive(Clone, Copy, Debug)]
pub struct Setting {
    /// `--integrator` value.
    pub integrator: &'static str,
    /// `--step-tolerance`, a_ref.
    pub tolerance: f64,
}

/// One cloud run and what it cost per R₀ fallen.
#[derive(Clone, Debug)]
pub struct LongRun {
    /// The integrator and tolerance asked for.
    pub setting: Setting,
    pub run: RunPoint,
    /// One exact direct product of the same cloud, seconds.
    pub direct_product: f64,
}

impl LongRun {
    /// Wall seconds per R₀ fallen.
    pub fn seconds_per_radius(&self) -> f64 {
        self.run.wall_seconds / self.run.fallen
    }

    /// Wall time per R₀ fallen in direct products of the cloud.
    pub fn direct_products_per_radius(&self) -> f64 {
        self.seconds_per_radius() / self.direct_product
    }

    /// Steps and products per R₀ fallen.
    pub fn per_radius(&self, count: u64) -> f64 {
        count as f64 / self.run.fallen
    }
}

/// The initial cloud radius R₀ = √(5/3) r.m.s. radius of the bench cloud of
/// `n` (a uniform ball of radius R has R₀ ≈ R), and its settling time per
/// R₀ at the dilute-cloud speed U_c ≈ 1 + 1.2 (N − 1)/R₀ (Nitsche &
/// Batchelor 1997, unit spheres): the span of `radii` R₀ in time units.
pub fn span_for(n: usize, radii: f64) -> f64 {
    let r0 = (n as f64 / RUN_FRACTION).cbrt() + 1.0;
    let speed = 1.0 + 1.2 * (n as f64 - 1.0) / r0;
    radii * r0 / speed
}

/// The direct product's time for the run's cloud of `n` at its start: the
/// fastest of `repeats` (at least one).
fn direct_product_seconds(n: usize, repeats: usize) -> f64 {
    let scene =
        sediment::scene::Scene::parse(&scene_text(n, 1.0, MAGMA), Path::new("<bench cloud>"))
            .expect("bench clouds are valid scenes");
    let op = DirectMobility::new(&scene.particles, Blocks::Translation);
    let f = scene.weights();
    let mut u = vec![0.0; f.len()];
    (0..repeats.max(1))
        .map(|_| timed(|| op.apply(&f, &mut u)).1)
        .fold(f64::INFINITY, f64::min)
}

/// Runs the cloud of `n` for `radii` R₀ with every setting.
pub fn long_runs(
    n: usize,
    radii: f64,
    settings: &[Setting],
    threads: usize,
    work: &Path,
) -> Result<Vec<LongRun>, Error> {
    let direct_product = direct_product_seconds(n, if n <= 20_000 { 3 } else { 1 });
    let span = span_for(n, radii);
    settings
        .iter()
        .map(|s| {
            say!(
                "bench: long run, N = {n}, {radii} R₀, {} at tolerance {:e}",
                s.integrator,
                s.tolerance
            );
            let flags = [
                "--integrator".to_owned(),
                s.integrator.to_owned(),
                "--step-tolerance".to_owned(),
                format!("{:e}", s.tolerance),
            ];
            let run = run_cloud(n, span, MAGMA, threads, work, &flags)?;
            Ok(LongRun {
                setting: *s,
                run,
                direct_product,
            })
        })
        .collect()
}

/// The Stokes number of the inertial bench clouds.
pub const INERTIAL_STOKES: f64 = 0.1;

/// The bench cloud's fluid at Stokes number `stokes` with `inertia`: unit
/// spheres of density ratio 1.2, `St = a³ (γ + ½) Re / 9` (docs/MODEL.md §2),
/// so `Re = 9 St / 1.7`.
fn at_stokes(stokes: f64, inertia: &'static str) -> CloudPhysics {
    CloudPhysics {
        reynolds: 9.0 * stokes / 1.7,
        inertia,
    }
}

/// The cloud of `n` at St = [`INERTIAL_STOKES`], overdamped and then
/// inertial, each for the time the overdamped magma cloud takes to fall
/// `radii` R₀, at step tolerance `tolerance` (the default integrators).
pub fn inertial_against_overdamped(
    n: usize,
    radii: f64,
    tolerance: f64,
    threads: usize,
    work: &Path,
) -> Result<[RunPoint; 2], Error> {
    let span = span_for(n, radii);
    let flags = ["--step-tolerance".to_owned(), format!("{tolerance:e}")];
    let run = |inertia| {
        say!("bench: {inertia} cloud, N = {n}, St = {INERTIAL_STOKES}, {span:.3} time units");
        run_cloud(
            n,
            span,
            at_stokes(INERTIAL_STOKES, inertia),
            threads,
            work,
            &flags,
        )
    };
    Ok([run("overdamped")?, run("inertial")?])
}
