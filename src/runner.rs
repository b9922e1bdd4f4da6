//! A run into a directory, as `sediment run` and the Python package's
//! `run` do it (docs/SCENES.md, "sediment run"): the scene loaded, the
//! model and far field chosen, frames streamed to `DIR/trajectory.csv`
//! (and XYZ or VTK on request), a checkpoint after every frame, a resume
//! that repeats the uninterrupted run bit for bit, and `DIR/summary.json`
//! written however the run ends. What a caller shows of it (a progress
//! bar, a message) and when it asks the run to stop is its [`Observer`].

use crate::dynamics::model::Model;
use crate::dynamics::simulation::{Frame, Outcome, Progress, RunOptions, Simulation};
use crate::error::Error;
use crate::output::checkpoint::{Checkpoint, Saved, fingerprint};
use crate::output::diagnostics::{DIAGNOSTICS_HEADER, Origin, write_diagnostics_row};
use crate::output::frames::{
    AppendFile, FrameFormat, TRAJECTORY_HEADER, VtkSeries, write_csv_frame, write_xyz_frame,
};
use crate::output::summary::{RunStatus, RunSummary};
use crate::ranks;
use crate::scene::{FarField, Integrator, Method, Scene};
use crate::threads::with_threads;
use crate::validation::cloud::cloud_reynolds_warning;
use std::cell::RefCell;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to run and how: the scene, the directory, and the overrides of the
/// scene's `[run]` and `[solver]` keys (`None`: the scene's value).
#[derive(Clone, Debug, Default)]
pub struct RunRequest {
    /// The scene file.
    pub scene: PathBuf,
    /// The run directory (created if missing).
    pub out: PathBuf,
    /// Overrides `[run] t_end`.
    pub t_end: Option<f64>,
    /// Worker threads (`None`: all cores).
    pub threads: Option<usize>,
    /// Continue the stopped run in `out` from its checkpoint.
    pub resume: bool,
    /// Replace a run already in `out`.
    pub force: bool,
    /// Frame formats besides the trajectory CSV.
    pub formats: Vec<FrameFormat>,
    /// Overrides `[run] integrator`.
    pub integrator: Option<Integrator>,
    /// Overrides `[run] tolerance` (largest position error per step, a_ref).
    pub step_tolerance: Option<f64>,
    /// Overrides `[solver] method`.
    pub method: Option<Method>,
    /// Overrides `[solver] far_field`.
    pub far_field: Option<FarField>,
    /// Overrides `[solver] accuracy`.
    pub accuracy: Option<f64>,
}

/// What the caller of [`run`] sees of it. Every method has a default that
/// does nothing, so a script's run is silent.
pub trait Observer: Send {
    /// The run is set up: model, integrator and far field are chosen, and
    /// `progress` is where it starts (t = 0, or the checkpoint's state).
    fn started(&mut self, _simulation: &Simulation, _progress: &Progress, _resumed: bool) {}
    /// Frame `progress.next_frame − 1` at time `t` is written.
    fn frame(&mut self, _t: f64, _progress: &Progress) {}
    /// Asked before every step: `true` stops the run with a checkpoint.
    fn stop_requested(&self) -> bool {
        false
    }
    /// The time loop has ended, however.
    fn finished(&mut self) {}
    /// Something the user should know about the run, which does not stop
    /// it (a cloud Reynolds number beyond Stokes flow).
    fn warning(&mut self, _text: &str) {}
}

/// An observer that shows nothing and never stops a run.
pub struct Silent;

impl Observer for Silent {}

/// The name of the lock file of a run directory.
const LOCK_FILE: &str = ".sediment.lock";

/// The open frame files of a run.
struct FrameFiles {
    trajectory: AppendFile,
    diagnostics: AppendFile,
    xyz: Option<AppendFile>,
    vtk: Option<VtkSeries>,
}

