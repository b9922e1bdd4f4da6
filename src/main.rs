//! The `sediment` program: the command line over the library, the benchmark
//! report and the plots (docs/SCENES.md).

/// `eprintln!` that never panics: a stderr that cannot be written to (closed,
/// a full disk, a pipe whose reader left) loses the message, not the run.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// `println!` that never panics, for the same reason.
macro_rules! show {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

mod benchmark;
mod cli;
mod heap;
mod plot;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    // Under `mpirun`, MPI for the whole command, finalised when this drops.
    #[cfg(feature = "mpi")]
    let _world = match sediment::ranks::mpi::World::start() {
        Ok(world) => world,
        Err(e) => {
            cli::report_error(&e);
            return ExitCode::FAILURE;
        }
    };
    match cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Every rank fails alike; rank 0 says why.
            if sediment::ranks::is_root() {
                cli::report_error(&e);
            }
            // A run stopped by a signal exits as the shell reports a process
            // killed by it, 128 + its number, after saving its checkpoint.
            match (&e, cli::received_signal()) {
                (sediment::Error::Interrupted { .. }, Some(signal)) => {
                    ExitCode::from(128 + signal as u8)
                }
                _ => ExitCode::FAILURE,
            }
        }
    }
}
