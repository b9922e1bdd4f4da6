//! The multipoles of a cell and their expansions at targets. The
//! expansions about a node centre `c`, with `R = x_i − c`,
//! `d_j = x_j − c` and the source moments `F = Σ F_j`, `A = Σ a_j² F_j`,
//! `Q = Σ F_j d_jᵀ`, `QA = Σ a_j² F_j d_jᵀ` (order 1), `O = Σ F_j d_j d_jᵀ`
//! (order 2), `T = Σ T_j`, from docs/MODEL.md §3 written as
//! `M^tt = ¾ [G(r) + (a_i² + a_j²)/3 D(r)]`, `G(r) = I/r + r rᵀ/r³`,
//! `D(r) = I/r³ − 3 r rᵀ/r⁵`:
//!
//! ```text
//! U_i += ¾ G(R) F + ¼ a_i² D(R) F + ¼ D(R) A − ¾ ∂_k G(R) Q_·k     (order 1)
//!        − ¼ ∂_k D(R) (a_i² Q + QA)_·k                               (order 1)
//!        + ⅜ ∂_k∂_l G(R) O_·kl                                       (order 2)
//!        + ¾ (T × R)/R³
//! Ω_i += ¾ (F × R)/R³ − ¾ [e(Q)/R³ − 3 ((Q R) × R)/R⁵]             (order 1)
//!        + ⅜ [3 R (R·T)/R⁵ − T/R³]
//! ```
//!
//! with `e(Q)_a = ε_abm Q_bm` and
//! `∂_k G_ab Q_bk = [(Qᵀ − Q) R + R tr Q]_a / R³ − 3 R_a (Rᵀ Q R) / R⁵`.
//! The torque terms are kept at order 0: torques vanish in sedimentation and
//! their couplings decay a power of `r` faster than the force's.

use super::octree::{Node, add_scaled, sub};
use crate::simd::Real;
use rayon::prelude::*;

/// Moments of one node's loads about its centre.
#[derive(Clone, Copy, Default)]
pub(super) struct Moments {
    f: [f64; 3],
    a2f: [f64; 3],
    /// `Q[b][k] = Σ F_b d_k`.
    q: [[f64; 3]; 3],
    /// `QA[b][k] = Σ a_j² F_b d_k`.
    qa: [[f64; 3]; 3],
    /// `O[b][kl] = Σ F_b d_k d_l`, the symmetric `kl` packed as
    /// xx, yy, zz, xy, xz, yz.
    o: [[f64; 6]; 3],
    /// `S_b = O_bkk` and `2 X_a − S_a`, `X_a = O_bba` (see [`quadrupole`]).
    trace_o: [f64; 3],
    x_minus_s: [f64; 3],
    t: [f64; 3],
}

/// Moments of every node of `nodes` (over the sorted spheres `x`, `a`) for
/// the sorted loads `f` (and `t`), up to `order`.
pub(super) fn node_moments(
    nodes: &[Node],
    x: &[[f64; 3]],
    a: &[f64],
    order: u8,
    f: &[[f64; 3]],
    t: &[[f64; 3]],
) -> Vec<Moments> {
    let order1 = order >= 1;
    let order2 = order >= 2;
    nodes
        .par_iter()
        .map(|node| {
            let mut m = Moments::default();
            for j in node.start..node.end {
                let fj = f[j];
                add_scaled(&mut m.f, 1.0, fj);
                add_scaled(&mut m.a2f, a[j] * a[j], fj);
                if order1 {
                    let d = sub(x[j], node.centre);
                    let a2 = a[j] * a[j];
                    for (k, fb) in fj.iter().enumerate() {
                        add_scaled(&mut m.q[k], *fb, d);
                        add_scaled(&mut m.qa[k], a2 * fb, d);
                    }
                    if order2 {
                        let dd = [
                            d[0] * d[0],
                            d[1] * d[1],
                            d[2] * d[2],
                            d[0] * d[1],
                            d[0] * d[2],
                            d[1] * d[2],
                        ];
                        for (row, fb) in m.o.iter_mut().zip(fj) {
                            for (o, p) in row.iter_mut().zip(dd) {
                                *o += fb * p;
                            }
                        }
                    }
                }
                if !t.is_empty() {
                    add_scaled(&mut m.t, 1.0, t[j]);
                }
            }
            if order2 {
                let o = &m.o;
                m.trace_o = [0, 1, 2].map(|b| o[b][0] + o[b][1] + o[b][2]);
                // X_a = Σ_b O_bba: O_xxa + O_yya + O_zza.
                let x = [
                    o[0][0] + o[1][3] + o[2][4],
                    o[0][3] + o[1][1] + o[2][5],
                    o[0][4] + o[1][5] + o[2][2],
                ];
                m.x_minus_s = [0, 1, 2].map(|a| 2.0 * x[a] - m.trace_o[a]);
            }
            m
        })
        .collect()
}