/// Runs `request`, telling `observer` how it goes; returns the summary
/// written to `DIR/summary.json`. A run stopped by the observer ends with
/// [`Error::Interrupted`] after saving its checkpoint; a failed one has
/// written its summary and kept every frame before the failure.
///
/// Under `mpirun` ([`crate::ranks`]) every rank runs the same simulation,
/// sharing its products; rank 0 alone touches the directory, the others
/// read only the checkpoint they resume from, all before rank 0 writes
/// anything. The ranks agree on the set-up's success and, before every
/// step, on whether to stop, so that none waits for another in a product.
pub fn run(request: &RunRequest, observer: &mut dyn Observer) -> Result<serde_json::Value, Error> {
    let scene = Scene::load(&request.scene)?;
    let options = options(&scene, request)?;
    let writes = ranks::is_root();
    // The directory is proved writable and locked before the operator's
    // set-up, which may take long.
    let dir = writes.then(|| prepare_dir(&request.out).and_then(|()| lock_dir(&request.out)));
    // Every rank builds the operator, its accuracy control shared.
    let simulation =
        ranks::distributed(|| Simulation::new(&scene, Model::choose(&scene), options))?;
    let digest = run_fingerprint(request, &simulation)?;
    let set_up = || -> Result<_, Error> {
        let Some(dir) = dir else {
            return match request.resume {
                true => resumed(request, &digest, &simulation)
                    .map(|(saved, wall)| (None, saved.progress, None, wall)),
                false => Ok((None, simulation.start(), None, 0.0)),
            };
        };
        let lock = dir?;
        let (progress, files, wall) = if request.resume {
            resume(request, &digest, &simulation)?
        } else {
            start(request, &simulation)?
        };
        Ok((Some(lock), progress, Some(files), wall))
    };
    let (_lock, mut progress, mut files, wall_before) =
        ranks::distributed(|| ranks::agree(set_up()))?;
    observer.started(&simulation, &progress, request.resume);
    let clock = Instant::now();
    let out = &request.out;
    let radius = &scene.particles.radius;
    let origin = Origin::of(&scene.particles.positions());
    let simulation_ref = &simulation;
    let digest_ref = &digest;
    // The frame callback and the stop check both reach the observer, one
    // at a time, on the thread that runs the loop.
    let observer = RefCell::new(observer);
    let ((result, progress, files, observer, cloud_reynolds), threads) =
        with_threads("threads", request.threads, move || {
            ranks::distributed(|| {
                let cloud_reynolds = simulation_ref.cloud_reynolds();
                if let Some(text) = cloud_reynolds_warning(cloud_reynolds) {
                    observer.borrow_mut().warning(&text);
                }
                // The state after the last frame on the output grid, kept for a
                // final frame off it (see `Checkpoint::on_grid`).
                let mut last_on_grid: Option<Saved> = None;
                let result = simulation_ref.advance(
                    &mut progress,
                    |frame, p| {
                        let Some(files) = files.as_mut() else {
                            observer.borrow_mut().frame(frame.t, p);
                            return Ok(());
                        };
                        write_frame(files, frame, radius, &origin)?;
                        let saved = files.saved(p)?;
                        let on_grid =
                            frame.t == frame.index as f64 * simulation_ref.options.output_interval;
                        Checkpoint {
                            fingerprint: digest_ref.clone(),
                            saved: saved.clone(),
                            on_grid: if on_grid { None } else { last_on_grid.clone() },
                            wall_seconds: wall_before + clock.elapsed().as_secs_f64(),
                        }
                        .save(out)?;
                        if on_grid {
                            last_on_grid = Some(saved);
                        }
                        observer.borrow_mut().frame(frame.t, p);
                        Ok(())
                    },
                    || ranks::any(observer.borrow().stop_requested()),
                );
                (result, progress, files, observer, cloud_reynolds)
            })
        })?;
    observer.into_inner().finished();
    let wall = wall_before + clock.elapsed().as_secs_f64();

    let status = match &result {
        Ok(Outcome::Finished) => RunStatus::Finished,
        Ok(Outcome::Interrupted) => RunStatus::Interrupted,
        Err(_) => RunStatus::Failed,
    };
    let mut summary = RunSummary::new(&simulation, &progress, status, wall, threads);
    summary.error = result.as_ref().err().map(ToString::to_string);
    summary.cloud_reynolds = Some(cloud_reynolds);
    // The run's own error comes first: a summary that cannot be written
    // after a failed frame (a full disk) must not hide why the run failed.
    let written = match writes {
        true => write_summary(&request.out, &summary),
        false => Ok(serde_json::to_value(&summary).expect("a summary always serialises")),
    };
    let outcome = result?;
    let summary = written?;
    match outcome {
        Outcome::Finished => Ok(summary),
        Outcome::Interrupted => {
            if let Some(files) = &files {
                Checkpoint {
                    fingerprint: digest,
                    saved: files.saved(&progress)?,
                    on_grid: None,
                    wall_seconds: wall,
                }
                .save(&request.out)?;
            }
            Err(Error::Interrupted {
                t: progress.t,
                resume: format!(
                    "sediment run {} --out {} --resume",
                    request.scene.display(),
                    request.out.display()
                ),
            })
        }
    }
}

