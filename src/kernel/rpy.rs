//! Rotne–Prager–Yamakawa (RPY) mobility blocks in scene units.
//!
//! # Conventions (docs/MODEL.md §2–§3, docs/MODEL.md §3.1)
//!
//! * Lengths in units of the reference radius `a_ref`; the force unit is
//!   `W0 = 6π μ a_ref U0` and the torque unit `W0 a_ref`, so an isolated sphere
//!   of radius `a` pushed by a unit force moves at speed `1/a`.
//! * Forces `F_j` and torques `T_j` are those sphere `j` exerts **on the fluid**.
//! * `r = x_i − x_j` points from the source `j` to the target `i`; `r = |r|`,
//!   `r̂ = r / r` (taken as 0 when `r = 0`, where every term that carries it
//!   vanishes).
//! * Each pair block is one of two shapes, so it is stored as scalars:
//!   `M = iso · I + dyad · r̂r̂ᵀ` (translation–translation and
//!   rotation–rotation) and `M v = cross · (v × r̂)` (the two
//!   translation–rotation couplings).
//!
//! With these conventions the 6N × 6N grand mobility is symmetric
//! (`M^tr_ij = (M^rt_ji)ᵀ`) and positive definite for any configuration,
//! overlapping or not: see `tests/kernel_identities.rs`.

use crate::simd::Real;
use nalgebra::{Matrix3, Vector3};

/// The six scalars that define the pair blocks of target `i` and source `j`.
///
/// `U_i += tt_iso F_j + tt_dyad (r̂·F_j) r̂ + tr_cross (T_j × r̂)` and
/// `Ω_i += rt_cross (F_j × r̂) + rr_iso T_j + rr_dyad (r̂·T_j) r̂`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairCoefficients<T = f64> {
    /// Isotropic part of the translation–translation block `M^tt_ij`.
    pub tt_iso: T,
    /// `r̂r̂ᵀ` part of `M^tt_ij`.
    pub tt_dyad: T,
    /// Angular velocity of `i` from a force at `j`: `Ω_i = rt_cross F_j × r̂`.
    pub rt_cross: T,
    /// Velocity of `i` from a torque at `j`: `U_i = tr_cross T_j × r̂`.
    pub tr_cross: T,
    /// Isotropic part of the rotation–rotation block `M^rr_ij`.
    pub rr_iso: T,
    /// `r̂r̂ᵀ` part of `M^rr_ij`.
    pub rr_dyad: T,
}

/// Self mobility of translation, $M^{tt}_{ii} = I/a$ (Stokes drag,
/// docs/MODEL.md §3).
#[inline(always)]
pub fn self_translation(a: f64) -> f64 {
    1.0 / a
}

/// Self mobility of rotation, $M^{rr}_{ii} = \tfrac34 I/a^3$ (docs/MODEL.md §3).
#[inline(always)]
pub fn self_rotation(a: f64) -> f64 {
    0.75 / (a * a * a)
}

/// Pair blocks for spheres that do not overlap, `r ≥ a_i + a_j` (docs/MODEL.md §3),
/// written in terms of `1/r` and `s = a_i² + a_j²` so that the direct sum can
/// call it inside its vectorised loop:
///
/// $$M^{tt} = \frac{3}{4r}\Big[\Big(1 + \frac{s}{3r^2}\Big) I + \Big(1 - \frac{s}{r^2}\Big)\hat r\hat r^T\Big],$$
/// $$M^{rt} F = \frac{3}{4r^2}\, F\times\hat r,\qquad M^{tr} T = \frac{3}{4r^2}\, T\times\hat r,\qquad
/// M^{rr} = \frac{3}{8r^3}\big(3\hat r\hat r^T - I\big).$$
///
/// `inv_r = 0` gives all-zero blocks, which the direct sum uses to mask pairs
/// it treats separately. Generic over [`Real`] so that the direct sum's SIMD
/// loop evaluates this very formula on eight pairs at once.
#[inline(always)]
pub fn far<T: Real>(inv_r: T, s: T) -> PairCoefficients<T> {
    let inv_r2 = inv_r * inv_r;
    let c = T::splat(0.75) * inv_r;
    let s_inv_r2 = s * inv_r2;
    let inv_r3 = inv_r2 * inv_r;
    let cross = T::splat(0.75) * inv_r2;
    PairCoefficients {
        tt_iso: c * s_inv_r2.mul_add(T::splat(1.0 / 3.0), T::splat(1.0)),
        tt_dyad: c * (T::splat(1.0) - s_inv_r2),
        rt_cross: cross,
        tr_cross: cross,
        rr_iso: T::splat(-0.375) * inv_r3,
        rr_dyad: T::splat(1.125) * inv_r3,
    }
}

