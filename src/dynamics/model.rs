//! Which physics a scene needs (docs/MODEL.md §5), decided once and reported.

use crate::scene::{Inertia, Scene};
use serde::Serialize;

/// `inertia = "auto"` takes the overdamped model when every sphere's Stokes
/// number is below this: the inertial results then differ from the
/// overdamped ones by O(St) < 1%, below the RPY approximation's own error
/// at contact (docs/MODEL.md §5).
pub const AUTO_STOKES_THRESHOLD: f64 = 1e-2;

/// The dynamics chosen for a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Dynamics {
    /// `dx/dt = U = M F`: particle inertia neglected.
    Overdamped,
    /// `St dV/dt = F_ext + F^h(V)` (and `J dΩ/dt = T^h` with rotation).
    Inertial,
}

/// The model of a run and why it was chosen.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Model {
    /// Overdamped or inertial.
    pub dynamics: Dynamics,
    /// Angular velocities computed (and, when inertial, rotational inertia).
    pub rotation: bool,
    /// Largest Stokes number of any sphere.
    pub max_stokes: f64,
    /// One sentence: what was chosen and why.
    pub reason: String,
}

/// Translational Stokes number of every sphere (velocity relaxation time in
/// time units, mass plus added mass): `St_k = a_k³ (γ_k + ½) Re / 9`
/// (docs/MODEL.md §2, which writes it as `St · a_k³ (γ_k + ½)/(γ_ref + ½)`).
pub fn stokes_numbers(scene: &Scene) -> Vec<f64> {
    let re = scene.fluid.reynolds;
    scene
        .particles
        .radius
        .iter()
        .zip(&scene.density_ratio)
        .map(|(a, g)| a * a * a * (g + 0.5) * re / 9.0)
        .collect()
}

/// Rotational inertia of every sphere in scene units:
/// `J_k = (2/5) γ_k a_k⁵ Re / 9` (no added moment of inertia; docs/MODEL.md §2).
pub fn rotational_inertia(scene: &Scene) -> Vec<f64> {
    let re = scene.fluid.reynolds;
    scene
        .particles
        .radius
        .iter()
        .zip(&scene.density_ratio)
        .map(|(a, g)| 0.4 * g * a.powi(5) * re / 9.0)
        .collect()
}

impl Model {
    /// The model for `scene` (its `[physics] inertia` and `rotation`).
    pub fn choose(scene: &Scene) -> Self {
        let max_stokes = stokes_numbers(scene).into_iter().fold(0.0, f64::max);
        let rotation = scene.physics.rotation;
        let (dynamics, reason) = match scene.physics.inertia {
            Inertia::Overdamped => (
                Dynamics::Overdamped,
                "asked for: inertia = \"overdamped\"".to_owned(),
            ),
            Inertia::Inertial => (
                Dynamics::Inertial,
                "asked for: inertia = \"inertial\"".to_owned(),
            ),
            Inertia::Auto if max_stokes < AUTO_STOKES_THRESHOLD => (
                Dynamics::Overdamped,
                format!(
                    "auto: overdamped, since the largest Stokes number {max_stokes:.2e} is below \
                     {AUTO_STOKES_THRESHOLD:e} (inertia would change velocities by O(St))"
                ),
            ),
            Inertia::Auto => (
                Dynamics::Inertial,
                format!(
                    "auto: inertial, since the largest Stokes number {max_stokes:.2e} reaches \
                     {AUTO_STOKES_THRESHOLD:e}"
                ),
            ),
        };
        Self {
            dynamics,
            rotation,
            max_stokes,
            reason,
        }
    }
}