/// Adds the expansion of `node` (moments `m`) at [`WIDTH`] targets at
/// once (positions `x`, radii `a`, lane by lane) to `u` and `w`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn expand<V: Real>(
    node: &Node,
    m: &Moments,
    order: u8,
    rotation: bool,
    x: [V; 3],
    a: V,
    u: &mut [V; 3],
    w: &mut [V; 3],
) {
    let c = splat3::<V>(node.centre);
    let r = [x[0] - c[0], x[1] - c[1], x[2] - c[2]];
    let r2 = vdot(r, r);
    let inv = r2.inv_sqrt();
    let inv2 = inv * inv;
    let inv3 = inv * inv2;
    let inv5 = inv3 * inv2;
    let f = splat3::<V>(m.f);
    let a2f = splat3::<V>(m.a2f);
    let a2 = a * a;
    let rf = vdot(r, f);
    let ra = vdot(r, a2f);
    // ¾ G F + ¼ a_i² D F + ¼ D A.
    vadd_scaled(u, V::splat(0.75) * inv + V::splat(0.25) * a2 * inv3, f);
    vadd_scaled(
        u,
        V::splat(0.75) * rf * inv3 - V::splat(0.75) * a2 * rf * inv5 - V::splat(0.75) * ra * inv5,
        r,
    );
    vadd_scaled(u, V::splat(0.25) * inv3, a2f);
    let q = splat33::<V>(&m.q);
    let qr = [vdot(q[0], r), vdot(q[1], r), vdot(q[2], r)];
    if order >= 1 {
        // −¾ ∂_k G Q: ((Qᵀ − Q) R + R tr Q)/R³ − 3 R (Rᵀ Q R)/R⁵.
        let qtr = transpose_times(&q, r);
        let trace = q[0][0] + q[1][1] + q[2][2];
        let rqr = vdot(r, qr);
        for c in 0..3 {
            u[c] = u[c]
                - V::splat(0.75)
                    * ((qtr[c] - qr[c] + r[c] * trace) * inv3 - V::splat(3.0) * r[c] * rqr * inv5);
        }
        dipole_of_size_terms(m, a2, r, inv2, inv5, u);
    }
    if order >= 2 {
        quadrupole(m, r, inv2, inv3, inv5, u);
    }
    if rotation {
        let t = splat3::<V>(m.t);
        vadd_scaled(u, V::splat(0.75) * inv3, vcross(t, r));
        vadd_scaled(w, V::splat(0.75) * inv3, vcross(f, r));
        if order >= 1 {
            let e = [q[1][2] - q[2][1], q[2][0] - q[0][2], q[0][1] - q[1][0]];
            vadd_scaled(w, -V::splat(0.75) * inv3, e);
            vadd_scaled(w, V::splat(2.25) * inv5, vcross(qr, r));
        }
        vadd_scaled(w, V::splat(1.125) * vdot(r, t) * inv5, r);
        vadd_scaled(w, -V::splat(0.375) * inv3, t);
    }
}

#[inline(always)]
fn splat3<V: Real>(v: [f64; 3]) -> [V; 3] {
    [V::splat(v[0]), V::splat(v[1]), V::splat(v[2])]
}

#[inline(always)]
fn splat33<V: Real>(m: &[[f64; 3]; 3]) -> [[V; 3]; 3] {
    [splat3(m[0]), splat3(m[1]), splat3(m[2])]
}

