//! `sediment`: clouds of rigid spheres settling through a viscous fluid in
//! Stokes flow, with Rotne–Prager–Yamakawa hydrodynamic interactions.
//!
//! The physical model is `PHYSICS.md` (shared with the project); the scene
//! format and command line are `INTERFACE.md`. The pipeline:
//! [`scene`] → forces ([`dynamics`]) → [`operator`] (built from [`kernel`]) →
//! [`solver`] → [`output`].

pub mod benchmark;
pub mod cli;
pub mod dynamics;
pub mod error;
pub mod kernel;
pub mod memory;
pub mod neighbors;
pub mod operator;
pub mod output;
pub mod particles;
pub mod plot;
pub mod precondition;
pub mod problem;
pub mod scene;
pub mod simd;
pub mod solver;
pub mod twin_multipole;
pub mod validation;

pub use error::Error;
pub use particles::Particles;