/// Creates `dir` if needed and proves it writable, before any work starts.
fn prepare_dir(dir: &Path) -> Result<(), Error> {
    let probe = dir.join(format!(".sediment-write-test-{}", std::process::id()));
    std::fs::create_dir_all(dir)
        .and_then(|()| std::fs::write(&probe, b""))
        .and_then(|()| std::fs::remove_file(&probe))
        .map_err(Error::io(dir))
}

/// Takes the run directory's advisory lock (released when the returned
/// file is dropped or the process ends), so that two runs never write into
/// one directory.
fn lock_dir(dir: &Path) -> Result<File, Error> {
    let path = dir.join(LOCK_FILE);
    let file = File::options()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(Error::io(&path))?;
    match file.try_lock() {
        Ok(()) => Ok(file),
        Err(std::fs::TryLockError::WouldBlock) => Err(Error::DirectoryInUse {
            dir: dir.to_path_buf(),
        }),
        Err(std::fs::TryLockError::Error(source)) => Err(Error::Io { path, source }),
    }
}

/// The scene's run settings with the request's overrides.
fn options(scene: &Scene, request: &RunRequest) -> Result<RunOptions, Error> {
    let mut options = RunOptions::from_scene(scene);
    if let Some(t) = request.t_end {
        if !(t.is_finite() && t >= 0.0) {
            return Err(Error::invalid("t_end", "a finite time ≥ 0", t));
        }
        options.t_end = t;
    }
    if let Some(tol) = request.step_tolerance {
        options.tolerance = in_unit_interval("step_tolerance", tol)?;
    }
    if let Some(i) = request.integrator {
        options.integrator = i;
    }
    if let Some(m) = request.method {
        options.solver.method = m;
    }
    if let Some(f) = request.far_field {
        options.solver.far_field = f;
    }
    if let Some(eps) = request.accuracy {
        options.solver.accuracy = in_unit_interval("accuracy", eps)?;
    }
    Ok(options)
}

/// `v` if it lies strictly between 0 and 1.
pub fn in_unit_interval(name: &str, v: f64) -> Result<f64, Error> {
    if v > 0.0 && v < 1.0 {
        Ok(v)
    } else {
        Err(Error::invalid(name, "strictly between 0 and 1", v))
    }
}

/// Digest of everything a resumed run must share with the saved one.
fn run_fingerprint(request: &RunRequest, simulation: &Simulation) -> Result<String, Error> {
    let text = std::fs::read(&request.scene).map_err(Error::io(&request.scene))?;
    let o = &simulation.options;
    let settings = format!(
        "{:?} {:?} {} {:?} {:e} {:?} {:e} {} {} {:e} {:?} {:?} {:e}",
        simulation.model.dynamics,
        simulation.scheme,
        simulation.model.rotation,
        o.solver.method,
        o.tolerance,
        o.solver.gmres.tolerance,
        o.output_interval,
        o.solver.gmres.restart,
        o.solver.gmres.max_iterations,
        simulation.scene().physics.stiffness,
        request.formats,
        simulation.far_field.used,
        o.solver.accuracy
    );
    Ok(fingerprint(&[&text, settings.as_bytes()]))
}

/// The files a run writes into its directory, which a new run replaces.
const RUN_FILES: [&str; 4] = [
    "summary.json",
    "checkpoint.json",
    "trajectory.xyz",
    "diagnostics.csv",
];

