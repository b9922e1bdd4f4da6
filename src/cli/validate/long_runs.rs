//! `sediment validate --long-runs --out DIR`: ensembles of settling clouds
//! followed for a fall of many initial cloud radii R₀ (docs/VALIDATION.md,
//! "Long runs"): the spheres lost into the tail against the distance
//! fallen, the shape sequence (torus, breakup) and the distances at which it
//! happens, per number of spheres and volume fraction, over several seeds.
//! Each run is a `sediment run` directory under DIR/runs, stopped once the
//! cloud has fallen far enough; a finished run is kept, so an interrupted
//! ensemble continues where it stopped.

use sediment::error::Error;
use sediment::output::diagnostics::Origin;
use sediment::runner::{Observer, RunRequest, run};
use sediment::scene::Scene;
use sediment::validation::cloud_start::start_theory;
use sediment::validation::power_fit;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What to run: sizes, volume fractions, seeds per case, the fall in R₀ and
/// the step tolerance.
#[derive(Clone, Debug)]
pub struct Ensembles {
    pub sizes: Vec<usize>,
    pub fractions: Vec<f64>,
    pub seeds: u64,
    pub radii: f64,
    pub tolerance: f64,
    /// Run nothing: tabulate the runs that have finished.
    pub tabulate_only: bool,
}

/// One finished run, read back from its diagnostics.
#[derive(Clone, Debug)]
struct LongRun {
    n: usize,
    fraction: f64,
    seed: u64,
    /// Frames: fallen (R₀), left, aspect ratio, core, clusters.
    rows: Vec<[f64; 5]>,
    steps: u64,
    wall_seconds: f64,
}

/// Below this core share the cloud counts as a torus (a ball has 1).
const TORUS_CORE: f64 = 0.5;

/// The leak rate is fitted from this fall on (the first R₀ or so are the
/// cloud forming its circulation, with no tail yet).
const LEAK_FROM: f64 = 5.0;

impl LongRun {
    fn fallen(&self) -> f64 {
        self.rows.last().map_or(0.0, |r| r[0])
    }

    /// Spheres lost when the cloud had fallen `at` R₀ (linear between
    /// frames), or `None` beyond the run.
    fn left_at(&self, at: f64) -> Option<f64> {
        self.rows.windows(2).find_map(|w| {
            let (a, b) = (w[0], w[1]);
            (a[0] <= at && at <= b[0] && b[0] > a[0])
                .then(|| a[1] + (b[1] - a[1]) * (at - a[0]) / (b[0] - a[0]))
        })
    }

    /// The first fall at which `pred` holds of a frame.
    fn first(&self, pred: impl Fn(&[f64; 5]) -> bool) -> Option<f64> {
        self.rows.iter().find(|r| pred(r)).map(|r| r[0])
    }

    fn breakup(&self) -> Option<f64> {
        self.first(|r| r[4] >= 2.0)
    }

    fn torus(&self) -> Option<f64> {
        self.first(|r| r[3] < TORUS_CORE && r[0] > 1.0)
    }

