//! `sediment bench --out DIR [--quick]`: the benchmark report
//! (docs/PERFORMANCE.md and its plots), every number from one run.

use super::with_threads;
use crate::benchmark::Machine;
use crate::benchmark::report::{Section, Sets, write};
use clap::Args;
use sediment::error::Error;
use std::path::PathBuf;

#[derive(Args)]
pub struct BenchArgs {
    /// Directory for PERFORMANCE.md and performance/ (plots, PNG and SVG).
    #[arg(long)]
    out: PathBuf,
    /// The smoke-run set: small sizes, seconds.
    #[arg(long)]
    quick: bool,
    /// Worker threads (default 2, the target machine's cores).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Skip the scipy/numpy comparison.
    #[arg(long)]
    no_python: bool,
    /// Run one section alone (the scipy/numpy/FMM3D comparison needs the
    /// whole report).
    #[arg(long, value_enum)]
    only: Option<Section>,
}

pub fn run(args: BenchArgs) -> Result<(), Error> {
    let sets = if args.quick {
        Sets::quick()
    } else {
        Sets::default_set()
    };
    let machine = Machine::read(args.threads);
    let work = std::env::temp_dir().join(format!("sediment-bench-{}", std::process::id()));
    std::fs::create_dir_all(&work).map_err(Error::io(&work))?;
    let command = format!(
        "sediment bench --out {}{} --threads {}{}",
        args.out.display(),
        if args.quick { " --quick" } else { "" },
        args.threads,
        args.only
            .map_or(String::new(), |s| format!(" --only {}", s.name()))
    );
    say!("bench: {} set on {}", sets.name, machine.stamp());
    let (result, _) = with_threads(Some(args.threads), || {
        write(
            &sets,
            &machine,
            &command,
            &args.out,
            &work,
            !args.no_python,
            args.only,
        )
    })?;
    let _ = std::fs::remove_dir_all(&work);
    result?;
    say!("bench: wrote {}", args.out.join("PERFORMANCE.md").display());
    Ok(())
}
