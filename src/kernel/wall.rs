//! The floor's correction to the RPY blocks: the Rotne–Prager–Blake
//! mobility of Swan & Brady (2007, Phys. Fluids 19, 113306), with each
//! sphere's Faxén operator on its own radius (docs/MODEL.md §11).
//!
//! Blake's (1971) image system of a point force at height `h_j` above a
//! no-slip plane, `G^im(x, y)`, projected onto target `i` and source `j`:
//!
//! ```text
//! tt = (1 + a_i²/6 ∇ₓ²)(1 + a_j²/6 ∇ᵧ²) G^im,   rt = ½ ∇ₓ × (1 + a_j²/6 ∇ᵧ²) G^im,
//! tr = rt(j, i)ᵀ,                              rr = ¼ ∇ₓ × ∇ᵧ × G^im,
//! ```
//!
//! at `x = x_i`, `y = x_j`, for `i = j` too (the self terms), in scene units.
//! The image geometry is that of `x̄_j = (x_j, y_j, 2z_f − z_j)`: the
//! horizontal offset `r_h = (x_i − x_j, y_i − y_j, 0)`, the vertical
//! `H = h_i + h_j`, and `ρ² = |r_h|² + H²`. Every block is a polynomial in
//! `1/ρ²` times `1/ρ`, so it costs one inverse square root, and is written
//! in the frame of `ẑ` and `r_h` (no division by `|r_h|`, which vanishes
//! for the self terms and for spheres stacked vertically):
//!
//! * translation and rotation ([`Axisymmetric`]):
//!   `M v = iso v + zz ẑ v_z + hh r_h (r_h·v) + hz r_h v_z + zh ẑ (r_h·v)`;
//! * the couplings ([`Coupling`]), with `q = ẑ × r_h`:
//!   `M v = spin ẑ × v + shear [r_h (q·v) + q (r_h·v)] + tilt q v_z + lift ẑ (q·v)`.
//!
//! The coefficients were derived by differentiating Blake's tensor
//! symbolically; the tests check them against the self terms of
//! docs/MODEL.md §11, and `tests/wall_mobility.rs` checks every block
//! against numerical surface quadrature of Blake's tensor over both
//! spheres (which equals the Faxén form for a sphere wholly in the fluid).

use crate::simd::Real;

/// The geometry of target `i` and the image of source `j`.
#[derive(Clone, Copy, Debug)]
pub struct WallPair<T> {
    /// Horizontal offset `x_i − x_j`.
    pub rx: T,
    /// Horizontal offset `y_i − y_j`.
    pub ry: T,
    /// Height of the target's centre above the floor.
    pub hi: T,
    /// Height of the source's centre above the floor.
    pub hj: T,
    /// The target's radius squared.
    pub ai2: T,
    /// The source's radius squared.
    pub aj2: T,
}

/// A block that is a true tensor symmetric about the vertical plane
/// through `ẑ` and `r_h`:
/// `M v = iso v + zz ẑ v_z + hh r_h (r_h·v) + hz r_h v_z + zh ẑ (r_h·v)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Axisymmetric<T> {
    /// Coefficient of `v`.
    pub iso: T,
    /// Coefficient of `ẑ v_z`.
    pub zz: T,
    /// Coefficient of `r_h (r_h·v)`.
    pub hh: T,
    /// Coefficient of `r_h v_z`.
    pub hz: T,
    /// Coefficient of `ẑ (r_h·v)`.
    pub zh: T,
}

/// A translation–rotation coupling, `q = ẑ × r_h`:
/// `M v = spin ẑ × v + shear [r_h (q·v) + q (r_h·v)] + tilt q v_z + lift ẑ (q·v)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coupling<T> {
    /// Coefficient of `ẑ × v`.
    pub spin: T,
    /// Coefficient of `r_h (q·v) + q (r_h·v)`.
    pub shear: T,
    /// Coefficient of `q v_z`.
    pub tilt: T,
    /// Coefficient of `ẑ (q·v)`.
    pub lift: T,
}

