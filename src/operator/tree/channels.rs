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

use super::cartesian::{Evaluation, Lanes, PAIRS, PointSource};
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

/// The lane that carries the sources' dipoles ([`Plan::p2m`]).
///
/// [`Plan::p2m`]: super::cartesian::Plan::p2m
pub(super) const DIPOLE_LANE: usize = PSI;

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
    }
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

/// Re-centres the `ψ` of the expansion `coeffs` by `h` (the new centre
/// minus the old one, negated: `ψ_new = ψ_old + h·φ`), coefficient by
/// coefficient.
pub(super) fn shift_psi(coeffs: &mut [Lanes], h: [f64; 3]) {
    for c in coeffs {
        c[PSI] += h[0] * c[PHI] + h[1] * c[PHI + 1] + h[2] * c[PHI + 2];
    }
}

/// [`shift_psi`] for the far cells in the lanes of a conversion batch,
/// each by its own `h`.
#[inline(always)]
pub(super) fn shift_psi_lanes<V: Vector, const C: usize>(coeffs: &mut [[V; C]], h: [V; 3]) {
    for c in coeffs {
        c[PSI] = c[PSI] + h[0] * c[PHI] + h[1] * c[PHI + 1] + h[2] * c[PHI + 2];
    }
}

/// The velocity and angular velocity at `z` from the centre of a local
/// expansion evaluated there as `e`, of a target of radius `a`.
#[inline(always)]
pub(super) fn velocities<V: Vector>(
    e: &Evaluation<V>,
    z: [f64; 3],
    a: f64,
    rotation: bool,
) -> ([f64; 3], [f64; 3]) {
    let value = e.value.store();
    let mut g = [[0.0; WIDTH]; 3];
    for (out, v) in g.iter_mut().zip(&e.gradient) {
        *out = v.store();
    }
    let mut s = [[0.0; WIDTH]; 6];
    for (out, v) in s.iter_mut().zip(&e.second) {
        *out = v.store();
    }
    // ∂_a ∂_b of channel `c`, from the packed symmetric pairs.
    let second = |a: usize, b: usize, c: usize| s[PACKED[a][b]][c];
    let mut u = [0.0; 3];
    let mut w = [0.0; 3];
    for i in 0..3 {
        let stretch: f64 = (0..3).map(|b| z[b] * g[i][PHI + b]).sum();
        let div_grad_phi: f64 = (0..3).map(|b| second(i, b, PHI + b)).sum();
        u[i] = 0.75 * (value[PHI + i] - stretch + g[i][PSI]) - 0.25 * a * a * div_grad_phi;
    }
    if rotation {
        let curl = |c: usize| {
            [
                g[1][c + 2] - g[2][c + 1],
                g[2][c] - g[0][c + 2],
                g[0][c + 1] - g[1][c],
            ]
        };
        let (curl_tau, curl_phi) = (curl(TAU), curl(PHI));
        for i in 0..3 {
            let div_grad_tau: f64 = (0..3).map(|b| second(i, b, TAU + b)).sum();
            u[i] += 0.75 * curl_tau[i];
            w[i] = 0.75 * curl_phi[i] + 0.375 * div_grad_tau;
        }
    }
    (u, w)
}
