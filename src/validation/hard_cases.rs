//! The hard configurations, as scene texts, shared by
//! `tests/hard_cases.rs` (which asserts) and `sediment bench` (which reports
//! iterations and times). Every scene asks for rotation, so
//! the resistance problems are the full 6N ones.

/// A named hard configuration.
pub struct Case {
    /// What makes it hard.
    pub name: String,
    /// The scene as TOML text.
    pub text: String,
}

fn case(name: impl Into<String>, body: &str) -> Case {
    Case {
        name: name.into(),
        text: format!("[physics]\nrotation = true\nallow_overlap = true\n{body}"),
    }
}

fn particles(points: &[([f64; 3], f64)]) -> String {
    points
        .iter()
        .map(|(p, a)| {
            format!(
                "[[particle]]\nposition = [{:?}, {:?}, {:?}]\nradius = {a:?}\n",
                p[0], p[1], p[2]
            )
        })
        .collect()
}

/// The resistance-problem cases: every one small enough for dense LU.
pub fn resistance_cases() -> Vec<Case> {
    let mut cases = Vec::new();
    // Two spheres and a third nearby at surface gaps from 1e-6 to 1e-2.
    for gap in [1e-6, 1e-4, 1e-2] {
        let d = 2.0 + gap;
        cases.push(case(
            format!("near contact: gap {gap:e}"),
            &particles(&[
                ([0.0, 0.0, 0.0], 1.0),
                ([d, 0.0, 0.0], 1.0),
                ([d / 2.0, d * 0.75f64.sqrt(), 0.0], 1.0),
            ]),
        ));
    }
    // Heavy overlap and nesting: pairs at a tenth of contact distance, a
    // small sphere inside a large one, two concentric spheres.
    cases.push(case(
        "heavy overlap and nested",
        &particles(&[
            ([0.0, 0.0, 0.0], 1.0),
            ([0.2, 0.0, 0.0], 1.0),
            ([10.0, 0.0, 0.0], 3.0),
            ([10.5, 0.5, 0.0], 0.5),
            ([20.0, 0.0, 0.0], 1.0),
            ([20.0, 0.0, 0.0], 2.0),
        ]),
    ));
    // Radii 1:50, touching.
    cases.push(case(
        "radii 1:50",
        &particles(&[
            ([0.0, 0.0, 0.0], 50.0),
            ([51.0, 0.0, 0.0], 1.0),
            ([0.0, 51.0, 0.0], 1.0),
            ([0.0, 0.0, 51.5], 1.0),
            ([120.0, 0.0, 0.0], 1.0),
        ]),
    ));
    cases.push(case(
        "polydisperse cloud (radii 0.2 to 10)",
        "[[cloud]]\ncount = 300\ncloud_radius = 80.0\nradius_range = [0.2, 10.0]\nseed = 11\n",
    ));
    // Dense packings: simple cubic lattices at volume fractions 0.30, 0.40
    // and 0.50 (spacing (4π/3 / φ)^(1/3)).
    for phi in [0.3, 0.4, 0.5] {
        let spacing = (4.0 * std::f64::consts::PI / 3.0 / phi).cbrt();
        cases.push(case(
            format!("dense packing φ = {phi}"),
            &format!("[[lattice]]\ncounts = [8, 8, 8]\nspacing = {spacing:?}\n"),
        ));
    }
    // Chains of 100 touching spheres.
    cases.push(case(
        "vertical chain of 100 touching",
        "[[lattice]]\ncounts = [1, 1, 100]\nspacing = 2.0\n",
    ));
    cases.push(case(
        "horizontal chain of 100 touching",
        "[[lattice]]\ncounts = [100, 1, 1]\nspacing = 2.0\n",
    ));
    cases
}

/// A vertical pair at distance 4 from rest, inertial model, at Stokes number
/// `stokes` (St = a³ (γ + ½) Re / 9 with a = 1, γ = 1.2, so Re = 9 St / 1.7),
/// run for `t_end`: the stiff-to-inertial sweep of the hard cases.
pub fn inertial_pair(stokes: f64, t_end: f64) -> String {
    format!(
        "[fluid]\nreynolds = {:?}\n[physics]\ninertia = \"inertial\"\n[run]\n\
         t_end = {t_end:?}\noutput_interval = {t_end:?}\n\
         [[particle]]\nposition = [0.0, 0.0, 0.0]\n[[particle]]\nposition = [0.0, 0.0, 4.0]\n",
        9.0 * stokes / 1.7
    )
}
