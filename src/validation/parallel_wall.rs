//! A sphere moving parallel to a no-slip plane, exactly: O'Neill's (1964,
//! Mathematika 11, 67) solution for translation and Dean & O'Neill's (1963,
//! Mathematika 10, 13) for rotation about an axis parallel to the plane, in
//! bispherical coordinates (cosh α = h/a). Each reduces to a three-term
//! recurrence for coefficients `A_n` (n ≥ 1), from which the force and
//! torque follow as series; here they are solved by Thomas's algorithm and
//! the series summed until their terms fall below 1e-17 relative
//! ((n + ½)α > 40).
//!
//! Normalised by 6πμ a^k (force from translation by 6πμaU, force from
//! rotation and torque from translation by 6πμa²(U or Ω), torque from
//! rotation by 6πμa³Ω), the four resistances `F_t, F_r, T_t, T_r` tend to
//! 1, 0, 0, 4/3 far from the plane, and reciprocity makes `F_r = T_t`
//! (tested). The mobility of a torque-free sphere pushed along the plane,
//! as a fraction of its free mobility, is then `1/(F_t − F_r T_t / T_r)`.

/// `coth x`, 1 to double precision beyond x = 20.
fn coth(x: f64) -> f64 {
    if x > 20.0 { 1.0 } else { 1.0 / x.tanh() }
}

/// `1/sinh x`, 0 beyond the range of `sinh`.
fn csch(x: f64) -> f64 {
    if x > 700.0 { 0.0 } else { 1.0 / x.sinh() }
}

/// Which motion along the plane.
#[derive(Clone, Copy, PartialEq)]
enum Motion {
    Translation,
    Rotation,
}

/// The force and torque (normalised as in the module documentation) on a
/// sphere in `motion` at `h_over_a`.
fn resistance(h_over_a: f64, motion: Motion) -> (f64, f64) {
    let alpha = h_over_a.acosh();
    let (sh, ch) = (alpha.sinh(), coth(alpha));
    let terms = ((40.0 / alpha).ceil() as usize + 5).max(20);
    let half = |n: usize| (n as f64 + 0.5) * alpha;
    // k_n = (n + ½) coth((n + ½)α) − coth α.
    let k: Vec<f64> = (0..terms + 2)
        .map(|n| (n as f64 + 0.5) * coth(half(n)) - ch)
        .collect();
    let l = |n: usize| {
        let n = n as f64;
        -(((0.5 - n) * alpha).exp() / (2.0 * n - 1.0)
            - (-(n + 1.5) * alpha).exp() / (2.0 * n + 3.0))
            / std::f64::consts::SQRT_2
    };
    // The recurrence: lower[i] A_{i−1} + diagonal[i] A_i + upper[i] A_{i+1} = rhs[i].
    let (mut lower, mut diagonal, mut upper, mut rhs) = (
        vec![0.0; terms],
        vec![0.0; terms],
        vec![0.0; terms],
        vec![0.0; terms],
    );
    for i in 1..=terms {
        let f = i as f64;
        let before = (2.0 * f - 1.0) * k[i - 1] - (2.0 * f - 3.0) * k[i];
        let after = (2.0 * f + 5.0) * k[i] - (2.0 * f + 3.0) * k[i + 1];
        lower[i - 1] = before * (f - 1.0) / (2.0 * f - 1.0);
        diagonal[i - 1] = -before * f / (2.0 * f + 1.0) - after * (f + 1.0) / (2.0 * f + 1.0);
        upper[i - 1] = after * (f + 2.0) / (2.0 * f + 3.0);
        rhs[i - 1] = match motion {
            Motion::Translation => {
                std::f64::consts::SQRT_2
                    * (2.0 * coth(half(i)) - coth(half(i - 1)) - coth(half(i + 1)))
            }
            Motion::Rotation => {
                let r = (2.0 * f + 1.0).powi(2)
                    * (alpha.exp() / (2.0 * f - 1.0) + (-alpha).exp() / (2.0 * f + 3.0))
                    * csch(half(i))
                    - (2.0 * f - 1.0) * csch(half(i - 1))
                    - (2.0 * f + 3.0) * csch(half(i + 1));
                -std::f64::consts::SQRT_2 * (-half(i)).exp() / (2.0 * f + 1.0) / sh * r
            }
        };
    }
    let solved = thomas(&lower, &diagonal, &upper, &rhs);
    let a = |n: usize| {
        if (1..=terms).contains(&n) {
            solved[n - 1]
        } else {
            0.0
        }
    };
    let e = |n: usize| {
        let f = n as f64;
        let own = match motion {
            // 2√2 e^{−x}/sinh x, written without overflow.
            Motion::Translation => {
                let x = half(n);
                2.0 * std::f64::consts::SQRT_2 * 2.0 * (-2.0 * x).exp() / (1.0 - (-2.0 * x).exp())
            }
            Motion::Rotation => {
                (std::f64::consts::SQRT_2 * (2.0 * f + 1.0) * (-half(n)).exp() - l(n) / sh)
                    * csch(half(n))
            }
        };
        own + k[n] * (f - 1.0) * f / (2.0 * f - 1.0) * a(n.wrapping_sub(1))
            - k[n] * (f + 1.0) * (f + 2.0) / (2.0 * f + 3.0) * a(n + 1)
    };
    let c = |n: usize| {
        if n == 0 {
            return 0.0;
        }
        let f = n as f64;
        let mut c = -2.0
            * k[n]
            * ((f - 1.0) / (2.0 * f - 1.0) * a(n - 1) - a(n)
                + (f + 2.0) / (2.0 * f + 3.0) * a(n + 1));
        if motion == Motion::Rotation {
            c += 4.0 * l(n) / sh * csch(half(n));
        }
        c
    };
    let b = |n: usize| {
        let f = n as f64;
        if n == 0 {
            0.0
        } else {
            (f - 1.0) * a(n - 1) - (2.0 * f + 1.0) * a(n) + (f + 2.0) * a(n + 1)
        }
    };
    let d = |n: usize| {
        let f = n as f64;
        -0.5 * (f - 1.0) * f * a(n.wrapping_sub(1)) + 0.5 * (f + 1.0) * (f + 2.0) * a(n + 1)
    };
    let (mut force, mut torque) = (0.0, 0.0);
    for n in 0..terms {
        let f = n as f64;
        force += e(n) + f * (f + 1.0) * c(n);
        let decay = (-(2.0 * f + 1.0) * alpha).exp();
        torque += (2.0 + decay)
            * (f * (f + 1.0) * (2.0 * a(n) + c(n) * ch) - (2.0 * f + 1.0 - ch) * e(n))
            + (2.0 - decay) * (f * (f + 1.0) * b(n) * ch - (2.0 * f + 1.0 - ch) * d(n));
    }
    let root2 = std::f64::consts::SQRT_2;
    match motion {
        Motion::Translation => (root2 / 6.0 * sh * force, torque * sh * sh / (9.0 * root2)),
        Motion::Rotation => (
            -root2 / 6.0 * sh * sh * force,
            4.0 / 9.0 * (1.0 - torque * sh.powi(3) / (4.0 * root2)),
        ),
    }
}

