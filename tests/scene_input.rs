//! Scene files: ids, defaults, generators, and every malformed input named
//! by file, line and key (docs/SCENES.md).

use sediment::scene::{FarField, Inertia, Method, Scene, SceneError};
use std::path::Path;

fn parse(text: &str) -> Result<Scene, SceneError> {
    Scene::parse(text, Path::new("scenes/test.toml"))
}

fn error(text: &str) -> SceneError {
    match parse(text) {
        Ok(_) => panic!("expected an error for:\n{text}"),
        Err(e) => e,
    }
}

const ONE: &str = "[[particle]]\nposition = [0.0, 0.0, 0.0]\n";

#[test]
fn defaults_are_the_documented_ones() {
    let s = parse(ONE).unwrap();
    assert_eq!((s.fluid.density_ratio, s.fluid.reynolds), (1.2, 0.0038));
    assert_eq!(s.physics.inertia, Inertia::Auto);
    assert!(
        !s.physics.rotation
            && s.physics.contacts
            && !s.physics.two_dimensional
            && !s.physics.allow_overlap
    );
    assert_eq!(s.physics.stiffness, sediment::scene::DEFAULT_STIFFNESS);
    assert_eq!(
        (
            s.solver.method,
            s.solver.far_field,
            s.solver.gmres.tolerance,
            s.solver.accuracy
        ),
        (Method::Gmres, FarField::Auto, 1e-10, 1e-3)
    );
    assert_eq!((s.particles.radius[0], s.density_ratio[0]), (1.0, 1.2));
}

#[test]
fn ids_follow_particles_then_lattices_then_clouds() {
    let s = parse(
        "[[cloud]]\ncount = 3\ncloud_radius = 10.0\ncenter = [100.0, 0.0, 0.0]\n\
         [[particle]]\nposition = [0.0, 0.0, -50.0]\nradius = 0.5\n\
         [[lattice]]\ncounts = [2, 1, 1]\nspacing = 3.0\n\
         [[particle]]\nposition = [0.0, 0.0, 50.0]\n",
    )
    .unwrap();
    assert_eq!(s.len(), 7);
    assert_eq!((s.particles.z[0], s.particles.z[1]), (-50.0, 50.0));
    assert_eq!((s.particles.x[2], s.particles.x[3]), (-1.5, 1.5));
    assert!(s.particles.x[4..].iter().all(|&x| (x - 100.0).abs() < 10.0));
}

#[test]
fn weights_scale_with_volume_and_buoyancy() {
    let s = parse(
        "[fluid]\ndensity_ratio = 1.5\n[[particle]]\nposition = [0.0, 0.0, 0.0]\n\
         [[particle]]\nposition = [10.0, 0.0, 0.0]\nradius = 2.0\ndensity_ratio = 0.5\n",
    )
    .unwrap();
    let w = s.weights();
    // F = −a³ (γ − 1)/(γ_ref − 1) ẑ: −1 for the reference sphere; a rising
    // sphere of radius 2 and γ = 0.5: −8 · (−0.5)/0.5 = +8.
    assert_eq!(w, vec![0.0, 0.0, -1.0, 0.0, 0.0, 8.0]);
}

#[test]
fn a_cloud_gives_every_sphere_its_velocities() {
    let s = parse(
        "[[particle]]\nposition = [0.0, 0.0, -50.0]\n\
         [[cloud]]\ncount = 4\ncloud_radius = 10.0\nvelocity = [0.0, 0.0, -1.0]\n\
         angular_velocity = [0.1, 0.0, 0.0]\n",
    )
    .unwrap();
    assert_eq!(s.velocity[0], [0.0; 3]);
    assert!(s.velocity[1..].iter().all(|&v| v == [0.0, 0.0, -1.0]));
    assert!(
        s.angular_velocity[1..]
            .iter()
            .all(|&w| w == [0.1, 0.0, 0.0])
    );
}

#[test]
fn same_seed_same_cloud() {
    let text = "[[cloud]]\ncount = 200\ncloud_radius = 20.0\nradius_range = [0.5, 1.5]\nseed = 9\n";
    assert_eq!(
        parse(text).unwrap().particles,
        parse(text).unwrap().particles
    );
}

