//! Exact Stokes resistance of two equal spheres moving perpendicular to their
//! line of centres, by the twin multipole expansion of Jeffrey & Onishi (1984,
//! J. Fluid Mech. 139, 261; §4 for the A and B functions, §7 for C), with the
//! recurrences as corrected by Townsend (2018, arXiv:1802.08226, eqs. 18–29).
//! It gives the exact speed of a side-by-side pair settling under gravity,
//! the reference RPY is compared with in docs/VALIDATION.md (the line-of-
//! centres case is Stimson & Jeffery's, [`crate::validation::stimson_jeffery_speed`]).
//!
//! For size ratio λ = 1 and scaled centre distance s = 2r/(a₁+a₂) = l (radii):
//!
//! ```text
//! Y^A₁₁ = Σ_{k even} f_k^A / (2s)^k       Y^A₁₂ = −Σ_{k odd}  f_k^A / (2s)^k
//! Y^B₁₁ = Σ_{k odd}  f_k^B / (2s)^k       Y^B₁₂ = −Σ_{k even} f_k^B / (2s)^k
//! Y^C₁₁ = Σ_{k even} f_k^C / (2s)^k       Y^C₁₂ =  Σ_{k odd}  f_k^C / (2s)^k
//! f_k^A = 2^k Σ_q P_{1,k−q,q},  f_k^B = 2^{k+1} Σ_q Q_{1,k−q,q}   (translation: P₁₀₀ = V₁₀₀ = 1)
//! f_k^C = 2^k Σ_q Q_{1,k−q,q}                                      (rotation:    Q₁₀₀ = 1)
//! ```
//!
//! with the recurrences for P, V, Q in `Multipoles::new`. The series
//! converge for s > 2, their terms falling as (2/s)^k: 150 terms are exact to
//! rounding from l = 2.5 (0.8¹⁵⁰ ≈ 3·10⁻¹⁵) and to 2·10⁻⁸ at l = 2.25.

/// Terms of the series: see the module's convergence note.
pub const TERMS: usize = 150;

/// The coefficients f_k(λ = 1) of Y^A, Y^B and Y^C, k = 0 … terms.
pub struct Coefficients {
    ya: Vec<f64>,
    yb: Vec<f64>,
    yc: Vec<f64>,
}

/// The six resistance functions of equal spheres for motion perpendicular to
/// the line of centres (Jeffrey & Onishi's normalisation: Y^A₁₁ → 1,
/// Y^C₁₁ → 1 far apart).
#[derive(Debug, Clone, Copy)]
pub struct Perpendicular {
    /// Y^A₁₁: a sphere's own force–velocity resistance.
    pub y11a: f64,
    /// Y^A₁₂: the partner's.
    pub y12a: f64,
    /// Y^B₁₁: torque from own translation.
    pub y11b: f64,
    /// Y^B₁₂: torque from the partner's translation.
    pub y12b: f64,
    /// Y^C₁₁: torque from own rotation.
    pub y11c: f64,
    /// Y^C₁₂: torque from the partner's rotation.
    pub y12c: f64,
}

/// A side-by-side settling pair, torque-free: fall speed in units of one
/// sphere's Stokes speed, and each sphere's angular speed (units of U₀/a),
/// positive when the sides facing each other move down.
#[derive(Debug, Clone, Copy)]
pub struct SideBySide {
    /// Fall speed, units of one sphere's Stokes speed.
    pub speed: f64,
    /// Angular speed of each sphere, U₀/a.
    pub spin: f64,
}

impl Coefficients {
    /// Runs the recurrences for `terms` orders (cost O(terms⁴), memory
    /// 3·terms³ doubles: 0.3 s and 80 MB at [`TERMS`]).
    pub fn new(terms: usize) -> Self {
        let translation = Multipoles::new(terms, Start::Translation);
        let ya = translation.sums(|m, p, q| m.p[m.at(1, p, q)], 1.0);
        let yb = translation.sums(|m, p, q| m.q[m.at(1, p, q)], 2.0);
        drop(translation);
        let rotation = Multipoles::new(terms, Start::Rotation);
        let yc = rotation.sums(|m, p, q| m.q[m.at(1, p, q)], 1.0);
        Coefficients { ya, yb, yc }
    }

