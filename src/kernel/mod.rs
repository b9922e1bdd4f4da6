//! The hydrodynamic kernel: Rotne–Prager–Yamakawa blocks as pure functions.
//!
//! Every consumer of the mobility (dense assembly, the matrix-free direct
//! sum, the tree's near field, the far-field checks and the flow field)
//! takes its physics from here, so the reference and the fast paths compute
//! the same thing by construction.

pub mod apply;
pub mod rpy;
pub mod wall;

pub use apply::{add_pair_velocity, field_velocity};
pub use rpy::{
    OffsetCoefficients, PairCoefficients, far, far_for_offset, pair, self_rotation,
    self_translation,
};
