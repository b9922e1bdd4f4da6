//! The `sediment` program: the command line over the library, the benchmark
//! report and the plots (docs/SCENES.md).

mod benchmark;
mod cli;
mod heap;
mod plot;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    match cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            cli::report_error(&e);
            ExitCode::FAILURE
        }
    }
}