    /// f_k^A (Jeffrey & Onishi's tabulated coefficients of Y^A), for tests.
    pub fn ya(&self) -> &[f64] {
        &self.ya
    }

    /// The resistance functions at centre distance `l` radii (`l` > 2).
    pub fn perpendicular(&self, l: f64) -> Perpendicular {
        let sum = |f: &[f64], parity: usize| -> f64 {
            let x = 1.0 / (2.0 * l);
            let mut power = 1.0;
            let mut total = 0.0;
            for (k, fk) in f.iter().enumerate() {
                if k % 2 == parity {
                    total += fk * power;
                }
                power *= x;
            }
            total
        };
        Perpendicular {
            y11a: sum(&self.ya, 0),
            y12a: -sum(&self.ya, 1),
            y11b: sum(&self.yb, 1),
            y12b: -sum(&self.yb, 0),
            y11c: sum(&self.yc, 0),
            y12c: sum(&self.yc, 1),
        }
    }

    /// Two equal spheres side by side (line of centres horizontal), each
    /// under its own weight, free to rotate. By symmetry both fall at U and
    /// spin at ±ω about the horizontal axis normal to the line of centres;
    /// the vertical force and the torque on sphere 1 (Jeffrey & Onishi eq. 1.6,
    /// with B̃_αβ = B_βαᵀ and Y^B₂₁ = −Y^B₁₂) are
    ///
    /// ```text
    /// F = 6π a U + 4π b ω,   T = 4π b U + 8π c ω = 0,
    /// a = Y^A₁₁ + Y^A₁₂,  b = Y^B₁₁ + Y^B₁₂,  c = Y^C₁₁ − Y^C₁₂,
    /// ```
    ///
    /// so U/U₀ = 1/(a − b²/(3c)) and ω = −b U/(2c) (μ = a = 1, F = 6π U₀). With
    /// sphere 1 at −x, the line of centres along +x and U < 0 (down), ω about
    /// +y positive turns sphere 1's +x side downward.
    pub fn side_by_side(&self, l: f64) -> SideBySide {
        let r = self.perpendicular(l);
        let a = r.y11a + r.y12a;
        let b = r.y11b + r.y12b;
        let c = r.y11c - r.y12c;
        let speed = 1.0 / (a - b * b / (3.0 * c));
        SideBySide {
            speed,
            spin: b * speed / (2.0 * c),
        }
    }
}

#[derive(Clone, Copy)]
enum Start {
    /// Sphere 1 translating: P₁₀₀ = V₁₀₀ = 1.
    Translation,
    /// Sphere 1 rotating: Q₁₀₀ = 1.
    Rotation,
}

/// The pure numbers P_{npq}, V_{npq}, Q_{npq} of the twin multipole
/// expansion, n = 1 … terms, p + q ≤ terms.
struct Multipoles {
    side: usize,
    p: Vec<f64>,
    v: Vec<f64>,
    q: Vec<f64>,
}