/// The powers `1/ρ, 1/ρ³, 1/ρ⁵, 1/ρ⁷` of the image distance, `t = 1/ρ²`,
/// and `H`, `H²`.
#[derive(Clone, Copy)]
struct Powers<T> {
    p1: T,
    p3: T,
    p5: T,
    p7: T,
    t: T,
    h: T,
    h2: T,
}

impl<T: Real> Powers<T> {
    #[inline(always)]
    fn of(g: &WallPair<T>) -> Self {
        let h = g.hi + g.hj;
        let h2 = h * h;
        let rho2 = g.rx.mul_add(g.rx, g.ry.mul_add(g.ry, h2));
        let p1 = rho2.inv_sqrt();
        let t = p1 * p1;
        let p3 = p1 * t;
        let p5 = p3 * t;
        let p7 = p5 * t;
        Self {
            p1,
            p3,
            p5,
            p7,
            t,
            h,
            h2,
        }
    }
}

/// A constant in every lane. Inlined (as is everything here) so that the
/// vector code sees it inside its target-feature context.
#[inline(always)]
fn c<T: Real>(x: f64) -> T {
    T::splat(x)
}

/// The translation block: Blake's image of a point force, its target
/// Laplacian on each sphere's radius, and the product of both Laplacians,
///
/// ```text
/// tt = G^im + (a_i²/6) ∇ₓ²G^im + (a_j²/6) ∇ᵧ²G^im + (a_i² a_j²/36) ∇ₓ²∇ᵧ²G^im,
/// ```
///
/// where `∇ᵧ²G^im(x_i, x_j) = [∇ₓ²G^im(x_j, x_i)]ᵀ` (Blake's tensor is
/// reciprocal): the target Laplacian with the roles of the spheres
/// exchanged, transposed. With `p_k = ρ^{−k}`, the target Laplacian with
/// the source at height `s`, `(1/6)∇ₓ²G^im`, is
///
/// ```text
/// iso = −p₃/4 + 3Hs p₅/2,              hh = 3p₅/4 − 15Hs p₇/2,
/// zz  = (3H²/4 − 6Hs) p₅ + 15H³s p₇/2,
/// hz  = (3H/4 − 3s/2) p₅ + 15H²s p₇/2,  zh = (3H/4 + 3s/2) p₅ − 15H²s p₇/2;
/// ```
///
/// the point-force image `iso = −3p₁/4 − 3h_ih_j p₃/2`,
/// `zz = (3h_ih_j − 3H²/4) p₃ − 9H²h_ih_j p₅/2`, `hh = −3p₃/4 + 9h_ih_j p₅/2`,
/// `hz, zh = 3(h_j − h_i) p₃/4 ∓ 9Hh_ih_j p₅/2`; and the product of both
/// Laplacians `iso = p₅/2 − 5H²p₇/2`, `zz = −2p₅ + 35H²p₇/2 − 35H⁴p₉/2`,
/// `hh = −5p₇/2 + 35H²p₉/2`, `hz = −zh = 15Hp₇/2 − 35H³p₉/2`. Summed with
/// the radii they depend on the pair only through `h_ih_j`,
/// `S = a_i² + a_j²`, `D = a_i² − a_j²`, `K = a_i²a_j²` and
/// `Q = a_i²h_j + a_j²h_i`: polynomials in `t = 1/ρ²`,
///
/// ```text
/// iso = p₁ [−3/4 − t (3h_ih_j/2 + S/4) + t² (3HQ/2 + K/2) − 5t³H²K/2],
/// hh  = p₃ [−3/4 + t (9h_ih_j/2 + 3S/4) − t² (15HQ/2 + 5K/2) + 35t³H²K/2],
/// ```
///
/// and the other three most cheaply through what is left of them beside
/// `hh R R̄ᵀ`, `R = r_h + Hẑ` and `R̄ = r_h − Hẑ` (the coefficients of `ẑ v_z`,
/// `r_h v_z` and `ẑ (r_h·v)` in it are `−H² hh`, `−H hh` and `H hh`; the
/// sums lose their highest powers of `t`):
///
/// ```text
/// zz + H² hh = p₃ [3h_ih_j − 3H²/2 + t (3H²S/2 − 6HQ − 2K) + 15t²H²K],
/// hz + H hh  = −3h_i p₃ (1 − D t)/2 + 5p₇HK,
/// zh − H hh  =  3h_j p₃ (1 + D t)/2 − 5p₇HK,
/// ```
///
/// the fewest operations per pair (evaluated by Horner's rule).
#[inline(always)]
fn translation<T: Real>(g: &WallPair<T>, p: &Powers<T>) -> Axisymmetric<T> {
    let Powers {
        p1,
        p3,
        p7,
        t,
        h,
        h2,
        ..
    } = *p;
    let hh = g.hi * g.hj;
    let sum = g.ai2 + g.aj2;
    let difference = g.ai2 - g.aj2;
    let k = g.ai2 * g.aj2;
    let q = g.ai2.mul_add(g.hj, g.aj2 * g.hi);
    let hq = h * q;
    let h2k = h2 * k;
    let iso = {
        let third = c::<T>(1.5).mul_add(hq, c::<T>(0.5) * k);
        let second = c::<T>(-1.5).mul_add(hh, c::<T>(-0.25) * sum);
        let inner = (c::<T>(-2.5) * h2k).mul_add(t, third);
        p1 * inner.mul_add(t, second).mul_add(t, c::<T>(-0.75))
    };
    let offset = {
        let second = c::<T>(4.5).mul_add(hh, c::<T>(0.75) * sum);
        let third = c::<T>(-7.5).mul_add(hq, c::<T>(-2.5) * k);
        let inner = (c::<T>(17.5) * h2k).mul_add(t, third);
        p3 * inner.mul_add(t, second).mul_add(t, c::<T>(-0.75))
    };
    let vertical = {
        let first = c::<T>(3.0).mul_add(hh, c::<T>(-1.5) * h2);
        let second = (c::<T>(1.5) * h2).mul_add(sum, c::<T>(-6.0).mul_add(hq, c::<T>(-2.0) * k));
        p3 * (c::<T>(15.0) * h2k).mul_add(t, second).mul_add(t, first)
    };
    let w = c::<T>(5.0) * p7 * h * k;
    let horizontal = (c::<T>(-1.5) * g.hi * p3).mul_add((-difference).mul_add(t, c::<T>(1.0)), w);
    let upward = (c::<T>(1.5) * g.hj * p3).mul_add(difference.mul_add(t, c::<T>(1.0)), -w);
    beside_offset(p, iso, offset, [vertical, horizontal, upward])
}