#[test]
fn touching_spheres_are_not_an_overlap() {
    let s = parse("[[lattice]]\ncounts = [3, 3, 3]\nspacing = 2.0\ncenter = [0.1, 0.2, 0.3]\n")
        .unwrap();
    assert_eq!(s.len(), 27);
}

#[test]
fn allow_overlap_accepts_overlapping_spheres() {
    let text = "[physics]\nallow_overlap = true\n[[particle]]\nposition = [0.0, 0.0, 0.0]\n[[particle]]\nposition = [0.5, 0.0, 0.0]\n";
    assert_eq!(parse(text).unwrap().len(), 2);
}

/// (scene, line, key, words the message must contain)
const MALFORMED: &[(&str, usize, &str, &str)] = &[
    (
        "[[particle]]\nposition = [0.0, 0.0, 0.0]\nradiuss = 1.0\n",
        3,
        "particle[0].radiuss",
        "unknown field",
    ),
    (
        "[fluid]\ndensity = 1.2\n[[particle]]\nposition = [0.0, 0.0, 0.0]\n",
        2,
        "fluid.density",
        "unknown field",
    ),
    ("[solvr]\nmethod = \"lu\"\n", 1, "solvr", "unknown field"),
    (
        "[[particle]]\nposition = [0.0, 0.0, 0.0]\nradius = \"big\"\n",
        3,
        "particle[0].radius",
        "invalid type",
    ),
    (
        "[[particle]]\nposition = [0.0, 0.0]\n",
        2,
        "particle[0].position",
        "3",
    ),
    ("[[particle]]\nradius = 1.0\n", 1, "particle[0]", "position"),
    (
        "[[particle]]\nposition = [nan, 0.0, 0.0]\n",
        2,
        "particle[0].position",
        "finite",
    ),
    (
        "[[particle]]\nposition = [0.0, inf, 0.0]\n",
        2,
        "particle[0].position",
        "finite",
    ),
    (
        "[[particle]]\nposition = [0.0, 0.0, 0.0]\nradius = 0.0\n",
        3,
        "particle[0].radius",
        "> 0",
    ),
    (
        "[[particle]]\nposition = [0.0, 0.0, 0.0]\nradius = -1.0\n",
        3,
        "particle[0].radius",
        "> 0",
    ),
    (
        "[fluid]\ndensity_ratio = 1.0\n",
        2,
        "fluid.density_ratio",
        "exactly 1",
    ),
    ("[fluid]\nreynolds = -0.1\n", 2, "fluid.reynolds", "≥ 0"),
    (
        "[solver]\ntolerance = 1.5\n",
        2,
        "solver.tolerance",
        "between 0 and 1",
    ),
    (
        "[solver]\naccuracy = 0.0\n",
        2,
        "solver.accuracy",
        "between 0 and 1",
    ),
    (
        "[solver]\nmethod = \"cholesky\"\n",
        2,
        "solver.method",
        "unknown variant",
    ),
    (
        "[physics]\ninertia = \"maybe\"\n",
        2,
        "physics.inertia",
        "unknown variant",
    ),
    (
        "[physics]\nrotation = 1\n",
        2,
        "physics.rotation",
        "invalid type",
    ),
    ("[run]\nt_end = -5.0\n", 2, "run.t_end", "≥ 0"),
    (
        "[[lattice]]\ncounts = [4, 0, 4]\nspacing = 5.0\n",
        2,
        "lattice[0].counts",
        "≥ 1",
    ),
    (
        "[[lattice]]\ncounts = [4, -2, 4]\nspacing = 5.0\n",
        2,
        "lattice[0].counts",
        "invalid value",
    ),
    (
        "[[lattice]]\ncounts = [2, 2, 2]\nspacing = 1.0\n",
        1,
        "lattice[0]",
        "overlap",
    ),
    (
        "\n[[cloud]]\ncount = 500\ncloud_radius = 5.0\n",
        2,
        "cloud[0]",
        "could not place",
    ),
    (
        "[[cloud]]\ncount = 5\ncloud_radius = 0.5\n",
        1,
        "cloud[0]",
        "must exceed",
    ),
    (
        "[[cloud]]\ncount = 5\ncloud_radius = 10.0\nradius_range = [2.0, 1.0]\n",
        4,
        "cloud[0].radius_range",
        "smallest",
    ),
    (
        "[[cloud]]\ncount = 5\ncloud_radius = 10.0\nvelocity = [1.0, nan, 0.0]\n",
        4,
        "cloud[0].velocity",
        "finite",
    ),
    (
        "[[cloud]]\ncount = 5\ncloud_radius = 10.0\nradius = 1.0\nradius_range = [1.0, 2.0]\n",
        4,
        "cloud[0].radius",
        "not both",
    ),
    (
        "[[particle]]\nposition = [0.0, 0.0, 0.0]\n[[particle]]\nposition = [1.0, 0.0, 0.0]\n",
        2,
        "particle[0].position",
        "overlap",
    ),
    ("name = \"nothing\"\n", 1, "", "no spheres"),
    ("[[particle]\nposition = [0.0, 0.0, 0.0]\n", 1, "", ""),
    // Reliability 2, finding 10: a longer array was cut to its first three.
    (
        "[[particle]]\nposition = [0.0, 0.0, 0.0, 0.0]\n",
        2,
        "particle[0].position",
        "expected an array of 3 values, found 4",
    ),
    (
        "[[lattice]]\ncounts = [2, 2, 2, 7]\nspacing = 3.0\n",
        2,
        "lattice[0].counts",
        "found 4",
    ),
    (
        "[[cloud]]\ncount = 3\ncloud_radius = 9.0\nradius_range = [0.5, 1.0, 2.0]\n",
        4,
        "cloud[0].radius_range",
        "expected an array of 2 values, found 3",
    ),
    // Finding 11: at 10¹⁶ a_ref from the origin a sphere could not move.
    (
        "[[particle]]\nposition = [0.0, 0.0, 0.0]\n[[particle]]\nposition = [0.0, 0.0, 1e16]\n",
        4,
        "particle[1].position",
        "coordinates beyond ±1e9",
    ),
    // two_dimensional confines motion to one x–z plane: every sphere on it.
    (
        "[physics]\ntwo_dimensional = true\n[[particle]]\nposition = [0.0, 0.0, 0.0]\n\
         [[particle]]\nposition = [5.0, 1.0, 0.0]\n",
        6,
        "particle[1].position",
        "x–z plane",
    ),
    // The smaller points: a duplicate key is named, inside its table, and
    // an unknown field of the second [[particle]] names that entry.
    (
        "[[particle]]\nposition = [0.0, 0.0, 0.0]\nradius = 1.0\nradius = 2.0\n",
        4,
        "particle[0].radius",
        "duplicate key",
    ),
    (
        "[[particle]]\nposition = [0.0, 0.0, 0.0]\n[[particle]]\nposition = [5.0, 0.0, 0.0]\ncolor = 1\n",
        5,
        "particle[1].color",
        "unknown field",
    ),
    (
        "[domain]\nfloor = 0.0\n[[particle]]\nposition = [0.0, 0.0, 3.0]\n[[particle]]\nposition = [5.0, 0.0, 0.5]\n",
        6,
        "particle[1].position",
        "sphere 1 (centre z = 0.5, radius 1) reaches below the floor",
    ),
    (
        "[domain]\nfloor = nan\n[[particle]]\nposition = [0.0, 0.0, 3.0]\n",
        2,
        "domain.floor",
        "finite",
    ),
    (
        "[domain]\nwall = 0.0\n[[particle]]\nposition = [0.0, 0.0, 3.0]\n",
        2,
        "domain.wall",
        "unknown field",
    ),
];

