//! The right-hand sides of the equations of motion: forces on a
//! configuration ([`crate::forces`]) and the mobility products that turn
//! them into velocities (docs/MODEL.md §5).

use crate::forces::ExternalForces;
use crate::operator::far_field::FarFieldChoice;
use crate::operator::{Blocks, Operator, TreeMobility};
use crate::particles::Particles;
use crate::scene::Scene;
use crate::solver::LinearOperator;
use serde::Serialize;
use std::sync::Mutex;

/// Counters of the work done, for the run summary.
#[derive(Clone, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct WorkStats {
    /// Mobility operators built (one per configuration visited).
    pub operators: u64,
    /// Mobility products (one per right-hand side, plus solver iterations).
    pub products: u64,
    /// GMRES iterations, summed over all solves.
    pub gmres_iterations: u64,
    /// The most GMRES iterations of any one solve.
    pub gmres_max_iterations: u64,
    /// Largest contact overlap δ of any accepted state, in a_ref.
    pub max_overlap: f64,
}

/// A scene's spheres as the equations of motion see them: fixed radii and
/// weights, positions supplied by the integrator as one 3N vector
/// `[x_0, y_0, z_0, x_1, …]`.
pub struct System<'a> {
    /// The scene the spheres come from.
    pub scene: &'a Scene,
    forces: ExternalForces,
    /// Spheres confined to the x–z plane (thesis §4.6).
    planar: bool,
    /// Exact sums or the tree, as chosen for the run.
    far_field: FarFieldChoice,
    /// The tree the far-field choice built and checked at the scene's
    /// starting positions, kept for the first use at exactly those
    /// positions (a tree is a deterministic function of them, so this
    /// changes no bit of the run).
    first_tree: Mutex<Option<TreeMobility>>,
}

impl<'a> System<'a> {
    /// The system of `scene` with the far field `far_field` and the operator
    /// that choice built at the scene's positions.
    pub fn new(scene: &'a Scene, far_field: FarFieldChoice, first: Operator) -> Self {
        let first_tree = match first {
            Operator::Tree(tree) => Some(tree),
            Operator::Direct(_) => None,
        };
        Self {
            scene,
            forces: ExternalForces::of_scene(scene),
            planar: scene.physics.two_dimensional,
            far_field,
            first_tree: Mutex::new(first_tree),
        }
    }

    /// The far field of the run.
    pub fn far_field(&self) -> &FarFieldChoice {
        &self.far_field
    }

    /// The tree of a step (or of one product) at positions `x` with
    /// `blocks`: the one built for the far-field choice when `x` are the
    /// scene's starting positions, a new one otherwise; `None` with exact
    /// sums.
    pub fn step_tree(&self, x: &[f64], blocks: Blocks) -> Option<TreeMobility> {
        if !self.far_field.is_tree() {
            return None;
        }
        let mut first = self.first_tree.lock().unwrap_or_else(|e| e.into_inner());
        if first
            .as_ref()
            .is_some_and(|t| t.blocks() == blocks && self.at_start(x))
        {
            return first.take();
        }
        drop(first);
        self.far_field.step_tree(&self.particles(x), blocks)
    }

    /// Whether `x` are exactly the scene's starting positions.
    fn at_start(&self, x: &[f64]) -> bool {
        let p = &self.scene.particles;
        (0..p.len()).all(|k| x[3 * k] == p.x[k] && x[3 * k + 1] == p.y[k] && x[3 * k + 2] == p.z[k])
    }

    /// Number of spheres.
    pub fn len(&self) -> usize {
        self.scene.len()
    }

    /// Whether there are no spheres.
    pub fn is_empty(&self) -> bool {
        self.scene.is_empty()
    }

    /// The spheres at positions `x`.
    pub fn particles(&self, x: &[f64]) -> Particles {
        Particles::from_spheres(
            self.scene
                .particles
                .radius
                .iter()
                .enumerate()
                .map(|(k, &a)| ([x[3 * k], x[3 * k + 1], x[3 * k + 2]], a)),
        )
    }

    /// External forces on the spheres `p` (weights plus contacts): 3N.
    pub fn external_forces(&self, p: &Particles) -> Vec<f64> {
        self.forces.at(p).0
    }

    /// Zeroes the components that leave the x–z plane: y for velocities
    /// (`translation`), x and z for angular velocities.
    pub fn confine(&self, v: &mut [f64], translation: bool) {
        if self.planar {
            for c in v.chunks_exact_mut(3) {
                if translation {
                    c[1] = 0.0;
                } else {
                    c[0] = 0.0;
                    c[2] = 0.0;
                }
            }
        }
    }

    /// Overdamped velocities `U = M^tt F` at `x` (docs/MODEL.md §5: torque-free
    /// spheres, so translation needs no rotation blocks), with the step's
    /// tree refitted to `x` when one is given.
    pub fn overdamped_velocity(
        &self,
        x: &[f64],
        step: Option<&TreeMobility>,
        stats: &mut WorkStats,
    ) -> Vec<f64> {
        let p = self.particles(x);
        let f = self.external_forces(&p);
        let op = self.far_field.stage_operator(step, &p, Blocks::Translation);
        let mut u = vec![0.0; f.len()];
        op.apply(&f, &mut u);
        stats.operators += 1;
        stats.products += 1;
        self.confine(&mut u, true);
        u
    }

    /// Overdamped angular velocities `Ω = M^rt F` at `x`, asked for only
    /// when rotation is modelled (one 6N product).
    pub fn overdamped_angular_velocity(&self, x: &[f64], stats: &mut WorkStats) -> Vec<f64> {
        let p = self.particles(x);
        let n = p.len();
        let mut f = self.external_forces(&p);
        f.resize(6 * n, 0.0);
        let op = match self.step_tree(x, Blocks::TranslationRotation) {
            Some(tree) => Operator::Tree(tree),
            None => self.far_field.operator(&p, Blocks::TranslationRotation),
        };
        let mut u = vec![0.0; 6 * n];
        op.apply(&f, &mut u);
        stats.operators += 1;
        stats.products += 1;
        let mut w = u.split_off(3 * n);
        self.confine(&mut w, false);
        w
    }

    /// The largest overlap at `x`: δ = a_i + a_j − r in a_ref, and δ as a
    /// fraction of the smaller sphere's radius (≥ 1: one centre has reached
    /// the other sphere's surface, a runaway).
    pub fn worst_overlap(&self, x: &[f64]) -> (f64, f64) {
        let p = self.particles(x);
        crate::neighbors::overlapping_pairs(&p, 1.0)
            .iter()
            .map(|o| {
                let delta = p.radius[o.i] + p.radius[o.j] - o.distance;
                (delta, delta / p.radius[o.i].min(p.radius[o.j]))
            })
            .fold((0.0, 0.0), |(d, f), (d2, f2)| (d.max(d2), f.max(f2)))
    }
}