    /// Spheres lost per R₀ fallen: the least-squares slope of `left`
    /// against the fall, from [`LEAK_FROM`] to the breakup (or the end).
    fn leak_rate(&self) -> Option<f64> {
        let end = self.breakup().unwrap_or(f64::INFINITY);
        let points: Vec<(f64, f64)> = self
            .rows
            .iter()
            .filter(|r| r[0] >= LEAK_FROM && r[0] <= end)
            .map(|r| (r[0], r[1]))
            .collect();
        if points.len() < 3 {
            return None;
        }
        let n = points.len() as f64;
        let (mx, my) = (
            points.iter().map(|p| p.0).sum::<f64>() / n,
            points.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
        let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
        Some(sxy / sxx)
    }
}

/// Falls up to this many R₀ share one scene (its end time), so that a run
/// stopped at a shorter fall continues to a longer one.
const SCENE_RADII: f64 = 250.0;

/// The scene of one run: unit spheres at the thesis's magma settings in a
/// ball of radius (N/φ)^⅓ + 1, gaps ≥ 0.1, one frame per R₀ of the speed at
/// the start, and an end well past `radii` R₀ (4 × the time to fall
/// max(`radii`, [`SCENE_RADII`]) at the starting speed; the run stops at
/// `radii`).
fn scene_text(n: usize, fraction: f64, seed: u64, radii: f64, tolerance: f64) -> String {
    let ball = (n as f64 / fraction).cbrt() + 1.0;
    let speed = start_theory(n, 1.0, ball, 2.1).speed;
    let per_radius = ball / speed;
    format!(
        "name = \"long run: {n} spheres at volume fraction {fraction}, seed {seed}\"\n\
         [fluid]\ndensity_ratio = 1.2\nreynolds = 0.0038\n\
         [physics]\ninertia = \"overdamped\"\n\
         [run]\nt_end = {:?}\noutput_interval = {per_radius:?}\ntolerance = {tolerance:e}\n\
         [[cloud]]\ncount = {n}\ncloud_radius = {ball:?}\nmin_gap = 0.1\nseed = {seed}\n",
        4.0 * radii.max(SCENE_RADII) * per_radius
    )
}

/// Stops a run once its cloud has fallen `radii` R₀.
struct UntilFallen {
    origin: Origin,
    radii: f64,
    done: bool,
}

impl Observer for UntilFallen {
    fn frame(&mut self, _t: f64, progress: &sediment::dynamics::simulation::Progress) {
        let x = progress.state.positions();
        let shape = sediment::validation::cloud::CloudShape::of(x, &vec![0.0; x.len()]);
        self.done = self.origin.fallen(shape.centroid[2]) >= self.radii;
    }

    fn stop_requested(&self) -> bool {
        self.done
    }
}

/// Runs (or continues) one case's run in `dir` and reads it back.
fn one_run(
    e: &Ensembles,
    (n, fraction, seed): (usize, f64, u64),
    dir: &Path,
    threads: Option<usize>,
) -> Result<LongRun, Error> {
    std::fs::create_dir_all(dir).map_err(Error::io(dir))?;
    let scene_path = dir.join("scene.toml");
    let out = dir.join("run");
    let read = || read_run(&out, (n, fraction, seed));
    if let Ok(done) = read()
        && done.fallen() >= e.radii
    {
        return Ok(done);
    }
    let text = scene_text(n, fraction, seed, e.radii, e.tolerance);
    std::fs::write(&scene_path, &text).map_err(Error::io(&scene_path))?;
    let scene = Scene::load(&scene_path)?;
    let resume = out.join("checkpoint.json").exists();
    let request = RunRequest {
        scene: scene_path,
        out: out.clone(),
        threads,
        resume,
        force: !resume,
        ..RunRequest::default()
    };
    let mut observer = UntilFallen {
        origin: Origin::of(&scene.particles.positions()),
        radii: e.radii,
        done: false,
    };
    say!(
        "validate: long run N = {n}, φ = {fraction}, seed {seed} → {}",
        out.display()
    );
    match run(&request, &mut observer) {
        Ok(_) | Err(Error::Interrupted { .. }) => {}
        Err(other) => return Err(other),
    }
    read()
}

/// The run in `out`: its diagnostics and its summary's steps and wall time.
fn read_run(out: &Path, (n, fraction, seed): (usize, f64, u64)) -> Result<LongRun, Error> {
    let path = out.join("diagnostics.csv");
    let text = std::fs::read_to_string(&path).map_err(Error::io(&path))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let index = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| Error::Io {
                path: path.clone(),
                source: std::io::Error::other(format!("no column `{name}`")),
            })
    };
    let columns = [
        index("fallen")?,
        index("left")?,
        index("aspect_ratio")?,
        index("core")?,
        index("clusters")?,
    ];
    let rows = lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let fields: Vec<&str> = l.split(',').collect();
            let mut row = [0.0; 5];
            for (slot, &k) in row.iter_mut().zip(&columns) {
                *slot = fields
                    .get(k)
                    .and_then(|f| f.parse().ok())
                    .unwrap_or(f64::NAN);
            }
            row
        })
        .collect();
    let summary_path = out.join("summary.json");
    let summary: serde_json::Value = std::fs::read_to_string(&summary_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    Ok(LongRun {
        n,
        fraction,
        seed,
        rows,
        steps: summary["steps_accepted"].as_u64().unwrap_or(0),
        wall_seconds: summary["wall_seconds"].as_f64().unwrap_or(f64::NAN),
    })
}