/// The translation block from `iso`, `hh` (`offset`) and what is left of
/// `zz`, `hz` and `zh` beside `hh R R̄ᵀ` ([`translation`]).
#[inline(always)]
fn beside_offset<T: Real>(
    p: &Powers<T>,
    iso: T,
    offset: T,
    [vertical, horizontal, upward]: [T; 3],
) -> Axisymmetric<T> {
    Axisymmetric {
        iso,
        zz: (-p.h2).mul_add(offset, vertical),
        hh: offset,
        hz: (-p.h).mul_add(offset, horizontal),
        zh: p.h.mul_add(offset, upward),
    }
}

/// The rotation block, `¼ ∇ₓ × ∇ᵧ × G^im` (no Faxén terms: vorticity is
/// harmonic).
#[inline(always)]
fn rotation<T: Real>(p: &Powers<T>) -> Axisymmetric<T> {
    let hz = c::<T>(-1.125) * p.h * p.p5;
    Axisymmetric {
        iso: c::<T>(2.625) * p.p3 - c::<T>(4.5) * p.h2 * p.p5,
        zz: c::<T>(-2.25) * p.p3 + c::<T>(3.375) * p.h2 * p.p5,
        hh: c::<T>(-3.375) * p.p5,
        hz,
        zh: -hz,
    }
}

