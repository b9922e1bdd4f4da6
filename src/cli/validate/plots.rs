//! The plots of `sediment validate`: each draws one figure of
//! docs/VALIDATION.md from numbers the experiments computed.

use super::{ANGLES, EXACT_BROADSIDE_FROM, Profile};
use crate::plot::{arrow_head, circle};
use plotters::prelude::*;
use sediment::scene::Scene;
use sediment::validation::twin_multipole::Coefficients;
use sediment::validation::{Pair, Positions, power_fit, stimson_jeffery_speed};
use std::path::Path;

/// Fall speed against distance for each angle, with the exact solutions
/// along the line of centres (Stimson & Jeffery) and broadside (Jeffrey &
/// Onishi).
pub fn plot_pairs(
    pairs: &[Pair],
    broadside: &Coefficients,
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::new(path, (760, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Two spheres: fall speed against distance (thesis figs. 6, 7)",
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(2.0..16.0, 1.0..1.7)?;
    chart
        .configure_mesh()
        .x_desc("centre distance l (sphere radii)")
        .y_desc("fall speed (single sphere's = 1)")
        .draw()?;
    for (k, theta) in ANGLES.iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        let points: Vec<(f64, f64)> = pairs
            .iter()
            .filter(|p| p.theta == *theta)
            .map(|p| (p.l, p.fall))
            .collect();
        chart
            .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))?
            .label(format!("RPY, θ = {theta}°"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2)));
        chart.draw_series(
            points
                .into_iter()
                .map(|p| Circle::new(p, 3, colour.filled())),
        )?;
    }
    let exact: Vec<(f64, f64)> = (0..=140)
        .map(|k| 2.0 + 1e-3 + k as f64 * 0.1)
        .map(|l| (l, stimson_jeffery_speed(l)))
        .collect();
    chart
        .draw_series(LineSeries::new(exact, BLACK.stroke_width(1)))?
        .label("exact, θ = 0° (Stimson & Jeffery 1926)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK));
    let dashed = BLACK.mix(0.6).stroke_width(2);
    let exact: Vec<(f64, f64)> = (0..=137)
        .map(|k| EXACT_BROADSIDE_FROM + k as f64 * 0.1)
        .map(|l| (l, broadside.side_by_side(l).speed))
        .collect();
    chart
        .draw_series(DashedLineSeries::new(exact, 6, 4, dashed))?
        .label("exact, θ = 90° (Jeffrey & Onishi 1984)")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], dashed));
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    root.present()?;
    Ok(())
}

/// Rotation period against spacing, log–log, with the fitted powers.
pub fn plot_periods(
    square: &[(f64, f64)],
    cube: &[(f64, f64)],
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::new(path, (760, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Rotation period against spacing (thesis fig. 32)",
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(
            (2.5..7.0)
                .log_scale()
                .with_key_points(vec![3.0, 4.0, 5.0, 6.0]),
            (20.0..1000.0)
                .log_scale()
                .with_key_points(vec![20.0, 50.0, 100.0, 200.0, 500.0, 1000.0]),
        )?;
    chart
        .configure_mesh()
        .x_desc("spacing d (sphere radii)")
        .y_desc("period (time units)")
        .x_label_formatter(&|d| format!("{d:.0}"))
        .y_label_formatter(&|t| format!("{t:.0}"))
        .draw()?;
    for (k, (name, points)) in [("vertical square", square), ("cube", cube)]
        .into_iter()
        .enumerate()
    {
        if points.len() < 2 {
            continue;
        }
        let (b, a) = power_fit(points);
        let colour = Palette99::pick(k).to_rgba();
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 4, colour.filled())))?
            .label(format!("{name}: period ≈ {a:.2} d^{b:.2}"))
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, colour.filled()));
        chart.draw_series(LineSeries::new(
            (0..=20).map(|i| {
                let d = 2.8 + i as f64 * 0.2;
                (d, a * d.powf(b))
            }),
            colour.stroke_width(1),
        ))?;
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    root.present()?;
    Ok(())
}

