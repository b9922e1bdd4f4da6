//! A small numeric abstraction so that one formula (the kernel's far-field
//! blocks) serves scalar code and explicit SIMD code alike.
//!
//! [`Real`] is implemented by `f64` (exact `1/√x`, unfused arithmetic: the
//! reference) and by four-lane vectors: [`Portable4`] everywhere, and on
//! x86-64 AVX2 + FMA vectors (with AVX-512's inverse square root where the
//! processor has it) used only behind a run-time feature check, [`Path`].

use std::ops::{Add, Mul, Neg, Sub};

/// Arithmetic a kernel formula may use.
pub trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Neg<Output = Self>
{
    /// Every lane `x`.
    fn splat(x: f64) -> Self;
    /// `self · b + c`: one rounding on the FMA vector, two elsewhere (a
    /// software FMA would be slow where the hardware has none).
    fn mul_add(self, b: Self, c: Self) -> Self;
    /// `self` where `a ≥ b`, else 0 (lane by lane; a NaN in `self` is
    /// replaced by 0 where the mask is false).
    fn keep_where_ge(self, a: Self, b: Self) -> Self;
    /// `1/√self`.
    fn inv_sqrt(self) -> Self;
}

impl Real for f64 {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn mul_add(self, b: Self, c: Self) -> Self {
        self * b + c
    }
    #[inline(always)]
    fn keep_where_ge(self, a: Self, b: Self) -> Self {
        if a >= b { self } else { 0.0 }
    }
    #[inline(always)]
    fn inv_sqrt(self) -> Self {
        1.0 / self.sqrt()
    }
}

/// Lanes of the vector types.
pub const WIDTH: usize = 4;

/// A vector of [`WIDTH`] doubles loaded from and summed back to memory.
pub trait Vector: Real {
    /// The lanes from memory.
    fn load(values: &[f64; WIDTH]) -> Self;
    /// The lanes, back in memory.
    fn store(self) -> [f64; WIDTH];
    /// The sum of the lanes, in a fixed order.
    fn sum(self) -> f64;
}

/// Four f64 lanes in plain Rust: the portable fallback.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Portable4([f64; WIDTH]);

macro_rules! lanewise {
    ($trait:ident, $method:ident, $op:tt) => {
        impl $trait for Portable4 {
            type Output = Self;
            #[inline(always)]
            fn $method(self, o: Self) -> Self {
                Self(std::array::from_fn(|l| self.0[l] $op o.0[l]))
            }
        }
    };
}
lanewise!(Add, add, +);
lanewise!(Sub, sub, -);
lanewise!(Mul, mul, *);

impl Neg for Portable4 {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self(self.0.map(|x| -x))
    }
}

impl Real for Portable4 {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Self([x; WIDTH])
    }
    #[inline(always)]
    fn mul_add(self, b: Self, c: Self) -> Self {
        Self(std::array::from_fn(|l| self.0[l] * b.0[l] + c.0[l]))
    }
    #[inline(always)]
    fn keep_where_ge(self, a: Self, b: Self) -> Self {
        Self(std::array::from_fn(|l| {
            self.0[l].keep_where_ge(a.0[l], b.0[l])
        }))
    }
    #[inline(always)]
    fn inv_sqrt(self) -> Self {
        Self(self.0.map(f64::inv_sqrt))
    }
}

impl Vector for Portable4 {
    #[inline(always)]
    fn load(values: &[f64; WIDTH]) -> Self {
        Self(*values)
    }
    #[inline(always)]
    fn store(self) -> [f64; WIDTH] {
        self.0
    }
    #[inline(always)]
    fn sum(self) -> f64 {
        (self.0[0] + self.0[1]) + (self.0[2] + self.0[3])
    }
}

/// Which vector code the kernels run, chosen once per process: the best
/// the processor supports, or the one `SEDIMENT_SIMD` names (`avx512`,
/// `avx2`, `portable`), so that benchmarks and tests can set the paths side
/// by side in one run. A name the processor cannot run falls back to the
/// best it can.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u8)]
pub enum Path {
    /// [`Portable4`]: plain Rust, every processor.
    Portable = 0,
    /// `Avx2`: AVX2 + FMA, `1/√x` by the correctly rounded square root and
    /// divide.
    Avx2 = 1,
    /// `Avx512`: the same four lanes with AVX-512F/VL's `vrsqrt14pd`
    /// estimate refined by two Newton steps.
    Avx512 = 2,
}

