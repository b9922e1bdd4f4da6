//! `sediment run SCENE --out DIR`: time integration (docs/SCENES.md,
//! "sediment run") by the library's [`sediment::runner`], with what a
//! terminal adds: what was chosen and why, a progress bar, and signals that
//! save a checkpoint: SIGINT (Ctrl-C), SIGTERM (what batch schedulers send)
//! and SIGHUP (a closed terminal) stop the run before its next step, save
//! it, and exit with 128 + the signal's number (130, 143, 129).

use super::{FAR_FIELDS, METHODS, choice};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use sediment::dynamics::simulation::{Progress, Simulation};
use sediment::error::Error;
use sediment::output::frames::FrameFormat;
use sediment::ranks;
use sediment::runner::{self, Observer, RunRequest};
use sediment::scene::{FarField, Integrator, Method};
use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM, SIGXFSZ};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, LazyLock};

#[derive(Args)]
pub struct RunArgs {
    /// Scene file (TOML, docs/SCENES.md).
    scene: PathBuf,
    /// Directory for trajectory.csv, summary.json and checkpoint.json
    /// (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Overrides [run] t_end.
    #[arg(long)]
    t_end: Option<f64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Continue the stopped run in DIR from its checkpoint.
    #[arg(long)]
    resume: bool,
    /// At the end, draw what the cloud did (as `sediment plot DIR`).
    #[arg(long)]
    plot: bool,
    /// Replace a run already in DIR.
    #[arg(long, conflicts_with = "resume")]
    force: bool,
    /// Also write frames as extended XYZ (trajectory.xyz) and/or VTK
    /// (vtk/frame_NNNNNN.vtk with vtk/frames.vtk.series), comma-separated.
    #[arg(long, value_parser = choice::<FrameFormat>(&["xyz", "vtk"]), value_delimiter = ',')]
    format: Vec<FrameFormat>,
    /// Overrides [run] integrator.
    #[arg(long, value_parser = choice::<Integrator>(
        &["auto", "dormand-prince", "bogacki-shampine", "rosenbrock-w", "runge-kutta-gill",
          "implicit-drag"]
    ))]
    integrator: Option<Integrator>,
    /// Overrides [run] tolerance (largest position error per step, in a_ref).
    #[arg(long)]
    step_tolerance: Option<f64>,
    /// Overrides [solver] method (for the inertial model's solves).
    #[arg(long, value_parser = choice::<Method>(METHODS))]
    method: Option<Method>,
    /// Overrides [solver] far_field.
    #[arg(long, value_parser = choice::<FarField>(FAR_FIELDS))]
    far_field: Option<FarField>,
    /// Overrides [solver] accuracy (relative error of the far-field tree).
    #[arg(long)]
    accuracy: Option<f64>,
}

/// The signals that stop a run with a checkpoint.
const STOPPING: [i32; 3] = [SIGINT, SIGTERM, SIGHUP];

/// The number of the stopping signal received (0: none); the time loop
/// checks it before every step.
static SIGNAL: LazyLock<Arc<AtomicUsize>> = LazyLock::new(|| Arc::new(AtomicUsize::new(0)));

/// The stopping signal received, if any: the exit status is 128 + it.
pub fn received_signal() -> Option<i32> {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s as i32),
    }
}

/// Catches the stopping signals, and SIGXFSZ, so that a write past a file
/// size limit (`ulimit -f`) fails with an error the run reports instead of
/// killing the process silently.
fn catch_signals() {
    for signal in STOPPING {
        if let Err(e) =
            signal_hook::flag::register_usize(signal, Arc::clone(&SIGNAL), signal as usize)
        {
            say!("warning: signal {signal} will not save a checkpoint ({e})");
        }
    }
    let ignored = Arc::new(AtomicBool::new(false));
    if let Err(e) = signal_hook::flag::register(SIGXFSZ, ignored) {
        say!("warning: a file size limit will end the run without a message ({e})");
    }
}

pub fn run(args: RunArgs) -> Result<(), Error> {
    let request = RunRequest {
        scene: args.scene,
        out: args.out,
        t_end: args.t_end,
        threads: args.threads,
        resume: args.resume,
        force: args.force,
        formats: args.format,
        integrator: args.integrator,
        step_tolerance: args.step_tolerance,
        method: args.method,
        far_field: args.far_field,
        accuracy: args.accuracy,
    };
    catch_signals();
    let mut terminal = Terminal {
        bar: None,
        quiet: !ranks::is_root(),
    };
    let summary = runner::run(&request, &mut terminal)?;
    // Under `mpirun`, rank 0 alone reports and plots.
    if terminal.quiet {
        return Ok(());
    }
    say!(
        "done: t = {} in {} steps ({} rejected), {:.2} s; frames in {}",
        summary["t_reached"].as_f64().unwrap_or(f64::NAN),
        summary["steps_accepted"],
        summary["steps_rejected"],
        summary["wall_seconds"].as_f64().unwrap_or(f64::NAN),
        request.out.join("trajectory.csv").display()
    );
    if args.plot {
        let [svg, png] = super::plot::plot_run(&request.out)?;
        say!("plots: {} and {}", svg.display(), png.display());
    }
    Ok(())
}

/// What a run shows on the terminal: what it chose, then a progress bar
/// (which indicatif draws only when stderr is a terminal); nothing on the
/// ranks of `mpirun` but rank 0 (`quiet`), which still stop on a signal.
struct Terminal {
    bar: Option<ProgressBar>,
    quiet: bool,
}

impl Observer for Terminal {
    fn started(&mut self, simulation: &Simulation, progress: &Progress, resumed: bool) {
        if self.quiet {
            return;
        }
        announce(simulation);
        if resumed {
            say!(
                "  resuming at t = {} (frame {})",
                progress.t,
                progress.next_frame
            );
        }
        let bar = ProgressBar::new(simulation.frame_count());
        bar.set_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{wide_bar}] frame {pos}/{len}, t = {msg}, ETA {eta}",
            )
            .expect("a valid template"),
        );
        bar.set_position(progress.next_frame);
        self.bar = Some(bar);
    }

    fn frame(&mut self, t: f64, progress: &Progress) {
        if let Some(bar) = &self.bar {
            bar.set_position(progress.next_frame);
            bar.set_message(format!("{t:.4}"));
        }
    }

    fn warning(&mut self, text: &str) {
        if !self.quiet {
            say!("warning: {text}");
        }
    }

    fn stop_requested(&self) -> bool {
        received_signal().is_some()
    }

    fn finished(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
    }
}

/// Says on stderr what the run will model and how.
fn announce(simulation: &Simulation) {
    let m = &simulation.model;
    say!(
        "sediment run: {} spheres; model {:?}, rotation {}: {}",
        simulation.len(),
        m.dynamics,
        if m.rotation { "on" } else { "off" },
        m.reason
    );
    say!(
        "  integrator {:?} ({}), step tolerance {:e}",
        simulation.scheme,
        simulation.scheme_reason,
        simulation.options.tolerance
    );
    let f = &simulation.far_field;
    match (f.theta, f.estimated_error) {
        (Some(theta), Some(error)) => say!(
            "  far field: {} (θ = {theta:.3}, order {}, sampled error {error:.1e})",
            f.reason,
            f.order.unwrap_or(0)
        ),
        _ => say!("  far field: {}", f.reason),
    }
    if ranks::size() > 1 {
        say!(
            "  ranks: {} (mpirun), each computing its share of every product",
            ranks::size()
        );
    }
}