#[inline(always)]
fn vdot<V: Real>(a: [V; 3], b: [V; 3]) -> V {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
fn vcross<V: Real>(a: [V; 3], b: [V; 3]) -> [V; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline(always)]
fn vadd_scaled<V: Real>(out: &mut [V; 3], c: V, v: [V; 3]) {
    out[0] = c.mul_add(v[0], out[0]);
    out[1] = c.mul_add(v[1], out[1]);
    out[2] = c.mul_add(v[2], out[2]);
}

/// `Mᵀ r`.
#[inline(always)]
fn transpose_times<V: Real>(m: &[[V; 3]; 3], r: [V; 3]) -> [V; 3] {
    [
        m[0][0] * r[0] + m[1][0] * r[1] + m[2][0] * r[2],
        m[0][1] * r[0] + m[1][1] * r[1] + m[2][1] * r[2],
        m[0][2] * r[0] + m[1][2] * r[1] + m[2][2] * r[2],
    ]
}

/// The first-order term of the RPY size corrections `¼ (a_i² + a_j²) D`:
/// `U_a −= ¼ ∂_k D_ab(R) Z_bk` with `Z = a_i² Q + QA`, where
/// `∂_k D_ab Z_bk = −3 [(Z + Zᵀ) R + R tr Z]_a / R⁵ + 15 R_a (Rᵀ Z R) / R⁷`.
/// Without it a cloud's sideways loads leave an error of first order in θ
/// (relative size a² θ / R²).
#[inline(always)]
fn dipole_of_size_terms<V: Real>(m: &Moments, a2: V, r: [V; 3], inv2: V, inv5: V, u: &mut [V; 3]) {
    let q = splat33::<V>(&m.q);
    let qa = splat33::<V>(&m.qa);
    let mut z = q;
    for (zb, qab) in z.iter_mut().zip(&qa) {
        for (zbk, qabk) in zb.iter_mut().zip(qab) {
            *zbk = a2.mul_add(*zbk, *qabk);
        }
    }
    let zr = [vdot(z[0], r), vdot(z[1], r), vdot(z[2], r)];
    let ztr = transpose_times(&z, r);
    let trace = z[0][0] + z[1][1] + z[2][2];
    let rzr = vdot(r, zr);
    let inv7 = inv5 * inv2;
    let (k3, k15, quarter) = (V::splat(3.0), V::splat(15.0), V::splat(0.25));
    for c in 0..3 {
        u[c] = u[c]
            - quarter * (k15 * r[c] * rzr * inv7 - k3 * (zr[c] + ztr[c] + r[c] * trace) * inv5);
    }
}

/// The second-order term of the force expansion, `U_a += ⅜ O_bkl ∂_k∂_l G_ab(R)`:
///
/// ```text
/// ⅜ [ 3P/R⁵ + (2X − S)/R³ − 6 (WᵀR + R tr W)/R⁵ − 3 R (S·R)/R⁵ + 15 R (R·P)/R⁷ ]
/// ```
///
/// with `S_b = O_bkk`, `X_a = O_bba` (both stored with the moments, as
/// `2X − S`), `W_bk = O_bkl R_l`, `P_b = W_bk R_k`.
#[inline(always)]
fn quadrupole<V: Real>(m: &Moments, r: [V; 3], inv2: V, inv3: V, inv5: V, u: &mut [V; 3]) {
    // W = O R, row b of O packed as xx, yy, zz, xy, xz, yz.
    let mut w = [[V::splat(0.0); 3]; 3];
    for (wb, o) in w.iter_mut().zip(&m.o) {
        let o: [V; 6] = [
            V::splat(o[0]),
            V::splat(o[1]),
            V::splat(o[2]),
            V::splat(o[3]),
            V::splat(o[4]),
            V::splat(o[5]),
        ];
        wb[0] = o[0] * r[0] + o[3] * r[1] + o[4] * r[2];
        wb[1] = o[3] * r[0] + o[1] * r[1] + o[5] * r[2];
        wb[2] = o[4] * r[0] + o[5] * r[1] + o[2] * r[2];
    }
    let p = [vdot(w[0], r), vdot(w[1], r), vdot(w[2], r)];
    let wt_r = transpose_times(&w, r);
    let trace_w = w[0][0] + w[1][1] + w[2][2];
    let sr = vdot(splat3(m.trace_o), r);
    let rp = vdot(r, p);
    let x_minus_s = splat3::<V>(m.x_minus_s);
    let inv7 = inv5 * inv2;
    let radial =
        V::splat(15.0) * rp * inv7 - V::splat(6.0) * trace_w * inv5 - V::splat(3.0) * sr * inv5;
    for c in 0..3 {
        u[c] = u[c]
            + V::splat(0.375)
                * (V::splat(3.0) * p[c] * inv5 + x_minus_s[c] * inv3
                    - V::splat(6.0) * wt_r[c] * inv5
                    + r[c] * radial);
    }
}