impl Path {
    /// The most capable path this processor runs.
    pub fn supported() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if Avx512::available() {
                return Self::Avx512;
            }
            if Avx2::available() {
                return Self::Avx2;
            }
        }
        Self::Portable
    }

    /// The path of this process: [`Self::supported`], lower if
    /// `SEDIMENT_SIMD` asks for it, or what [`Self::select`] set last.
    pub fn current() -> Self {
        match CHOSEN.load(std::sync::atomic::Ordering::Relaxed) {
            UNSET => {
                let asked = match std::env::var("SEDIMENT_SIMD").as_deref() {
                    Ok("portable") => Self::Portable,
                    Ok("avx2") => Self::Avx2,
                    _ => Self::Avx512,
                };
                Self::select(asked)
            }
            code => Self::from_code(code),
        }
    }

    /// Makes `asked` (or, if the processor cannot run it, the best path it
    /// can) the path of every kernel from now on, and returns it: for
    /// benchmarks that time the paths side by side in one run.
    pub fn select(asked: Self) -> Self {
        let path = asked.min(Self::supported());
        CHOSEN.store(path as u8, std::sync::atomic::Ordering::Relaxed);
        path
    }

    fn from_code(code: u8) -> Self {
        match code {
            0 => Self::Portable,
            1 => Self::Avx2,
            _ => Self::Avx512,
        }
    }
}

/// [`Path::current`] as its discriminant, [`UNSET`] before the first use.
static CHOSEN: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(UNSET);
const UNSET: u8 = u8::MAX;

#[cfg(target_arch = "x86_64")]
pub use x86::{Avx2, Avx512};

#[cfg(target_arch = "x86_64")]
mod x86 {
    //! Four f64 lanes in an AVX2 register, with FMA; the AVX-512 variant
    //! differs only in its inverse square root.
    //!
    //! SAFETY (for every `unsafe` block below): a value of these types
    //! exists only inside code that runs after its `available` returned
    //! true (the kernels dispatch on [`super::Path::current`]), so the
    //! instructions these intrinsics emit are supported by the processor.

    use super::{Real, Vector, WIDTH};
    use std::arch::x86_64::*;
    use std::ops::{Add, Mul, Neg, Sub};

