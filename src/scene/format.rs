//! The scene file as written (docs/SCENES.md), before validation. Every
//! table rejects unknown keys, and every value that validation may reject
//! keeps its span so the error can name its line.

pub use crate::settings::{FarField, Method};
use serde::Deserialize;
use toml::Spanned;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawScene {
    pub name: Option<String>,
    pub description: Option<String>,
    pub fluid: Option<RawFluid>,
    pub physics: Option<RawPhysics>,
    pub solver: Option<RawSolver>,
    pub run: Option<RawRun>,
    #[serde(default)]
    pub particle: Vec<Spanned<RawParticle>>,
    #[serde(default)]
    pub lattice: Vec<Spanned<RawLattice>>,
    #[serde(default)]
    pub cloud: Vec<Spanned<RawCloud>>,
    #[serde(default)]
    pub from_file: Vec<Spanned<RawFromFile>>,
    pub domain: Option<RawDomain>,
}

/// `[domain]`: the fluid's boundaries.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDomain {
    /// Height of a no-slip floor below every sphere.
    pub floor: Option<Spanned<f64>>,
}

/// `[[from_file]]`: spheres read from a CSV file.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFromFile {
    /// The file, relative to the scene file's directory.
    pub path: Spanned<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFluid {
    pub density_ratio: Option<Spanned<f64>>,
    pub reynolds: Option<Spanned<f64>>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
/// `[physics] inertia`: which dynamics (docs/MODEL.md §5).
pub enum Inertia {
    /// Overdamped when every Stokes number is below 10⁻², inertial otherwise.
    Auto,
    /// Particle inertia neglected.
    Overdamped,
    /// Particle inertia, with added mass.
    Inertial,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPhysics {
    pub inertia: Option<Inertia>,
    pub rotation: Option<bool>,
    pub contacts: Option<bool>,
    pub stiffness: Option<Spanned<f64>>,
    pub two_dimensional: Option<bool>,
    pub allow_overlap: Option<bool>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSolver {
    pub method: Option<Method>,
    pub tolerance: Option<Spanned<f64>>,
    pub far_field: Option<Spanned<FarField>>,
    pub accuracy: Option<Spanned<f64>>,
    pub restart: Option<Spanned<u32>>,
    pub max_iterations: Option<Spanned<u32>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRun {
    pub t_end: Option<Spanned<f64>>,
    pub output_interval: Option<Spanned<f64>>,
    pub tolerance: Option<Spanned<f64>>,
    pub integrator: Option<Integrator>,
}

/// `[run] integrator`: the time integrator (docs/MODEL.md §6); `auto` takes,
/// for the overdamped model, Dormand–Prince while no spheres touch (below
/// step tolerance 1e-3; Bogacki–Shampine from it on), Bogacki–Shampine
/// while any do and the Rosenbrock–W method while stiff
/// contacts last, and implicit drag for the inertial one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// By the model and the physics (docs/MODEL.md §6).
    Auto,
    /// Dormand–Prince 5(4).
    DormandPrince,
    /// Bogacki–Shampine 3(2).
    BogackiShampine,
    /// Rosenbrock–W ROS34PW2 3(2), contacts linearly implicit.
    RosenbrockW,
    /// Runge–Kutta–Gill 4 with step doubling (the thesis).
    RungeKuttaGill,
    /// Implicit drag, extrapolated (inertial).
    ImplicitDrag,
}

pub type Vec3 = Spanned<Fixed<f64, 3>>;

/// An array of exactly `N` values: serde's own arrays take the first `N`
/// elements of a longer one and drop the rest without a word
/// (`position = [0, 0, 0, 7]`), so the length is checked here.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fixed<T, const N: usize>(pub [T; N]);

impl<'de, T: Deserialize<'de> + Copy + Default, const N: usize> Deserialize<'de> for Fixed<T, N> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let values = Vec::<T>::deserialize(d)?;
        if values.len() != N {
            return Err(serde::de::Error::custom(format!(
                "expected an array of {N} values, found {}",
                values.len()
            )));
        }
        let mut out = [T::default(); N];
        out.copy_from_slice(&values);
        Ok(Self(out))
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawParticle {
    pub position: Vec3,
    pub radius: Option<Spanned<f64>>,
    pub density_ratio: Option<Spanned<f64>>,
    pub velocity: Option<Vec3>,
    pub angular_velocity: Option<Vec3>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLattice {
    pub counts: Spanned<Fixed<u32, 3>>,
    pub spacing: Spanned<f64>,
    pub center: Option<Vec3>,
    pub radius: Option<Spanned<f64>>,
    pub density_ratio: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCloud {
    pub count: Spanned<u32>,
    pub cloud_radius: Spanned<f64>,
    pub center: Option<Vec3>,
    pub radius: Option<Spanned<f64>>,
    pub radius_range: Option<Spanned<Fixed<f64, 2>>>,
    pub min_gap: Option<Spanned<f64>>,
    pub seed: Option<u64>,
    pub density_ratio: Option<Spanned<f64>>,
    pub velocity: Option<Vec3>,
    pub angular_velocity: Option<Vec3>,
}
