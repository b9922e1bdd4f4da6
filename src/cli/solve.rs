//! `sediment solve SCENE`: one instant (docs/SCENES.md).

use super::{FAR_FIELDS, METHODS, choice, with_threads};
use clap::Args;
use sediment::error::Error;
use sediment::output::{csv, summary::SolveSummary};
use sediment::problem::{self, Problem, SolveOptions};
use sediment::ranks;
use sediment::runner::in_unit_interval;
use sediment::scene::{FarField, Method, Scene};
use sediment::validation::cloud;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct SolveArgs {
    /// Scene file (TOML, docs/SCENES.md).
    scene: PathBuf,
    /// mobility: velocities from forces; resistance: forces from velocities.
    #[arg(long, value_parser = choice::<Problem>(&["mobility", "resistance"]), default_value = "mobility")]
    problem: Problem,
    /// Overrides [solver] method.
    #[arg(long, value_parser = choice::<Method>(METHODS))]
    method: Option<Method>,
    /// Overrides [solver] far_field.
    #[arg(long, value_parser = choice::<FarField>(FAR_FIELDS))]
    far_field: Option<FarField>,
    /// Overrides [solver] accuracy (relative error of the far-field tree).
    #[arg(long)]
    accuracy: Option<f64>,
    /// Overrides [solver] tolerance (GMRES relative residual).
    #[arg(long)]
    tolerance: Option<f64>,
    /// Model rotation (6N unknowns), overriding [physics] rotation.
    #[arg(long, conflicts_with = "no_rotation")]
    rotation: bool,
    /// Do not model rotation (3N unknowns), overriding [physics] rotation.
    #[arg(long)]
    no_rotation: bool,
    /// Overrides [solver] max_iterations (GMRES iteration cap).
    #[arg(long)]
    max_iterations: Option<usize>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// The mobility problem with these loads (CSV `id,fx,fy,fz` or
    /// `id,fx,fy,fz,tx,ty,tz`, forces and torques on the fluid) in place of
    /// weights and contacts; torques turn rotation on.
    #[arg(long, conflicts_with = "problem")]
    loads: Option<PathBuf>,
    /// Write the CSV here instead of to stdout.
    #[arg(long)]
    output: Option<PathBuf>,
    /// Write a JSON summary here.
    #[arg(long)]
    summary: Option<PathBuf>,
}

pub fn run(args: SolveArgs) -> Result<(), Error> {
    refuse_clobbering(&args)?;
    let scene = Scene::load(&args.scene)?;
    let mut options = SolveOptions::from_scene(&scene);
    options.problem = args.problem;
    let settings = &mut options.solver;
    if let Some(m) = args.method {
        settings.method = m;
    }
    if let Some(f) = args.far_field {
        settings.far_field = f;
    }
    if let Some(a) = args.accuracy {
        settings.accuracy = in_unit_interval("--accuracy", a)?;
    }
    if let Some(t) = args.tolerance {
        settings.gmres.tolerance = in_unit_interval("--tolerance", t)?;
    }
    if let Some(m) = args.max_iterations {
        settings.gmres.max_iterations = m;
    }
    options.rotation = (options.rotation || args.rotation) && !args.no_rotation;
    if let Some(path) = &args.loads {
        let loads = sediment::forces::read_loads(path, scene.len())?;
        if loads.torques.is_some() {
            if args.no_rotation {
                return Err(Error::invalid(
                    "--no-rotation",
                    "absent when the loads have torques",
                    path.display(),
                ));
            }
            options.rotation = true;
        }
        options.loads = Some(loads);
    }
    if ranks::is_root()
        && options.problem == Problem::Resistance
        && !options.rotation
        && scene.angular_velocity.iter().flatten().any(|&w| w != 0.0)
    {
        say!(
            "warning: the scene's angular velocities are ignored without rotation (use --rotation)"
        );
    }

    let (solution, threads) = with_threads(args.threads, || {
        ranks::distributed(|| problem::solve(&scene, &options))
    })?;
    let solution = solution?;
    // Under `mpirun`, every rank holds the solution; rank 0 alone reports it.
    if !ranks::is_root() {
        return Ok(());
    }
    // The cloud's Reynolds number, from the velocities of its own weights.
    let cloud_reynolds =
        (options.problem == Problem::Mobility && options.loads.is_none()).then(|| {
            cloud::cloud_reynolds(
                &scene.particles,
                &solution.velocities[..3 * scene.len()],
                scene.fluid.reynolds,
            )
        });
    if let Some(text) = cloud_reynolds.and_then(cloud::cloud_reynolds_warning) {
        say!("warning: {text}");
    }
    if let Some(f) = &solution.stats.force_accuracy {
        say!(
            "forces to {:e}: estimated error {:.1e} (GMRES tolerance {:.1e} and tree accuracy \
             {:.1e}, chosen for a residual amplified {:.0} times and a tree error {:.1} times; \
             condition estimate {:.0}; {} stage{})",
            f.asked,
            f.error_estimate,
            f.tolerance,
            f.operator_accuracy,
            f.amplification,
            f.operator_amplification,
            f.condition_estimate,
            f.stages,
            if f.stages == 1 { "" } else { "s" }
        );
        if f.error_estimate > f.asked {
            say!(
                "warning: the estimated error of the forces exceeds the asked accuracy {:e} \
                 (the tree could not be made accurate enough): use --far-field exact",
                f.asked
            );
        }
    }

    if let Some(path) = &args.summary {
        let mut summary = SolveSummary::new(&scene, &options, &solution, threads);
        summary.cloud_reynolds = cloud_reynolds;
        let mut json = serde_json::to_vec_pretty(&summary).expect("a summary always serialises");
        json.push(b'\n');
        write_file(path, &json)?;
    }
    let mut table = Vec::new();
    csv::write_solution(&mut table, &scene, &solution).expect("writing to memory cannot fail");
    match &args.output {
        Some(path) => write_file(path, &table)?,
        None => std::io::stdout()
            .write_all(&table)
            .map_err(Error::io(Path::new("<stdout>")))?,
    }
    Ok(())
}

/// Refuses an `--output` that is the `--summary` or the scene itself: one
/// would silently overwrite the other.
fn refuse_clobbering(args: &SolveArgs) -> Result<(), Error> {
    let named = [
        ("--output", args.output.as_deref()),
        ("--summary", args.summary.as_deref()),
        ("the scene", Some(args.scene.as_path())),
    ];
    for (i, (a, pa)) in named.iter().enumerate() {
        for (b, pb) in &named[i + 1..] {
            if let (Some(pa), Some(pb)) = (pa, pb)
                && same_file(pa, pb)
            {
                return Err(Error::invalid(
                    *a,
                    format!("another file than {b}"),
                    pa.display(),
                ));
            }
        }
    }
    Ok(())
}

/// Whether two paths name one file: compared after resolving their
/// directories (the files themselves need not exist yet).
fn same_file(a: &Path, b: &Path) -> bool {
    let resolve = |p: &Path| {
        let dir = p
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        dir.canonicalize()
            .ok()
            .map(|d| d.join(p.file_name().unwrap_or_default()))
    };
    a == b || matches!((resolve(a), resolve(b)), (Some(x), Some(y)) if x == y)
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    std::fs::write(path, bytes).map_err(Error::io(path))
}
