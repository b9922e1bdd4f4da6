//! The far-field grand mobility as seven Laplace potentials (four without
//! rotation), one per lane of the expansions of [`super::cartesian`]
//! (docs/MODEL.md §8).
//!
//! With `M^tt = ¾ [G(r) + (a_i² + a_j²)/3 D(r)]`, `G = I/r + r rᵀ/r³`,
//! `D = I/r³ − 3 r rᵀ/r⁵ = −∇∇(1/r)` (docs/MODEL.md §3) and the potentials
//! of the sources `j` (forces `F_j`, torques `T_j`, radii `a_j`, centres
//! `y_j`)
//!
//! ```text
//! φ_b = Σ_j F_jb / r                                   (channels 0–2, charges)
//! ψ   = Σ_j (y_j − c)·F_j / r − ⅓ Σ_j a_j² F_j·∇_x(1/r)  (channel 3, charges and dipoles;
//!                                                         c the expansion centre)
//! τ_b = Σ_j T_jb / r                                    (channels 4–6, charges)
//! ```
//!
//! the velocities at a target `x = c + z` of radius `a` are
//!
//! ```text
//! U_a = ¾ [φ_a − z_b ∂_a φ_b + ∂_a ψ] − ¼ a² ∂_a ∂_b φ_b + ¾ (∇ × τ)_a
//! Ω_a = ¾ (∇ × φ)_a + ⅜ ∂_a ∂_b τ_b
//! ```
//!
//! The first bracket is the Stokeslet in harmonic potentials (Tornberg &
//! Greengard, J. Comput. Phys. 227 (2008)); the source's size term
//! `a_j²/3 D(r) F_j = −a_j²/3 ∇(F_j·∇_x(1/r))` is a gradient like `∇ψ`'s,
//! so it rides in `ψ` as a dipole; the rotlet and the rotation block are
//! the curl and the second derivatives of `1/r`. `ψ` is always
//! taken about the centre of the expansion that holds it, so no term
//! carries an absolute position: moving an expansion by `h` adds `h·φ` to
//! the charges of `ψ` ([`shift_psi`]), and the truncation error of `ψ` is
//! never multiplied by the size of the cloud.
//!
//! Above a floor (docs/MODEL.md §11; heights `h` above it), the image of a
//! source of force `f` at height `h_j` sits at its mirror point `ȳ_j`, below
//! the floor. With `R = x − ȳ_j`, `g = (f_x, f_y, −f_z)` and derivatives in
//! `x`, Blake's image system is
//!
//! ```text
//! 8πμ u^im = −G(R) f − 2h_j² g_k ∂_k ∇(1/R) − 2h_j g_k ∂_k G_·z(R)
//!          = −G(R) f + 2∇(h_j g_z/R) − 2ẑ χ + 2x_z ∇χ,   χ = h_j g·∇(1/R)
//! ```
//!
//! (with `G_·z = ẑ/R − R_z ∇(1/R)` and `R_z = x_z + h_j` the terms in `h_j²`
//! cancel): the free Stokeslet of the force `−f` at `ȳ_j`, a gradient, and
//! `x_z ∇χ − ẑχ`, the form of a harmonic `χ` that solves Stokes' equations
//! (cf. Gimbutas, Greengard & Veerapaneni, J. Fluid Mech. 776 (2015)). The
//! target's Faxén operator `(a_i²/6) ∇ₓ²` adds `(a_i²/3) ∇(∇·φ̄)`, the free
//! size term of `−f`, and `(2a_i²/3) ∇∂_z χ`; the source's, with `∇ᵧ² =
//! ∇_R² + 2∂_{R_z}∂_{h_j} + ∂²_{h_j}` at fixed `x`, adds the free size term of
//! `−f`, `(2a_j²/3) ∇(g_z ∂_z(1/R))` and `2x_z ∇χ' − 2ẑχ'`, `χ' = (a_j²/3)
//! g_k ∂_k ∂_z(1/R)`, and both operators together `(2a_i²/3) ∇∂_z χ'`. So
//! the images are sources of the free channels with force `−f`, with in `ψ`
//! the further charge `2h_j g_z` and dipole `(2a_j²/3) g_z ẑ`, and one more
//! potential `χ` of dipoles and quadrupoles, `2x_z ∇χ − 2ẑχ` in the velocity
//! with the target's height `x_z = h_i` a factor at evaluation.
//!
//! A torque `T` (`½ T × ∇ᵧ` on Blake's tensor, `tr = rt(j, i)ᵀ`) has the
//! image `8πμ u = M ∇ × τ̄ + 2x_z ∇ν`, `τ̄ = M T/R`, `M = diag(1, 1, −1)`,
//! `ν = (∇ × τ̄)_z` (the point-force image's terms in `h_j` cancel in the
//! derivative as above), and `M ∇ × τ̄ = ∇ × τ̄ − 2ẑν`: so `τ̄` rides in the
//! free channels `τ` and `ν` in `χ`, whose `−2ẑχ` then supplies the `−2ẑν`.
//! The angular velocities are half the curls, `∇ × (x_z ∇χ − ẑχ) = 2ẑ × ∇χ`
//! and `∇ × (M ∇ × τ̄) = ∇(∇·τ̄) + 2ẑ × ∇ν`. In all, with `g = M f`,
//!
//! ```text
//! images:  φ: −f,  ψ: charge −δ̄·f + 2h_j g_z, dipole a_j² f/3 + (2a_j²/3) g_z ẑ,
//!          τ: M T,  χ: dipole h_j g + (T_y, −T_x, 0), quadrupole (a_j²/3) g_k ∂_k ∂_z
//! U_a += (3/2) [h_i ∂_a χ − δ_az χ + (a_i²/3) ∂_a ∂_z χ],   Ω += (3/2) ẑ × ∇χ
//! ```
//!
//! beside the free forms of `φ, ψ, τ` (`χ` is channel 4 without rotation, 7
//! with it). `tests` check every block against [`crate::kernel::wall`].

