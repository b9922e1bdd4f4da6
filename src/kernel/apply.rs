//! Every application of one RPY pair block to a load: the exact,
//! overlap-aware sums of the direct operator, the tree's near field, the
//! far-field accuracy checks and the flow field around the spheres all add
//! their pairs through [`add_pair_velocity`] (docs/MODEL.md §3).

use super::rpy::pair;
use nalgebra::Vector3;

/// Adds to `u` (and, given a torque, to `w`) the velocity and angular
/// velocity that source `j` of radius `aj`, at offset `d = x_i − x_j` from
/// target `i` of radius `ai`, induces with force `f` and torque `t` on the
/// fluid:
///
/// ```text
/// U_i += tt_iso F + tt_dyad (r̂·F) r̂ + tr_cross (T × r̂)
/// Ω_i += rt_cross (F × r̂) + rr_iso T + rr_dyad (r̂·T) r̂
/// ```
///
/// with the coefficients of [`pair`] in whichever regime `r = |d|` falls.
/// Concentric spheres (`r = 0`) have no line of centres: `r̂ = 0` leaves the
/// isotropic parts alone, which is the nested form's limit. The blocks are
/// applied as matrices ([`super::PairCoefficients::tt`] and its kin) and
/// added to `u` and `w` in this order, which the direct sum's results
/// have always had.
#[inline]
pub fn add_pair_velocity(
    d: [f64; 3],
    ai: f64,
    aj: f64,
    f: [f64; 3],
    t: Option<[f64; 3]>,
    u: &mut [f64; 3],
    w: &mut [f64; 3],
) {
    let d = Vector3::from(d);
    let r = d.norm();
    let rhat = if r > 0.0 { d / r } else { d };
    let c = pair(r, ai, aj);
    let f = Vector3::from(f);
    add(u, &(c.tt(&rhat) * f));
    if let Some(t) = t {
        let t = Vector3::from(t);
        add(u, &(c.tr(&rhat) * t));
        add(w, &(c.rt(&rhat) * f + c.rr(&rhat) * t));
    }
}

/// The fluid velocity at a point `d = x − x_j` from a sphere of radius `aj`
/// that exerts force `f` on the fluid: the kernel's translation block at a
/// target of radius 0, `3/(4r) [(1 + a_j²/(3r²)) I + (1 − a_j²/r²) r̂r̂ᵀ] f`
/// outside the sphere (docs/MODEL.md §3.2). Inside it the fluid
/// moves with the sphere, which the caller knows and this does not.
pub fn field_velocity(d: [f64; 3], aj: f64, f: [f64; 3]) -> [f64; 3] {
    let (mut u, mut unused) = ([0.0; 3], [0.0; 3]);
    add_pair_velocity(d, 0.0, aj, f, None, &mut u, &mut unused);
    u
}

fn add(out: &mut [f64; 3], v: &Vector3<f64>) {
    for k in 0..3 {
        out[k] += v[k];
    }
}