/// The translation block of a pair of equal radii `a_i = a_j = a`: the
/// polynomials of [`translation`] at `S = 2a²`, `D = 0`, `K = a⁴` and
/// `Q = a²H`,
///
/// ```text
/// iso = p₁ [−3/4 − t (3h_ih_j/2 + a²/2) + t² (3a²H²/2 + a⁴/2) − 5t³a⁴H²/2],
/// hh  = p₃ [−3/4 + t (9h_ih_j/2 + 3a²/2) − t² (15a²H²/2 + 5a⁴/2) + 35t³a⁴H²/2],
/// zz + H² hh = p₃ [3h_ih_j − 3H²/2 − t (3a²H² + 2a⁴) + 15t²a⁴H²],
/// hz + H hh  = −3h_i p₃/2 + 5p₇a⁴H,   zh − H hh = 3h_j p₃/2 − 5p₇a⁴H,
/// ```
///
/// whose coefficients are each one operation on `H²` and constants of the
/// target (about 30 operations a pair against 50).
#[inline(always)]
fn translation_equal_radii<T: Real>(g: &WallPair<T>, p: &Powers<T>) -> Axisymmetric<T> {
    let Powers {
        p1,
        p3,
        p7,
        t,
        h,
        h2,
        ..
    } = *p;
    let a2 = g.ai2;
    let a4 = a2 * a2;
    let hh = g.hi * g.hj;
    let iso = {
        let second = c::<T>(-1.5).mul_add(hh, c::<T>(-0.5) * a2);
        let third = (c::<T>(1.5) * a2).mul_add(h2, c::<T>(0.5) * a4);
        let fourth = (c::<T>(-2.5) * a4) * h2;
        p1 * fourth
            .mul_add(t, third)
            .mul_add(t, second)
            .mul_add(t, c::<T>(-0.75))
    };
    let offset = {
        let second = c::<T>(4.5).mul_add(hh, c::<T>(1.5) * a2);
        let third = (c::<T>(-7.5) * a2).mul_add(h2, c::<T>(-2.5) * a4);
        let fourth = (c::<T>(17.5) * a4) * h2;
        p3 * fourth
            .mul_add(t, third)
            .mul_add(t, second)
            .mul_add(t, c::<T>(-0.75))
    };
    let vertical = {
        let first = c::<T>(3.0).mul_add(hh, c::<T>(-1.5) * h2);
        let second = (c::<T>(-3.0) * a2).mul_add(h2, c::<T>(-2.0) * a4);
        let third = (c::<T>(15.0) * a4) * h2;
        p3 * third.mul_add(t, second).mul_add(t, first)
    };
    let w = (c::<T>(5.0) * a4) * h * p7;
    let horizontal = (c::<T>(-1.5) * g.hi).mul_add(p3, w);
    let upward = (c::<T>(1.5) * g.hj).mul_add(p3, -w);
    beside_offset(p, iso, offset, [vertical, horizontal, upward])
}

/// The angular velocity of target `i` from a force on source `j`, and of
/// `j` from a force on `i` (each with the roles exchanged: the source's
/// height `s` and radius squared `a²`), `½ ∇ₓ × (1 + a²/6 ∇ᵧ²) G^im`:
///
/// ```text
/// shear = 9s p₅/4 − 15a²H p₇/4,           lift = 3p₃/4,
/// spin  = 3(H + s) p₃/4 − 9a²H p₅/4 − H² shear,
/// tilt  = −3p₃/4 − 3a² p₅/2 − 2H shear,
/// ```
///
/// (spin and tilt by the identities that cancel their `s p₅` and `a² p₇`
/// terms against `shear`: `spin = 3(H+s)p₃/4 − 9H²s p₅/4 + a²(15H³p₇/4 −
/// 9Hp₅/4)` and `tilt = −3p₃/4 − 9Hs p₅/2 + a²(15H²p₇/2 − 3p₅/2)`
/// expanded). With `EQUAL_RADII` the radius's terms are the same for both.
#[inline(always)]
fn couplings<T: Real, const EQUAL_RADII: bool>(
    g: &WallPair<T>,
    p: &Powers<T>,
) -> (Coupling<T>, Coupling<T>) {
    let shared = CouplingFactors::of(p);
    let of_target = shared.radius_terms(g.ai2);
    let of_source = if EQUAL_RADII {
        of_target
    } else {
        shared.radius_terms(g.aj2)
    };
    (
        shared.coupling(g.hj, of_source),
        shared.coupling(g.hi, of_target),
    )
}