/// Mean and standard error of the mean of `values` (NaN when empty).
fn mean_and_error(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, (var / n).sqrt())
}

fn cell(value: Option<f64>) -> String {
    value.map_or(String::new(), |v| format!("{v:.2}"))
}

/// Runs every case of `e` under `out`/runs (or, with `tabulate_only`, takes
/// those that have finished) and writes long_runs.csv (a row
/// per run), long_runs_ensembles.csv (a row per case, means ± standard
/// errors over the seeds) and the plot long_runs_left.svg.
pub fn long_runs(e: &Ensembles, out: &Path, threads: Option<usize>) -> Result<(), Error> {
    let mut runs = Vec::new();
    for &n in &e.sizes {
        for &fraction in &e.fractions {
            for seed in 1..=e.seeds {
                let dir: PathBuf = out
                    .join("runs")
                    .join(format!("n{n}_phi{fraction}_seed{seed}"));
                let case = (n, fraction, seed);
                if !e.tabulate_only {
                    runs.push(one_run(e, case, &dir, threads)?);
                } else if let Ok(done) = read_run(&dir.join("run"), case)
                    && done.fallen() >= e.radii
                {
                    runs.push(done);
                }
            }
        }
    }
    let marks = [25.0, 50.0, 100.0];
    let mut csv = String::from(
        "n,phi,seed,fallen,left_25,left_50,left_100,leak_rate,torus_at,breakup_at,steps,wall_seconds\n",
    );
    for r in &runs {
        let _ = writeln!(
            csv,
            "{},{},{},{:.2},{},{},{},{},{},{},{},{:.1}",
            r.n,
            r.fraction,
            r.seed,
            r.fallen(),
            cell(r.left_at(marks[0])),
            cell(r.left_at(marks[1])),
            cell(r.left_at(marks[2])),
            r.leak_rate().map_or(String::new(), |v| format!("{v:.3}")),
            cell(r.torus()),
            cell(r.breakup()),
            r.steps,
            r.wall_seconds,
        );
    }
    std::fs::write(out.join("long_runs.csv"), &csv)
        .map_err(Error::io(&out.join("long_runs.csv")))?;
    let mut ensembles = String::from(
        "n,phi,seeds,left_100,left_100_error,leak_rate,leak_rate_error,tori,torus_at,torus_at_error,breakups,breakup_at,breakup_at_error\n",
    );
    let mut rates: Vec<(f64, Vec<(f64, f64)>)> = Vec::new();
    for &fraction in &e.fractions {
        let mut points = Vec::new();
        for &n in &e.sizes {
            let case = runs_of(&runs, n, fraction);
            if case.is_empty() {
                continue;
            }
            let collect = |f: &dyn Fn(&LongRun) -> Option<f64>| -> Vec<f64> {
                case.iter().filter_map(|r| f(r)).collect()
            };
            let left = collect(&|r| r.left_at(100.0));
            let rate = collect(&|r| r.leak_rate());
            let torus = collect(&|r| r.torus());
            let breakup = collect(&|r| r.breakup());
            let (l, le) = mean_and_error(&left);
            let (k, ke) = mean_and_error(&rate);
            let (t, te) = mean_and_error(&torus);
            let (b, be) = mean_and_error(&breakup);
            if k.is_finite() && k > 0.0 {
                points.push((n as f64, k));
            }
            let _ = writeln!(
                ensembles,
                "{n},{fraction},{},{l:.1},{le:.1},{k:.3},{ke:.3},{},{t:.1},{te:.1},{},{b:.1},{be:.1}",
                case.len(),
                torus.len(),
                breakup.len()
            );
        }
        rates.push((fraction, points));
    }
    for (fraction, points) in &rates {
        if points.len() >= 2 {
            let (exponent, prefactor) = power_fit(points);
            let _ = writeln!(
                ensembles,
                "# φ = {fraction}: leak rate ≈ {prefactor:.3} N^{exponent:.2} spheres per R₀"
            );
        }
    }
    let path = out.join("long_runs_ensembles.csv");
    std::fs::write(&path, &ensembles).map_err(Error::io(&path))?;
    plot_left(&runs, e, &out.join("long_runs_left"))
}