/// Paths of the spheres in the x–z plane, one colour each, the start marked.
pub fn plot_paths(
    frames: &[Positions],
    caption: &str,
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let (mut x_lo, mut x_hi, mut z_lo, mut z_hi) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (_, p) in frames.iter().flatten() {
        (x_lo, x_hi) = (x_lo.min(p[0]), x_hi.max(p[0]));
        (z_lo, z_hi) = (z_lo.min(p[2]), z_hi.max(p[2]));
    }
    // Equal scales on both axes, as the thesis draws them.
    let (width, height) = ((x_hi - x_lo).max(1.0) + 4.0, (z_hi - z_lo).max(1.0) + 4.0);
    let side = width.max(height);
    let (xc, zc) = ((x_lo + x_hi) / 2.0, (z_lo + z_hi) / 2.0);
    let pixels = if height > 3.0 * width {
        (420, 820)
    } else {
        (760, 760)
    };
    let (x_half, z_half) = if height > 3.0 * width {
        (side * 0.25, side / 2.0)
    } else {
        (side / 2.0, side / 2.0)
    };
    let root = SVGBackend::new(path, pixels).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 18))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(xc - x_half..xc + x_half, zc - z_half..zc + z_half)?;
    chart
        .configure_mesh()
        .x_desc("x (sphere radii)")
        .y_desc("z (sphere radii)")
        .draw()?;
    let spheres = frames.first().map_or(0, Vec::len);
    for i in 0..spheres {
        let colour = Palette99::pick(i).to_rgba();
        let points: Vec<(f64, f64)> = frames.iter().map(|f| (f[i].1[0], f[i].1[2])).collect();
        chart
            .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))?
            .label(format!("sphere {i}"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2)));
        chart.draw_series(points.first().map(|&p| Circle::new(p, 5, colour.filled())))?;
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    root.present()?;
    Ok(())
}

/// The spheres at the given times, seen along y in the centroid frame, one
/// panel each, numbered so that the exchange of the pairs can be followed.
pub fn plot_snapshots(
    frames: &[Positions],
    times: &[f64],
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::new(path, (300 * times.len() as u32, 340)).into_drawing_area();
    root.fill(&WHITE)?;
    let reach = frames
        .iter()
        .flatten()
        .map(|(_, p)| p[0].abs().max(p[2].abs()))
        .fold(0.0, f64::max)
        + 1.5;
    for (panel, &t) in root.split_evenly((1, times.len())).iter().zip(times) {
        let Some(frame) = frames.iter().find(|f| (f[0].0 - t).abs() < 1e-9) else {
            return Err(format!("no frame at t = {t}").into());
        };
        let mut chart = ChartBuilder::on(panel)
            .caption(format!("t = {t}"), ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(40)
            .build_cartesian_2d(-reach..reach, -reach..reach)?;
        chart
            .configure_mesh()
            .x_desc("x (sphere radii)")
            .y_desc("z (sphere radii)")
            .draw()?;
        for (i, (_, p)) in frame.iter().enumerate() {
            let outline = circle((p[0], p[2]), 1.0);
            let colour = Palette99::pick(i).to_rgba();
            chart.draw_series(std::iter::once(Polygon::new(
                outline,
                colour.mix(0.5).filled(),
            )))?;
            chart.draw_series(std::iter::once(Text::new(
                i.to_string(),
                (p[0] - 0.25, p[2] + 0.4),
                ("sans-serif", 14),
            )))?;
        }
    }
    root.present()?;
    Ok(())
}

/// Mean fall speed against number density, log density axis (fig. 42).
pub fn plot_speeds(
    points: &[(f64, f64, f64)],
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::new(path, (760, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let top = points.iter().map(|p| p.2.max(p.1)).fold(1.0, f64::max) * 1.15;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "32-sphere lattice: mean fall speed at t = 0 and t = 5 (thesis fig. 42)",
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(
            (0.1..20.0)
                .log_scale()
                .with_key_points(vec![0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0]),
            0.0..top,
        )?;
    chart
        .configure_mesh()
        .x_desc("number density (spacing-5 lattice = 1)")
        .y_desc("mean fall speed (single sphere's = 1)")
        .x_label_formatter(&|d| format!("{d}"))
        .draw()?;
    for (k, (label, at)) in [("t = 0", 1usize), ("t = 5", 2)].into_iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        let series: Vec<(f64, f64)> = points
            .iter()
            .map(|p| (p.0, if at == 1 { p.1 } else { p.2 }))
            .collect();
        chart
            .draw_series(LineSeries::new(series.clone(), colour.stroke_width(2)))?
            .label(label)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2)));
        chart.draw_series(
            series
                .into_iter()
                .map(|p| Circle::new(p, 4, colour.filled())),
        )?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// A planar cloud's height profile, with its fit.
/// Spheres per height bin against height above the front, with the fits.
pub fn plot_profiles(curves: &[Profile], path: &Path) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::new(path, (760, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let z_top = curves
        .iter()
        .flat_map(|c| c.1.iter().map(|p| p.0))
        .fold(1.0, f64::max);
    let n_top = curves
        .iter()
        .flat_map(|c| c.1.iter().map(|p| p.1))
        .fold(1.0, f64::max)
        * 1.15;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Planar clouds: spheres per height bin, with A z^b e^(-z/c) (figs. 27-30)",
            ("sans-serif", 18),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..z_top * 1.05, 0.0..n_top)?;
    chart
        .configure_mesh()
        .x_desc("height above the lowest sphere (radii)")
        .y_desc("spheres per bin (a twelfth of the cloud's height)")
        .draw()?;
    for (k, (label, profile, fit)) in curves.iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        chart
            .draw_series(
                profile
                    .iter()
                    .filter(|p| p.1 > 0.0)
                    .map(|&p| Circle::new(p, 4, colour.filled())),
            )?
            .label(label.clone())
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, colour.filled()));
        if let Some((a, b, c)) = *fit {
            chart.draw_series(LineSeries::new(
                (1..=200).map(|i| {
                    let z = i as f64 * z_top * 1.05 / 200.0;
                    (z, a * z.powf(b) * (-z / c).exp())
                }),
                colour.stroke_width(1),
            ))?;
        }
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    root.present()?;
    Ok(())
}

