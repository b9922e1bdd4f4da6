//! The command line (INTERFACE.md): argument parsing and the commands.

mod bench;
mod flow;
mod run;
mod solve;
mod validate;

use crate::error::Error;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "sediment",
    version,
    about = "Clouds of spheres settling through a viscous fluid (Stokes flow, RPY hydrodynamics)"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// One instant, no time stepping: velocities from forces (mobility) or
    /// forces from velocities (resistance).
    Solve(solve::SolveArgs),
    /// Time integration from t = 0 to t_end: trajectory.csv, summary.json
    /// and a checkpoint in --out DIR.
    Run(run::RunArgs),
    /// The thesis's two-sphere speeds (with the exact Stimson–Jeffery
    /// solution) and rotation periods: tables and plots (docs/VALIDATION.md).
    Validate(validate::ValidateArgs),
    /// The fluid velocity on a plane around the spheres, drawn as arrows
    /// (SVG or PNG), in the lab or the centroid frame.
    Flow(flow::FlowArgs),
    /// The benchmark report: GMRES against LU, speed against error,
    /// `sediment run` scaling, hard cases (docs/PERFORMANCE.md).
    Bench(bench::BenchArgs),
}

/// Runs the parsed command line.
pub fn run(cli: Cli) -> Result<(), Error> {
    match cli.command {
        Command::Solve(args) => solve::run(args),
        Command::Run(args) => run::run(args),
        Command::Validate(args) => validate::run(args),
        Command::Flow(args) => flow::run(args),
        Command::Bench(args) => bench::run(args),
    }
}

/// Runs `f` in a rayon pool of `threads` workers (all cores when `None`),
/// returning its result and the pool's size.
pub fn with_threads<T: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> T + Send,
) -> Result<(T, usize), Error> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if n == 0 {
            return Err(Error::Unsupported("--threads must be at least 1".into()));
        }
        builder = builder.num_threads(n);
    }
    let pool = builder
        .build()
        .map_err(|e| Error::Unsupported(format!("cannot start {threads:?} threads: {e}")))?;
    let size = pool.current_num_threads();
    Ok((pool.install(f), size))
}
