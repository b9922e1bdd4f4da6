//! `sediment validate --out DIR`: the thesis's two-sphere and rotating-group
//! results regenerated (docs/VALIDATION.md): CSV tables and SVG plots.

mod floor;
mod long_runs;
mod plots;

use super::with_threads;
use crate::plot::{plot_error, register_fonts};
use clap::Args;
use plots::{
    plot_pairs, plot_paths, plot_periods, plot_profiles, plot_snapshots, plot_speeds, plot_top_view,
};
use sediment::error::Error;
use sediment::problem::{SolveOptions, solve};
use sediment::scene::Scene;
use sediment::validation::cloud_start::start_ensemble;
use sediment::validation::twin_multipole::{Coefficients, TERMS};
use sediment::validation::{
    Pair, fit_profile, height_profile, in_centroid_frame, lattice_fall_speed, lattice_scene,
    orbit_period, pair, power_fit, stimson_jeffery_speed, trajectories,
};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct ValidateArgs {
    /// Directory for the tables and plots (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Instead: the long-run ensembles (hours; docs/VALIDATION.md, "Long
    /// runs"), resumable, under DIR/runs.
    #[arg(long)]
    long_runs: bool,
    /// Long runs: numbers of spheres.
    #[arg(long, value_delimiter = ',', default_values_t = [500, 1000, 2000, 4000])]
    sizes: Vec<usize>,
    /// Long runs: volume fractions.
    #[arg(long, value_delimiter = ',', default_values_t = [0.01, 0.05])]
    fractions: Vec<f64>,
    /// Long runs: seeds per case.
    #[arg(long, default_value_t = 5)]
    seeds: u64,
    /// Long runs: the fall to follow, in initial cloud radii R₀.
    #[arg(long, default_value_t = 100.0)]
    radii: f64,
    /// Long runs: step tolerance (largest position error per step, a_ref;
    /// at 1e-2 dilute clouds' contacts overlap by up to 0.2 a).
    #[arg(long, default_value_t = 1e-3)]
    step_tolerance: f64,
    /// Long runs: run nothing, tabulate the runs finished so far.
    #[arg(long)]
    tabulate: bool,
    /// Instead: the floor's validation alone (a few minutes;
    /// docs/VALIDATION.md, "The floor").
    #[arg(long, conflicts_with = "long_runs")]
    floor: bool,
}

/// Centre distances of the pair tables (thesis figs. 6–8, 10–11: l = 2 … 16).
const DISTANCES: [f64; 12] = [
    2.0, 2.25, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 16.0,
];
const ANGLES: [f64; 3] = [0.0, 45.0, 90.0];
/// Spacings of the rotating square and cube (thesis fig. 32).
const SPACINGS: [f64; 4] = [3.0, 4.0, 5.0, 6.0];
/// Number densities of fig. 42, relative to the spacing-5 lattice: spacings
/// 10, 6.30, 5, 3.15, 2.5, 2.2 and 2 (touching).
const DENSITIES: [f64; 7] = [
    0.125,
    0.5,
    1.0,
    4.0,
    8.0,
    125.0 / (2.2 * 2.2 * 2.2),
    125.0 / 8.0,
];
/// Nearest distance of the broadside exact values: the series' terms fall as
/// (2/l)^k, 0.889¹⁵⁰ ≈ 2·10⁻⁸ at 2.25 (see [`sediment::validation::twin_multipole`]).
const EXACT_BROADSIDE_FROM: f64 = 2.25;
/// Snapshot times of the vertical square (thesis figs. 19–21): the start, the
/// upper pair passing the lower one, the square re-formed with its pairs
/// exchanged. The thesis's t = 12 and 35 in its time unit; ours are at the
/// same fractions of our half period, 105 (docs/VALIDATION.md, fig. 32).
const SNAPSHOT_TIMES: [f64; 3] = [0.0, 36.0, 105.0];
/// A planar cloud's height profile at one time: its label, the counts per
/// height bin and the thesis's fit A z^b e^(−z/c) when it converged.
type Profile = (String, Vec<(f64, f64)>, Option<(f64, f64, f64)>);

/// Clouds at the start (spheres, volume fraction) of the ensemble table,
/// and the clouds in each ensemble.
const CLOUD_STARTS: [(usize, f64); 6] = [
    (500, 0.01),
    (1000, 0.01),
    (2000, 0.01),
    (500, 0.05),
    (1000, 0.05),
    (2000, 0.05),
];
const CLOUD_START_SEEDS: u64 = 16;

/// Height bins of the planar clouds' profiles over the cloud's height.
const PROFILE_BINS: f64 = 12.0;

