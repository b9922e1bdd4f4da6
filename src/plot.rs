//! Plots shared by the commands: the embedded font, and line plots written
//! both as SVG and as PNG (plotters, DejaVu Sans from the `dejavu` crate, so
//! no system font is needed).

use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use sediment::error::Error;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// Registers DejaVu Sans as plotters' "sans-serif"; every plot calls it
/// first (plotters' ab_glyph text backend knows no font by itself).
pub fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            // The embedded font is a valid TrueType file; failure here is a
            // build defect, and text would then be missing from every plot.
            let font = match style {
                FontStyle::Bold => dejavu::sans::bold(),
                _ => dejavu::sans::regular(),
            };
            if register_font("sans-serif", style, font).is_err() {
                say!("warning: the embedded DejaVu Sans font did not load; plots lack text");
            }
        }
    });
}

/// A failed drawing of the plot at `path`, as the commands report it: an
/// error writing that file.
pub fn plot_error(path: &Path) -> impl FnOnce(Box<dyn std::error::Error>) -> Error + '_ {
    move |e| Error::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(format!("drawing the plot failed: {e}")),
    }
}

/// A circle of `radius` about `centre` as a closed polyline of 48 sides.
pub fn circle(centre: (f64, f64), radius: f64) -> Vec<(f64, f64)> {
    (0..=48)
        .map(|k| {
            let t = k as f64 / 48.0 * std::f64::consts::TAU;
            (centre.0 + radius * t.cos(), centre.1 + radius * t.sin())
        })
        .collect()
}

/// The two strokes of an arrow head at `tip` for an arrow of direction and
/// length `along`, each `back` times the arrow's length, 20° off its line.
pub fn arrow_head(tip: (f64, f64), along: (f64, f64), back: f64) -> [[(f64, f64); 2]; 2] {
    let (hx, hy) = (-back * along.0, -back * along.1);
    [(0.94, 0.34), (0.94, -0.34)]
        .map(|(c, s)| [tip, (tip.0 + c * hx - s * hy, tip.1 + s * hx + c * hy)])
}

/// One curve of a [`LinePlot`].
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Dashed, for extrapolations and reference curves.
    pub dashed: bool,
}

impl Series {
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            points,
            dashed: false,
        }
    }

    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }
}

/// A line plot: markers at the measured points, optional log axes.
pub struct LinePlot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub log_x: bool,
    pub log_y: bool,
    pub series: Vec<Series>,
    /// Where the legend goes: the corner the curves leave empty.
    pub legend: SeriesLabelPosition,
}

impl LinePlot {
    /// Writes `stem`.svg and `stem`.png; returns the two paths.
    pub fn save(&self, stem: &Path) -> Result<[PathBuf; 2], Error> {
        register_fonts();
        let svg = stem.with_extension("svg");
        let png = stem.with_extension("png");
        let size = (860, 560);
        self.draw(SVGBackend::new(&svg, size).into_drawing_area())
            .map_err(plot_error(&svg))?;
        self.draw(BitMapBackend::new(&png, size).into_drawing_area())
            .map_err(plot_error(&png))?;
        Ok([svg, png])
    }

    /// Writes `plots` side by side, `columns` to a row, as one figure
    /// `stem`.svg and `stem`.png; returns the two paths.
    pub fn save_grid(
        plots: &[LinePlot],
        columns: usize,
        stem: &Path,
    ) -> Result<[PathBuf; 2], Error> {
        register_fonts();
        let grid = (plots.len().div_ceil(columns), columns);
        let size = (620 * grid.1 as u32, 430 * grid.0 as u32);
        let svg = stem.with_extension("svg");
        let png = stem.with_extension("png");
        Self::draw_grid(plots, grid, SVGBackend::new(&svg, size).into_drawing_area())
            .map_err(plot_error(&svg))?;
        Self::draw_grid(
            plots,
            grid,
            BitMapBackend::new(&png, size).into_drawing_area(),
        )
        .map_err(plot_error(&png))?;
        Ok([svg, png])
    }

