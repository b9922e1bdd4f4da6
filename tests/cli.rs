//! The command line as scripts use it (docs/SCENES.md): `sediment solve`.

use std::path::PathBuf;
use std::process::{Command, Output};

fn sediment(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sediment"))
        .args(args)
        .output()
        .expect("run sediment")
}

fn scenario(name: &str) -> String {
    format!("{}/scenarios/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sediment-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn rows(csv: &str) -> Vec<Vec<f64>> {
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

#[test]
fn solve_writes_the_fixed_header_and_one_row_per_sphere() {
    let out = sediment(&[
        "solve",
        &scenario("pair_theta45_l4_rotation.toml"),
        "--threads",
        "2",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(
        text.lines().next(),
        Some("id,x,y,z,radius,vx,vy,vz,wx,wy,wz,fx,fy,fz,tx,ty,tz")
    );
    let r = rows(&text);
    assert_eq!(r.len(), 2);
    // The tilted pair of docs/MODEL.md §9 at r = 4, θ = 45°: vz = −1.27734375
    // exactly (a short sum of dyadic fractions), ω = 3 sin θ/(4r²).
    for row in &r {
        assert!((row[7] + 1.27734375).abs() < 1e-14);
        assert!((row[9].abs() - 3.0 * 0.5f64.sqrt() / 64.0).abs() < 1e-14);
    }
}

#[test]
fn summary_has_the_fixed_keys() {
    let summary = temp("summary.json");
    let out = sediment(&[
        "solve",
        &scenario("lattice_4x2x4_d5_rotation.toml"),
        "--problem",
        "resistance",
        "--summary",
        summary.to_str().unwrap(),
        "--output",
        temp("lattice.csv").to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    for key in [
        "problem",
        "method",
        "far_field",
        "particles",
        "unknowns",
        "iterations",
        "residual",
        "setup_seconds",
        "solve_seconds",
        "threads",
    ] {
        assert!(json.get(key).is_some(), "missing {key}");
    }
    assert_eq!(json["problem"], "resistance");
    assert_eq!(
        (json["particles"].as_u64(), json["unknowns"].as_u64()),
        (Some(32), Some(192))
    );
    // Spheres at rest: zero velocities, so zero forces and zero iterations.
    assert_eq!(json["iterations"], 0);
}

#[test]
fn resistance_by_gmres_and_lu_agree() {
    let scene = temp("moving.toml");
    let mut text = String::from("[physics]\nrotation = true\n");
    for k in 0..20 {
        let (x, z) = ((k % 5) as f64 * 3.1, (k / 5) as f64 * 2.7);
        text += &format!(
            "[[particle]]\nposition = [{x}, 0.3, {z}]\nradius = {}\nvelocity = [0.1, 0.0, -1.0]\nangular_velocity = [0.0, 0.2, 0.0]\n",
            0.8 + 0.02 * k as f64
        );
    }
    std::fs::write(&scene, text).unwrap();
    let run = |method: &str| {
        let out = sediment(&[
            "solve",
            scene.to_str().unwrap(),
            "--problem",
            "resistance",
            "--method",
            method,
            "--tolerance",
            "1e-12",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        rows(&String::from_utf8(out.stdout).unwrap())
    };
    let (g, l) = (run("gmres"), run("lu"));
    // Both solve to relative residual ≤ 1e-12 on a system of condition ~10:
    // forces agree to ~1e-11 relative; entries are O(1), so 1e-9 absolute.
    for (a, b) in g.iter().zip(&l) {
        for c in 11..17 {
            assert!(
                (a[c] - b[c]).abs() < 1e-9,
                "column {c}: {} vs {}",
                a[c],
                b[c]
            );
        }
    }
}

/// The tree carries the floor's images, with rotation too: `solve` of the
/// 1000-sphere cloud above the floor by the tree at accuracy 1e-6 gives
/// the exact sums' velocities and angular velocities to that accuracy
/// (relative 2-norm over every sphere; the contract is the relative error
/// of the generalised velocity, docs/MODEL.md §8).
#[test]
fn the_tree_above_a_floor_gives_the_exact_sums_velocities() {
    let scene = scenario("floor_cloud_1000.toml");
    let solve = |far_field: &str| {
        let out = sediment(&[
            "solve",
            scene.as_str(),
            "--rotation",
            "--far-field",
            far_field,
            "--accuracy",
            "1e-6",
        ]);
        assert!(
            out.status.success(),
            "{far_field}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        rows(&String::from_utf8(out.stdout).unwrap())
    };
    let (tree, exact) = (solve("tree"), solve("exact"));
    let (mut diff, mut size) = (0.0, 0.0);
    for (t, e) in tree.iter().zip(&exact) {
        for c in 5..11 {
            diff += (t[c] - e[c]).powi(2);
            size += e[c] * e[c];
        }
    }
    let error = (diff / size).sqrt();
    assert!(error <= 1e-6, "relative error {error:e}");
}

#[test]
fn bad_scene_fails_with_file_line_and_key_and_no_output() {
    let scene = temp("bad.toml");
    std::fs::write(
        &scene,
        "[[particle]]\nposition = [0.0, 0.0, 0.0]\nradius = -2.0\n",
    )
    .unwrap();
    let out = sediment(&["solve", scene.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(out.stdout.is_empty());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains(&format!(
            "{}:3:10: key `particle[0].radius`",
            scene.display()
        )),
        "{err}"
    );
}

#[test]
fn gmres_that_does_not_converge_exits_non_zero_with_the_residual() {
    // Spheres that move (a zero right-hand side would converge at once).
    let scene = temp("moving_cloud.toml");
    let mut text = String::new();
    for k in 0..50 {
        text += &format!(
            "[[particle]]\nposition = [{}, {}, {}]\nvelocity = [0.0, 0.0, -1.0]\n",
            (k % 5) as f64 * 2.5,
            ((k / 5) % 5) as f64 * 2.5,
            (k / 25) as f64 * 2.5
        );
    }
    std::fs::write(&scene, text).unwrap();
    let out = sediment(&[
        "solve",
        scene.to_str().unwrap(),
        "--problem",
        "resistance",
        "--max-iterations",
        "2",
        "--tolerance",
        "1e-12",
    ]);
    assert!(!out.status.success());
    assert!(out.stdout.is_empty());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("did not converge")
            && err.contains("relative residual")
            && err.contains("after 2 iterations"),
        "{err}"
    );
}

#[test]
fn lu_refuses_a_matrix_that_cannot_fit_before_allocating_it() {
    // 216000 spheres with rotation: a 1.3·10⁶-square matrix, 13 TB.
    let scene = temp("huge.toml");
    std::fs::write(
        &scene,
        "[physics]\nrotation = true\n[[lattice]]\ncounts = [60, 60, 60]\nspacing = 3.0\n",
    )
    .unwrap();
    let o = sediment(&[
        "solve",
        scene.to_str().unwrap(),
        "--problem",
        "resistance",
        "--method",
        "lu",
    ]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("GiB") && stderr.contains("--method gmres"),
        "{stderr}"
    );
    assert!(o.stdout.is_empty(), "no partial output");
}

#[test]
fn flow_field_of_one_sphere_is_the_rpy_field_of_its_weight() {
    let csv = temp("flow.csv");
    let svg = temp("flow.svg");
    let o = sediment(&[
        "flow",
        &scenario("one_sphere.toml"),
        "--out",
        svg.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
        "--margin",
        "5",
        "--grid",
        "5",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    let rows = rows(&std::fs::read_to_string(&csv).unwrap());
    let at = |x: f64, z: f64| {
        rows.iter()
            .find(|r| r[0] == x && r[1] == z)
            .unwrap_or_else(|| panic!("no sample at ({x}, {z})"))[4]
    };
    // F = −ẑ: along the force u_z = −(3/(2r) − 1/(2r³)), across it
    // −(3/(4r) + 1/(4r³)) (docs/MODEL.md §3 with a point target); a handful of
    // roundings of O(1) terms, so 1e-14.
    assert!((at(0.0, -2.0) + 0.75 - 1.0 / 16.0).abs() < 1e-14);
    assert!((at(2.0, 0.0) + 0.375 + 1.0 / 32.0).abs() < 1e-14);
    // Inside the sphere the fluid moves with it.
    assert!((at(0.0, 0.0) + 1.0).abs() < 1e-14);
}

#[test]
fn flow_writes_png_when_asked() {
    let png = temp("flow.png");
    let o = sediment(&[
        "flow",
        &scenario("one_sphere.toml"),
        "--out",
        png.to_str().unwrap(),
        "--grid",
        "5",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "not a PNG");
}

#[test]
fn bench_quick_writes_the_whole_report_with_its_plots() {
    let dir = temp("bench");
    let o = sediment(&[
        "bench",
        "--quick",
        "--no-python",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(dir.join("PERFORMANCE.md")).unwrap();
    for heading in [
        "## Resistance problem: GMRES against dense LU",
        "## GMRES iterations against N and volume fraction",
        "## Speed against error: the far-field tree",
        "## Speed against error: the GMRES tolerance",
        "## Scaling runs: `sediment run`",
        "## Long cloud runs: cost per cloud radius fallen",
        "## Hard cases",
        "## Against what a user would pick instead",
    ] {
        assert!(md.contains(heading), "missing {heading}");
    }
    // Every table names the command, the machine's CPU, threads and date.
    let tables = md.lines().filter(|l| l.starts_with("| --- |")).count();
    let stamps = md
        .lines()
        .filter(|l| l.starts_with("*`sediment bench") && l.contains(" threads, "))
        .count();
    assert!(
        tables >= 9 && stamps == tables,
        "{tables} tables, {stamps} stamps"
    );
    // Every plot the report shows exists as SVG and as PNG.
    let mut plots = 0;
    for (at, _) in md.match_indices("](performance/") {
        let name = &md[at + 2..];
        let name = &name[..name.find(')').unwrap()];
        let path = dir.join(name);
        let bytes = std::fs::read(&path).unwrap_or_else(|_| panic!("missing {name}"));
        if name.ends_with(".png") {
            assert!(
                bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
                "{name} is not a PNG"
            );
            plots += 1;
        } else {
            assert!(String::from_utf8_lossy(&bytes).contains("<svg"), "{name}");
        }
    }
    assert!(plots >= 7, "{plots} plots");
    assert!(md.contains("Skipped (`--no-python`)"));
}

// Reliability 2: resource guards and refusals of the command line.

#[test]
fn absurd_resources_are_refused_at_once() {
    let dir = std::env::temp_dir().join(format!("sediment-cli-guards-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("one.toml");
    std::fs::write(&scene, "[[particle]]\nposition = [0.0, 0.0, 0.0]\n").unwrap();
    let s = scene.to_str().unwrap();
    let out = dir.join("flow.svg");
    for (args, words) in [
        (
            vec!["solve", s, "--threads", "100000"],
            "--threads must be a whole number from 1 to 1024",
        ),
        (
            vec![
                "flow",
                s,
                "--out",
                out.to_str().unwrap(),
                "--grid",
                "100000",
            ],
            "--grid",
        ),
        (vec!["solve", "/dev/zero"], "larger than 64 MiB"),
    ] {
        let started = std::time::Instant::now();
        let o = Command::new(env!("CARGO_BIN_EXE_sediment"))
            .args(&args)
            .output()
            .unwrap();
        assert!(!o.status.success(), "{args:?}");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(stderr.contains(words), "{args:?}: {stderr}");
        assert!(
            started.elapsed().as_secs() < 10,
            "{args:?} took {:?}",
            started.elapsed()
        );
    }
    // A lattice of 10⁸ spheres is refused by its memory estimate, before
    // any sphere is made.
    let big = dir.join("big.toml");
    std::fs::write(
        &big,
        "[[lattice]]\ncounts = [1000, 1000, 100]\nspacing = 3.0\n",
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_sediment"))
        .args(["solve", big.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(stderr.contains("GiB to load and solve"), "{stderr}");
}

#[test]
fn solve_refuses_non_finite_answers() {
    let dir = std::env::temp_dir().join(format!("sediment-cli-nan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A radius whose cube underflows: the rotation blocks divide by zero.
    let tiny = dir.join("tiny.toml");
    std::fs::write(
        &tiny,
        "[physics]\nrotation = true\n[[particle]]\nposition = [0.0, 0.0, 0.0]\nradius = 1e-110\n\
         [[particle]]\nposition = [5.0, 0.0, 0.0]\n",
    )
    .unwrap();
    // Two identical spheres at one point: the dense matrix is singular.
    let coincident = dir.join("coincident.toml");
    std::fs::write(
        &coincident,
        "[physics]\nallow_overlap = true\ncontacts = false\n[[particle]]\nposition = [0.0, 0.0, 0.0]\n\
         [[particle]]\nposition = [0.0, 0.0, 0.0]\n",
    )
    .unwrap();
    for (scene, extra, words) in [
        (&tiny, vec![], "non-finite"),
        (
            &coincident,
            vec!["--problem", "resistance", "--method", "lu"],
            "singular",
        ),
    ] {
        let mut args = vec!["solve", scene.to_str().unwrap()];
        args.extend(extra);
        let o = Command::new(env!("CARGO_BIN_EXE_sediment"))
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stdout)
        );
        assert!(stderr.contains(words), "{args:?}: {stderr}");
        assert!(o.stdout.is_empty(), "nothing printed");
    }
}

#[test]
fn solve_refuses_an_output_that_would_overwrite_the_summary_or_the_scene() {
    let dir = std::env::temp_dir().join(format!("sediment-cli-clobber-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("one.toml");
    let text = "[[particle]]\nposition = [0.0, 0.0, 0.0]\n";
    std::fs::write(&scene, text).unwrap();
    let s = scene.to_str().unwrap();
    let same = dir.join("out.json");
    let twice = format!(
        "{}/../{}/out.json",
        dir.display(),
        dir.file_name().unwrap().to_str().unwrap()
    );
    for args in [
        vec![
            "solve",
            s,
            "--output",
            same.to_str().unwrap(),
            "--summary",
            &twice,
        ],
        vec!["solve", s, "--output", s],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_sediment"))
            .args(&args)
            .output()
            .unwrap();
        assert!(!o.status.success(), "{args:?}");
        assert!(String::from_utf8_lossy(&o.stderr).contains("another file"));
    }
    assert_eq!(std::fs::read_to_string(&scene).unwrap(), text);
}

#[test]
fn flow_reports_an_unwritable_plot_as_the_system_does() {
    let o = Command::new(env!("CARGO_BIN_EXE_sediment"))
        .args([
            "flow",
            "scenarios/square_vertical.toml",
            "--out",
            "/nonexistent/dir/flow.png",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        stderr.contains("/nonexistent/dir/flow.png: No such file or directory"),
        "{stderr}"
    );
    assert!(!stderr.contains("Os {"), "Rust debug output: {stderr}");
}

/// `--loads FILE`: arbitrary forces and torques in place of the weights,
/// the same through the dense matrix, the direct sum and (to its accuracy)
/// the tree; a malformed file names its line and column.
#[test]
fn solve_with_loads_from_a_file_checks_every_operator() {
    let dir = std::env::temp_dir().join(format!("sediment-cli-loads-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("cloud.toml");
    std::fs::write(
        &scene,
        "[[cloud]]\ncount = 400\ncloud_radius = 20.0\nradius_range = [0.5, 1.5]\nseed = 3\n",
    )
    .unwrap();
    let loads = dir.join("loads.csv");
    let mut text = String::from("id,fx,fy,fz,tx,ty,tz\n");
    // Rows in reverse order, loads pseudo-random in every direction.
    for k in (0..400u64).rev() {
        let v: Vec<f64> = (0..6)
            .map(|c| (((k * 6 + c) * 2_654_435_761 % 1_000_003) as f64 / 1_000_003.0) - 0.5)
            .collect();
        text += &format!(
            "{k},{},{},{},{},{},{}\n",
            v[0], v[1], v[2], v[3], v[4], v[5]
        );
    }
    std::fs::write(&loads, &text).unwrap();
    let s = scene.to_str().unwrap();
    let l = loads.to_str().unwrap();
    let table = |extra: &[&str]| -> Vec<Vec<f64>> {
        let mut args = vec!["solve", s, "--loads", l];
        args.extend(extra);
        let o = sediment(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout)
            .unwrap()
            .lines()
            .skip(1)
            .map(|r| r.split(',').map(|v| v.parse().unwrap()).collect())
            .collect()
    };
    let dense = table(&["--method", "lu"]);
    let direct = table(&["--far-field", "exact"]);
    let tree = table(&["--far-field", "tree", "--accuracy", "1e-4"]);
    let error = |a: &[Vec<f64>], b: &[Vec<f64>]| {
        let (mut d, mut n) = (0.0, 0.0);
        for (ra, rb) in a.iter().zip(b) {
            for c in 5..11 {
                d += (ra[c] - rb[c]).powi(2);
                n += rb[c].powi(2);
            }
        }
        (d / n).sqrt()
    };
    // The loads as given, rotation turned on by the torques.
    assert_eq!(dense[399][11..17].len(), 6);
    assert!(
        dense.iter().any(|r| r[8] != 0.0),
        "angular velocities computed"
    );
    // Dense and direct sum the same terms in other orders: rounding.
    assert!(error(&direct, &dense) < 1e-13, "{}", error(&direct, &dense));
    // The tree within its asked accuracy (checked on 64 sampled spheres,
    // so the whole may exceed it slightly: a factor 2 of margin).
    assert!(error(&tree, &dense) < 2e-4, "{}", error(&tree, &dense));

    std::fs::write(&loads, "id,fx,fy,fz\n0,1,2\n").unwrap();
    let o = sediment(&["solve", s, "--loads", l]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("loads.csv:2:1"));
}