/// The far blocks of [`far`] as the vector loops apply them: to the offset
/// `d = x_i − x_j = r r̂` instead of `r̂`, each `r̂` folded into its
/// coefficient as `d/r`, so that a pair costs no normalisation:
///
/// $$M^{tt} F = t_{iso} F + t_d\,(d\cdot F)\,d,\qquad t_{iso} = \frac{1}{r}\Big(\frac34 + \frac{q}{4}\Big),\quad
/// t_d = \frac{3}{4r^3}(1 - q),\quad q = \frac{s}{r^2},$$
/// $$M^{rt} F = c\, F\times d,\qquad M^{tr} T = c\, T\times d,\qquad c = \frac{3}{4r^3},\qquad
/// M^{rr} T = -\frac{3}{8r^3} T + \frac{9}{8r^5}(d\cdot T)\,d.$$
///
/// The same blocks as [`far`] (tested to rounding), fewer operations.
/// `inv_r = 0` again gives all-zero blocks.
#[inline(always)]
pub fn far_for_offset<T: Real>(inv_r: T, s: T) -> OffsetCoefficients<T> {
    let inv_r2 = inv_r * inv_r;
    let inv_r3 = inv_r2 * inv_r;
    let q = s * inv_r2;
    OffsetCoefficients {
        tt_iso: inv_r * q.mul_add(T::splat(0.25), T::splat(0.75)),
        tt_offset: inv_r3 * q.mul_add(T::splat(-0.75), T::splat(0.75)),
        cross_offset: T::splat(0.75) * inv_r3,
        rr_iso: T::splat(-0.375) * inv_r3,
        rr_offset: T::splat(1.125) * inv_r3 * inv_r2,
    }
}

/// The far pair blocks of [`far_for_offset`], applied to the offset `d`:
///
/// `U_i += tt_iso F_j + tt_offset (d·F_j) d + cross_offset (T_j × d)` and
/// `Ω_i += cross_offset (F_j × d) + rr_iso T_j + rr_offset (d·T_j) d`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OffsetCoefficients<T> {
    /// Isotropic part of `M^tt_ij`, as in [`PairCoefficients::tt_iso`].
    pub tt_iso: T,
    /// `tt_dyad / r²`: the coefficient of `d dᵀ` in `M^tt_ij`.
    pub tt_offset: T,
    /// `rt_cross / r = tr_cross / r`: the coefficient of `· × d` in both
    /// couplings.
    pub cross_offset: T,
    /// Isotropic part of `M^rr_ij`.
    pub rr_iso: T,
    /// `rr_dyad / r²`: the coefficient of `d dᵀ` in `M^rr_ij`.
    pub rr_offset: T,
}

