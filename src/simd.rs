//! A small numeric abstraction so that one formula (the kernel's far-field
//! blocks) serves scalar code and explicit SIMD code alike.
//!
//! [`Real`] is implemented by `f64` (exact `1/√x`, unfused arithmetic: the
//! reference) and by four-lane vectors: [`Portable4`] everywhere, and on
//! x86-64 an AVX2 + FMA vector used only behind a run-time feature check.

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

#[cfg(target_arch = "x86_64")]
pub use avx2::Avx2;

#[cfg(target_arch = "x86_64")]
mod avx2 {
    //! Four f64 lanes in an AVX2 register, with FMA.
    //!
    //! SAFETY (for every `unsafe` block below): an `Avx2` value exists only
    //! inside code that runs after [`Avx2::available`] returned true (the
    //! direct sum dispatches on it), so the AVX2 and FMA instructions these
    //! intrinsics emit are supported by the processor.

    use super::{Real, Vector, WIDTH};
    use std::arch::x86_64::*;
    use std::ops::{Add, Mul, Neg, Sub};

    #[derive(Clone, Copy, Debug)]
    /// Four f64 lanes in an AVX2 register.
    pub struct Avx2(__m256d);

    impl Avx2 {
        /// Whether this processor has AVX2 and FMA.
        pub fn available() -> bool {
            is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")
        }
    }

    macro_rules! binary {
        ($trait:ident, $method:ident, $intrinsic:ident) => {
            impl $trait for Avx2 {
                type Output = Self;
                #[inline(always)]
                fn $method(self, o: Self) -> Self {
                    Self(unsafe { $intrinsic(self.0, o.0) })
                }
            }
        };
    }
    binary!(Add, add, _mm256_add_pd);
    binary!(Sub, sub, _mm256_sub_pd);
    binary!(Mul, mul, _mm256_mul_pd);

    impl Neg for Avx2 {
        type Output = Self;
        #[inline(always)]
        fn neg(self) -> Self {
            Self(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
        }
    }

    impl Real for Avx2 {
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
        /// `1 / √x` with the correctly rounded vector square root and
        /// divide. (A single-precision `vrsqrtps` estimate refined by three
        /// Newton steps was measured 1.4× slower on this machine's Zen-class
        /// cores, whose multiply pipes are the loop's bottleneck; see
        /// docs/PERFORMANCE_HISTORY.md.) `x = 0` gives +∞, which callers mask.
        #[inline(always)]
        fn inv_sqrt(self) -> Self {
            Self(unsafe { _mm256_div_pd(_mm256_set1_pd(1.0), _mm256_sqrt_pd(self.0)) })
        }
    }

    impl Vector for Avx2 {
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
                let v = Avx2::load(&values).inv_sqrt();
                let mut out = [0.0; WIDTH];
                for (l, o) in out.iter_mut().enumerate() {
                    let mut one_hot = [0.0; WIDTH];
                    one_hot[l] = 1.0;
                    *o = (v * Avx2::load(&one_hot)).sum();
                }
                check(out);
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
    }
}
