//! The right-hand sides of the equations of motion: forces on a
//! configuration (weights and contacts) and the mobility products that turn
//! them into velocities (PHYSICS.md §5, §7).

use super::contacts::add_contact_forces;
use crate::operator::{Blocks, DirectMobility, Operator, TreeMobility, TreeParams};
use crate::particles::Particles;
use crate::scene::Scene;
use crate::solver::LinearOperator;
use serde::Serialize;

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
    pub scene: &'a Scene,
    weights: Vec<f64>,
    /// Spheres confined to the x–z plane (thesis §4.6).
    planar: bool,
    /// The far-field tree's parameters, when the run uses it.
    tree: Option<TreeParams>,
}

impl<'a> System<'a> {
    pub fn new(scene: &'a Scene, tree: Option<TreeParams>) -> Self {
        Self {
            scene,
            weights: scene.weights(),
            planar: scene.physics.two_dimensional,
            tree,
        }
    }

    /// The mobility operator of the spheres `p`: exact pair sums, or the
    /// tree with the run's parameters.
    pub fn operator(&self, p: &Particles, blocks: Blocks) -> Operator {
        match self.tree {
            Some(params) => Operator::Tree(TreeMobility::new(p, blocks, params)),
            None => Operator::Direct(DirectMobility::new(p, blocks)),
        }
    }

    pub fn len(&self) -> usize {
        self.scene.len()
    }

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
        let mut f = self.weights.clone();
        if self.scene.physics.contacts {
            add_contact_forces(p, self.scene.physics.stiffness, &mut f);
        }
        f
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

    /// The tree of one time step, built at its starting positions `x` and
    /// refitted at every stage ([`TreeMobility::refit`]) so that the stages
    /// see one smooth velocity field; `None` with exact pair sums.
    pub fn step_tree(&self, x: &[f64]) -> Option<TreeMobility> {
        self.tree
            .map(|params| TreeMobility::new(&self.particles(x), Blocks::Translation, params))
    }

    /// Overdamped velocities `U = M^tt F` at `x` (PHYSICS.md §5: torque-free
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
        let op = match step {
            Some(tree) => Operator::Tree(tree.refit(&p)),
            None => self.operator(&p, Blocks::Translation),
        };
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
        let op = self.operator(&p, Blocks::TranslationRotation);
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
