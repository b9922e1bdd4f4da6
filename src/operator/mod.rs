//! The grand mobility as a linear operator (docs/MODEL.md §3).
//!
//! Generalised vectors are laid out as all forces, then all torques:
//! `[F_0, F_1, …, F_{N−1}, T_0, …, T_{N−1}]` (3 components each) on input and
//! `[U_0, …, U_{N−1}, Ω_0, …, Ω_{N−1}]` on output. A translation-only operator
//! uses the first 3N entries alone, so the 3N layout is a prefix of the 6N one.

pub mod dense;
pub mod direct;
pub mod far_field;
mod mutual;
pub mod tree;
mod wall_sum;

pub use dense::DenseMobility;
pub use direct::DirectMobility;
pub use far_field::{FarFieldReport, Operator};
pub use tree::{StageSeconds, TreeCounts, TreeMobility, TreeParams};

use crate::solver::LinearOperator;

/// Which blocks of the grand mobility an operator applies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Blocks {
    /// `M^tt` alone, 3N unknowns: torque-free spheres whose angular velocity
    /// is not asked for (docs/MODEL.md §5).
    Translation,
    /// The full 6N grand mobility, translation and rotation.
    TranslationRotation,
}

impl Blocks {
    /// Both blocks with rotation, translation alone without.
    pub fn from_rotation(rotation: bool) -> Self {
        if rotation {
            Self::TranslationRotation
        } else {
            Self::Translation
        }
    }

    /// Number of unknowns for `n` spheres.
    pub fn dim(self, n: usize) -> usize {
        match self {
            Self::Translation => 3 * n,
            Self::TranslationRotation => 6 * n,
        }
    }

    /// Whether the rotation blocks are applied.
    pub fn rotation(self) -> bool {
        self == Self::TranslationRotation
    }
}

/// "Apply the grand mobility to forces and torques": every mobility operator
/// (dense, direct sum, tree) is a linear operator that also says which blocks
/// it applies and to how many spheres.
pub trait Mobility: LinearOperator {
    /// The blocks the operator applies.
    fn blocks(&self) -> Blocks;
    /// The number of spheres.
    fn particles(&self) -> usize;
}
