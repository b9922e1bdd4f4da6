//! The right-hand sides of the equations of motion: forces on a
//! configuration ([`crate::forces`]) and the mobility products that turn
//! them into velocities (docs/MODEL.md §5).

use super::contact_jacobian::ContactJacobian;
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
    /// Trees built for the steps after the first (a tree serves steps
    /// while it meets the asked accuracy).
    #[serde(default)]
    pub trees_rebuilt: u64,
    /// The most overlapping pairs of any accepted state.
    #[serde(default)]
    pub max_contact_pairs: u64,
    /// Largest overlap of a sphere with the floor in any accepted state,
    /// as a share of its radius.
    #[serde(default)]
    pub max_floor_overlap: f64,
    /// Steps within their error tolerance rejected because they went too
    /// far past a contact's onset ([`System::onset_overlap`]).
    #[serde(default)]
    pub onset_rejections: u64,
}

/// The contacts of one step ([`System::step_contacts`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepContacts {
    /// Spheres touch at the step's start.
    pub touching: bool,
    /// The same pairs touch at its predicted end: the largest bound
    /// `k (1/a_i + 1/a_j)` on their springs' relaxation rate.
    pub lasting_rate: Option<f64>,
}

/// A tree kept from step to step, and the positions it was built at.
struct KeptTree {
    anchor: Vec<f64>,
    tree: TreeMobility,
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
    /// The tree the steps use, with the positions it was built at: the
    /// one the far-field choice built and checked at the scene's starting
    /// positions, until the spheres have moved too far for it.
    kept: Mutex<Option<KeptTree>>,
}

impl<'a> System<'a> {
    /// The system of `scene` with the far field `far_field` and the operator
    /// that choice built at the scene's positions.
    pub fn new(scene: &'a Scene, far_field: FarFieldChoice, first: Operator) -> Self {
        let kept = match first {
            Operator::Tree(tree) => Some(KeptTree {
                anchor: scene.particles.positions(),
                tree,
            }),
            Operator::Direct(_) => None,
        };
        Self {
            scene,
            forces: ExternalForces::of_scene(scene),
            planar: scene.physics.two_dimensional,
            far_field,
            kept: Mutex::new(kept),
        }
    }

    /// The far field of the run.
    pub fn far_field(&self) -> &FarFieldChoice {
        &self.far_field
    }

    /// The tree of a step from positions `x` with `blocks` (docs/MODEL.md
    /// §6), `None` with exact sums, and whether it was built for this step.
    /// `anchor` holds where the run's current tree was built (`None`: the
    /// scene's starting positions). That tree, refitted, serves while it
    /// still meets the asked accuracy at `x`
    /// ([`FarFieldChoice::still_accurate`]); then a new one is built at `x`
    /// and `anchor` moves there. The tree is a deterministic function of
    /// its anchor, so a run resumed with its anchor repeats the
    /// uninterrupted run exactly.
    pub fn step_tree(
        &self,
        x: &[f64],
        blocks: Blocks,
        anchor: &mut Option<Vec<f64>>,
    ) -> Option<(TreeMobility, bool)> {
        if !self.far_field.is_tree() {
            return None;
        }
        let mut kept = self.kept.lock().unwrap_or_else(|e| e.into_inner());
        let start = anchor
            .clone()
            .unwrap_or_else(|| self.scene.particles.positions());
        let current = kept
            .as_ref()
            .is_some_and(|k| k.tree.blocks() == blocks && k.anchor == start);
        if !current {
            let tree = self.far_field.step_tree(&self.particles(&start), blocks)?;
            *kept = Some(KeptTree {
                anchor: start,
                tree,
            });
        }
        let k = kept.as_ref().expect("kept above");
        if k.anchor == x || self.far_field.still_accurate(&k.tree, &self.particles(x)) {
            return Some((k.tree.clone(), false));
        }
        let tree = self.far_field.step_tree(&self.particles(x), blocks)?;
        *kept = Some(KeptTree {
            anchor: x.to_vec(),
            tree: tree.clone(),
        });
        *anchor = Some(x.to_vec());
        Some((tree, true))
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
        .in_domain(self.scene.particles.domain)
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
        let op = self.far_field.operator(&p, Blocks::TranslationRotation);
        let mut u = vec![0.0; 6 * n];
        op.apply(&f, &mut u);
        stats.operators += 1;
        stats.products += 1;
        let mut w = u.split_off(3 * n);
        self.confine(&mut w, false);
        w
    }

