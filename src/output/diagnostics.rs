//! `DIR/diagnostics.csv`: what the cloud does, a row per frame
//! (docs/SCENES.md): the centroid of the cloud's spheres, its velocity, the
//! radius of gyration about it (the contract's first eight columns), then
//! the cloud radius, the aspect ratio, the spheres in the cloud and those
//! that have left it (docs/MODEL.md §1), the distance fallen in initial
//! cloud radii R₀, the share of the cloud in its core (a torus has none) and
//! the clusters it has broken into.

use super::frames::AppendFile;
use crate::dynamics::simulation::Frame;
use crate::error::Error;
use crate::validation::cloud::CloudShape;
use crate::validation::clusters::{clusters, linking_length};
use std::io::Write;

/// Header of `DIR/diagnostics.csv`; the first eight columns are fixed.
pub const DIAGNOSTICS_HEADER: &str =
    "t,cx,cy,cz,vx,vy,vz,rg,cloud_radius,aspect_ratio,members,left,fallen,core,clusters";

/// The reference a run's rows are measured from: the cloud at t = 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Origin {
    /// Height of the cloud's centroid at t = 0.
    pub height: f64,
    /// The cloud radius R₀ at t = 0.
    pub cloud_radius: f64,
    /// The clusters' linking length, twice the mean spacing at t = 0.
    pub linking: f64,
}

impl Origin {
    /// The origin of a run whose spheres start at `x` (3N).
    pub fn of(x: &[f64]) -> Self {
        let shape = CloudShape::of(x, &vec![0.0; x.len()]);
        Self {
            height: shape.centroid[2],
            cloud_radius: shape.cloud_radius,
            linking: linking_length(shape.members, shape.cloud_radius),
        }
    }

    /// The distance fallen from `height`, in R₀ (0 for a single sphere,
    /// whose cloud radius is 0).
    pub fn fallen(&self, height: f64) -> f64 {
        match self.cloud_radius > 0.0 {
            true => (self.height - height) / self.cloud_radius,
            false => 0.0,
        }
    }
}

/// Appends the row of `frame` to `file`.
pub fn write_diagnostics_row(
    file: &mut AppendFile,
    frame: &Frame,
    origin: &Origin,
) -> Result<(), Error> {
    let s = CloudShape::of(frame.x, frame.v);
    file.append(|out| {
        writeln!(
            out,
            "{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{},{},{:?},{:?},{}",
            frame.t,
            s.centroid[0],
            s.centroid[1],
            s.centroid[2],
            s.velocity[0],
            s.velocity[1],
            s.velocity[2],
            s.gyration_radius,
            s.cloud_radius,
            s.aspect_ratio,
            s.members,
            s.left,
            origin.fallen(s.centroid[2]),
            s.core,
            clusters(frame.x, origin.linking),
        )
    })
}