#[test]
fn malformed_scenes_name_file_line_and_key() {
    for (text, line, key, words) in MALFORMED {
        let e = error(text);
        assert_eq!(e.path, Path::new("scenes/test.toml"));
        assert_eq!(
            e.position.map(|p| p.0),
            Some(*line),
            "line for:\n{text}\n{e}"
        );
        if !key.is_empty() {
            assert_eq!(e.key.as_deref(), Some(*key), "key for:\n{text}\n{e}");
        }
        assert!(e.message.contains(words), "message for:\n{text}\n{e}");
        let shown = e.to_string();
        assert!(
            shown.starts_with(&format!("scenes/test.toml:{line}:")),
            "{shown}"
        );
    }
    assert!(MALFORMED.len() >= 20);
}

#[test]
fn a_missing_file_is_named() {
    let e = Scene::load(Path::new("/nonexistent/scene.toml")).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("/nonexistent/scene.toml: cannot read"),
        "{e}"
    );
}

mod fuzz {
    //! The parser under random damage: any text gives a scene or an error,
    //! never a panic, and every error names the file.

    use proptest::prelude::*;
    use sediment::scene::Scene;
    use std::path::Path;

    const VALID: &str = "name = \"fuzz\"\n[fluid]\ndensity_ratio = 1.2\nreynolds = 0.0038\n\
        [physics]\ninertia = \"auto\"\nrotation = true\nstiffness = 1000.0\n\
        [solver]\nmethod = \"gmres\"\ntolerance = 1e-10\nfar_field = \"auto\"\naccuracy = 1e-3\n\
        [run]\nt_end = 10.0\noutput_interval = 1.0\n\
        [[particle]]\nposition = [0.0, 0.0, 0.0]\nradius = 1.0\nvelocity = [0.0, 0.0, -1.0]\n\
        [[lattice]]\ncounts = [2, 2, 2]\nspacing = 4.0\ncenter = [20.0, 0.0, 0.0]\n\
        [[cloud]]\ncount = 20\ncloud_radius = 15.0\ncenter = [-40.0, 0.0, 0.0]\nseed = 3\n";

