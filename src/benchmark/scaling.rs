//! `sediment run` on settling clouds of growing size, each a child process
//! of this binary (so that its peak memory is its own), read back from its
//! summary.json.

use sediment::error::Error;
use std::path::Path;
use std::process::Command;

/// Volume fraction of the scaling clouds: that of scenarios/cloud_1000.toml
/// and cloud_10000.toml (10000 spheres in a ball of radius 54).
pub const RUN_FRACTION: f64 = 0.0635;

/// One run.
#[derive(Clone, Debug)]
pub struct RunPoint {
    pub n: usize,
    pub span: f64,
    pub wall_seconds: f64,
    pub steps: u64,
    pub rejected: u64,
    pub products: u64,
    pub gmres_iterations: u64,
    pub far_field: String,
    pub theta: Option<f64>,
    pub peak_mib: f64,
    pub integrator: String,
    pub tolerance: f64,
    pub trees_rebuilt: u64,
    pub max_contact_pairs: u64,
    pub max_overlap: f64,
    /// Distance the cloud fell, in initial cloud radii R₀ (the last row
    /// of diagnostics.csv).
    pub fallen: f64,
}

impl RunPoint {
    pub fn seconds_per_time_unit(&self) -> f64 {
        self.wall_seconds / self.span
    }
}

/// The fluid and model of a bench cloud.
#[derive(Clone, Copy, Debug)]
pub struct CloudPhysics {
    /// `[fluid] reynolds`.
    pub reynolds: f64,
    /// `[physics] inertia`.
    pub inertia: &'static str,
}

/// The thesis's magma case: St ≈ 10⁻⁴, overdamped by `auto`.
pub const MAGMA: CloudPhysics = CloudPhysics {
    reynolds: 0.0038,
    inertia: "auto",
};

/// The scene text of a cloud of `n` (density ratio 1.2) with `physics`.
pub fn scene_text(n: usize, span: f64, physics: CloudPhysics) -> String {
    let radius = (n as f64 / RUN_FRACTION).cbrt() + 1.0;
    let CloudPhysics { reynolds, inertia } = physics;
    format!(
        "name = \"bench cloud of {n}\"\n\
         [fluid]\ndensity_ratio = 1.2\nreynolds = {reynolds:?}\n\
         [physics]\ninertia = \"{inertia}\"\n\
         [run]\nt_end = {span:?}\noutput_interval = {span:?}\n\
         [[cloud]]\ncount = {n}\ncloud_radius = {radius:?}\nmin_gap = 0.1\nseed = 1\n"
    )
}

/// Runs `sediment run` on a cloud of `n` with `physics` for `span` time
/// units in `work`, with the further command-line flags `flags`
/// (`--integrator`, …).
pub fn run_cloud(
    n: usize,
    span: f64,
    physics: CloudPhysics,
    threads: usize,
    work: &Path,
    flags: &[String],
) -> Result<RunPoint, Error> {
    let scene = work.join(format!("cloud_{n}.toml"));
    std::fs::write(&scene, scene_text(n, span, physics)).map_err(Error::io(&scene))?;
    let out = work.join(format!("run_{n}"));
    let exe = std::env::current_exe().map_err(Error::io(Path::new("<current executable>")))?;
    let status = Command::new(&exe)
        .arg("run")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .arg("--force")
        .arg("--threads")
        .arg(threads.to_string())
        .args(flags)
        .status()
        .map_err(Error::io(&exe))?;
    if !status.success() {
        return Err(Error::Io {
            path: out.clone(),
            source: std::io::Error::other(format!(
                "`sediment run {}` failed ({status}); its output is in this directory",
                scene.display()
            )),
        });
    }
    let path = out.join("summary.json");
    let text = std::fs::read_to_string(&path).map_err(Error::io(&path))?;
    let summary: serde_json::Value = serde_json::from_str(&text).map_err(|e| Error::Io {
        path: path.clone(),
        source: std::io::Error::other(e),
    })?;
    let number = |key: &str| summary[key].as_f64().unwrap_or(f64::NAN);
    let count = |key: &str| summary[key].as_u64().unwrap_or(0);
    Ok(RunPoint {
        n,
        span,
        wall_seconds: number("wall_seconds"),
        steps: count("steps_accepted"),
        rejected: count("steps_rejected"),
        products: count("mobility_products"),
        gmres_iterations: count("gmres_iterations"),
        far_field: summary["far_field"].as_str().unwrap_or("?").to_string(),
        theta: summary["theta"].as_f64(),
        peak_mib: number("peak_memory_mib"),
        integrator: summary["integrator"].as_str().unwrap_or("?").to_string(),
        tolerance: number("tolerance"),
        trees_rebuilt: count("trees_rebuilt"),
        max_contact_pairs: count("max_contact_pairs"),
        max_overlap: number("max_overlap"),
        fallen: last_fallen(&out.join("diagnostics.csv"))?,
    })
}

/// The `fallen` column of the last row of a run's diagnostics.csv.
fn last_fallen(path: &Path) -> Result<f64, Error> {
    let text = std::fs::read_to_string(path).map_err(Error::io(path))?;
    let column = text
        .lines()
        .next()
        .and_then(|h| h.split(',').position(|c| c == "fallen"));
    let value = column.and_then(|k| {
        text.lines()
            .last()
            .and_then(|row| row.split(',').nth(k))
            .and_then(|v| v.parse().ok())
    });
    value.ok_or_else(|| Error::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other("no `fallen` value in the last row"),
    })
}
