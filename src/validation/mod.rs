//! Quantities of the thesis's §4 and of the exact two-sphere solution, computed
//! from the library for `sediment validate` and the tests (docs/VALIDATION.md).

pub mod cloud;
pub mod cloud_start;
pub mod clusters;
pub mod floor;
pub mod hard_cases;
pub mod parallel_wall;
pub mod twin_multipole;

use crate::dynamics::model::Model;
use crate::dynamics::simulation::{RunOptions, Simulation};
use crate::error::Error;
use crate::problem::{SolveOptions, solve};
use crate::scene::Scene;
use std::path::Path;

/// Fall speed (in units of one sphere's) of two equal spheres falling side by
/// side along their line of centres, centre distance `l` radii: the exact
/// Stokes solution of Stimson & Jeffery (1926, Proc. R. Soc. A 111, 110), in
/// the form of Happel & Brenner, *Low Reynolds Number Hydrodynamics* §6.3:
///
/// ```text
/// U/U₀ = 1/λ,  λ = (4/3) sinh α Σₙ n(n+1)/((2n−1)(2n+3))
///                  · [1 − (4 sinh²(n+½)α − (2n+1)² sinh²α) / (2 sinh(2n+1)α + (2n+1) sinh 2α)],
/// cosh α = l/2.
/// ```
///
/// Terms fall as e^{−(2n+1)α}; the sum stops when that is below 1e-17
/// relative (2n+1)α > 40, about 20/α terms, 2·10⁴ at a gap of 10⁻⁶).
pub fn stimson_jeffery_speed(l: f64) -> f64 {
    assert!(l > 2.0, "the spheres must not touch (l = {l})");
    let alpha = (l / 2.0).acosh();
    let mut sum = 0.0;
    let mut n = 1.0f64;
    while (2.0 * n + 1.0) * alpha <= 40.0 {
        let top = 4.0 * ((n + 0.5) * alpha).sinh().powi(2)
            - (2.0 * n + 1.0).powi(2) * alpha.sinh().powi(2);
        let bottom =
            2.0 * ((2.0 * n + 1.0) * alpha).sinh() + (2.0 * n + 1.0) * (2.0 * alpha).sinh();
        sum += n * (n + 1.0) / ((2.0 * n - 1.0) * (2.0 * n + 3.0)) * (1.0 - top / bottom);
        n += 1.0;
    }
    1.0 / (4.0 / 3.0 * alpha.sinh() * sum)
}

/// The settling of two unit spheres at distance `l`, the line of centres at
/// `theta` degrees from the vertical (thesis §4.3, figs. 5–11).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Pair {
    /// Centre distance, radii.
    pub l: f64,
    /// Angle of the line of centres from the vertical, degrees.
    pub theta: f64,
    /// Fall speed (positive down) and sideways speed of each sphere.
    pub fall: f64,
    /// Sideways speed of each sphere.
    pub sideways: f64,
    /// Angular speed of each sphere (0 without rotation).
    pub spin: f64,
    /// Tilt of the velocity from the vertical, degrees.
    pub tilt: f64,
}

/// Solves the pair's mobility problem (rotation on: its angular speed).
pub fn pair(l: f64, theta: f64) -> Result<Pair, Error> {
    let (s, c) = theta.to_radians().sin_cos();
    let text = format!(
        "[physics]\nrotation = true\n[[particle]]\nposition = [0.0, 0.0, 0.0]\n\
         [[particle]]\nposition = [{:?}, 0.0, {:?}]\n",
        l * s,
        l * c
    );
    let scene = Scene::parse(&text, Path::new("pair.toml"))?;
    let solution = solve(&scene, &SolveOptions::from_scene(&scene))?;
    let v = &solution.velocities;
    let n = scene.len();
    let (fall, sideways) = (-v[2], v[0]);
    Ok(Pair {
        l,
        theta,
        fall,
        sideways,
        spin: v[3 * n + 1].abs(),
        tilt: sideways.atan2(fall).to_degrees().abs(),
    })
}

/// The first time after `t = 0` at which the spheres of `scene` return to
/// their starting shape (positions relative to the centroid), by a run of
/// the scene (the model it chooses) to its `t_end` with frames every
/// `output_interval`: the first local minimum of the largest shape change
/// that follows an excursion of at least half the largest, and is below a
/// fifth of it. `None` if there is none.
pub fn orbit_period(scene: &Scene) -> Result<Option<f64>, Error> {
    let frames = in_centroid_frame(&trajectories(scene)?);
    let start = &frames[0];
    let change: Vec<f64> = frames
        .iter()
        .map(|frame| {
            frame
                .iter()
                .zip(start)
                .map(|((_, a), (_, b))| {
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
                })
                .fold(0.0, f64::max)
        })
        .collect();
    let widest = change.iter().copied().fold(0.0, f64::max);
    let mut away = false;
    for k in 1..change.len().saturating_sub(1) {
        away |= change[k] > 0.5 * widest;
        if away
            && change[k] < change[k - 1]
            && change[k] <= change[k + 1]
            && change[k] < 0.2 * widest
        {
            return Ok(Some(frames[k][0].0));
        }
    }
    Ok(None)
}

/// Positions relative to their centroid.
fn shape(x: &[f64]) -> Vec<f64> {
    let n = (x.len() / 3) as f64;
    let c: Vec<f64> = (0..3)
        .map(|k| x.iter().skip(k).step_by(3).sum::<f64>() / n)
        .collect();
    x.iter().enumerate().map(|(i, v)| v - c[i % 3]).collect()
}