    /// Values to splice in where a value stood.
    const VALUES: &[&str] = &[
        "0",
        "-1",
        "1e400",
        "nan",
        "inf",
        "-inf",
        "1e-300",
        "\"x\"",
        "true",
        "[1, 2]",
        "[nan, 0, 0]",
        "4294967295",
        "99999999999",
        "{}",
        "0.5",
        "[]",
        "\"tree\"",
        "1",
    ];

    fn check(text: &str) {
        if let Err(e) = Scene::parse(text, Path::new("fuzz.toml")) {
            assert!(e.to_string().contains("fuzz.toml"), "{e}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]

        /// Every value replaced, one at a time, by a hostile one.
        #[test]
        fn hostile_values(line in 0usize..40, value in 0usize..VALUES.len()) {
            let mut lines: Vec<String> = VALID.lines().map(str::to_owned).collect();
            let k = line % lines.len();
            if let Some(eq) = lines[k].find(" = ") {
                lines[k] = format!("{} = {}", &lines[k][..eq], VALUES[value]);
            }
            check(&lines.join("\n"));
        }

        /// Bytes deleted, duplicated or inserted anywhere.
        #[test]
        fn damaged_text(at in 0usize..600, len in 0usize..20, insert in "[ -~\n]{0,12}") {
            let bytes = VALID.as_bytes();
            let at = at % bytes.len();
            let end = (at + len).min(bytes.len());
            let mut text = String::from_utf8_lossy(&bytes[..at]).into_owned();
            text.push_str(&insert);
            text.push_str(&String::from_utf8_lossy(&bytes[end..]));
            check(&text);
        }
    }
}

/// A scene file and a sphere file side by side in a fresh directory.
fn scene_with_file(
    name: &str,
    csv: &str,
    extra: &str,
) -> (std::path::PathBuf, Result<Scene, SceneError>) {
    let dir =
        std::env::temp_dir().join(format!("sediment-from-file-{name}-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("data")).unwrap();
    std::fs::write(dir.join("data/cloud.csv"), csv).unwrap();
    let scene = dir.join("scene.toml");
    std::fs::write(
        &scene,
        format!("[[particle]]\nposition = [0.0, 0.0, -50.0]\n{extra}[[from_file]]\npath = \"data/cloud.csv\"\n"),
    )
    .unwrap();
    let result = Scene::load(&scene);
    (dir, result)
}

#[test]
fn from_file_reads_spheres_after_the_inline_ones_relative_to_the_scene() {
    let (_, s) = scene_with_file(
        "ok",
        "z,x,y,radius,vz,density_ratio\n0,0,0,2.0,-1.5,3.0\n10,0,0,1.0,0,1.2\n\n",
        "",
    );
    let s = s.unwrap();
    assert_eq!(s.len(), 3);
    // Columns in any order; ids after the inline particle, in row order.
    assert_eq!((s.particles.z[1], s.particles.z[2]), (0.0, 10.0));
    assert_eq!((s.particles.radius[1], s.density_ratio[1]), (2.0, 3.0));
    assert_eq!(s.velocity[1], [0.0, 0.0, -1.5]);
    // Absent columns take the inline defaults: radius 1, the fluid's ratio.
    let (_, s) = scene_with_file("defaults", "x,y,z\n5,0,0\n", "");
    let s = s.unwrap();
    assert_eq!((s.particles.radius[1], s.density_ratio[1]), (1.0, 1.2));
    assert_eq!(s.angular_velocity[1], [0.0; 3]);
}

#[test]
fn from_file_errors_name_the_csv_file_line_column_and_key() {
    let cases = [
        (
            "x,y,z,radius\n0,0,0,1\n5,0,0,-2\n",
            (3, 7),
            "from_file[0].radius",
            "> 0",
        ),
        (
            "x,y,z\n0,0,zero\n",
            (2, 5),
            "from_file[0].z",
            "expected a number",
        ),
        ("x,y,z\n0,0,inf\n", (2, 5), "from_file[0].z", "finite"),
        (
            "x,y,z,colour\n0,0,0,red\n",
            (1, 7),
            "from_file[0].colour",
            "unknown column",
        ),
        ("x,y\n0,0\n", (1, 1), "from_file[0].z", "no `z` column"),
        (
            "x,y,z\n0,0\n",
            (2, 1),
            "from_file[0].path",
            "2 values in a row",
        ),
        ("x,y,z\n", (2, 1), "from_file[0].path", "no spheres"),
        (
            "x,y,z\n0,0,0\n1,0,0\n",
            (2, 1),
            "from_file[0]",
            "overlap at the start",
        ),
    ];
    for (csv, position, key, words) in cases {
        let (dir, result) = scene_with_file("bad", csv, "");
        let e = result.expect_err(csv);
        assert_eq!(e.path, dir.join("data/cloud.csv"), "{csv}: {e}");
        assert_eq!(e.position, Some(position), "{csv}: {e}");
        assert_eq!(e.key.as_deref(), Some(key), "{csv}: {e}");
        assert!(e.message.contains(words), "{csv}: {e}");
    }
}

#[test]
fn from_file_a_missing_file_is_named_with_its_key() {
    let dir =
        std::env::temp_dir().join(format!("sediment-from-file-missing-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, "[[from_file]]\npath = \"nowhere.csv\"\n").unwrap();
    let e = Scene::load(&scene).unwrap_err();
    assert_eq!(e.path, dir.join("nowhere.csv"));
    assert_eq!(e.key.as_deref(), Some("from_file[0].path"));
    assert!(e.message.contains("cannot read"), "{e}");
}

/// Reliability 2, finding 2: with a reference sphere lighter than the fluid
/// (γ_ref < 1) the weight once divided by γ_ref − 1 < 0 and reversed
/// gravity. The unit is |γ_ref − 1| (docs/MODEL.md §2): heavy spheres sink,
/// light ones rise, whatever the reference.
#[test]
fn a_reference_lighter_than_the_fluid_keeps_heavy_spheres_sinking() {
    let s = parse(
        "[fluid]\ndensity_ratio = 0.5\n\
         [[particle]]\nposition = [0.0, 0.0, 0.0]\ndensity_ratio = 2.0\n\
         [[particle]]\nposition = [100.0, 0.0, 0.0]\n",
    )
    .unwrap();
    // −a³ (γ − 1)/|γ_ref − 1|: −1/0.5 = −2 for the heavy sphere, +1 for the
    // reference sphere, which rises at one unit speed.
    assert_eq!(s.weights(), vec![0.0, 0.0, -2.0, 0.0, 0.0, 1.0]);
    let solution =
        sediment::problem::solve(&s, &sediment::problem::SolveOptions::from_scene(&s)).unwrap();
    // Each alone would move at its weight; 100 radii apart, the other's
    // flow adds at most 3/(4·100) ≈ 0.0075 per unit of its weight.
    let (heavy, light) = (solution.velocities[2], solution.velocities[5]);
    assert!((heavy + 2.0).abs() < 0.0075 * 1.01, "{heavy}");
    assert!((light - 1.0).abs() < 0.0075 * 2.0 * 1.01, "{light}");
}

/// Every scenario shipped loads: its keys, ranges and generators are valid
/// (a scenario is read by users before any test runs it).
#[test]
fn every_scenario_loads() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            Scene::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            count += 1;
        }
    }
    assert!(
        count >= 40,
        "only {count} scenarios found in {}",
        dir.display()
    );
}
