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

/// The velocities and angular velocities at [`WIDTH`] points `z` from the
/// centre of a local expansion evaluated there as `e` (one point per lane),
/// of targets of radii `a`; the angular velocities (zero) and the rotlets
/// only with rotation, `C = channels(true)`.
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
    if C == channels(true) {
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
