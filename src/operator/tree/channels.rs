//! The far-field grand mobility as eight Laplace potentials, one per lane
//! of the expansions of [`super::cartesian`] (docs/MODEL.md §8).
//!
//! With `M^tt = ¾ [G(r) + (a_i² + a_j²)/3 D(r)]`, `G = I/r + r rᵀ/r³`,
//! `D = I/r³ − 3 r rᵀ/r⁵ = −∇∇(1/r)` (docs/MODEL.md §3) and the potentials
//! of the sources `j` (forces `F_j`, torques `T_j`, radii `a_j`, centres
//! `y_j`)
//!
//! ```text
//! φ_b = Σ_j F_jb / r          (channels 0–2, charges)
//! ψ   = Σ_j (y_j − c)·F_j / r (channel 3, charges; c the expansion centre)
//! χ   = Σ_j a_j² F_j·∇_x(1/r) (channel 4, dipoles)
//! τ_b = Σ_j T_jb / r          (channels 5–7, charges)
//! ```
//!
//! the velocities at a target `x = c + z` of radius `a` are
//!
//! ```text
//! U_a = ¾ [φ_a − z_b ∂_a φ_b + ∂_a ψ] − ¼ a² ∂_a ∂_b φ_b − ¼ ∂_a χ + ¾ (∇ × τ)_a
//! Ω_a = ¾ (∇ × φ)_a + ⅜ ∂_a ∂_b τ_b
//! ```
//!
//! The first bracket is the Stokeslet in harmonic potentials (Tornberg &
//! Greengard, J. Comput. Phys. 227 (2008)); the rotlet and the rotation
//! block are the curl and the second derivatives of `1/r`. `ψ` is always
//! taken about the centre of the expansion that holds it, so no term
//! carries an absolute position: moving an expansion by `h` adds `h·φ` to
//! the charges of `ψ` ([`shift_psi`]), and the truncation error of `ψ` is
//! never multiplied by the size of the cloud.

use super::cartesian::{Evaluation, Lanes, PAIRS};
use crate::simd::{Vector, WIDTH};

/// The lanes of `φ_x, φ_y, φ_z`.
const PHI: usize = 0;
/// The lane of `ψ`.
const PSI: usize = 3;
/// The lane of `χ`.
const CHI: usize = 4;
/// The lanes of `τ_x, τ_y, τ_z`.
const TAU: usize = 5;

const _: () = assert!(WIDTH == 8, "eight potentials, one per lane");

/// The charges of one source at `delta` from its cell's centre, and its
/// dipoles (χ's lane alone).
#[inline(always)]
pub(super) fn source<V: Vector>(
    delta: [f64; 3],
    a: f64,
    f: [f64; 3],
    t: Option<[f64; 3]>,
) -> (V, [V; 3]) {
    let mut q = [0.0; WIDTH];
    q[PHI..PHI + 3].copy_from_slice(&f);
    q[PSI] = delta[0] * f[0] + delta[1] * f[1] + delta[2] * f[2];
    if let Some(t) = t {
        q[TAU..TAU + 3].copy_from_slice(&t);
    }
    let dipole = |b: usize| {
        let mut d = [0.0; WIDTH];
        d[CHI] = a * a * f[b];
        V::load(&d)
    };
    (V::load(&q), [dipole(0), dipole(1), dipole(2)])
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
        u[i] = 0.75 * (value[PHI + i] - stretch + g[i][PSI])
            - 0.25 * a * a * div_grad_phi
            - 0.25 * g[i][CHI];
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
