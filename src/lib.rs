//! `sediment`: clouds of rigid spheres settling through a viscous fluid in
//! Stokes flow, with Rotne–Prager–Yamakawa hydrodynamic interactions.
//!
//! The physical model is `docs/MODEL.md`; the scene format, the command
//! line and the Python contract are `docs/SCENES.md`. The pipeline:
//! [`scene`] → [`forces`] → [`operator`] (built from [`kernel`], far field
//! chosen by [`operator::far_field`]) → [`solver`] → [`dynamics`] →
//! [`output`].
//!
//! This crate is the library: physics and numerics, no terminal, no plots.
//! The `sediment` program (default feature `cli`) adds the command line,
//! the benchmark report and the plots.

#![warn(missing_docs)]

pub mod domain;
pub mod dynamics;
pub mod error;
pub mod forces;
pub mod kernel;
pub mod memory;
pub mod neighbors;
pub mod operator;
pub mod output;
pub mod particles;
pub mod precondition;
pub mod problem;
pub mod ranks;
pub mod resistance;
pub mod runner;
pub mod scene;
pub mod settings;
pub mod simd;
pub mod solver;
pub mod threads;
pub mod validation;

pub use error::Error;
pub use particles::Particles;
pub use settings::SolverSettings;
