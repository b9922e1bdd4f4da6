//! `sediment flow SCENE --out FILE.svg|FILE.png`: the fluid velocity on the plane
//! y = const around the scene's spheres (thesis figs. 4, 40, 41).
//!
//! Outside the spheres the field is the RPY field of each sphere's force,
//! `u(x) = Σ_j [¾ (I/r + r rᵀ/r³) + ¼ a_j² (I/r³ − 3 r rᵀ/r⁵)] F_j`,
//! `r = x − x_j` (docs/MODEL.md §3 with a point target: at a sphere's surface
//! it equals that sphere's own velocity `F_j/a_j` when it is alone); inside
//! a sphere the fluid moves with it. The spheres are torque-free, so their
//! rotation adds no disturbance at this order.

use super::with_threads;
use crate::plot::{arrow_head, circle, register_fonts};
use clap::{Args, ValueEnum};
use plotters::prelude::*;
use sediment::error::Error;
use sediment::kernel;
use sediment::problem::{SolveOptions, solve};
use sediment::scene::Scene;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The most arrows along a side: 10⁶ sampled points at most, each a sum
/// over every sphere, and more than a plot can show.
const MAX_GRID: usize = 1000;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Frame {
    /// Velocities as seen from the lab (the fluid at rest far away).
    Lab,
    /// Velocities relative to the spheres' mean velocity.
    Centroid,
}

#[derive(Args)]
pub struct FlowArgs {
    /// Scene file (TOML, docs/SCENES.md).
    scene: PathBuf,
    /// The plot: PNG if the name ends in .png, SVG otherwise.
    #[arg(long)]
    out: PathBuf,
    /// Also the sampled field as CSV: x,z,ux,uy,uz.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// The plane's y.
    #[arg(long, default_value_t = 0.0)]
    y: f64,
    /// Reference frame of the velocities.
    #[arg(long, value_enum, default_value_t = Frame::Lab)]
    frame: Frame,
    /// Arrows along the longer side of the plot.
    #[arg(long, default_value_t = 30)]
    grid: usize,
    /// Margin around the spheres, in radii of the largest sphere.
    #[arg(long, default_value_t = 4.0)]
    margin: f64,
    /// Draw the flow at this time, after an overdamped run from t = 0.
    #[arg(long, default_value_t = 0.0)]
    at: f64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
}

pub fn run(args: FlowArgs) -> Result<(), Error> {
    let mut scene = Scene::load(&args.scene)?;
    // The outputs are proved writable before any work, so that a bad path
    // fails at once with the system's own message.
    for path in std::iter::once(&args.out).chain(&args.csv) {
        std::fs::File::create(path).map_err(Error::io(path))?;
    }
    if !(args.at.is_finite() && args.at >= 0.0) {
        return Err(Error::invalid("--at", "a finite time ≥ 0", args.at));
    }
    if args.at > 0.0 {
        let (moved, _) = with_threads(args.threads, || advance_to(&scene, args.at))?;
        scene.particles = moved?;
    }
    if !(2..=MAX_GRID).contains(&args.grid) {
        return Err(Error::invalid(
            "--grid",
            format!("a whole number from 2 to {MAX_GRID}"),
            args.grid,
        ));
    }
    if !args.y.is_finite() {
        return Err(Error::invalid("--y", "a finite number", args.y));
    }
    if !(args.margin.is_finite() && args.margin >= 0.0) {
        return Err(Error::invalid(
            "--margin",
            "a finite number ≥ 0",
            args.margin,
        ));
    }
    let mut options = SolveOptions::from_scene(&scene);
    options.rotation = false;
    let (solution, _) = with_threads(args.threads, || solve(&scene, &options))?;
    let solution = solution?;
    let n = scene.len();
    let p = &scene.particles;
    let mean: [f64; 3] = match args.frame {
        Frame::Lab => [0.0; 3],
        Frame::Centroid => [0, 1, 2]
            .map(|c| (0..n).map(|k| solution.velocities[3 * k + c]).sum::<f64>() / n as f64),
    };
    // The plotted window: the spheres' x–z extent plus the margin.
    let pad = args.margin * p.max_radius();
    let (x_lo, x_hi) = range(&p.x, pad);
    let (z_lo, z_hi) = range(&p.z, pad);
    let step = (x_hi - x_lo).max(z_hi - z_lo) / args.grid as f64;
    let mut samples = Vec::new();
    let mut x = x_lo + step / 2.0;
    while x < x_hi {
        let mut z = z_lo + step / 2.0;
        while z < z_hi {
            let u = velocity(
                &scene,
                &solution.loads,
                &solution.velocities,
                [x, args.y, z],
            );
            samples.push(([x, z], [u[0] - mean[0], u[1] - mean[1], u[2] - mean[2]]));
            z += step;
        }
        x += step;
    }
    if let Some(path) = &args.csv {
        let mut text = String::from("x,z,ux,uy,uz\n");
        for ([x, z], u) in &samples {
            let _ = writeln!(text, "{x:?},{z:?},{:?},{:?},{:?}", u[0], u[1], u[2]);
        }
        std::fs::write(path, text).map_err(Error::io(path))?;
    }
    let title = format!(
        "Fluid velocity on y = {} at t = {} ({} frame): {}",
        args.y,
        args.at,
        match args.frame {
            Frame::Lab => "lab",
            Frame::Centroid => "centroid",
        },
        scene.name.as_deref().unwrap_or("scene")
    );
    draw(
        &scene,
        &samples,
        step,
        [x_lo, x_hi, z_lo, z_hi],
        args.y,
        &title,
        &args.out,
    )
    .map_err(|e| Error::Io {
        path: args.out.clone(),
        source: std::io::Error::other(e.to_string()),
    })?;
    say!("{} arrows in {}", samples.len(), args.out.display());
    Ok(())
}