/// Pair blocks for partially overlapping spheres, `|a_i − a_j| < r ≤ a_i + a_j`
/// (docs/MODEL.md §3.1; Zuk, Wajnryb, Mizerski & Szymczak 2014, J. Fluid Mech.
/// 741 R5, and Wajnryb et al. 2013, J. Fluid Mech. 731 R3):
///
/// $$M^{tt} = \frac{1}{a_i a_j}\Big\{\frac{16r^3(a_i+a_j) - \big((a_i-a_j)^2 + 3r^2\big)^2}{32r^3} I +
/// \frac{3\big((a_i-a_j)^2 - r^2\big)^2}{32r^3}\hat r\hat r^T\Big\},\qquad
/// M^{rr} = \frac{3}{4a_i^3a_j^3}\big\{A I + B\hat r\hat r^T\big\},$$
///
///
/// $$\Omega_i = \frac{3}{8a_i^3a_j}\,\frac{(a_i - a_j + r)^2\,[a_j^2 + 2a_j(a_i + r) - 3(a_i - r)^2]}{8r^2}\, F_j\times\hat r,$$
///
/// $$U_i = \frac{3}{8a_j^3a_i}\,\frac{(a_j - a_i + r)^2\,[a_i^2 + 2a_i(a_j + r) - 3(a_j - r)^2]}{8r^2}\, T_j\times\hat r,$$
/// with $A$ and $B$ of docs/MODEL.md §3.1.
///
/// The `a³` belongs to the sphere that rotates or carries the torque, which
/// keeps the grand mobility symmetric.
pub fn partial_overlap(r: f64, ai: f64, aj: f64) -> PairCoefficients {
    let r2 = r * r;
    let r3 = r2 * r;
    let d = ai - aj;
    let d2 = d * d;
    let tt_iso = (16.0 * r3 * (ai + aj) - (d2 + 3.0 * r2).powi(2)) / (32.0 * r3) / (ai * aj);
    let tt_dyad = 3.0 * (d2 - r2).powi(2) / (32.0 * r3) / (ai * aj);

    let (ai2, aj2) = (ai * ai, aj * aj);
    let (ai3, aj3) = (ai2 * ai, aj2 * aj);
    let mixed = ai2 + 4.0 * ai * aj + aj2;
    let rr_a = (5.0 * r3 * r3 - 27.0 * r2 * r2 * (ai2 + aj2) + 32.0 * r3 * (ai3 + aj3)
        - 9.0 * r2 * (ai2 - aj2).powi(2)
        - d2 * d2 * mixed)
        / (64.0 * r3);
    let rr_b = 3.0 * (d2 - r2).powi(2) * (mixed - r2) / (64.0 * r3);
    let rr_scale = 0.75 / (ai3 * aj3);

    let rt_cross = 3.0 / (8.0 * ai3 * aj)
        * (ai - aj + r).powi(2)
        * (aj2 + 2.0 * aj * (ai + r) - 3.0 * (ai - r).powi(2))
        / (8.0 * r2);
    let tr_cross = 3.0 / (8.0 * aj3 * ai)
        * (aj - ai + r).powi(2)
        * (ai2 + 2.0 * ai * (aj + r) - 3.0 * (aj - r).powi(2))
        / (8.0 * r2);

    PairCoefficients {
        tt_iso,
        tt_dyad,
        rt_cross,
        tr_cross,
        rr_iso: rr_scale * rr_a,
        rr_dyad: rr_scale * rr_b,
    }
}

/// Pair blocks when one sphere lies inside the other, `r ≤ |a_i − a_j|`
/// (docs/MODEL.md §3.1; Zuk et al. 2014): the pair moves as the larger sphere.
///
/// $$M^{tt} = \frac{I}{\max(a_i, a_j)},\qquad M^{rr} = \frac{3}{4}\frac{I}{\max(a_i, a_j)^3},$$
///
/// $$\Omega_i = \frac34 \frac{r}{a_i^3} F_j\times\hat r \ \text{if } a_i > a_j,\qquad
/// U_i = \frac34 \frac{r}{a_j^3} T_j\times\hat r \ \text{if } a_j > a_i\ \text{(else 0)}.$$
pub fn nested(r: f64, ai: f64, aj: f64) -> PairCoefficients {
    let big = ai.max(aj);
    PairCoefficients {
        tt_iso: 1.0 / big,
        tt_dyad: 0.0,
        rt_cross: if ai > aj {
            0.75 * r / (ai * ai * ai)
        } else {
            0.0
        },
        tr_cross: if aj > ai {
            0.75 * r / (aj * aj * aj)
        } else {
            0.0
        },
        rr_iso: 0.75 / (big * big * big),
        rr_dyad: 0.0,
    }
}

/// Pair blocks of target `i` (radius `ai`) and source `j` (radius `aj`) at
/// centre distance `r`, in whichever regime the distance falls: apart,
/// partially overlapping, or one inside the other. The three forms are
/// continuous at `r = a_i + a_j` and at `r = |a_i − a_j|`.
///
/// This is for two *distinct* spheres; the self blocks of a sphere are
/// [`self_translation`] and [`self_rotation`].
pub fn pair(r: f64, ai: f64, aj: f64) -> PairCoefficients {
    if r >= ai + aj {
        far(1.0 / r, ai * ai + aj * aj)
    } else if r > (ai - aj).abs() {
        partial_overlap(r, ai, aj)
    } else {
        nested(r, ai, aj)
    }
}

