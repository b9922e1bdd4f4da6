//! A small numeric abstraction so that one formula (the kernel's far-field
//! blocks) serves scalar code and explicit SIMD code alike.
//!
//! [`Real`] is implemented by `f64` (exact `1/√x`, unfused arithmetic: the
//! reference) and by eight-lane vectors: [`Portable`] everywhere, and on
//! x86-64 two AVX2 + FMA registers or one AVX-512 register, used only
//! behind a run-time feature check, [`Path`].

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
pub const WIDTH: usize = 8;

/// A vector of [`WIDTH`] doubles loaded from and summed back to memory.
pub trait Vector: Real {
    /// The lanes from memory.
    fn load(values: &[f64; WIDTH]) -> Self;
    /// The lanes, back in memory.
    fn store(self) -> [f64; WIDTH];
    /// The sum of the lanes, in a fixed order.
    fn sum(self) -> f64;

    /// Three vectors from memory: a block's three components. Written out,
    /// not by `array::map`, whose closure is compiled without the vector
    /// features and so calls the load intrinsic instead of inlining it.
    #[inline(always)]
    fn load3(values: &[[f64; WIDTH]; 3]) -> [Self; 3] {
        [
            Self::load(&values[0]),
            Self::load(&values[1]),
            Self::load(&values[2]),
        ]
    }

    /// Three vectors back in memory (written out as [`Self::load3`] is).
    #[inline(always)]
    fn store3(v: [Self; 3]) -> [[f64; WIDTH]; 3] {
        [v[0].store(), v[1].store(), v[2].store()]
    }
}

/// Eight f64 lanes in plain Rust: the portable fallback.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Portable([f64; WIDTH]);

