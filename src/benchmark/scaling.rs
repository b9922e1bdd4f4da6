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
    pub products: u64,
    pub far_field: String,
    pub theta: Option<f64>,
    pub peak_mib: f64,
}

impl RunPoint {
    pub fn seconds_per_time_unit(&self) -> f64 {
        self.wall_seconds / self.span
    }
}

/// The scene text of a cloud of `n` (overdamped: St ≈ 10⁻⁴, `auto`).
fn scene_text(n: usize, span: f64) -> String {
    let radius = (n as f64 / RUN_FRACTION).cbrt() + 1.0;
    format!(
        "name = \"bench cloud of {n}\"\n\
         [fluid]\ndensity_ratio = 1.2\nreynolds = 0.0038\n\
         [run]\nt_end = {span:?}\noutput_interval = {span:?}\n\
         [[cloud]]\ncount = {n}\ncloud_radius = {radius:?}\nmin_gap = 0.1\nseed = 1\n"
    )
}

/// Runs `sediment run` on a cloud of `n` for `span` time units in `work`.
pub fn run_cloud(n: usize, span: f64, threads: usize, work: &Path) -> Result<RunPoint, Error> {
    let scene = work.join(format!("cloud_{n}.toml"));
    std::fs::write(&scene, scene_text(n, span)).map_err(Error::io(&scene))?;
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
    Ok(RunPoint {
        n,
        span,
        wall_seconds: number("wall_seconds"),
        steps: summary["steps_accepted"].as_u64().unwrap_or(0),
        products: summary["mobility_products"].as_u64().unwrap_or(0),
        far_field: summary["far_field"].as_str().unwrap_or("?").to_string(),
        theta: summary["theta"].as_f64(),
        peak_mib: number("peak_memory_mib"),
    })
}