/// Solves the tridiagonal system `lower[i] x[i−1] + diagonal[i] x[i] +
/// upper[i] x[i+1] = rhs[i]` by forward elimination and back substitution.
fn thomas(lower: &[f64], diagonal: &[f64], upper: &[f64], rhs: &[f64]) -> Vec<f64> {
    let n = diagonal.len();
    let (mut c, mut d) = (vec![0.0; n], vec![0.0; n]);
    for i in 0..n {
        let previous = if i == 0 {
            (0.0, 0.0)
        } else {
            (c[i - 1], d[i - 1])
        };
        let pivot = diagonal[i] - lower[i] * previous.0;
        c[i] = upper[i] / pivot;
        d[i] = (rhs[i] - lower[i] * previous.1) / pivot;
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        x[i] = d[i] - if i + 1 < n { c[i] * x[i + 1] } else { 0.0 };
    }
    x
}

/// The four resistances `(F_t, T_t, F_r, T_r)` of a sphere at `h_over_a`
/// moving along the plane (module documentation).
pub fn parallel_resistances(h_over_a: f64) -> (f64, f64, f64, f64) {
    assert!(
        h_over_a > 1.0,
        "the sphere must not touch the wall (h/a = {h_over_a})"
    );
    let (ft, tt) = resistance(h_over_a, Motion::Translation);
    let (fr, tr) = resistance(h_over_a, Motion::Rotation);
    (ft, tt, fr, tr)
}

/// The exact mobility of a torque-free sphere pushed parallel to the
/// plane, as a fraction of its free mobility: `1/(F_t − F_r T_t / T_r)`.
pub fn oneill_parallel_mobility(h_over_a: f64) -> f64 {
    let (ft, tt, fr, tr) = parallel_resistances(h_over_a);
    1.0 / (ft - fr * tt / tr)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reciprocity (F_r = T_t) and the far limits (1, 0, 0, 4/3 to
    /// O(ξ)): independent checks of both solutions' normalisation. The
    /// two couplings are different series of different recurrences, equal
    /// only if both are right: 1e-10 of their size.
    #[test]
    fn the_resistances_are_reciprocal_and_tend_to_the_free_ones() {
        for h in [1.05, 1.5431, 3.7622, 10.0] {
            let (_, tt, fr, _) = parallel_resistances(h);
            assert!(
                (tt - fr).abs() <= 1e-10 * tt.abs(),
                "h/a = {h}: {tt} vs {fr}"
            );
        }
        let (ft, tt, _, tr) = parallel_resistances(1000.0);
        assert!((ft - 1.0 - 9.0 / 16.0 / 1000.0).abs() < 1e-5);
        assert!(tt.abs() < 1e-9 && (tr - 4.0 / 3.0).abs() < 1e-8);
    }

    /// docs/MODEL.md §11: the RPY–Blake parallel self mobility
    /// overestimates the exact one by 3.8% at h/a = 1.543, 1.3% at 2 and
    /// 0.10% at 3.76 (quoted to two digits).
    #[test]
    fn the_model_overestimates_oneill_as_documented() {
        for (h, excess) in [(1.5431f64, 0.038), (2.0, 0.0127), (3.7622, 0.0010)] {
            let xi = 1.0 / h;
            let model = 1.0 - 9.0 * xi / 16.0 + xi.powi(3) / 8.0 - xi.powi(5) / 16.0;
            let measured = model / oneill_parallel_mobility(h) - 1.0;
            assert!(
                (measured - excess).abs() < 0.05 * excess,
                "h/a = {h}: {measured}"
            );
        }
    }
}
