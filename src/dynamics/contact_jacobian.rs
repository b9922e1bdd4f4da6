//! The contacts' part of the Jacobian of the overdamped equations, and the
//! linear systems of a Rosenbrock–W step with it (docs/MODEL.md §6).
//!
//! For `dx/dt = M(x) F(x)` the stiff part of `∂(MF)/∂x` is `M ∂F_c/∂x`:
//! a contact spring of stiffness k relaxes in a time about `1/(k m)`, m the
//! pair's relative mobility, however dilute the cloud. [`ContactJacobian`]
//! keeps `J = M_B K_B` for groups B of touching spheres: `K_B` the
//! linearised springs ([`linearised_contacts`]) among them, `M_B` the exact
//! grand mobility of the group alone (RPY, symmetric positive definite for
//! any configuration, docs/MODEL.md §3), so `J` has real eigenvalues ≤ 0
//! and `I/(hγ) − J` is invertible for every step. Everything a W-method may
//! leave out is left out: the far field of the contact forces, the motion
//! of the mobility itself, the springs' transverse stiffness.

use crate::error::Error;
use crate::forces::contacts::{LinearisedContact, linearised_contacts};
use crate::operator::{Blocks, DenseMobility};
use crate::particles::Particles;
use crate::solver::SolverError;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

/// The most spheres in one group: a larger cluster of touching spheres is
/// cut into groups of about this size (breadth-first, so a group is a
/// compact piece of the cluster), and the springs between two groups keep
/// only their diagonal blocks. A group's system is a dense 3B × 3B matrix,
/// 2 MB and a few milliseconds to factor at B = 128.
pub const MAX_GROUP: usize = 128;

/// One group of touching spheres and its block `J_B = M_B K_B`.
struct Group {
    /// The spheres, in the group's order.
    spheres: Vec<usize>,
    /// `J_B`, 3B × 3B.
    jacobian: DMatrix<f64>,
}

/// The contact Jacobian of one configuration: zero outside the groups.
pub struct ContactJacobian {
    groups: Vec<Group>,
    /// Zero the y rows and columns (motion confined to the x–z plane).
    planar: bool,
}

impl ContactJacobian {
    /// The Jacobian of the contacts of stiffness `k` among the spheres `p`.
    pub fn at(p: &Particles, k: f64, planar: bool) -> Self {
        let contacts = linearised_contacts(p, k);
        let groups = groups_of(p.len(), &contacts)
            .into_par_iter()
            .map(|spheres| group_jacobian(p, spheres, &contacts, planar))
            .collect();
        Self { groups, planar }
    }

    /// `J = 0`: no contacts modelled.
    pub fn none(planar: bool) -> Self {
        Self {
            groups: Vec::new(),
            planar,
        }
    }

    /// The spheres in contact.
    pub fn spheres(&self) -> usize {
        self.groups.iter().map(|g| g.spheres.len()).sum()
    }

    /// `I/s − J` factored for the step's `s = hγ`.
    pub fn factor(&self, s: f64) -> Result<FactoredStep, Error> {
        let groups = self
            .groups
            .par_iter()
            .map(|g| {
                let dim = g.jacobian.nrows();
                let w = DMatrix::identity(dim, dim) / s - &g.jacobian;
                let lu = w.lu();
                if lu.is_invertible() {
                    Ok((g.spheres.clone(), lu))
                } else {
                    Err(Error::Solver(SolverError::Singular { pivot: 0, dim }))
                }
            })
            .collect::<Result<Vec<_>, Error>>()?;
        Ok(FactoredStep {
            s,
            groups,
            planar: self.planar,
        })
    }
}

/// `I/s − J`, factored: what every stage of a step solves with.
pub struct FactoredStep {
    s: f64,
    groups: Vec<(Vec<usize>, nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>)>,
    planar: bool,
}

