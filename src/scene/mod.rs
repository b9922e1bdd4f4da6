//! Scenes: the TOML format of docs/SCENES.md, loaded, generated and validated
//! into a typed [`Scene`]. This and `output`/`cli` are the only modules that
//! touch files.

mod error;
mod format;
mod from_file;
mod generate;
mod validate;

pub use error::SceneError;
pub use format::{FarField, Inertia, Integrator, Method};

use crate::particles::Particles;
pub use crate::settings::SolverSettings;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The contact spring constant used when a scene gives none: force per
/// length in scene units (W0 / a_ref). A unit sphere under its own weight
/// (force 1) then compresses a contact by 1e-3 radii, small beside the
/// sphere, while the contact relaxation time a/k = 1e-3 stays far above
/// rounding (docs/MODEL.md §7).
pub const DEFAULT_STIFFNESS: f64 = 1000.0;

/// `[fluid]`: the dimensionless numbers of docs/MODEL.md §2.
#[derive(Clone, Debug, PartialEq)]
pub struct Fluid {
    /// γ_ref, density ratio of the reference (radius-1) sphere; ≠ 1.
    pub density_ratio: f64,
    /// Diameter-based Reynolds number of the reference sphere, ≥ 0.
    pub reynolds: f64,
}

/// `[physics]`: which physics the scene asks for.
#[derive(Clone, Debug, PartialEq)]
pub struct Physics {
    /// `inertia`: auto, overdamped or inertial.
    pub inertia: Inertia,
    /// `rotation`: angular velocities (and rotational inertia).
    pub rotation: bool,
    /// `contacts`: soft spring contacts.
    pub contacts: bool,
    /// Contact spring constant k (docs/MODEL.md §7).
    pub stiffness: f64,
    /// `two_dimensional`: motion confined to the x–z plane.
    pub two_dimensional: bool,
    /// `allow_overlap`: spheres may overlap at t = 0.
    pub allow_overlap: bool,
}

/// `[run]`.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSettings {
    /// End time.
    pub t_end: f64,
    /// Time between frames.
    pub output_interval: f64,
    /// Largest position error allowed per step, in a_ref.
    pub tolerance: f64,
    /// The time integrator asked for.
    pub integrator: Integrator,
}

/// `[run] tolerance` when a scene gives none: each step's estimated position
/// error stays below 1e-6 a_ref, so a run of 10⁴ steps drifts by at most
/// ~1e-2 a_ref, well below the RPY approximation's own error near contact.
pub const DEFAULT_RUN_TOLERANCE: f64 = 1e-6;

/// The largest scene file read: far more than any hand-written scene, and a
/// bound on what `solve /dev/zero` reads before it is refused.
pub const MAX_SCENE_BYTES: u64 = 64 << 20;

/// A validated scene: spheres in id order (docs/SCENES.md) and settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// The scene file, for messages.
    pub path: PathBuf,
    /// `name`.
    pub name: Option<String>,
    /// `description`.
    pub description: Option<String>,
    /// `[fluid]`.
    pub fluid: Fluid,
    /// `[physics]`.
    pub physics: Physics,
    /// `[solver]`.
    pub solver: SolverSettings,
    /// `[run]`.
    pub run: RunSettings,
    /// Centres and radii, in id order.
    pub particles: Particles,
    /// γ_k of every sphere.
    pub density_ratio: Vec<f64>,
    /// Initial velocity of every sphere.
    pub velocity: Vec<[f64; 3]>,
    /// Initial angular velocity of every sphere.
    pub angular_velocity: Vec<[f64; 3]>,
}

impl Scene {
    /// Reads and validates the scene file at `path`, refusing one larger
    /// than [`MAX_SCENE_BYTES`] (or endless, as `/dev/zero`) before reading
    /// it all.
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let refuse = |message: String| SceneError {
            path: path.to_path_buf(),
            position: None,
            key: None,
            message,
        };
        let mut bytes = Vec::new();
        std::fs::File::open(path)
            .and_then(|f| f.take(MAX_SCENE_BYTES + 1).read_to_end(&mut bytes))
            .map_err(|e| refuse(format!("cannot read the scene file: {e}")))?;
        if bytes.len() as u64 > MAX_SCENE_BYTES {
            return Err(refuse(format!(
                "the scene file is larger than {} MiB: give large configurations as a CSV \
                 file with [[from_file]]",
                MAX_SCENE_BYTES >> 20
            )));
        }
        let text = String::from_utf8(bytes)
            .map_err(|e| refuse(format!("the scene file is not UTF-8 text: {e}")))?;
        Self::parse(&text, path)
    }

    /// Validates scene text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, SceneError> {
        validate::parse(error::Source { path, text })
    }

    /// Number of spheres.
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// Whether the scene has no spheres.
    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    /// Buoyant weight of every sphere as a 3N force vector (on the fluid),
    /// [`crate::forces::weights`].
    pub fn weights(&self) -> Vec<f64> {
        crate::forces::weights(
            &self.particles.radius,
            &self.density_ratio,
            self.fluid.density_ratio,
        )
    }
}