/// The spheres seen from above, each with an arrow for the velocity of its
/// top surface relative to its centre, `a (Ω × ẑ)` (scaled to be visible).
pub fn plot_top_view(
    scene: &Scene,
    velocities: &[f64],
    caption: &str,
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let p = &scene.particles;
    let n = p.len();
    let reach = (0..n)
        .map(|k| p.x[k].abs().max(p.y[k].abs()) + p.radius[k])
        .fold(0.0, f64::max)
        + 1.0;
    let root = SVGBackend::new(path, (640, 640)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 16))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(-reach..reach, -reach..reach)?;
    chart
        .configure_mesh()
        .x_desc("x (sphere radii)")
        .y_desc("y (sphere radii)")
        .draw()?;
    let spin: Vec<[f64; 2]> = (0..n)
        .map(|k| {
            let w = &velocities[3 * n + 3 * k..3 * n + 3 * k + 3];
            [w[1] * p.radius[k], -w[0] * p.radius[k]]
        })
        .collect();
    let longest = spin.iter().map(|s| s[0].hypot(s[1])).fold(1e-300, f64::max);
    let red = RGBColor(200, 60, 40);
    for (k, top) in spin.iter().enumerate() {
        let outline = circle((p.x[k], p.y[k]), p.radius[k]);
        chart.draw_series(std::iter::once(Polygon::new(
            outline,
            red.mix(0.35).filled(),
        )))?;
        let scale = 0.9 * p.radius[k] / longest;
        let (dx, dy) = (top[0] * scale, top[1] * scale);
        let (x0, y0) = (p.x[k] - dx / 2.0, p.y[k] - dy / 2.0);
        let tip = (x0 + dx, y0 + dy);
        let blue = RGBColor(30, 80, 180).stroke_width(3);
        chart.draw_series(std::iter::once(PathElement::new([(x0, y0), tip], blue)))?;
        for stroke in arrow_head(tip, (dx, dy), 0.35) {
            chart.draw_series(std::iter::once(PathElement::new(stroke, blue)))?;
        }
    }
    root.present()?;
    Ok(())
}

/// The legend, in the one style of this command's plots.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}
