//! The command line (docs/SCENES.md): argument parsing and
//! the commands, each a thin layer over the library.

mod bench;
mod flow;
mod plot;
mod run;
mod solve;
mod validate;

pub use run::received_signal;

use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Parser, Subcommand};
use sediment::error::Error;
use serde::de::{DeserializeOwned, IntoDeserializer, value::StrDeserializer};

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
    /// What the cloud of a run did (DIR/diagnostics.csv) against the
    /// distance fallen: DIR/diagnostics.svg and .png.
    Plot(plot::PlotArgs),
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
        Command::Plot(args) => plot::run(args),
        Command::Bench(args) => bench::run(args),
    }
}

/// Prints `e` as the one paragraph a failed command ends with. A stderr
/// that cannot be written to (closed, or a full disk) loses the message
/// but never panics: the exit status still tells.
pub fn report_error(e: &Error) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "error: {e}");
}

/// Runs `f` in a pool of `--threads` workers (all cores when `None`).
pub fn with_threads<T: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> T + Send,
) -> Result<(T, usize), Error> {
    sediment::threads::with_threads("--threads", threads, f)
}

/// A clap parser for a library enum: the possible values (`names`, with
/// hyphens where the scene format has underscores) are listed in `--help`,
/// and a value is read by the enum's own serde names, so the command line
/// and the scene format never disagree.
fn choice<T: DeserializeOwned + Clone + Send + Sync + 'static>(
    names: &'static [&'static str],
) -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(names).map(|name: String| {
        let snake = name.replace('-', "_");
        let de: StrDeserializer<'_, serde::de::value::Error> = snake.as_str().into_deserializer();
        T::deserialize(de).expect("every listed name deserialises")
    })
}

/// The names of `[solver] method`.
const METHODS: &[&str] = &["gmres", "lu"];
/// The names of `[solver] far_field`.
const FAR_FIELDS: &[&str] = &["exact", "tree", "auto"];