impl PairCoefficients<f64> {
    /// The translation–translation block `M^tt_ij = tt_iso I + tt_dyad r̂r̂ᵀ`.
    pub fn tt(&self, rhat: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::identity() * self.tt_iso + rhat * rhat.transpose() * self.tt_dyad
    }

    /// `M^rt_ij`, the matrix of `F ↦ rt_cross F × r̂` (angular velocity of `i`
    /// from a force at `j`).
    pub fn rt(&self, rhat: &Vector3<f64>) -> Matrix3<f64> {
        cross_with(rhat) * self.rt_cross
    }

    /// `M^tr_ij`, the matrix of `T ↦ tr_cross T × r̂` (velocity of `i` from a
    /// torque at `j`).
    pub fn tr(&self, rhat: &Vector3<f64>) -> Matrix3<f64> {
        cross_with(rhat) * self.tr_cross
    }

    /// The rotation–rotation block `M^rr_ij = rr_iso I + rr_dyad r̂r̂ᵀ`.
    pub fn rr(&self, rhat: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::identity() * self.rr_iso + rhat * rhat.transpose() * self.rr_dyad
    }
}

/// The matrix `C` with `C v = v × r̂`, that is `−[r̂]×`.
fn cross_with(rhat: &Vector3<f64>) -> Matrix3<f64> {
    let (x, y, z) = (rhat.x, rhat.y, rhat.z);
    Matrix3::new(0.0, z, -y, -z, 0.0, x, y, -x, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// docs/MODEL.md §3.1 (checks): at r = 2 for two unit spheres the overlap
    /// form equals the far form, tt = 0.4375 I + 0.1875 r̂r̂ᵀ and the rotation
    /// coupling 0.1875. Both sides are a handful of roundings of O(1) numbers,
    /// so 1e-14 (≈ 50 ulp) is ample.
    #[test]
    fn touching_unit_spheres_match_the_documented_values() {
        for c in [far(0.5, 2.0), partial_overlap(2.0, 1.0, 1.0)] {
            assert!((c.tt_iso - 0.4375).abs() < 1e-14);
            assert!((c.tt_dyad - 0.1875).abs() < 1e-14);
            assert!((c.rt_cross - 0.1875).abs() < 1e-14);
            assert!((c.tr_cross - 0.1875).abs() < 1e-14);
        }
    }

    /// The offset form is [`far`] with `r̂ = d/r` folded in: each
    /// coefficient times its power of `r` is the corresponding one, to a few
    /// roundings of O(1) numbers (1e-14 relative), over distances from
    /// contact to 10⁴ and radii 1:10.
    #[test]
    fn offset_form_is_the_far_form() {
        for (r, ai, aj) in [
            (2.0, 1.0, 1.0),
            (3.7, 0.5, 2.0),
            (11.0, 1.0, 10.0),
            (1e4, 1.0, 1.0),
        ] {
            let (s, inv_r) = (ai * ai + aj * aj, 1.0 / r);
            let (c, o) = (far(inv_r, s), far_for_offset(inv_r, s));
            let close = |a: f64, b: f64| assert!((a - b).abs() <= 1e-14 * b.abs(), "{a} vs {b}");
            close(o.tt_iso, c.tt_iso);
            close(o.tt_offset * r * r, c.tt_dyad);
            close(o.cross_offset * r, c.rt_cross);
            close(o.cross_offset * r, c.tr_cross);
            close(o.rr_iso, c.rr_iso);
            close(o.rr_offset * r * r, c.rr_dyad);
        }
        let zero = far_for_offset(0.0, 3.0);
        for v in [
            zero.tt_iso,
            zero.tt_offset,
            zero.cross_offset,
            zero.rr_iso,
            zero.rr_offset,
        ] {
            assert_eq!(v, 0.0);
        }
    }

    #[test]
    fn masked_far_form_is_zero() {
        let c = far(0.0, 3.0);
        for v in [
            c.tt_iso, c.tt_dyad, c.rt_cross, c.tr_cross, c.rr_iso, c.rr_dyad,
        ] {
            assert_eq!(v, 0.0);
        }
    }
}