/// The spheres after an overdamped run of `scene` to time `t`.
fn advance_to(scene: &Scene, t: f64) -> Result<sediment::Particles, Error> {
    let mut scene = scene.clone();
    scene.physics.inertia = sediment::scene::Inertia::Overdamped;
    (scene.run.t_end, scene.run.output_interval) = (t, t);
    let last = sediment::validation::trajectories(&scene)?
        .pop()
        .expect("a run has a frame at t = 0");
    Ok(sediment::Particles::from_spheres(
        last.iter()
            .zip(&scene.particles.radius)
            .map(|((_, c), &a)| (*c, a)),
    )
    .in_domain(scene.particles.domain))
}

fn range(v: &[f64], pad: f64) -> (f64, f64) {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (lo - pad, hi + pad)
}

/// The fluid velocity at `x` (module documentation): the kernel's field
/// of every sphere's force (with its image above a floor), the sphere's own
/// velocity inside it, and nothing below the floor, where there is no fluid.
fn velocity(scene: &Scene, loads: &[f64], velocities: &[f64], x: [f64; 3]) -> [f64; 3] {
    let p = &scene.particles;
    let mut u = [0.0; 3];
    let wall = p.wall_heights();
    if let Some(floor) = p.domain.floor()
        && x[2] <= floor
    {
        return u;
    }
    for j in 0..p.len() {
        let d = [x[0] - p.x[j], x[1] - p.y[j], x[2] - p.z[j]];
        let a = p.radius[j];
        if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= a * a {
            return [
                velocities[3 * j],
                velocities[3 * j + 1],
                velocities[3 * j + 2],
            ];
        }
        let f = [loads[3 * j], loads[3 * j + 1], loads[3 * j + 2]];
        let field = kernel::field_velocity(d, a, f);
        for k in 0..3 {
            u[k] += field[k];
        }
        if let (Some((heights, damping)), Some(floor)) = (&wall, p.domain.floor()) {
            let f = f.map(|c| damping[j] * c);
            let image = kernel::wall::field_velocity_above_floor(d, x[2] - floor, heights[j], a, f);
            for k in 0..3 {
                u[k] += image[k];
            }
        }
    }
    u
}

/// Arrows (in-plane components, scaled so the longest spans 0.9 of a grid
/// cell), the spheres' outlines seen along y and their cross-sections on
/// the plane.
fn draw(
    scene: &Scene,
    samples: &[([f64; 2], [f64; 3])],
    step: f64,
    window: [f64; 4],
    y: f64,
    title: &str,
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let [x_lo, x_hi, z_lo, z_hi] = window;
    let aspect = (z_hi - z_lo) / (x_hi - x_lo);
    let width = 760u32;
    let height = ((width as f64 - 75.0) * aspect + 90.0).clamp(300.0, 1400.0) as u32;
    register_fonts();
    let size = (width, height);
    let picture = Picture {
        scene,
        samples,
        step,
        window,
        y,
        title,
    };
    match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("png") => {
            picture.draw_on(BitMapBackend::new(path, size).into_drawing_area())
        }
        _ => picture.draw_on(SVGBackend::new(path, size).into_drawing_area()),
    }
}

/// What [`draw`] puts on the page, for any plotters backend.
struct Picture<'a> {
    scene: &'a Scene,
    samples: &'a [([f64; 2], [f64; 3])],
    step: f64,
    window: [f64; 4],
    y: f64,
    title: &'a str,
}

impl Picture<'_> {
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), Box<dyn std::error::Error>>
    where
        DB::ErrorType: 'static,
    {
        let Picture {
            scene,
            samples,
            step,
            window,
            y,
            title,
        } = *self;
        let [x_lo, x_hi, z_lo, z_hi] = window;
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(x_lo..x_hi, z_lo..z_hi)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("x (radii)")
            .y_desc("z (radii)")
            .draw()?;
        let longest = samples
            .iter()
            .map(|(_, u)| (u[0] * u[0] + u[2] * u[2]).sqrt())
            .fold(0.0, f64::max)
            .max(1e-300);
        let scale = 0.9 * step / longest;
        let blue = RGBColor(30, 80, 180);
        for ([x, z], u) in samples {
            let (dx, dz) = (u[0] * scale, u[2] * scale);
            let tip = (x + dx, z + dz);
            chart.draw_series(std::iter::once(PathElement::new([(*x, *z), tip], blue)))?;
            for stroke in arrow_head(tip, (dx, dz), 0.3) {
                chart.draw_series(std::iter::once(PathElement::new(stroke, blue)))?;
            }
        }
        // The floor, a thick line across the window.
        let p = &scene.particles;
        if let Some(floor) = p
            .domain
            .floor()
            .filter(|z| (window[2]..=window[3]).contains(z))
        {
            chart.draw_series(std::iter::once(PathElement::new(
                [(window[0], floor), (window[1], floor)],
                BLACK.stroke_width(3),
            )))?;
        }
        // Every sphere as seen along y (outlined, as the thesis draws them),
        // and filled where it cuts the plane.
        for j in 0..p.len() {
            let outline = circle((p.x[j], p.z[j]), p.radius[j]);
            chart.draw_series(std::iter::once(PathElement::new(
                outline,
                RGBColor(120, 120, 120),
            )))?;
            let dy = p.y[j] - y;
            let a2 = p.radius[j] * p.radius[j] - dy * dy;
            if a2 > 0.0 {
                let section = circle((p.x[j], p.z[j]), a2.sqrt());
                chart.draw_series(std::iter::once(Polygon::new(
                    section,
                    RGBColor(200, 60, 40).mix(0.6).filled(),
                )))?;
            }
        }
        root.present()?;
        Ok(())
    }
}