impl FactoredStep {
    /// `u` with `(I/s − J) u = r` (3N): `u = s r` outside the groups.
    pub fn solve(&self, r: &[f64]) -> Vec<f64> {
        let mut u: Vec<f64> = r.iter().map(|v| self.s * v).collect();
        let solved: Vec<(usize, DVector<f64>)> = self
            .groups
            .par_iter()
            .enumerate()
            .map(|(g, (spheres, lu))| {
                let rhs = DVector::from_iterator(
                    3 * spheres.len(),
                    spheres
                        .iter()
                        .flat_map(|&k| r[3 * k..3 * k + 3].iter().copied()),
                );
                (g, lu.solve(&rhs).expect("factored as invertible"))
            })
            .collect();
        for (g, x) in solved {
            for (slot, &k) in self.groups[g].0.iter().enumerate() {
                u[3 * k..3 * k + 3].copy_from_slice(&x.as_slice()[3 * slot..3 * slot + 3]);
            }
        }
        if self.planar {
            for c in u.chunks_exact_mut(3) {
                c[1] = 0.0;
            }
        }
        u
    }
}

/// The groups of touching spheres: connected components of the contact
/// graph (a sphere on the floor alone is one), each cut breadth-first into
/// pieces of at most [`MAX_GROUP`].
fn groups_of(n: usize, contacts: &[LinearisedContact]) -> Vec<Vec<usize>> {
    let mut partners = vec![Vec::new(); n];
    let mut touching = vec![false; n];
    for c in contacts {
        touching[c.i] = true;
        if let Some(j) = c.j {
            touching[j] = true;
            partners[c.i].push(j);
            partners[j].push(c.i);
        }
    }
    let mut seen = vec![false; n];
    let mut groups = Vec::new();
    for start in 0..n {
        if seen[start] || !touching[start] {
            continue;
        }
        let mut order = vec![start];
        seen[start] = true;
        let mut head = 0;
        while head < order.len() {
            for &next in &partners[order[head]] {
                if !seen[next] {
                    seen[next] = true;
                    order.push(next);
                }
            }
            head += 1;
        }
        groups.extend(order.chunks(MAX_GROUP).map(<[usize]>::to_vec));
    }
    groups
}