use super::cartesian::{Evaluation, Lanes, PAIRS, PointSource, SourceLanes};
use crate::simd::{Vector, WIDTH};

/// The lanes of `φ_x, φ_y, φ_z`.
const PHI: usize = 0;
/// The lane of `ψ`.
const PSI: usize = 3;
/// The lanes of `τ_x, τ_y, τ_z`.
const TAU: usize = 4;

/// The potentials a product needs: the first four lanes without
/// rotation, seven with it.
pub(super) const fn channels(rotation: bool) -> usize {
    if rotation { TAU + 3 } else { PSI + 1 }
}

const _: () = assert!(WIDTH >= TAU + 3, "one potential per lane");

/// The potentials of the floor's images: the free ones and `χ`, the last.
pub(super) const fn image_channels(rotation: bool) -> usize {
    channels(rotation) + 1
}

const _: () = assert!(WIDTH >= image_channels(true), "one potential per lane");

/// Where the sources' moments go in free space ([`Plan::p2m`]): dipoles
/// in `ψ`.
///
/// [`Plan::p2m`]: super::cartesian::Plan::p2m
pub(super) const FREE_LANES: SourceLanes = SourceLanes {
    dipole: PSI,
    second: None,
};

/// Where the images' moments go: dipoles in `ψ`, dipoles and quadrupoles
/// in `χ`.
pub(super) const fn image_lanes(rotation: bool) -> SourceLanes {
    SourceLanes {
        dipole: PSI,
        second: Some(channels(rotation)),
    }
}

/// One source at `delta` from its cell's centre: its charges in every
/// lane and its dipole `−a² F/3` (ψ's).
#[inline(always)]
pub(super) fn source(delta: [f64; 3], a: f64, f: [f64; 3], t: Option<[f64; 3]>) -> PointSource {
    let mut charges = [0.0; WIDTH];
    charges[PHI..PHI + 3].copy_from_slice(&f);
    charges[PSI] = delta[0] * f[0] + delta[1] * f[1] + delta[2] * f[2];
    if let Some(t) = t {
        charges[TAU..TAU + 3].copy_from_slice(&t);
    }
    PointSource {
        delta,
        charges,
        dipole: f.map(|fb| -a * a * fb / 3.0),
        ..PointSource::default()
    }
}

/// The floor's image of a source of force `f` (and torque `t`, with
/// rotation), radius `a` and height `h` above the floor, at `delta` from
/// its (mirrored) cell's centre: the free source of `−f` and `M t` with
/// `ψ`'s further charge `2h g_z` and dipole `(2a²/3) g_z ẑ`, and `χ`'s
/// dipole `h g + (t_y, −t_x, 0)` and quadrupole `(a²/3) g`, with
/// `g = M f`, `M = diag(1, 1, −1)` (module doc).
#[inline(always)]
pub(super) fn image_source(
    delta: [f64; 3],
    a: f64,
    h: f64,
    f: [f64; 3],
    t: Option<[f64; 3]>,
) -> PointSource {
    let mirrored = |v: [f64; 3]| [v[0], v[1], -v[2]];
    let mut s = source(delta, a, f.map(|fb| -fb), t.map(mirrored));
    let g = mirrored(f);
    s.charges[PSI] += 2.0 * h * g[2];
    s.dipole[2] += 2.0 * a * a * g[2] / 3.0;
    s.second_dipole = g.map(|gb| h * gb);
    if let Some(t) = t {
        s.second_dipole[0] += t[1];
        s.second_dipole[1] -= t[0];
    }
    s.z_quadrupole = g.map(|gb| a * a * gb / 3.0);
    s
}

