//! The time integration of the spheres' motion (docs/MODEL.md §5):
//! the model chosen for a scene, the integrators and the time loop.

pub mod contact_jacobian;
pub mod integrate;
pub mod model;
pub mod rosenbrock;
pub mod simulation;
pub mod system;