impl Multipoles {
    /// Fills the tables in order of p + q, which every right-hand side
    /// lowers (Townsend 2018 eqs. 18, 27–29; Jeffrey & Onishi 4.6–4.8):
    ///
    /// ```text
    /// P_{npq} = Σ_{s=1}^{q} C(n+s, n+1) [ (2n+1)/(2(n+1)) · (3(n+s) − (ns+1)(2ns−s−n+2))/(s(n+s)(2s−1)) · P_{s,q−s,p−n+1}
    ///           + n(2n−1)/(2(n+1)) · P_{s,q−s,p−n−1} + n(4n²−1)/(2(n+1)(2s+1)) · V_{s,q−s−2,p−n+1}
    ///           − 2(4n²−1)/(3(n+1)) · Q_{s,q−s−1,p−n+1} ]
    /// V_{npq} = P_{npq} + 2n/((n+1)(2n+3)) Σ_{s=1}^{q} C(n+s, n+1) P_{s,q−s,p−n−1}
    /// Q_{npq} = Σ_{s=1}^{q} C(n+s, n+1) [ s/(n+1) · Q_{s,q−s−1,p−n} − 3/(2ns(n+1)) · P_{s,q−s,p−n} ]
    /// ```
    fn new(terms: usize, start: Start) -> Self {
        let side = terms + 1;
        let zeros = || vec![0.0; side * side * side];
        let mut m = Multipoles {
            side,
            p: zeros(),
            v: zeros(),
            q: zeros(),
        };
        let origin = m.at(1, 0, 0);
        match start {
            Start::Translation => (m.p[origin], m.v[origin]) = (1.0, 1.0),
            Start::Rotation => m.q[origin] = 1.0,
        }
        let binomial = binomials(2 * side);
        for total in 1..=terms {
            for p in 0..=total {
                let q = total - p;
                for n in 1..side {
                    let (nf, n2) = (n as f64, (4 * n * n - 1) as f64);
                    let (mut pv, mut vv, mut qv) = (0.0, 0.0, 0.0);
                    for s in 1..=q {
                        let c = binomial[n + s][n + 1];
                        let sf = s as f64;
                        let (rest, shift) = ((q - s) as isize, p as isize - n as isize);
                        let up = m.get(&m.p, s, rest, shift + 1);
                        let down = m.get(&m.p, s, rest, shift - 1);
                        let same = m.get(&m.p, s, rest, shift);
                        let v_up = m.get(&m.v, s, rest - 2, shift + 1);
                        let q_up = m.get(&m.q, s, rest - 1, shift + 1);
                        let q_same = m.get(&m.q, s, rest - 1, shift);
                        let ns = nf * sf;
                        pv += c
                            * ((2.0 * nf + 1.0) / (2.0 * (nf + 1.0))
                                * (3.0 * (nf + sf) - (ns + 1.0) * (2.0 * ns - sf - nf + 2.0))
                                / (sf * (nf + sf) * (2.0 * sf - 1.0))
                                * up
                                + nf * (2.0 * nf - 1.0) / (2.0 * (nf + 1.0)) * down
                                + nf * n2 / (2.0 * (nf + 1.0) * (2.0 * sf + 1.0)) * v_up
                                - 2.0 * n2 / (3.0 * (nf + 1.0)) * q_up);
                        vv += c * down;
                        qv += c * (sf / (nf + 1.0) * q_same - 3.0 / (2.0 * ns * (nf + 1.0)) * same);
                    }
                    let at = m.at(n, p, q);
                    m.p[at] = pv;
                    m.v[at] = pv + 2.0 * nf / ((nf + 1.0) * (2.0 * nf + 3.0)) * vv;
                    m.q[at] = qv;
                }
            }
        }
        m
    }

    fn at(&self, n: usize, p: usize, q: usize) -> usize {
        (n * self.side + p) * self.side + q
    }

    /// The entry (n, p, q) of `table`, zero where p or q (which the
    /// recurrences shift down) is negative or out of range.
    fn get(&self, table: &[f64], n: usize, p: isize, q: isize) -> f64 {
        match (usize::try_from(p), usize::try_from(q)) {
            (Ok(p), Ok(q)) if n < self.side && p < self.side && q < self.side => {
                table[self.at(n, p, q)]
            }
            _ => 0.0,
        }
    }

    /// `scale`·2^k Σ_q entry(1, k−q, q) for k = 0 … terms (λ = 1).
    fn sums(&self, entry: impl Fn(&Self, usize, usize) -> f64, scale: f64) -> Vec<f64> {
        (0..self.side)
            .map(|k| {
                scale * 2f64.powi(k as i32) * (0..=k).map(|q| entry(self, k - q, q)).sum::<f64>()
            })
            .collect()
    }
}

/// Pascal's triangle to row `rows − 1`, as f64 (C(300, 150) ≈ 9·10⁸⁸ fits).
fn binomials(rows: usize) -> Vec<Vec<f64>> {
    let mut table: Vec<Vec<f64>> = Vec::with_capacity(rows);
    for n in 0..rows {
        let mut row = vec![1.0; n + 1];
        for k in 1..n {
            row[k] = table[n - 1][k - 1] + table[n - 1][k];
        }
        table.push(row);
    }
    table
}