    fn draw_grid<DB: DrawingBackend>(
        plots: &[LinePlot],
        grid: (usize, usize),
        root: DrawingArea<DB, Shift>,
    ) -> Result<(), Box<dyn std::error::Error>>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        for (plot, area) in plots.iter().zip(root.split_evenly(grid)) {
            plot.draw_into(&area)?;
        }
        root.present()?;
        Ok(())
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, Shift>,
    ) -> Result<(), Box<dyn std::error::Error>>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        self.draw_into(&root)?;
        root.present()?;
        Ok(())
    }

    /// Draws the plot into `root` (already filled).
    fn draw_into<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), Box<dyn std::error::Error>>
    where
        DB::ErrorType: 'static,
    {
        let points = || self.series.iter().flat_map(|s| s.points.iter().copied());
        let finite = |v: f64, log: bool| v.is_finite() && (!log || v > 0.0);
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for (x, y) in points().filter(|&(x, y)| finite(x, self.log_x) && finite(y, self.log_y)) {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
        if x0 > x1 {
            return Err("a plot with no finite points".into());
        }
        let pad = |lo: f64, hi: f64, log: bool| {
            if log {
                (lo / 1.6, hi * 1.6)
            } else {
                let d = (hi - lo).max(hi.abs() * 1e-3).max(1e-12);
                (lo - 0.06 * d, hi + 0.06 * d)
            }
        };
        let ((x0, x1), (y0, y1)) = (pad(x0, x1, self.log_x), pad(y0, y1, self.log_y));
        let log = |lo: f64, hi: f64| (lo..hi).log_scale().with_key_points(one_two_five(lo, hi));
        match (self.log_x, self.log_y) {
            (true, true) => self.chart(root, log(x0, x1), log(y0, y1)),
            (true, false) => self.chart(root, log(x0, x1), y0..y1),
            (false, true) => self.chart(root, x0..x1, log(y0, y1)),
            (false, false) => self.chart(root, x0..x1, y0..y1),
        }
    }

    fn chart<DB, X, Y>(
        &self,
        root: &DrawingArea<DB, Shift>,
        x: X,
        y: Y,
    ) -> Result<(), Box<dyn std::error::Error>>
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static,
        X: AsRangedCoord<Value = f64>,
        Y: AsRangedCoord<Value = f64>,
        X::CoordDescType: ValueFormatter<f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(75)
            .build_cartesian_2d(x, y)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .x_label_formatter(&|v| number(*v))
            .y_label_formatter(&|v| number(*v))
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        for (k, series) in self.series.iter().enumerate() {
            let colour = Palette99::pick(k).to_rgba();
            let style = colour.stroke_width(2);
            let points = series.points.clone();
            let legend = move |(x, y): (i32, i32)| PathElement::new([(x, y), (x + 22, y)], style);
            if series.dashed {
                chart
                    .draw_series(DashedLineSeries::new(points, 8, 5, style))?
                    .label(series.label.clone())
                    .legend(legend);
            } else {
                chart
                    .draw_series(LineSeries::new(points.clone(), style))?
                    .label(series.label.clone())
                    .legend(legend);
                chart.draw_series(
                    points
                        .into_iter()
                        .map(|p| Circle::new(p, 4, colour.filled())),
                )?;
            }
        }
        chart
            .configure_series_labels()
            .position(self.legend.clone())
            .label_font(("sans-serif", 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        Ok(())
    }
}

/// Labels of a log axis: 1, 2, 5 per decade when the range spans under
/// three decades, powers of ten otherwise.
fn one_two_five(lo: f64, hi: f64) -> Vec<f64> {
    let (first, last) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let steps: &[f64] = if last - first <= 3 {
        &[1.0, 2.0, 5.0]
    } else {
        &[1.0]
    };
    let every = ((last - first) / 8).max(1);
    (first..=last)
        .filter(|e| (e - first) % every == 0)
        .flat_map(|e| steps.iter().map(move |m| m * 10f64.powi(e)))
        .filter(|v| (lo..=hi).contains(v))
        .collect()
}

/// Axis numbers: plain in [0.01, 10⁴), powers of ten outside.
fn number(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if !(0.01..1e4).contains(&a) {
        format!("{v:.0e}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}