/// What the two couplings of a pair share (methods, not closures: all of
/// it must inline into the vector-feature caller).
#[derive(Clone, Copy)]
struct CouplingFactors<T> {
    lift: T,
    per_height: T,
    shear_radius: T,
    spin_radius: T,
    tilt_radius: T,
    h: T,
    twice_h: T,
    h2: T,
}

/// The terms of [`couplings`] of a sphere's radius: `−15a²H p₇/4`,
/// `−9a²H p₅/4` and `−3p₃/4 − 3a² p₅/2`.
#[derive(Clone, Copy)]
struct RadiusTerms<T> {
    shear: T,
    spin: T,
    tilt: T,
}

impl<T: Real> CouplingFactors<T> {
    #[inline(always)]
    fn of(p: &Powers<T>) -> Self {
        Self {
            lift: c::<T>(0.75) * p.p3,
            per_height: c::<T>(2.25) * p.p5,
            shear_radius: c::<T>(3.75) * p.h * p.p7,
            spin_radius: c::<T>(2.25) * p.h * p.p5,
            tilt_radius: c::<T>(1.5) * p.p5,
            h: p.h,
            twice_h: p.h + p.h,
            h2: p.h2,
        }
    }

    #[inline(always)]
    fn radius_terms(&self, a2: T) -> RadiusTerms<T> {
        RadiusTerms {
            shear: -(self.shear_radius * a2),
            spin: -(self.spin_radius * a2),
            tilt: -self.tilt_radius.mul_add(a2, self.lift),
        }
    }

    /// The coupling of a source at height `s` with the terms `r` of its radius.
    #[inline(always)]
    fn coupling(&self, s: T, r: RadiusTerms<T>) -> Coupling<T> {
        let shear = self.per_height.mul_add(s, r.shear);
        Coupling {
            spin: (-self.h2).mul_add(shear, (self.h + s).mul_add(self.lift, r.spin)),
            shear,
            tilt: (-self.twice_h).mul_add(shear, r.tilt),
            lift: self.lift,
        }
    }
}

/// The wall correction of every block of target `i` and source `j`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallBlocks<T> {
    /// Velocity of `i` from a force on `j`.
    pub tt: Axisymmetric<T>,
    /// Angular velocity of `i` from a force on `j`.
    pub rt: Coupling<T>,
    /// Velocity of `i` from a torque on `j`.
    pub tr: Coupling<T>,
    /// Angular velocity of `i` from a torque on `j`.
    pub rr: Axisymmetric<T>,
}

/// The wall correction of target `i` and source `j` (docs/MODEL.md §11):
/// translation alone, or every block with `ROTATION`; with `EQUAL_RADII`
/// for a pair of equal radii in fewer operations (`g.ai2` is taken for
/// both).
#[inline(always)]
pub fn wall_blocks<T: Real, const ROTATION: bool, const EQUAL_RADII: bool>(
    g: &WallPair<T>,
) -> WallBlocks<T> {
    let p = Powers::of(g);
    let tt = if EQUAL_RADII {
        translation_equal_radii(g, &p)
    } else {
        translation(g, &p)
    };
    if !ROTATION {
        let zero = c::<T>(0.0);
        let none = Coupling {
            spin: zero,
            shear: zero,
            tilt: zero,
            lift: zero,
        };
        let rr = Axisymmetric {
            iso: zero,
            zz: zero,
            hh: zero,
            hz: zero,
            zh: zero,
        };
        return WallBlocks {
            tt,
            rt: none,
            tr: none,
            rr,
        };
    }
    // tr(i, j) = rt(j, i)ᵀ: the source's coupling with r_h and q reversed,
    // transposed: (spin, shear, tilt, lift) → (−spin, shear, −lift, −tilt).
    let (rt, back) = couplings::<T, EQUAL_RADII>(g, &p);
    WallBlocks {
        tt,
        rt,
        tr: Coupling {
            spin: -back.spin,
            shear: back.shear,
            tilt: -back.lift,
            lift: -back.tilt,
        },
        rr: rotation(&p),
    }
}