    /// The contacts' Jacobian at `x` (docs/MODEL.md §6): empty without
    /// contacts.
    pub fn contact_jacobian(&self, x: &[f64]) -> ContactJacobian {
        if !self.scene.physics.contacts {
            return ContactJacobian::none(self.planar);
        }
        let k = self.scene.physics.stiffness;
        ContactJacobian::at(&self.particles(x), k, self.planar)
    }

    /// The contacts of a step of size `h` from `x` (docs/MODEL.md §6):
    /// whether spheres touch (each other or the floor) at `x`, and, when
    /// the same contacts hold at the Euler prediction `x + h u` (`u` the
    /// velocities at `x`), the largest `k (1/a_i + 1/a_j)` over them (`k/a_i`
    /// on the floor), a bound on the springs' relaxation rate `k m` (m ≤ the
    /// sum of the self-mobilities, which the floor only lowers).
    pub fn step_contacts(&self, x: &[f64], u: &[f64], h: f64) -> StepContacts {
        if !self.scene.physics.contacts {
            return StepContacts::default();
        }
        let contacts = |x: &[f64]| -> Vec<(usize, Option<usize>)> {
            self.contacts(x)
                .into_iter()
                .map(|(i, j, _)| (i, j))
                .collect()
        };
        let now = contacts(x);
        if now.is_empty() {
            return StepContacts::default();
        }
        let predicted: Vec<f64> = x.iter().zip(u).map(|(x, u)| x + h * u).collect();
        let a = &self.scene.particles.radius;
        let k = self.scene.physics.stiffness;
        let lasting_rate = (now == contacts(&predicted)).then(|| {
            now.iter()
                .map(|&(i, j)| k * (1.0 / a[i] + j.map_or(0.0, |j| 1.0 / a[j])))
                .fold(0.0, f64::max)
        });
        StepContacts {
            touching: true,
            lasting_rate,
        }
    }

    /// The overlaps at `x`: the largest δ = a_i + a_j − r in a_ref, the
    /// largest δ as a fraction of the smaller sphere's radius (≥ 1: one
    /// centre has reached the other sphere's surface, a runaway), and the
    /// number of overlapping pairs.
    pub fn overlaps(&self, x: &[f64]) -> (f64, f64, usize) {
        let p = self.particles(x);
        let pairs = crate::neighbors::overlapping_pairs(&p, 1.0);
        let (delta, fraction) = pairs
            .iter()
            .map(|o| {
                let delta = p.radius[o.i] + p.radius[o.j] - o.distance;
                (delta, delta / p.radius[o.i].min(p.radius[o.j]))
            })
            .fold((0.0f64, 0.0f64), |(d, f), (d2, f2)| (d.max(d2), f.max(f2)));
        (delta, fraction, pairs.len())
    }

    /// The deepest contact at positions `end` that was not there at `start`,
    /// as a share of the smaller radius (of the sphere's radius for the
    /// floor): how far a step went past a contact's onset, which the error
    /// estimate of an explicit step does not see (docs/MODEL.md §6). Zero
    /// without contacts.
    pub fn onset_overlap(&self, start: &[f64], end: &[f64]) -> f64 {
        if !self.scene.physics.contacts {
            return 0.0;
        }
        let before: std::collections::HashSet<(usize, Option<usize>)> = self
            .contacts(start)
            .into_iter()
            .map(|(i, j, _)| (i, j))
            .collect();
        self.contacts(end)
            .into_iter()
            .filter(|(i, j, _)| !before.contains(&(*i, *j)))
            .map(|(_, _, share)| share)
            .fold(0.0, f64::max)
    }

    /// Every contact at positions `x`: the overlapping pairs `(i, Some(j))`
    /// and the spheres on the floor `(i, None)`, each with its overlap as a
    /// share of the smaller radius (of the sphere's, on the floor).
    fn contacts(&self, x: &[f64]) -> Vec<(usize, Option<usize>, f64)> {
        let p = self.particles(x);
        let a = &p.radius;
        crate::neighbors::overlapping_pairs(&p, 1.0)
            .iter()
            .map(|o| {
                (
                    o.i,
                    Some(o.j),
                    (a[o.i] + a[o.j] - o.distance) / a[o.i].min(a[o.j]),
                )
            })
            .chain(
                crate::forces::contacts::floor_overlaps(&p)
                    .map(|(i, delta)| (i, None, delta / a[i])),
            )
            .collect()
    }

    /// The largest overlap of a sphere with the floor at positions `x`, as
    /// a share of its radius, `(a − h)/a` (0 without a floor or overlap).
    pub fn floor_overlap(&self, x: &[f64]) -> f64 {
        let p = self.particles(x);
        crate::forces::contacts::floor_overlaps(&p)
            .map(|(i, delta)| delta / p.radius[i])
            .fold(0.0, f64::max)
    }
}
