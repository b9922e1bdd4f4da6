//! The time integration of the spheres' motion (docs/MODEL.md §5):
//! the model chosen for a scene, the integrators and the time loop.

pub mod integrate;
pub mod model;
pub mod simulation;
pub mod system;