/// `PACKED[a][b]`: where [`PAIRS`] keeps `∂_a ∂_b`.
const PACKED: [[usize; 3]; 3] = [[0, 3, 4], [3, 1, 5], [4, 5, 2]];

const _: () = {
    let mut k = 0;
    while k < 6 {
        let (a, b) = PAIRS[k];
        assert!(PACKED[a][b] == k && PACKED[b][a] == k);
        k += 1;
    }
};

/// Two loads in one expansion, translation in unbounded fluid: the
/// channels of the first in lanes 0–3, of the second in lanes 4–7 (what
/// the accuracy control checks, two loads for the cost of one upward
/// pass).
pub(super) const PAIRED_CHANNELS: usize = 2 * channels(false);

/// The lane of the second load's `φ_x`, if `paired`.
const fn second_load(paired: bool) -> Option<usize> {
    if paired { Some(channels(false)) } else { None }
}

/// Where the moments of two loads go ([`paired_source`]): each load's
/// dipoles in its `ψ`.
pub(super) const PAIRED_LANES: SourceLanes = SourceLanes {
    dipole: PSI,
    second: Some(channels(false) + PSI),
};

/// One source of two loads `f` and `g` ([`PAIRED_CHANNELS`]): the
/// [`source`] of each in its lanes, the second's dipole as the second
/// dipole.
#[inline(always)]
pub(super) fn paired_source(delta: [f64; 3], a: f64, f: [f64; 3], g: [f64; 3]) -> PointSource {
    let mut s = source(delta, a, f, None);
    let second = source(delta, a, g, None);
    let at = channels(false);
    s.charges[at..2 * at].copy_from_slice(&second.charges[..at]);
    s.second_dipole = second.dipole;
    s
}

/// Re-centres the `ψ` of the expansion `coeffs` by `h` (the new centre
/// minus the old one, negated: `ψ_new = ψ_old + h·φ`), coefficient by
/// coefficient; both loads' if `paired`.
pub(super) fn shift_psi(coeffs: &mut [Lanes], h: [f64; 3], paired: bool) {
    for c in coeffs {
        c[PSI] += h[0] * c[PHI] + h[1] * c[PHI + 1] + h[2] * c[PHI + 2];
        if let Some(o) = second_load(paired) {
            c[o + PSI] += h[0] * c[o + PHI] + h[1] * c[o + PHI + 1] + h[2] * c[o + PHI + 2];
        }
    }
}

/// [`shift_psi`] for the far cells in the lanes of a conversion batch,
/// each by its own `h`.
#[inline(always)]
pub(super) fn shift_psi_lanes<V: Vector, const C: usize>(
    coeffs: &mut [[V; C]],
    h: [V; 3],
    paired: bool,
) {
    for c in coeffs {
        c[PSI] = c[PSI] + h[0] * c[PHI] + h[1] * c[PHI + 1] + h[2] * c[PHI + 2];
        if let Some(o) = second_load(paired) {
            c[o + PSI] =
                c[o + PSI] + h[0] * c[o + PHI] + h[1] * c[o + PHI + 1] + h[2] * c[o + PHI + 2];
        }
    }
}

/// A paired evaluation ([`PAIRED_CHANNELS`]) as the evaluations of its two
/// loads.
#[inline(always)]
pub(super) fn halves<V: Vector>(
    e: &Evaluation<V, PAIRED_CHANNELS>,
) -> [Evaluation<V, { channels(false) }>; 2] {
    const AT: usize = channels(false);
    let mut out = [Evaluation {
        value: [V::splat(0.0); AT],
        gradient: [[V::splat(0.0); AT]; 3],
        second: [[V::splat(0.0); AT]; 6],
    }; 2];
    for (half, o) in out.iter_mut().enumerate() {
        for c in 0..AT {
            let from = half * AT + c;
            o.value[c] = e.value[from];
            for a in 0..3 {
                o.gradient[a][c] = e.gradient[a][from];
            }
            for ab in 0..6 {
                o.second[ab][c] = e.second[ab][from];
            }
        }
    }
    out
}

