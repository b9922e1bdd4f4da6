//! The external forces on the spheres (docs/MODEL.md §7): buoyant
//! weights and soft contacts, or loads read from a file. Both the instant problems ([`crate::problem`])
//! and the equations of motion ([`crate::dynamics`]) take them from here.

pub mod contacts;
pub mod loads;

pub use contacts::{ContactStats, add_contact_forces};
pub use loads::{Loads, read_loads};

use crate::particles::Particles;
use crate::scene::Scene;

/// Buoyant weight of every sphere as a 3N force vector (on the fluid),
/// `F_g,k = −a_k³ (γ_k − 1)/|γ_ref − 1| ẑ` in units of the reference
/// sphere's buoyant weight (docs/MODEL.md §2). The magnitude
/// `|γ_ref − 1|` is the unit: a reference sphere lighter than the fluid
/// (γ_ref < 1) rises, and a sphere heavier than the fluid still sinks.
pub fn weights(radius: &[f64], density_ratio: &[f64], reference_density_ratio: f64) -> Vec<f64> {
    let unit = (reference_density_ratio - 1.0).abs();
    let mut f = vec![0.0; 3 * radius.len()];
    for (k, (a, gamma)) in radius.iter().zip(density_ratio).enumerate() {
        f[3 * k + 2] = -a * a * a * (gamma - 1.0) / unit;
    }
    f
}

/// The external forces of a scene at any configuration of its spheres:
/// the weights (fixed: radii and densities do not change) and, when the
/// scene has them, the contact springs of stiffness `k`.
#[derive(Clone, Debug)]
pub struct ExternalForces {
    weights: Vec<f64>,
    /// Contact stiffness, or `None` without contacts.
    stiffness: Option<f64>,
}

impl ExternalForces {
    /// The forces the scene's `[physics]` asks for.
    pub fn of_scene(scene: &Scene) -> Self {
        Self {
            weights: scene.weights(),
            stiffness: scene.physics.contacts.then_some(scene.physics.stiffness),
        }
    }

    /// Weights plus contacts on the spheres `p` (3N), with what the contacts
    /// did.
    pub fn at(&self, p: &Particles) -> (Vec<f64>, ContactStats) {
        let mut f = self.weights.clone();
        let stats = match self.stiffness {
            Some(k) => add_contact_forces(p, k, &mut f),
            None => ContactStats::default(),
        };
        (f, stats)
    }
}