/// A new run: refuses to overwrite one unless `force`, and with `force`
/// removes every file of the run it replaces, so that no old summary or
/// frame sits beside the new ones.
fn start(
    request: &RunRequest,
    simulation: &Simulation,
) -> Result<(Progress, FrameFiles, f64), Error> {
    let dir = &request.out;
    let trajectory = dir.join("trajectory.csv");
    if trajectory.exists() && !request.force {
        return Err(Error::RunExists {
            dir: dir.clone(),
            resumable: Checkpoint::path(dir).exists(),
        });
    }
    for name in RUN_FILES {
        let path = dir.join(name);
        match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(Error::Io { path, source: e });
            }
            _ => {}
        }
    }
    VtkSeries::remove(dir)?;
    let files = FrameFiles {
        trajectory: AppendFile::create(&trajectory, TRAJECTORY_HEADER)?,
        diagnostics: AppendFile::create(&dir.join("diagnostics.csv"), DIAGNOSTICS_HEADER)?,
        xyz: match request.formats.contains(&FrameFormat::Xyz) {
            true => Some(AppendFile::create(&dir.join("trajectory.xyz"), "")?),
            false => None,
        },
        vtk: match request.formats.contains(&FrameFormat::Vtk) {
            true => Some(VtkSeries::create(dir, 0)?),
            false => None,
        },
    };
    if let Some(vtk) = &files.vtk {
        vtk.write_floor(&simulation.scene().particles)?;
    }
    Ok((simulation.start(), files, 0.0))
}

/// The state a resumed run continues from, checked against the
/// simulation, and the wall time it had taken: the checkpoint's, or for a
/// run that ended with a frame off the output grid and now goes further,
/// its last frame on it.
fn resumed(
    request: &RunRequest,
    digest: &str,
    simulation: &Simulation,
) -> Result<(Saved, f64), Error> {
    let dir = &request.out;
    let checkpoint = Checkpoint::load(dir, digest)?;
    let saved = match checkpoint.on_grid {
        Some(on_grid) if simulation.options.t_end > checkpoint.saved.progress.t => on_grid,
        _ => checkpoint.saved,
    };
    simulation
        .check_resumable(&saved.progress)
        .map_err(|why| Error::Resume {
            path: Checkpoint::path(dir),
            why: format!("{why}; start again with --force"),
        })?;
    Ok((saved, checkpoint.wall_seconds))
}

/// A resumed run ([`resumed`]) with the frame files cut back to its state.
fn resume(
    request: &RunRequest,
    digest: &str,
    simulation: &Simulation,
) -> Result<(Progress, FrameFiles, f64), Error> {
    let dir = &request.out;
    let (saved, wall) = resumed(request, digest, simulation)?;
    let xyz = match (saved.xyz_bytes, request.formats.contains(&FrameFormat::Xyz)) {
        (Some(length), true) => Some(AppendFile::reopen(&dir.join("trajectory.xyz"), length)?),
        _ => None,
    };
    let files = FrameFiles {
        trajectory: AppendFile::reopen(&dir.join("trajectory.csv"), saved.trajectory_bytes)?,
        diagnostics: AppendFile::reopen(&dir.join("diagnostics.csv"), saved.diagnostics_bytes)?,
        xyz,
        vtk: match request.formats.contains(&FrameFormat::Vtk) {
            true => Some(VtkSeries::create(dir, saved.progress.next_frame)?),
            false => None,
        },
    };
    Ok((saved.progress, files, wall))
}

impl FrameFiles {
    /// The state `progress` with the files' lengths, synced to disk first
    /// so that a checkpoint never names bytes the disk does not hold.
    fn saved(&self, progress: &Progress) -> Result<Saved, Error> {
        self.trajectory.sync()?;
        self.diagnostics.sync()?;
        if let Some(xyz) = &self.xyz {
            xyz.sync()?;
        }
        Ok(Saved {
            progress: progress.clone(),
            trajectory_bytes: self.trajectory.len(),
            diagnostics_bytes: self.diagnostics.len(),
            xyz_bytes: self.xyz.as_ref().map(AppendFile::len),
        })
    }
}

fn write_frame(
    files: &mut FrameFiles,
    frame: &Frame,
    radius: &[f64],
    origin: &Origin,
) -> Result<(), Error> {
    write_csv_frame(&mut files.trajectory, frame)?;
    write_diagnostics_row(&mut files.diagnostics, frame, origin)?;
    if let Some(xyz) = &mut files.xyz {
        write_xyz_frame(xyz, frame, radius)?;
    }
    if let Some(vtk) = &mut files.vtk {
        vtk.write(frame, radius)?;
    }
    Ok(())
}

/// Writes `DIR/summary.json` and returns it as JSON.
fn write_summary(dir: &Path, summary: &RunSummary) -> Result<serde_json::Value, Error> {
    let path = dir.join("summary.json");
    let value = serde_json::to_value(summary).expect("a summary always serialises");
    let mut json = serde_json::to_vec_pretty(&value).expect("JSON always serialises");
    json.push(b'\n');
    std::fs::write(&path, json).map_err(Error::io(&path))?;
    Ok(value)
}