/// The velocities and angular velocities at [`WIDTH`] points `z` from the
/// centre of a local expansion evaluated there as `e` (one point per lane),
/// of targets of radii `a`; the angular velocities (zero) and the rotlets
/// only with rotation, `C ≥ channels(true)`.
///
/// [`WIDTH`]: crate::simd::WIDTH
#[inline(always)]
pub(super) fn velocities<V: Vector, const C: usize>(
    e: &Evaluation<V, C>,
    z: [V; 3],
    a: V,
) -> ([V; 3], [V; 3]) {
    // Plain loops, no closures: this must inline into the caller compiled
    // with the vector instructions.
    let g = &e.gradient;
    let s = &e.second;
    let zero = V::splat(0.0);
    let (mut u, mut w) = ([zero; 3], [zero; 3]);
    let size = V::splat(0.25) * a * a;
    for i in 0..3 {
        let mut stretch = zero;
        let mut div_grad_phi = zero;
        for b in 0..3 {
            stretch = z[b].mul_add(g[i][PHI + b], stretch);
            div_grad_phi = div_grad_phi + s[PACKED[i][b]][PHI + b];
        }
        u[i] = V::splat(0.75) * (e.value[PHI + i] - stretch + g[i][PSI]) - size * div_grad_phi;
    }
    if C >= channels(true) {
        for i in 0..3 {
            let (j, k) = ((i + 1) % 3, (i + 2) % 3);
            let curl_tau = g[j][TAU + k] - g[k][TAU + j];
            let curl_phi = g[j][PHI + k] - g[k][PHI + j];
            let mut div_grad_tau = zero;
            for b in 0..3 {
                div_grad_tau = div_grad_tau + s[PACKED[i][b]][TAU + b];
            }
            u[i] = V::splat(0.75).mul_add(curl_tau, u[i]);
            w[i] = V::splat(0.75) * curl_phi + V::splat(0.375) * div_grad_tau;
        }
    }
    (u, w)
}

/// The velocities and angular velocities (zero without rotation) at
/// [`WIDTH`] targets `z` from the centre of a local expansion of the
/// floor's images evaluated there as `e`, `C = image_channels(rotation)`,
/// of radii `a` and heights `h` above the floor: the free forms of the
/// channels `φ, ψ, τ`, `(3/2) [h ∇χ − ẑχ + (a²/3) ∇∂_z χ]` and, with
/// rotation, `(3/2) ẑ × ∇χ` (module doc).
///
/// [`WIDTH`]: crate::simd::WIDTH
#[inline(always)]
pub(super) fn image_velocities<V: Vector, const C: usize>(
    e: &Evaluation<V, C>,
    z: [V; 3],
    a: V,
    h: V,
) -> ([V; 3], [V; 3]) {
    let chi = C - 1;
    let (mut u, mut w) = velocities(e, z, a);
    let size = a * a * V::splat(1.0 / 3.0);
    for (i, ui) in u.iter_mut().enumerate() {
        let mut term = h.mul_add(e.gradient[i][chi], size * e.second[PACKED[i][2]][chi]);
        if i == 2 {
            term = term - e.value[chi];
        }
        *ui = V::splat(1.5).mul_add(term, *ui);
    }
    if C == image_channels(true) {
        w[0] = V::splat(-1.5).mul_add(e.gradient[1][chi], w[0]);
        w[1] = V::splat(1.5).mul_add(e.gradient[0][chi], w[1]);
    }
    (u, w)
}

#[cfg(test)]
mod tests {
    //! The images' potentials against the floor's blocks of
    //! [`crate::kernel::wall`]: one source's moments, expanded about its own
    //! image point, have no truncation error (the multipole stops at degree
    //! two) and nor has the local expansion at its own centre to second
    //! derivatives (order 4), so the two agree to rounding.

    use super::super::cartesian::{Conversions, Plan};
    use super::*;
    use crate::kernel::wall::{WallPair, wall_blocks};
    use crate::simd::{Portable, Real};

