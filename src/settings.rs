//! How the mobility is applied and the resistance problem solved: one set of
//! settings, with its defaults stated once, shared by the scene's `[solver]`
//! table, `sediment solve`, `sediment run` and the Python package
//! (docs/SCENES.md, `[solver]`).

use crate::solver::GmresParams;
use serde::{Deserialize, Serialize};

/// `[solver] method`: how a resistance problem (and the inertial model's
/// implicit solves) is solved.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Restarted GMRES on the matrix-free operator.
    Gmres,
    /// Dense LU of the assembled grand mobility: the reference.
    Lu,
}

/// `[solver] far_field`: how the mobility is applied (docs/MODEL.md §8).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FarField {
    /// Every pair summed exactly.
    Exact,
    /// The octree, its opening angle and expansion order chosen for
    /// `accuracy`.
    Tree,
    /// The tree from [`crate::operator::far_field::tree_from`] spheres on
    /// (a size that falls with the asked accuracy), exact sums below.
    Auto,
}

/// The solver settings of one scene or one call.
#[derive(Clone, Debug, PartialEq)]
pub struct SolverSettings {
    /// Dense LU or matrix-free GMRES. Default [`Method::Gmres`].
    pub method: Method,
    /// Exact sums, the tree, or the choice by size. Default [`FarField::Auto`].
    pub far_field: FarField,
    /// Relative 2-norm error of the velocities the tree must meet,
    /// dimensionless, in (0, 1). Default `1e-3`.
    pub accuracy: f64,
    /// GMRES tolerance (relative residual, default `1e-10`), restart length
    /// (default 50) and iteration cap (default 1000): [`GmresParams`].
    pub gmres: GmresParams,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            method: Method::Gmres,
            far_field: FarField::Auto,
            accuracy: 1e-3,
            gmres: GmresParams::default(),
        }
    }
}
