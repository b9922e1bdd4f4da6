//! `sediment plot DIR`: what the cloud of a run did, from
//! `DIR/diagnostics.csv`, against the distance fallen in initial cloud radii
//! R₀: the centroid's speed, the cloud's size, its aspect ratio and the
//! spheres that have left it (docs/SCENES.md), as `DIR/diagnostics.svg` and
//! `DIR/diagnostics.png`.

use crate::plot::{LinePlot, Series};
use clap::Args;
use plotters::prelude::SeriesLabelPosition;
use sediment::error::Error;
use sediment::scene::SceneError;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct PlotArgs {
    /// A run's output directory (`sediment run --out DIR`).
    dir: PathBuf,
}

/// The columns the plot reads, by name.
const COLUMNS: [&str; 11] = [
    "vx",
    "vy",
    "vz",
    "rg",
    "cloud_radius",
    "aspect_ratio",
    "members",
    "left",
    "fallen",
    "core",
    "clusters",
];

pub fn run(args: PlotArgs) -> Result<(), Error> {
    let [svg, png] = plot_run(&args.dir)?;
    say!("wrote {} and {}", svg.display(), png.display());
    Ok(())
}

/// Draws the diagnostics of the run in `dir`; returns the two files.
pub fn plot_run(dir: &Path) -> Result<[PathBuf; 2], Error> {
    let path = dir.join("diagnostics.csv");
    let rows = read_columns(&path)?;
    let column = |name: &str| -> Vec<f64> {
        let k = COLUMNS
            .iter()
            .position(|c| *c == name)
            .expect("a listed column");
        rows.iter().map(|r| r[k]).collect()
    };
    let fallen = column("fallen");
    let r0 = column("cloud_radius").first().copied().unwrap_or(0.0);
    let against =
        |values: Vec<f64>| -> Vec<(f64, f64)> { fallen.iter().copied().zip(values).collect() };
    let (vx, vy, vz) = (column("vx"), column("vy"), column("vz"));
    let speed: Vec<f64> = (0..rows.len())
        .map(|k| (vx[k] * vx[k] + vy[k] * vy[k] + vz[k] * vz[k]).sqrt())
        .collect();
    let scaled = |values: Vec<f64>| -> Vec<f64> {
        values
            .into_iter()
            .map(|v| if r0 > 0.0 { v / r0 } else { v })
            .collect()
    };
    let x_label = "distance fallen (R₀)".to_owned();
    let panel = |title: &str, y_label: &str, series: Vec<Series>| LinePlot {
        title: title.to_owned(),
        x_label: x_label.clone(),
        y_label: y_label.to_owned(),
        log_x: false,
        log_y: false,
        series,
        legend: SeriesLabelPosition::UpperRight,
    };
    let members = column("members");
    let left = column("left");
    let total = members.first().copied().unwrap_or(0.0) + left.first().copied().unwrap_or(0.0);
    let plots = [
        panel(
            "centroid speed",
            "|U_c| (U0)",
            vec![Series::new("cloud's spheres", against(speed))],
        ),
        panel(
            "size",
            "R₀",
            vec![
                Series::new("cloud radius R_c", against(scaled(column("cloud_radius")))),
                Series::new("radius of gyration", against(scaled(column("rg")))),
            ],
        ),
        panel(
            "shape",
            "(dimensionless)",
            vec![
                Series::new(
                    "aspect ratio (horizontal / vertical)",
                    against(column("aspect_ratio")),
                ),
                Series::new("core (ball 1, torus 0)", against(column("core"))),
                Series::new("clusters", against(column("clusters"))),
            ],
        ),
        panel(
            &format!("spheres that left the cloud (of {total:.0})"),
            "spheres",
            vec![Series::new("left (beyond 2 R_c)", against(left))],
        ),
    ];
    LinePlot::save_grid(&plots, 2, &dir.join("diagnostics"))
}

/// The [`COLUMNS`] of every row of `path`, checked: a missing column, a
/// short row or a field that is not a number is an error naming the file,
/// the line and the column.
fn read_columns(path: &Path) -> Result<Vec<[f64; COLUMNS.len()]>, Error> {
    let error = |line: Option<usize>, key: &str, message: String| {
        Error::Scene(SceneError {
            path: path.to_path_buf(),
            position: line.map(|l| (l, 1)),
            key: Some(key.to_owned()),
            message,
        })
    };
    let text = std::fs::read_to_string(path).map_err(Error::io(path))?;
    let mut lines = text.lines().enumerate().map(|(k, l)| (k + 1, l));
    let header: Vec<&str> = lines
        .next()
        .map(|(_, h)| h.trim().split(',').collect())
        .unwrap_or_default();
    let index = COLUMNS
        .iter()
        .map(|name| {
            header
                .iter()
                .position(|h| h == name)
                .ok_or_else(|| error(Some(1), name, format!("the header has no column `{name}`")))
        })
        .collect::<Result<Vec<usize>, Error>>()?;
    let mut rows = Vec::new();
    for (line, text) in lines.filter(|(_, l)| !l.trim().is_empty()) {
        let fields: Vec<&str> = text.split(',').collect();
        let mut row = [0.0; COLUMNS.len()];
        for (slot, (&k, name)) in index.iter().zip(COLUMNS).enumerate() {
            let field = fields
                .get(k)
                .ok_or_else(|| error(Some(line), name, format!("the row has no field `{name}`")))?;
            row[slot] = field
                .trim()
                .parse()
                .map_err(|_| error(Some(line), name, format!("`{field}` is not a number")))?;
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(error(None, "rows", "the file has no frames yet".into()));
    }
    Ok(rows)
}
