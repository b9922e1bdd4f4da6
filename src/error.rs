//! The errors the library's operations end with; each prints as one
//! paragraph that says what went wrong and what to do about it.

use crate::dynamics::model::Dynamics;
use crate::scene::{Integrator, SceneError};
use crate::solver::SolverError;
use std::fmt;
use std::path::PathBuf;

/// Every way a solve, a run or a resume can fail.
#[derive(Debug)]
pub enum Error {
    /// The scene file is malformed or asks for something impossible.
    Scene(SceneError),
    /// A linear solver failed.
    Solver(SolverError),
    /// A file could not be read or written.
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// An argument (a command-line flag, a Python keyword, a setting) is
    /// outside its range.
    InvalidArgument {
        /// Its name as the caller wrote it (`--accuracy`, `tolerance`).
        name: String,
        /// What it must be.
        expected: String,
        /// What it was.
        found: String,
    },
    /// A solve's answer came out non-finite.
    NonFinite {
        /// What came out so (`"velocities"`, `"forces and torques"`).
        quantity: &'static str,
    },
    /// The far-field tree has no matrix for dense LU to factor.
    TreeWithLu,
    /// The integrator asked for does not integrate the scene's model.
    IntegratorMismatch {
        /// The scene file.
        scene: PathBuf,
        /// The integrator asked for.
        integrator: Integrator,
        /// The model the scene needs.
        dynamics: Dynamics,
    },
    /// A saved run cannot be resumed.
    Resume {
        /// The checkpoint or frame file.
        path: PathBuf,
        /// Why, and what to do.
        why: String,
    },
    /// The output directory already holds a run.
    RunExists {
        /// The directory.
        dir: PathBuf,
        /// Whether it has a checkpoint to resume from.
        resumable: bool,
    },
    /// A run would write more frames than [`crate::dynamics::simulation::MAX_FRAMES`].
    TooManyFrames {
        /// Frames it would write.
        frames: f64,
        /// About how many bytes of trajectory.csv that is.
        bytes: f64,
    },
    /// Another process holds the run directory's lock.
    DirectoryInUse {
        /// The directory.
        dir: PathBuf,
    },
    /// The worker threads could not be started.
    Threads {
        /// The number asked for (`None`: all cores).
        asked: Option<usize>,
        /// What the thread pool said.
        why: String,
    },
    /// The ranks of an MPI run could not work together (docs/MODEL.md §12).
    Ranks {
        /// What went wrong.
        why: String,
    },
    /// A time integration blew up at time `t`.
    Diverged {
        /// The time of the last accepted state.
        t: f64,
        /// What happened.
        why: String,
    },
    /// A run was stopped on request and can be resumed.
    Interrupted {
        /// The time it reached.
        t: f64,
        /// The command that continues it.
        resume: String,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Scene(e) => write!(f, "{e}"),
            Self::Solver(e) => write!(f, "{e}"),
            Self::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Self::InvalidArgument {
                name,
                expected,
                found,
            } => write!(f, "{name} must be {expected}, found {found}"),
            Self::NonFinite { quantity } => write!(
                f,
                "the {quantity} came out non-finite (NaN or infinite): radii or distances beyond \
                 what double precision resolves (a radius of 1e-110 cubed underflows to 0), or \
                 coincident spheres; nothing was written"
            ),
            Self::TreeWithLu => write!(
                f,
                "far_field = \"tree\" has no matrix to factor: use method = \"gmres\" with it"
            ),
            Self::IntegratorMismatch {
                scene,
                integrator,
                dynamics,
            } => write!(
                f,
                "{}: integrator {integrator:?} does not integrate the {dynamics:?} model \
                 (overdamped: dormand_prince, bogacki_shampine, rosenbrock_w or runge_kutta_gill; \
                 inertial: implicit_drag or runge_kutta_gill)",
                scene.display()
            ),
            Self::Resume { path, why } => write!(f, "{}: {why}", path.display()),
            Self::RunExists {
                dir,
                resumable: true,
            } => write!(
                f,
                "{} already holds a run (trajectory.csv): continue it with --resume, replace it \
                 with --force, or choose another --out",
                dir.display()
            ),
            Self::RunExists {
                dir,
                resumable: false,
            } => write!(
                f,
                "{} holds a trajectory.csv but no checkpoint: that run stopped before its first \
                 frame was saved, so there is nothing to resume; replace it with --force, or \
                 choose another --out",
                dir.display()
            ),
            Self::TooManyFrames { frames, bytes } => write!(
                f,
                "t_end / output_interval asks for {frames:.3e} frames (about {:.1e} GB of \
                 trajectory.csv), beyond the {} a run may write: raise [run] output_interval or \
                 lower t_end",
                bytes / 1e9,
                crate::dynamics::simulation::MAX_FRAMES
            ),
            Self::DirectoryInUse { dir } => write!(
                f,
                "{} is in use by another sediment run (its lock file .sediment.lock is held): \
                 wait for it to end, or choose another --out",
                dir.display()
            ),
            Self::Threads { asked, why } => match asked {
                Some(n) => write!(f, "cannot start {n} threads: {why}"),
                None => write!(f, "cannot start the worker threads: {why}"),
            },
            Self::Ranks { why } => write!(f, "MPI: {why}"),
            Self::Diverged { t, why } => write!(
                f,
                "the run stopped at t = {t}: {why}. Every frame before it is in the trajectory"
            ),
            Self::Interrupted { t, resume } => write!(
                f,
                "interrupted at t = {t}; the run is saved and continues with `{resume}`"
            ),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Scene(e) => Some(e),
            Self::Solver(e) => Some(e),
            Self::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

impl From<SceneError> for Error {
    fn from(e: SceneError) -> Self {
        Self::Scene(e)
    }
}

impl From<SolverError> for Error {
    fn from(e: SolverError) -> Self {
        Self::Solver(e)
    }
}

impl Error {
    /// An argument `name` outside its range: it must be `expected`.
    pub fn invalid(
        name: impl Into<String>,
        expected: impl Into<String>,
        found: impl fmt::Display,
    ) -> Self {
        Self::InvalidArgument {
            name: name.into(),
            expected: expected.into(),
            found: found.to_string(),
        }
    }

    /// A closure for `map_err` that names the file of an I/O error.
    pub fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