macro_rules! lanewise {
    ($trait:ident, $method:ident, $op:tt) => {
        impl $trait for Portable {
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

impl Neg for Portable {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self(self.0.map(|x| -x))
    }
}

impl Real for Portable {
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

impl Vector for Portable {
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
        let l = self.0;
        ((l[0] + l[1]) + (l[2] + l[3])) + ((l[4] + l[5]) + (l[6] + l[7]))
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
    /// [`Portable`]: plain Rust, every processor.
    Portable = 0,
    /// `Avx2`: AVX2 + FMA, `1/√x` by the correctly rounded square root and
    /// divide.
    Avx2 = 1,
    /// `Avx512`: one AVX-512 register, `1/√x` by the `vrsqrt14pd`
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

    /// The path's name as a reader knows the instructions.
    pub fn name(self) -> &'static str {
        match self {
            Self::Portable => "portable",
            Self::Avx2 => "AVX2",
            Self::Avx512 => "AVX-512",
        }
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

/// Defines `fn $name(args) -> ret` that runs the generic `$generic::<V>(args)`
/// with the vector type of this process ([`Path::current`]), compiled with
/// that path's instructions: the one way a kernel is dispatched.
macro_rules! dispatched {
    ($(#[$doc:meta])* $vis:vis fn $name:ident => $generic:ident $(::<$($fixed:tt),*>)? ($($arg:ident : $ty:ty),* $(,)?) -> $ret:ty) => {
        $(#[$doc])*
        $vis fn $name($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,fma,avx512f")]
            fn avx512($($arg: $ty),*) -> $ret {
                $generic::<crate::simd::Avx512 $($(, $fixed)*)?>($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,fma")]
            fn avx2($($arg: $ty),*) -> $ret {
                $generic::<crate::simd::Avx2 $($(, $fixed)*)?>($($arg),*)
            }
            match crate::simd::Path::current() {
                // SAFETY: `Path::current` names only a path the processor supports.
                #[cfg(target_arch = "x86_64")]
                crate::simd::Path::Avx512 => unsafe { avx512($($arg),*) },
                #[cfg(target_arch = "x86_64")]
                crate::simd::Path::Avx2 => unsafe { avx2($($arg),*) },
                _ => $generic::<crate::simd::Portable $($(, $fixed)*)?>($($arg),*),
            }
        }
    };
}
pub(crate) use dispatched;

#[cfg(target_arch = "x86_64")]
pub use x86::{Avx2, Avx512};

#[cfg(target_arch = "x86_64")]
mod x86 {
    //! Eight f64 lanes: two AVX2 registers with FMA, or one AVX-512
    //! register with its inverse square root estimate.
    //!
    //! SAFETY (for every `unsafe` block below): a value of these types
    //! exists only inside code that runs after its `available` returned
    //! true (the kernels dispatch on [`super::Path::current`]), so the
    //! instructions these intrinsics emit are supported by the processor.

    use super::{Real, Vector, WIDTH};
    use std::arch::x86_64::*;
    use std::ops::{Add, Mul, Neg, Sub};

    /// Eight f64 lanes in two AVX2 registers.
    #[derive(Clone, Copy, Debug)]
    pub struct Avx2([__m256d; 2]);

    /// Eight f64 lanes in one AVX-512 register.
    #[derive(Clone, Copy, Debug)]
    pub struct Avx512(__m512d);

    impl Avx2 {
        /// Whether this processor has AVX2 and FMA.
        pub fn available() -> bool {
            is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")
        }

        #[inline(always)]
        fn each(self, o: Self, f: impl Fn(__m256d, __m256d) -> __m256d) -> Self {
            Self([f(self.0[0], o.0[0]), f(self.0[1], o.0[1])])
        }
    }

    impl Avx512 {
        /// Whether this processor has AVX2, FMA and AVX-512F.
        pub fn available() -> bool {
            Avx2::available() && is_x86_feature_detected!("avx512f")
        }
    }

    macro_rules! binary {
        ($trait:ident, $method:ident, $avx2:ident, $avx512:ident) => {
            impl $trait for Avx2 {
                type Output = Self;
                #[inline(always)]
                fn $method(self, o: Self) -> Self {
                    self.each(o, |a, b| unsafe { $avx2(a, b) })
                }
            }
            impl $trait for Avx512 {
                type Output = Self;
                #[inline(always)]
                fn $method(self, o: Self) -> Self {
                    Self(unsafe { $avx512(self.0, o.0) })
                }
            }
        };
    }
    binary!(Add, add, _mm256_add_pd, _mm512_add_pd);
    binary!(Sub, sub, _mm256_sub_pd, _mm512_sub_pd);
    binary!(Mul, mul, _mm256_mul_pd, _mm512_mul_pd);

    impl Neg for Avx2 {
        type Output = Self;
        #[inline(always)]
        fn neg(self) -> Self {
            self.each(self, |a, _| unsafe {
                _mm256_xor_pd(a, _mm256_set1_pd(-0.0))
            })
        }
    }

    impl Neg for Avx512 {
        type Output = Self;
        #[inline(always)]
        fn neg(self) -> Self {
            // The sign bit flipped in the integer domain (AVX-512F alone has
            // no floating-point xor).
            Self(unsafe {
                _mm512_castsi512_pd(_mm512_xor_si512(
                    _mm512_castpd_si512(self.0),
                    _mm512_set1_epi64(i64::MIN),
                ))
            })
        }
    }

    impl Real for Avx2 {
        #[inline(always)]
        fn splat(x: f64) -> Self {
            let v = unsafe { _mm256_set1_pd(x) };
            Self([v, v])
        }
        #[inline(always)]
        fn mul_add(self, b: Self, c: Self) -> Self {
            Self([0, 1].map(|h| unsafe { _mm256_fmadd_pd(self.0[h], b.0[h], c.0[h]) }))
        }
        #[inline(always)]
        fn keep_where_ge(self, a: Self, b: Self) -> Self {
            Self([0, 1].map(|h| unsafe {
                _mm256_and_pd(self.0[h], _mm256_cmp_pd::<_CMP_GE_OQ>(a.0[h], b.0[h]))
            }))
        }
        /// `1 / √x` with the correctly rounded vector square root and
        /// divide. (A single-precision `vrsqrtps` estimate refined by three
        /// Newton steps was measured 1.4× slower on the Zen-class cores this
        /// was first tuned on; see docs/PERFORMANCE_HISTORY.md.) `x = 0`
        /// gives +∞, which callers mask.
        #[inline(always)]
        fn inv_sqrt(self) -> Self {
            Self(
                self.0
                    .map(|x| unsafe { _mm256_div_pd(_mm256_set1_pd(1.0), _mm256_sqrt_pd(x)) }),
            )
        }
    }

    impl Real for Avx512 {
        #[inline(always)]
        fn splat(x: f64) -> Self {
            Self(unsafe { _mm512_set1_pd(x) })
        }
        #[inline(always)]
        fn mul_add(self, b: Self, c: Self) -> Self {
            Self(unsafe { _mm512_fmadd_pd(self.0, b.0, c.0) })
        }
        #[inline(always)]
        fn keep_where_ge(self, a: Self, b: Self) -> Self {
            Self(unsafe { _mm512_maskz_mov_pd(_mm512_cmp_pd_mask::<_CMP_GE_OQ>(a.0, b.0), self.0) })
        }
        /// `1 / √x` from `vrsqrt14pd` (relative error below 2⁻¹⁴) and two
        /// Newton steps `y ← y (3/2 − (x/2) y²)`, each squaring the error:
        /// below 2⁻⁵⁶ in exact arithmetic, a few ulp with rounding. `x = 0`
        /// gives NaN, which callers mask (they keep only lanes with
        /// x ≥ (a_i + a_j)² > 0).
        #[inline(always)]
        fn inv_sqrt(self) -> Self {
            Self(unsafe {
                let half = _mm512_mul_pd(self.0, _mm512_set1_pd(0.5));
                let three_halves = _mm512_set1_pd(1.5);
                let mut y = _mm512_rsqrt14_pd(self.0);
                for _ in 0..2 {
                    let yy = _mm512_mul_pd(y, y);
                    y = _mm512_mul_pd(y, _mm512_fnmadd_pd(half, yy, three_halves));
                }
                y
            })
        }
    }

    /// The lanes' sum in a fixed order, pairwise.
    #[inline(always)]
    fn pairwise(l: [f64; WIDTH]) -> f64 {
        ((l[0] + l[1]) + (l[2] + l[3])) + ((l[4] + l[5]) + (l[6] + l[7]))
    }

    impl Vector for Avx2 {
        #[inline(always)]
        fn load(values: &[f64; WIDTH]) -> Self {
            let p = values.as_ptr();
            Self(unsafe { [_mm256_loadu_pd(p), _mm256_loadu_pd(p.add(4))] })
        }
        #[inline(always)]
        fn store(self) -> [f64; WIDTH] {
            let mut lanes = [0.0; WIDTH];
            let p = lanes.as_mut_ptr();
            unsafe {
                _mm256_storeu_pd(p, self.0[0]);
                _mm256_storeu_pd(p.add(4), self.0[1]);
            }
            lanes
        }
        #[inline(always)]
        fn sum(self) -> f64 {
            pairwise(self.store())
        }
    }

    impl Vector for Avx512 {
        #[inline(always)]
        fn load(values: &[f64; WIDTH]) -> Self {
            Self(unsafe { _mm512_loadu_pd(values.as_ptr()) })
        }
        #[inline(always)]
        fn store(self) -> [f64; WIDTH] {
            let mut lanes = [0.0; WIDTH];
            unsafe { _mm512_storeu_pd(lanes.as_mut_ptr(), self.0) };
            lanes
        }
        #[inline(always)]
        fn sum(self) -> f64 {
            pairwise(self.store())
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
            check(Portable::load(&values).inv_sqrt().0);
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
        let zero = Portable::splat(0.0);
        let masked = zero.inv_sqrt().keep_where_ge(zero, Portable::splat(1.0));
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