/// The runs of `n` spheres at volume fraction `fraction`.
fn runs_of(runs: &[LongRun], n: usize, fraction: f64) -> Vec<&LongRun> {
    runs.iter()
        .filter(|r| r.n == n && r.fraction == fraction)
        .collect()
}

/// Spheres lost (as a share of N) against the fall, the mean over each
/// case's seeds at every whole R₀.
fn plot_left(runs: &[LongRun], e: &Ensembles, stem: &Path) -> Result<(), Error> {
    use crate::plot::{LinePlot, Series};
    let mut series = Vec::new();
    for &fraction in &e.fractions {
        for &n in &e.sizes {
            let case = runs_of(runs, n, fraction);
            if case.is_empty() {
                continue;
            }
            let points: Vec<(f64, f64)> = (0..=e.radii as usize)
                .filter_map(|at| {
                    let left: Vec<f64> = case.iter().filter_map(|r| r.left_at(at as f64)).collect();
                    (left.len() == case.len() && !left.is_empty())
                        .then(|| (at as f64, mean_and_error(&left).0 / n as f64))
                })
                .collect();
            let label = format!("N = {n}, φ = {:.0}%", 100.0 * fraction);
            let s = Series::new(label, points);
            series.push(if fraction == e.fractions[0] {
                s
            } else {
                s.dashed()
            });
        }
    }
    let plot = LinePlot {
        title: format!("spheres lost into the tail (mean of {} seeds)", e.seeds),
        x_label: "distance fallen (R₀)".to_owned(),
        y_label: "left / N".to_owned(),
        log_x: false,
        log_y: false,
        series,
        legend: plotters::prelude::SeriesLabelPosition::UpperLeft,
    };
    plot.save(stem).map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run whose cloud loses 3 spheres per R₀ from the start, turns into a
    /// torus at 40 R₀ and breaks in two at 70 R₀, a frame per R₀.
    fn synthetic() -> LongRun {
        let rows = (0..=90)
            .map(|k| {
                let fallen = f64::from(k);
                let core = if fallen < 40.0 { 1.0 } else { 0.2 };
                let clusters = if fallen < 70.0 { 1.0 } else { 2.0 };
                [fallen, 3.0 * fallen, 1.0, core, clusters]
            })
            .collect();
        LongRun {
            n: 1000,
            fraction: 0.01,
            seed: 1,
            rows,
            steps: 0,
            wall_seconds: 0.0,
        }
    }

    #[test]
    fn the_tail_torus_and_breakup_are_read_from_the_frames() {
        let r = synthetic();
        assert!((r.left_at(25.5).unwrap() - 76.5).abs() < 1e-12);
        assert_eq!(r.left_at(95.0), None);
        assert!((r.leak_rate().unwrap() - 3.0).abs() < 1e-12);
        assert_eq!(r.torus(), Some(40.0));
        assert_eq!(r.breakup(), Some(70.0));
    }

    #[test]
    fn the_standard_error_is_that_of_the_mean() {
        // Sample standard deviation of 1, 2, 3 is 1; over √3.
        let (mean, error) = mean_and_error(&[1.0, 2.0, 3.0]);
        assert!((mean - 2.0).abs() < 1e-15);
        assert!((error - 1.0 / 3f64.sqrt()).abs() < 1e-15);
    }
}