impl<T: Real> WallBlocks<T> {
    /// The blocks of the pair the other way round, source `j` as the
    /// target of `i` (`M_ji = M_ijᵀ`: the grand mobility is symmetric),
    /// for the same offset `r_h = x_i − x_j`: each transposed, the
    /// couplings exchanged. Transposing swaps `hz` and `zh` of a tensor
    /// block, and of a coupling negates `spin` (`ẑ×` is antisymmetric) and
    /// swaps `tilt` and `lift` (`q v_z` and `ẑ (q·v)` are each other's
    /// transposes).
    #[inline(always)]
    pub fn transposed(&self) -> Self {
        let tensor = |m: &Axisymmetric<T>| Axisymmetric {
            hz: m.zh,
            zh: m.hz,
            ..*m
        };
        let coupling = |m: &Coupling<T>| Coupling {
            spin: -m.spin,
            shear: m.shear,
            tilt: m.lift,
            lift: m.tilt,
        };
        Self {
            tt: tensor(&self.tt),
            rt: coupling(&self.tr),
            tr: coupling(&self.rt),
            rr: tensor(&self.rr),
        }
    }
}

impl<T: Real> Axisymmetric<T> {
    /// `out += M v` for the horizontal offset `(rx, ry)`.
    #[inline(always)]
    pub fn add_to(&self, rx: T, ry: T, v: [T; 3], out: &mut [T; 3]) {
        let rv = rx.mul_add(v[0], ry * v[1]);
        let horizontal = self.hh.mul_add(rv, self.hz * v[2]);
        out[0] = self.iso.mul_add(v[0], horizontal.mul_add(rx, out[0]));
        out[1] = self.iso.mul_add(v[1], horizontal.mul_add(ry, out[1]));
        out[2] = (self.iso + self.zz).mul_add(v[2], self.zh.mul_add(rv, out[2]));
    }
}

impl<T: Real> Coupling<T> {
    /// `out += M v` for the horizontal offset `(rx, ry)`.
    #[inline(always)]
    pub fn add_to(&self, rx: T, ry: T, v: [T; 3], out: &mut [T; 3]) {
        let rv = rx.mul_add(v[0], ry * v[1]);
        let qv = rx.mul_add(v[1], -(ry * v[0]));
        let x = self.shear * (rx * qv - ry * rv) - self.tilt * ry * v[2];
        let y = self.shear * (ry * qv + rx * rv) + self.tilt * rx * v[2];
        out[0] = out[0] + x - self.spin * v[1];
        out[1] = out[1] + y + self.spin * v[0];
        out[2] = self.lift.mul_add(qv, out[2]);
    }
}

/// The floor's part of the fluid velocity at a point `d = x − x_j` from a
/// sphere of radius `aj`, centre height `hj`, exerting force `f`, the point
/// at height `h` above the floor: the translation block at a target of
/// radius 0 (docs/MODEL.md §11; [`super::field_velocity`] is the free part).
pub fn field_velocity_above_floor(d: [f64; 3], h: f64, hj: f64, aj: f64, f: [f64; 3]) -> [f64; 3] {
    let g = WallPair {
        rx: d[0],
        ry: d[1],
        hi: h,
        hj,
        ai2: 0.0,
        aj2: aj * aj,
    };
    let mut u = [0.0; 3];
    wall_blocks::<f64, false, false>(&g)
        .tt
        .add_to(d[0], d[1], f, &mut u);
    u
}