    macro_rules! four_lanes {
        ($name:ident, $doc:literal) => {
            #[derive(Clone, Copy, Debug)]
            #[doc = $doc]
            pub struct $name(__m256d);

            impl Add for $name {
                type Output = Self;
                #[inline(always)]
                fn add(self, o: Self) -> Self {
                    Self(unsafe { _mm256_add_pd(self.0, o.0) })
                }
            }

            impl Sub for $name {
                type Output = Self;
                #[inline(always)]
                fn sub(self, o: Self) -> Self {
                    Self(unsafe { _mm256_sub_pd(self.0, o.0) })
                }
            }

            impl Mul for $name {
                type Output = Self;
                #[inline(always)]
                fn mul(self, o: Self) -> Self {
                    Self(unsafe { _mm256_mul_pd(self.0, o.0) })
                }
            }

            impl Neg for $name {
                type Output = Self;
                #[inline(always)]
                fn neg(self) -> Self {
                    Self(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
                }
            }

            impl Vector for $name {
                #[inline(always)]
                fn load(values: &[f64; WIDTH]) -> Self {
                    Self(unsafe { _mm256_loadu_pd(values.as_ptr()) })
                }
                #[inline(always)]
                fn store(self) -> [f64; WIDTH] {
                    let mut lanes = [0.0; WIDTH];
                    unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), self.0) };
                    lanes
                }
                #[inline(always)]
                fn sum(self) -> f64 {
                    let lanes = self.store();
                    (lanes[0] + lanes[1]) + (lanes[2] + lanes[3])
                }
            }
        };
    }

    four_lanes!(Avx2, "Four f64 lanes in an AVX2 register.");
    four_lanes!(
        Avx512,
        "Four f64 lanes in an AVX2 register, with AVX-512F/VL's inverse square root."
    );

    impl Avx2 {
        /// Whether this processor has AVX2 and FMA.
        pub fn available() -> bool {
            is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")
        }
    }

    impl Avx512 {
        /// Whether this processor has AVX2, FMA, AVX-512F and AVX-512VL.
        pub fn available() -> bool {
            Avx2::available()
                && is_x86_feature_detected!("avx512f")
                && is_x86_feature_detected!("avx512vl")
        }
    }

    /// The operations both types share but for the inverse square root.
    macro_rules! real {
        ($name:ident, $inv_sqrt:expr) => {
            impl Real for $name {
                #[inline(always)]
                fn splat(x: f64) -> Self {
                    Self(unsafe { _mm256_set1_pd(x) })
                }
                #[inline(always)]
                fn mul_add(self, b: Self, c: Self) -> Self {
                    Self(unsafe { _mm256_fmadd_pd(self.0, b.0, c.0) })
                }
                #[inline(always)]
                fn keep_where_ge(self, a: Self, b: Self) -> Self {
                    Self(unsafe { _mm256_and_pd(self.0, _mm256_cmp_pd::<_CMP_GE_OQ>(a.0, b.0)) })
                }
                #[inline(always)]
                fn inv_sqrt(self) -> Self {
                    let f: fn(__m256d) -> __m256d = $inv_sqrt;
                    Self(f(self.0))
                }
            }
        };
    }

    // `1 / √x` with the correctly rounded vector square root and divide.
    // (A single-precision `vrsqrtps` estimate refined by three Newton steps
    // was measured 1.4× slower on the Zen-class cores this was first tuned
    // on; see docs/PERFORMANCE_HISTORY.md.) `x = 0` gives +∞, which callers
    // mask.
    real!(Avx2, |x| unsafe {
        _mm256_div_pd(_mm256_set1_pd(1.0), _mm256_sqrt_pd(x))
    });

    // `1 / √x` from `vrsqrt14pd` (relative error below 2⁻¹⁴) and two Newton
    // steps `y ← y (3/2 − (x/2) y²)`, each squaring the error: below 2⁻⁵⁶
    // in exact arithmetic, a few ulp with rounding. `x = 0` gives NaN,
    // which callers mask (they keep only lanes with x ≥ (a_i + a_j)² > 0).
    real!(Avx512, |x| unsafe { rsqrt_newton(x) });

    #[inline]
    #[target_feature(enable = "avx2,fma,avx512f,avx512vl")]
    fn rsqrt_newton(x: __m256d) -> __m256d {
        let half = _mm256_mul_pd(x, _mm256_set1_pd(0.5));
        let three_halves = _mm256_set1_pd(1.5);
        let mut y = _mm256_rsqrt14_pd(x);
        for _ in 0..2 {
            let yy = _mm256_mul_pd(y, y);
            y = _mm256_mul_pd(y, _mm256_fnmadd_pd(half, yy, three_halves));
        }
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every path of `1/√x` agrees with the scalar `1/√x` (two correct
    /// roundings, so to 2 ulp; 8e-16 relative is about 4 ulp) across 40
    /// decades.
    #[test]
    fn inverse_square_root_agrees_on_every_path() {
        let xs: Vec<f64> = (0..400)
            .map(|k| 10f64.powf(-20.0 + 0.1 * k as f64) * (1.0 + 0.37 * (k % 3) as f64))
            .collect();
        for chunk in xs.chunks_exact(WIDTH) {
            let values: [f64; WIDTH] = chunk.try_into().unwrap();
            let exact = values.map(|x| 1.0 / x.sqrt());
            let check = |got: [f64; WIDTH]| {
                for (g, e) in got.iter().zip(&exact) {
                    assert!(((g - e) / e).abs() < 8e-16, "{g} vs {e}");
                }
            };
            check(Portable4::load(&values).inv_sqrt().0);
            #[cfg(target_arch = "x86_64")]
            if Avx2::available() {
                check(Avx2::load(&values).inv_sqrt().store());
            }
            #[cfg(target_arch = "x86_64")]
            if Avx512::available() {
                check(Avx512::load(&values).inv_sqrt().store());
            }
        }
    }

    #[test]
    fn masked_zero_gives_zero_not_nan() {
        let zero = Portable4::splat(0.0);
        let masked = zero.inv_sqrt().keep_where_ge(zero, Portable4::splat(1.0));
        assert_eq!(masked.sum(), 0.0);
        #[cfg(target_arch = "x86_64")]
        if Avx2::available() {
            let zero = Avx2::splat(0.0);
            assert_eq!(
                zero.inv_sqrt().keep_where_ge(zero, Avx2::splat(1.0)).sum(),
                0.0
            );
        }
        #[cfg(target_arch = "x86_64")]
        if Avx512::available() {
            let zero = Avx512::splat(0.0);
            assert_eq!(
                zero.inv_sqrt()
                    .keep_where_ge(zero, Avx512::splat(1.0))
                    .sum(),
                0.0
            );
        }
    }
}