    /// The image velocity and angular velocity at `x` (radius `ai`) of a
    /// force `f` (and torque `t`) at `y` (radius `aj`), floor at height 0,
    /// through the potentials.
    fn through_potentials<const C: usize>(
        x: [f64; 3],
        ai: f64,
        y: [f64; 3],
        aj: f64,
        f: [f64; 3],
        t: Option<[f64; 3]>,
    ) -> [f64; 6] {
        let plan = Plan::new(4);
        let image = [y[0], y[1], -y[2]];
        let mut full = vec![[0.0; WIDTH]; plan.len()];
        let mut scratch = vec![0.0; 4 * plan.len()];
        let s = image_source([0.0; 3], aj, y[2], f, t);
        plan.p2m::<Portable>(&[s], image_lanes(t.is_some()), &mut scratch, &mut full);
        let mut reduced = vec![[0.0; WIDTH]; plan.reduced_len()];
        plan.reduce(&mut full, &mut reduced);
        let mut batch = Conversions::<Portable, C>::new(&plan);
        plan.load_batch(&[&reduced], &mut batch);
        let r = [0, 1, 2].map(|k| Portable::splat(x[k] - image[k]));
        // ψ about the target's centre, as the tree converts it.
        shift_psi_lanes(&mut batch.multipoles, r.map(|c| -c), false);
        plan.m2l(r, &mut batch);
        let mut local = vec![[0.0; WIDTH]; plan.len()];
        plan.add_conversions(&mut batch, &mut local);
        plan.complete(&mut local);
        let mut scratch = vec![Portable::splat(0.0); plan.len()];
        let zero = [Portable::splat(0.0); 3];
        let e = plan.l2p::<Portable, C>(zero, &local, &mut scratch);
        let (u, w) = image_velocities(&e, zero, Portable::splat(ai), Portable::splat(x[2]));
        let first = |v: [Portable; 3]| v.map(|c| c.store()[0]);
        let (u, w) = (first(u), first(w));
        [u[0], u[1], u[2], w[0], w[1], w[2]]
    }

    fn through_blocks(
        x: [f64; 3],
        ai: f64,
        y: [f64; 3],
        aj: f64,
        f: [f64; 3],
        t: Option<[f64; 3]>,
    ) -> [f64; 6] {
        let g = WallPair {
            rx: x[0] - y[0],
            ry: x[1] - y[1],
            hi: x[2],
            hj: y[2],
            ai2: ai * ai,
            aj2: aj * aj,
        };
        let (mut u, mut w) = ([0.0; 3], [0.0; 3]);
        let b = wall_blocks::<f64, true, false>(&g);
        b.tt.add_to(g.rx, g.ry, f, &mut u);
        if let Some(t) = t {
            b.tr.add_to(g.rx, g.ry, t, &mut u);
            b.rt.add_to(g.rx, g.ry, f, &mut w);
            b.rr.add_to(g.rx, g.ry, t, &mut w);
        }
        [u[0], u[1], u[2], w[0], w[1], w[2]]
    }

    #[test]
    fn the_images_give_the_floors_blocks() {
        let cases = [
            // Far apart, unequal radii.
            (
                [0.3, -1.1, 2.5],
                0.7,
                [2.0, 0.4, 1.2],
                1.1,
                [0.3, -0.8, 0.5],
            ),
            // One sphere above the other, touching the floor.
            ([0.0, 0.0, 5.0], 1.0, [0.0, 0.0, 1.0], 1.0, [0.2, 0.1, -1.0]),
            // A sphere's own image (the self term).
            ([1.0, 2.0, 1.5], 1.2, [1.0, 2.0, 1.5], 1.2, [1.0, -0.5, 0.7]),
            // Radii 1:10, close to the floor.
            (
                [4.0, -3.0, 10.5],
                10.0,
                [-2.0, 1.0, 1.05],
                1.0,
                [-0.4, 0.9, 0.2],
            ),
        ];
        let torques = [
            None,
            Some([0.4, -0.7, 0.9]),
            Some([0.0, 0.0, 1.0]),
            Some([1.0, 0.0, 0.0]),
        ];
        for (x, ai, y, aj, f) in cases {
            for t in torques {
                let u = match t {
                    None => through_potentials::<{ image_channels(false) }>(x, ai, y, aj, f, t),
                    Some(_) => through_potentials::<{ image_channels(true) }>(x, ai, y, aj, f, t),
                };
                let exact = through_blocks(x, ai, y, aj, f, t);
                let size = exact.iter().map(|c| c * c).sum::<f64>().sqrt();
                for k in 0..6 {
                    assert!(
                        (u[k] - exact[k]).abs() < 1e-12 * size,
                        "x {x:?} y {y:?} t {t:?} component {k}: {} vs {}",
                        u[k],
                        exact[k]
                    );
                }
            }
        }
    }
}