/// `J_B = M_B K_B` of one group.
fn group_jacobian(
    p: &Particles,
    spheres: Vec<usize>,
    contacts: &[LinearisedContact],
    planar: bool,
) -> Group {
    let size = spheres.len();
    let dim = 3 * size;
    let mut slot = std::collections::HashMap::with_capacity(size);
    for (s, &k) in spheres.iter().enumerate() {
        slot.insert(k, s);
    }
    let mut stiffness = DMatrix::<f64>::zeros(dim, dim);
    let mut add = |row: usize, col: usize, sign: f64, g: &[[f64; 3]; 3]| {
        for (r, g_row) in g.iter().enumerate() {
            for (c, v) in g_row.iter().enumerate() {
                stiffness[(3 * row + r, 3 * col + c)] += sign * v;
            }
        }
    };
    for c in contacts {
        let Some(partner) = c.j else {
            // The floor holds its sphere alone.
            if let Some(&i) = slot.get(&c.i) {
                add(i, i, 1.0, &c.stiffness);
            }
            continue;
        };
        match (slot.get(&c.i), slot.get(&partner)) {
            (Some(&i), Some(&j)) => {
                add(i, i, 1.0, &c.stiffness);
                add(j, j, 1.0, &c.stiffness);
                add(i, j, -1.0, &c.stiffness);
                add(j, i, -1.0, &c.stiffness);
            }
            // A spring to another group keeps its diagonal block: the
            // sphere is still held, as if its partner stood still.
            (Some(&i), None) => add(i, i, 1.0, &c.stiffness),
            (None, Some(&j)) => add(j, j, 1.0, &c.stiffness),
            (None, None) => {}
        }
    }
    let members = p.subset(&spheres);
    let mobility = DenseMobility::assemble(&members, Blocks::Translation);
    let m = DMatrix::from_column_slice(dim, dim, &mobility.into_column_major());
    let mut jacobian = m * stiffness;
    if planar {
        for s in 0..size {
            jacobian.row_mut(3 * s + 1).fill(0.0);
            jacobian.column_mut(3 * s + 1).fill(0.0);
        }
    }
    Group { spheres, jacobian }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forces::add_contact_forces;
    use crate::operator::DirectMobility;
    use crate::solver::LinearOperator;

    /// For a pair pressed together along z, `J` is the derivative of the
    /// velocities `M F_c` along the line of centres up to the term `J`
    /// leaves out, the mobility's own change `(∂m/∂r) k δ`: relative to
    /// `m k` that is `δ |∂m/∂r| / m ≈ 10⁻³ · 0.7` at overlap δ = 10⁻³.
    #[test]
    fn pair_jacobian_matches_the_relative_velocity_derivative() {
        let k = 1000.0;
        let at =
            |gap: f64| Particles::from_spheres([([0.0; 3], 1.0), ([0.0, 0.0, 2.0 - gap], 1.0)]);
        let velocity = |p: &Particles| {
            let mut f = vec![0.0; 6];
            add_contact_forces(p, k, &mut f);
            let op = DirectMobility::new(p, Blocks::Translation);
            let mut u = vec![0.0; 6];
            op.apply(&f, &mut u);
            u
        };
        let (p, eps) = (at(1e-3), 1e-7);
        let jacobian = ContactJacobian::at(&p, k, false);
        assert_eq!(jacobian.spheres(), 2);
        let j = &jacobian.groups[0].jacobian;
        // Move sphere 1 up by ε: the relative velocity u_1z − u_0z changes by
        // (J_{5,5} − J_{2,5}) ε.
        let relative = |u: &[f64]| u[5] - u[2];
        let change = (relative(&velocity(&at(1e-3 - eps))) - relative(&velocity(&p))) / eps;
        let predicted = j[(5, 5)] - j[(2, 5)];
        assert!(
            (change - predicted).abs() < 1.5e-3 * predicted.abs(),
            "{change} vs {predicted}"
        );
        // −2k(M_self − M_pair,∥) at contact: ≈ −k · 0.75 for unit spheres.
        assert!(predicted < -700.0 && predicted > -800.0, "{predicted}");
    }

    /// `(I/s − J) u = r` is solved exactly inside a group and is `u = s r`
    /// outside; a chain longer than a group is cut into groups.
    #[test]
    fn solve_inverts_the_step_matrix() {
        let count = MAX_GROUP + 5;
        let mut p = Particles::from_spheres((0..count).map(|k| ([1.95 * k as f64, 0.0, 0.0], 1.0)));
        let far = count + 1;
        p.push([0.0, 50.0, 0.0], 1.0);
        let jacobian = ContactJacobian::at(&p, 1000.0, false);
        assert_eq!(jacobian.groups.len(), 2);
        assert_eq!(jacobian.spheres(), count);
        let s = 0.01;
        let step = jacobian.factor(s).unwrap();
        let r: Vec<f64> = (0..3 * far).map(|i| (i as f64 * 0.37).sin()).collect();
        let u = step.solve(&r);
        for g in &jacobian.groups {
            let uu = DVector::from_iterator(
                3 * g.spheres.len(),
                g.spheres
                    .iter()
                    .flat_map(|&k| u[3 * k..3 * k + 3].iter().copied()),
            );
            let back = &uu / s - &g.jacobian * &uu;
            for (slot, &k) in g.spheres.iter().enumerate() {
                for c in 0..3 {
                    let (got, want) = (back[3 * slot + c], r[3 * k + c]);
                    assert!(
                        (got - want).abs() < 1e-10 * (1.0 + want.abs()),
                        "{got} vs {want}"
                    );
                }
            }
        }
        let lone = 3 * count;
        assert_eq!(
            &u[lone..lone + 3],
            &[s * r[lone], s * r[lone + 1], s * r[lone + 2]]
        );
    }
}