impl WallBlocks<f64> {
    /// The four blocks as 3 × 3 matrices `[tt, tr; rt, rr]` for the
    /// horizontal offset `(rx, ry)`, row-major, for dense assembly.
    pub fn matrices(&self, rx: f64, ry: f64) -> [[[f64; 3]; 3]; 4] {
        let mut out = [[[0.0; 3]; 3]; 4];
        for col in 0..3 {
            let mut e = [0.0; 3];
            e[col] = 1.0;
            let mut columns = [[0.0; 3]; 4];
            self.tt.add_to(rx, ry, e, &mut columns[0]);
            self.tr.add_to(rx, ry, e, &mut columns[1]);
            self.rt.add_to(rx, ry, e, &mut columns[2]);
            self.rr.add_to(rx, ry, e, &mut columns[3]);
            for (block, column) in columns.iter().enumerate() {
                for row in 0..3 {
                    out[block][row][col] = column[row];
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The self terms of docs/MODEL.md §11 at ξ = a/h (total mobility =
    /// free self term + wall correction). Both sides are short sums of
    /// O(1) terms, so 1e-14 relative is a few dozen roundings.
    #[test]
    fn self_terms_match_the_closed_forms() {
        for (a, h) in [(1.0, 1.0), (1.0, 1.3), (0.5, 2.0), (2.0, 7.0)] {
            let xi: f64 = a / h;
            let g = WallPair {
                rx: 0.0,
                ry: 0.0,
                hi: h,
                hj: h,
                ai2: a * a,
                aj2: a * a,
            };
            let m = wall_blocks::<f64, true, false>(&g).matrices(0.0, 0.0);
            let [tt, tr, rt, rr] = m;
            let close = |x: f64, y: f64| (x - y).abs() <= 1e-14 * y.abs().max(1.0 / a.powi(3));
            let free_t = 1.0 / a;
            let free_r = 0.75 / (a * a * a);
            assert!(close(
                free_t + tt[0][0],
                (1.0 - 9.0 * xi / 16.0 + xi.powi(3) / 8.0 - xi.powi(5) / 16.0) / a
            ));
            assert!(close(
                free_t + tt[1][1],
                (1.0 - 9.0 * xi / 16.0 + xi.powi(3) / 8.0 - xi.powi(5) / 16.0) / a
            ));
            assert!(close(
                free_t + tt[2][2],
                (1.0 - 9.0 * xi / 8.0 + xi.powi(3) / 2.0 - xi.powi(5) / 8.0) / a
            ));
            assert!(close(
                free_r + rr[0][0],
                0.75 / a.powi(3) * (1.0 - 5.0 * xi.powi(3) / 16.0)
            ));
            assert!(close(
                free_r + rr[2][2],
                0.75 / a.powi(3) * (1.0 - xi.powi(3) / 8.0)
            ));
            // Ω = (3/32)(ξ⁴/a²) ẑ × F: a force along +x turns the sphere about +y.
            let k = 3.0 / 32.0 * xi.powi(4) / (a * a);
            assert!(close(rt[1][0], k) && close(rt[0][1], -k));
            assert!(close(tr[0][1], k) && close(tr[1][0], -k), "tr = rtᵀ");
            for (r, row) in tt.iter().enumerate() {
                for (c, v) in row.iter().enumerate() {
                    if r != c {
                        assert!(v.abs() < 1e-15, "off-diagonal tt {v}");
                    }
                }
            }
        }
    }

    /// No slip: the fluid velocity of a sphere's force, free part plus
    /// image, vanishes on the floor, for a sphere of any radius (the
    /// source's Faxén operator acts on Blake's tensor, which vanishes on
    /// the plane for every source position). Sums of O(1) terms: 1e-15.
    #[test]
    fn the_flow_field_vanishes_on_the_floor() {
        let (hj, aj, f) = (2.5, 1.3, [0.3, -0.7, 1.1]);
        for (x, y) in [(0.0, 0.0), (1.7, -0.4), (-6.0, 3.0)] {
            let d = [x, y, -hj];
            let free = crate::kernel::field_velocity(d, aj, f);
            let image = field_velocity_above_floor(d, 0.0, hj, aj, f);
            for k in 0..3 {
                assert!(
                    (free[k] + image[k]).abs() < 1e-15,
                    "at ({x}, {y}): {free:?} {image:?}"
                );
            }
        }
    }

    /// The blocks of a pair of equal radii by the shorter polynomials are
    /// those of the general ones, every block, at separations from the
    /// self term to far away and heights from touching the floor up. Both
    /// are short sums of terms of the block's size: 1e-13 of the largest
    /// entry is a few hundred roundings.
    #[test]
    fn equal_radii_take_the_general_blocks() {
        for a in [1.0, 0.4, 2.5] {
            for (rx, ry, hi, hj) in [
                (0.0, 0.0, 1.0, 1.0),
                (0.3, -2.1, 1.2, 4.0),
                (-7.0, 5.5, 9.0, 1.1),
                (40.0, 3.0, 2.0, 30.0),
            ] {
                let (hi, hj) = (a * hi, a * hj);
                let g = WallPair {
                    rx,
                    ry,
                    hi,
                    hj,
                    ai2: a * a,
                    aj2: a * a,
                };
                let general = wall_blocks::<f64, true, false>(&g).matrices(rx, ry);
                let equal = wall_blocks::<f64, true, true>(&g).matrices(rx, ry);
                for (m, e) in general.iter().zip(&equal) {
                    let scale = m.iter().flatten().fold(0.0_f64, |s, v| s.max(v.abs()));
                    for (x, y) in m.iter().flatten().zip(e.iter().flatten()) {
                        assert!((x - y).abs() <= 1e-13 * scale, "{m:?} {e:?}");
                    }
                }
                let translation = wall_blocks::<f64, false, true>(&g).tt;
                assert_eq!(translation, wall_blocks::<f64, true, true>(&g).tt);
            }
        }
    }

    /// Reciprocity: the wall blocks of (i, j) are those of (j, i)
    /// transposed, for unequal radii and heights, off the symmetry axis.
    #[test]
    fn blocks_are_reciprocal() {
        let (hi, hj, ai, aj) = (2.3, 1.4, 1.7, 0.6);
        let (rx, ry) = (1.1, -0.8);
        let ij = WallPair {
            rx,
            ry,
            hi,
            hj,
            ai2: ai * ai,
            aj2: aj * aj,
        };
        let ji = WallPair {
            rx: -rx,
            ry: -ry,
            hi: hj,
            hj: hi,
            ai2: aj * aj,
            aj2: ai * ai,
        };
        let [tt, tr, rt, rr] = wall_blocks::<f64, true, false>(&ij).matrices(rx, ry);
        let [tt2, tr2, rt2, rr2] = wall_blocks::<f64, true, false>(&ji).matrices(-rx, -ry);
        // And the blocks of (j, i) from those of (i, j) as the direct
        // sum's pairs evaluated both ways at once take them.
        let [tt3, tr3, rt3, rr3] = wall_blocks::<f64, true, false>(&ij)
            .transposed()
            .matrices(rx, ry);
        for r in 0..3 {
            for col in 0..3 {
                assert!((tt[r][col] - tt2[col][r]).abs() < 1e-15);
                assert!((rr[r][col] - rr2[col][r]).abs() < 1e-15);
                assert!((tr[r][col] - rt2[col][r]).abs() < 1e-15);
                assert!((rt[r][col] - tr2[col][r]).abs() < 1e-15);
                for (m, m3) in [(tt2, tt3), (tr2, tr3), (rt2, rt3), (rr2, rr3)] {
                    assert!((m[r][col] - m3[r][col]).abs() < 1e-15, "transposed");
                }
            }
        }
    }
}
