//! The fluid the spheres are in (docs/MODEL.md §11): unbounded, or bounded
//! below by one no-slip plane wall, the floor. The floor adds the image
//! terms of [`crate::kernel::wall`] to every mobility and a contact spring
//! on the overlap of each sphere with the plane ([`crate::forces`]).

use serde::Serialize;

/// Unbounded fluid or a floor.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Domain {
    /// Fluid everywhere.
    #[default]
    Unbounded,
    /// Fluid above the plane `z = floor`, no slip on it.
    Floor {
        /// Height of the plane.
        z: f64,
    },
}

impl Domain {
    /// The floor's height, if there is one.
    pub fn floor(&self) -> Option<f64> {
        match *self {
            Self::Unbounded => None,
            Self::Floor { z } => Some(z),
        }
    }

    /// What a summary says of the domain.
    pub fn describe(&self) -> String {
        match *self {
            Self::Unbounded => "unbounded fluid".into(),
            Self::Floor { z } => format!("a no-slip floor at z = {z}"),
        }
    }
}

/// How a sphere overlapping the floor (`h < a`) is evaluated, which the
/// model proper excludes (docs/MODEL.md §11): its wall terms at `h = a`,
/// and its rows and columns of the whole mobility scaled by `d = h/a`
/// (RigidMultiblobsWall's remedy, applied on both sides as `D M D` so the
/// mobility stays symmetric and positive semidefinite). `h` is clamped to
/// `[0, a]`: a centre below the floor does not move.
pub fn wall_height_and_damping(h: f64, a: f64) -> (f64, f64) {
    if h >= a {
        (h, 1.0)
    } else {
        (a, (h / a).max(0.0))
    }
}