/// Least-squares fit of `y = A x^b` in log–log: returns `(b, A)`.
pub fn power_fit(points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = points.iter().map(|(x, y)| (x.ln(), y.ln())).unzip();
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx).powi(2)).sum();
    let b = sxy / sxx;
    (b, (my - b * mx).exp())
}

/// A vertical square (`counts = [2, 1, 2]`) or a cube (`[2, 2, 2]`) of unit
/// spheres at spacing `d`, overdamped, run long enough for one period.
pub fn lattice_scene(counts: [u32; 3], d: f64, t_end: f64) -> Result<Scene, Error> {
    let text = format!(
        "[physics]\ninertia = \"overdamped\"\n[run]\nt_end = {t_end:?}\noutput_interval = 0.5\n\
         [[lattice]]\ncounts = [{}, {}, {}]\nspacing = {d:?}\n",
        counts[0], counts[1], counts[2]
    );
    Ok(Scene::parse(&text, Path::new("lattice.toml"))?)
}

/// One frame: the time and the position of every sphere.
pub type Positions = Vec<(f64, [f64; 3])>;

/// Positions of every sphere at every frame of a run of `scene` (the model
/// it chooses, to its `t_end`): `frames[k][i] = (t, [x, y, z])` of sphere `i`.
pub fn trajectories(scene: &Scene) -> Result<Vec<Positions>, Error> {
    let sim = Simulation::new(scene, Model::choose(scene), RunOptions::from_scene(scene))?;
    let mut progress = sim.start();
    let mut frames = Vec::new();
    sim.advance(
        &mut progress,
        |f, _| {
            frames.push(
                f.x.chunks_exact(3)
                    .map(|c| (f.t, [c[0], c[1], c[2]]))
                    .collect::<Vec<_>>(),
            );
            Ok(())
        },
        || false,
    )?;
    Ok(frames)
}

/// The same positions relative to each frame's centroid.
pub fn in_centroid_frame(frames: &[Positions]) -> Vec<Positions> {
    frames
        .iter()
        .map(|frame| {
            let flat: Vec<f64> = frame.iter().flat_map(|(_, p)| *p).collect();
            shape(&flat)
                .chunks_exact(3)
                .zip(frame)
                .map(|(c, (t, _))| (*t, [c[0], c[1], c[2]]))
                .collect()
        })
        .collect()
}

/// Mean fall speed of the 32-sphere lattice of thesis fig. 42 at t = 0 and
/// at `t`, for a number density `density` times the spacing-5 lattice's
/// (spacing `5 / density^(1/3)`), overdamped, no rotation.
pub fn lattice_fall_speed(density: f64, t: f64) -> Result<(f64, f64), Error> {
    let spacing = 5.0 / density.cbrt();
    let text = format!(
        "[physics]\ninertia = \"overdamped\"\n[run]\nt_end = {t:?}\noutput_interval = {t:?}\n\
         [[lattice]]\ncounts = [4, 2, 4]\nspacing = {spacing:?}\n"
    );
    let scene = Scene::parse(&text, Path::new("density.toml"))?;
    let sim = Simulation::new(
        &scene,
        Model::choose(&scene),
        RunOptions::from_scene(&scene),
    )?;
    let mut progress = sim.start();
    let mut speeds = Vec::new();
    sim.advance(
        &mut progress,
        |f, _| {
            let n = (f.v.len() / 3) as f64;
            speeds.push(-f.v.iter().skip(2).step_by(3).sum::<f64>() / n);
            Ok(())
        },
        || false,
    )?;
    Ok((speeds[0], speeds[speeds.len() - 1]))
}

/// Number density of a planar cloud's spheres against height above its
/// lowest sphere, in bins of `bin` radii: `(height at the bin's middle,
/// spheres per bin)`.
pub fn height_profile(positions: &[(f64, [f64; 3])], bin: f64) -> Vec<(f64, f64)> {
    let lowest = positions
        .iter()
        .map(|(_, p)| p[2])
        .fold(f64::INFINITY, f64::min);
    let mut counts: Vec<f64> = Vec::new();
    for (_, p) in positions {
        let k = ((p[2] - lowest) / bin) as usize;
        if counts.len() <= k {
            counts.resize(k + 1, 0.0);
        }
        counts[k] += 1.0;
    }
    counts
        .into_iter()
        .enumerate()
        .map(|(k, c)| ((k as f64 + 0.5) * bin, c))
        .collect()
}

/// The thesis's fit `f(z) = A z^b e^(−z/c)` (§4.6) by least squares on
/// `ln f = ln A + b ln z − z/c` over the non-empty bins: `(A, b, c)`.
pub fn fit_profile(profile: &[(f64, f64)]) -> Option<(f64, f64, f64)> {
    let rows: Vec<[f64; 4]> = profile
        .iter()
        .filter(|(_, c)| *c > 0.0)
        .map(|&(z, c)| [1.0, z.ln(), -z, c.ln()])
        .collect();
    if rows.len() < 3 {
        return None;
    }
    // Normal equations of the 3-parameter linear least squares.
    let mut m = nalgebra::Matrix3::zeros();
    let mut r = nalgebra::Vector3::zeros();
    for row in &rows {
        let x = nalgebra::Vector3::new(row[0], row[1], row[2]);
        m += x * x.transpose();
        r += x * row[3];
    }
    let p = m.lu().solve(&r)?;
    Some((p[0].exp(), p[1], 1.0 / p[2]))
}