pub fn run(args: ValidateArgs) -> Result<(), Error> {
    std::fs::create_dir_all(&args.out).map_err(Error::io(&args.out))?;
    register_fonts();
    if args.long_runs {
        let ensembles = long_runs::Ensembles {
            sizes: args.sizes,
            fractions: args.fractions,
            seeds: args.seeds,
            radii: args.radii,
            tolerance: args.step_tolerance,
            tabulate_only: args.tabulate,
        };
        return long_runs::long_runs(&ensembles, &args.out, args.threads);
    }
    if args.floor {
        let (result, _) = with_threads(args.threads, || floor::validate_floor(&args.out))?;
        return result.map(|()| show!("tables and plots in {}", args.out.display()));
    }
    let (result, _) = with_threads(args.threads, || validate(&args.out))?;
    result
}

fn validate(out: &Path) -> Result<(), Error> {
    // Pairs.
    let mut pairs: Vec<Pair> = Vec::new();
    for theta in ANGLES {
        for l in DISTANCES {
            pairs.push(pair(l, theta)?);
        }
    }
    // The exact speeds along the line of centres (Stimson & Jeffery) and
    // broadside (Jeffrey & Onishi), where their series converge.
    let broadside = Coefficients::new(TERMS);
    let exact = |p: &Pair| -> Option<(f64, Option<f64>)> {
        if p.theta == 0.0 && p.l > 2.0 {
            Some((stimson_jeffery_speed(p.l), None))
        } else if p.theta == 90.0 && p.l >= EXACT_BROADSIDE_FROM {
            let e = broadside.side_by_side(p.l);
            Some((e.speed, Some(e.spin)))
        } else {
            None
        }
    };
    let mut csv = String::from(
        "l,theta,fall,sideways,spin,tilt_degrees,exact_fall,exact_spin,rpy_fall_error\n",
    );
    for p in &pairs {
        let exact = exact(p);
        let _ = writeln!(
            csv,
            "{},{},{:.6},{:.6},{:.6},{:.3},{},{},{}",
            p.l,
            p.theta,
            p.fall,
            p.sideways,
            p.spin,
            p.tilt,
            exact.map_or(String::new(), |(e, _)| format!("{e:.6}")),
            exact
                .and_then(|(_, w)| w)
                .map_or(String::new(), |w| format!("{w:.6}")),
            exact.map_or(String::new(), |(e, _)| format!("{:.2e}", p.fall / e - 1.0)),
        );
    }
    write(&out.join("pairs.csv"), &csv)?;
    let path = out.join("pairs.svg");
    plot_pairs(&pairs, &broadside, &path).map_err(plot_error(&path))?;

    // Rotation periods.
    let mut square = Vec::new();
    let mut cube = Vec::new();
    for d in SPACINGS {
        if let Some(t) = orbit_period(&lattice_scene([2, 1, 2], d, 4.0 * d.powi(3) + 200.0)?)? {
            square.push((d, t));
        }
        if let Some(t) = orbit_period(&lattice_scene([2, 2, 2], d, d.powi(3) + 200.0)?)? {
            cube.push((d, t));
        }
    }
    let mut csv = String::from("group,spacing,period\n");
    for (name, points) in [("square", &square), ("cube", &cube)] {
        for (d, t) in points.iter() {
            let _ = writeln!(csv, "{name},{d},{t}");
        }
    }
    write(&out.join("periods.csv"), &csv)?;
    let path = out.join("periods.svg");
    plot_periods(&square, &cube, &path).map_err(plot_error(&path))?;

    // Trajectories in the centroid frame of the vertical square (figs. 22,
    // 24), the displaced square (fig. 23) and three on a vertical line
    // (figs. 16–17).
    for (name, text, centroid, caption) in [
        (
            "square_vertical_centroid",
            include_str!("../../../scenarios/square_vertical.toml"),
            true,
            "Vertical square, centroid frame (thesis fig. 24)",
        ),
        (
            "square_vertical_displaced",
            include_str!("../../../scenarios/square_vertical_displaced.toml"),
            true,
            "Displaced square, centroid frame (fig. 23)",
        ),
        (
            "three_horizontal_line",
            include_str!("../../../scenarios/three_horizontal_line.toml"),
            true,
            "Three in a row, centroid frame (figs. 14-15)",
        ),
        (
            "three_vertical_line",
            include_str!("../../../scenarios/three_vertical_line.toml"),
            true,
            "Three in a column, centroid frame (figs. 16-17)",
        ),
    ] {
        let scene = Scene::parse(text, Path::new(&format!("scenarios/{name}.toml")))?;
        let frames = trajectories(&scene)?;
        let frames = if centroid {
            in_centroid_frame(&frames)
        } else {
            frames
        };
        let path = out.join(format!("{name}.svg"));
        plot_paths(&frames, caption, &path).map_err(plot_error(&path))?;
        if name == "square_vertical_centroid" {
            let path = out.join("square_vertical_snapshots.svg");
            plot_snapshots(&frames, &SNAPSHOT_TIMES, &path).map_err(plot_error(&path))?;
        }
    }

    // Top views of the horizontal triangle and square with the direction
    // in which each sphere's top surface moves (figs. 13, 18).
    for (name, text, caption) in [
        (
            "triangle_horizontal_top",
            include_str!("../../../scenarios/triangle_horizontal.toml"),
            "Horizontal triangle from above: top surfaces move inward (fig. 13)",
        ),
        (
            "square_horizontal_top",
            include_str!("../../../scenarios/square_horizontal.toml"),
            "Horizontal square from above: top surfaces move inward (fig. 18)",
        ),
    ] {
        let scene = Scene::parse(text, Path::new(&format!("scenarios/{name}.toml")))?;
        let mut options = SolveOptions::from_scene(&scene);
        options.rotation = true;
        let solution = solve(&scene, &options)?;
        let path = out.join(format!("{name}.svg"));
        plot_top_view(&scene, &solution.velocities, caption, &path).map_err(plot_error(&path))?;
    }

    // Mean fall speed at t = 0 and t = 5 against number density (fig. 42).
    let mut csv = String::from("density,spacing,mean_fall_speed_t0,mean_fall_speed\n");
    let mut speeds = Vec::new();
    for density in DENSITIES {
        let (v0, v) = lattice_fall_speed(density, 5.0)?;
        let spacing = 5.0 / density.cbrt();
        let _ = writeln!(csv, "{density:.4},{spacing:.2},{v0:.5},{v:.5}");
        speeds.push((density, v0, v));
    }
    write(&out.join("fall_speed_density.csv"), &csv)?;
    let path = out.join("fall_speed_density.svg");
    plot_speeds(&speeds, &path).map_err(plot_error(&path))?;

    // Planar clouds: height profiles and the thesis's fit (figs. 25–30).
    let mut csv = String::from("cloud,t,height,spheres,fit\n");
    let mut fits = String::from("cloud,t,A,b,c\n");
    let mut curves = Vec::new();
    for (name, text) in [
        (
            "regular",
            include_str!("../../../scenarios/planar_regular.toml"),
        ),
        (
            "random",
            include_str!("../../../scenarios/planar_random.toml"),
        ),
    ] {
        let scene = Scene::parse(text, Path::new(&format!("scenarios/planar_{name}.toml")))?;
        let frames = trajectories(&scene)?;
        for frame in &frames {
            let t = frame[0].0;
            if t != 10.0 && t != 40.0 {
                continue;
            }
            let (lo, hi) = frame.iter().fold((f64::MAX, f64::MIN), |(l, h), (_, p)| {
                (l.min(p[2]), h.max(p[2]))
            });
            let profile = height_profile(frame, ((hi - lo) / PROFILE_BINS).max(1.0));
            let fit = fit_profile(&profile);
            for &(z, c) in &profile {
                let f = fit.map_or(String::new(), |(a, b, cc)| {
                    format!("{:.3}", a * z.powf(b) * (-z / cc).exp())
                });
                let _ = writeln!(csv, "{name},{t},{z},{c},{f}");
            }
            if let Some((a, b, c)) = fit {
                let _ = writeln!(fits, "{name},{t},{a:.4},{b:.4},{c:.4}");
            }
            curves.push((format!("{name}, t = {t}"), profile, fit));
        }
    }
    write(&out.join("planar_profiles.csv"), &csv)?;
    write(&out.join("planar_fits.csv"), &fits)?;
    let path = out.join("planar_profiles.svg");
    plot_profiles(&curves, &path).map_err(plot_error(&path))?;

    // Clouds at the start against the point-cloud theory (issue 15).
    let mut csv = String::from(
        "spheres,fraction,clouds,speed,speed_error,theory_speed,point_speed,\
         vertical_fluctuation,fluctuation_error,theory_fluctuation,\
         horizontal_coefficient,horizontal_error\n",
    );
    for (n, fraction) in CLOUD_STARTS {
        let e = start_ensemble(n, fraction, 0.01, CLOUD_START_SEEDS)?;
        let t = e.theory;
        let _ = writeln!(
            csv,
            "{n},{fraction},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4}",
            e.clouds,
            e.speed.mean,
            e.speed.error,
            t.speed,
            t.point_speed,
            e.vertical_fluctuation.mean,
            e.vertical_fluctuation.error,
            t.vertical_fluctuation,
            e.horizontal_coefficient.mean,
            e.horizontal_coefficient.error,
        );
    }
    write(&out.join("cloud_start.csv"), &csv)?;

    // The floor (issue 16).
    floor::validate_floor(out)?;

    let tilt = pairs
        .iter()
        .find(|p| p.l == 4.0 && p.theta == 45.0)
        .map_or(f64::NAN, |p| p.tilt);
    show!("tilt at l = 4, θ = 45°: {tilt:.3}° (thesis: about 3.7°)");
    if square.len() >= 2 && cube.len() >= 2 {
        show!(
            "period exponents: vertical square d^{:.2} (thesis ≈ 2.8), cube d^{:.2} (thesis ≈ 2)",
            power_fit(&square).0,
            power_fit(&cube).0
        );
    }
    show!("tables and plots in {}", out.display());
    Ok(())
}

fn write(path: &Path, text: &str) -> Result<(), Error> {
    std::fs::write(path, text).map_err(Error::io(path))
}
