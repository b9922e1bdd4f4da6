//! The binary under `mpirun -np 2` and `-np 3` (Open MPI, oversubscribed on
//! a 2-core machine) against one process (docs/MODEL.md §12): `solve`
//! (exact, tree, resistance, with rotation, polydisperse, above a floor) within 1e-13
//! relative, `run` within 1e-12, a run resumed on another number of ranks
//! as the uninterrupted one, and only rank 0 writing. Built only with
//! `--features mpi`; `.ci/run` runs it.
//!
//! Every target's sum is the same whichever rank computes it, so the
//! results are in fact identical; the tolerances are the contract's, which
//! allows a reduction order to differ in its last bits.

#![cfg(feature = "mpi")]

mod common;

use common::{relative_difference, rng, uniform};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_sediment");

/// `sediment ARGS` under `mpirun -np ranks` with one thread per rank
/// (`ranks == 0`: one process, no `mpirun`, two threads); panics with its
/// stderr if it fails.
fn sediment(ranks: usize, args: &[&str]) -> Output {
    let mut command = if ranks == 0 {
        let mut c = Command::new(BIN);
        c.args(args).args(["--threads", "2"]);
        c
    } else {
        let mut c = Command::new("mpirun");
        c.args(["-np", &ranks.to_string(), "--oversubscribe", BIN])
            .args(args)
            .args(["--threads", "1"])
            // Open MPI refuses root without these (CI runs as root).
            .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
            .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1");
        c
    };
    let out = command.output().expect("mpirun (Open MPI) is installed");
    assert!(
        out.status.success(),
        "sediment {args:?} on {ranks} ranks failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Every number of a CSV file after its header, row by row.
fn numbers(path: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(path).expect("the CSV was written");
    text.lines()
        .skip(1)
        .flat_map(|line| line.split(','))
        .map(|v| v.parse().expect("a number"))
        .collect()
}

/// A fresh directory for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sediment-mpi-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A polydisperse cloud of `n` spheres (radii 0.5–1.5, no overlaps) in a
/// ball of radius `r`, each moving down at unit speed and turning about x,
/// as `cloud.csv` beside `scene.toml` in `dir`, with `extra` TOML appended.
fn polydisperse_scene(dir: &Path, n: usize, r: f64, extra: &str) -> PathBuf {
    let mut g = rng(7);
    let mut spheres: Vec<([f64; 3], f64)> = Vec::new();
    while spheres.len() < n {
        let x = [0; 3].map(|_| uniform(&mut g, -r, r));
        let a = uniform(&mut g, 0.5, 1.5);
        let inside = x.iter().map(|c| c * c).sum::<f64>() < r * r;
        let apart = spheres.iter().all(|(y, b)| {
            let d2: f64 = (0..3).map(|k| (x[k] - y[k]).powi(2)).sum();
            d2 > (a + b + 0.05).powi(2)
        });
        if inside && apart {
            spheres.push((x, a));
        }
    }
    let mut csv = String::from("x,y,z,radius,vx,vy,vz,wx,wy,wz\n");
    for (x, a) in &spheres {
        csv += &format!("{},{},{},{a},0,0,-1,0.1,0,0\n", x[0], x[1], x[2]);
    }
    std::fs::write(dir.join("cloud.csv"), csv).unwrap();
    let scene = dir.join("scene.toml");
    std::fs::write(
        &scene,
        format!("[fluid]\ndensity_ratio = 1.2\n\n[[from_file]]\npath = \"cloud.csv\"\n{extra}"),
    )
    .unwrap();
    scene
}

/// `sediment solve` with `args` on one process and on 2 and 3 ranks: the
/// velocities (or forces) of the ranks within 1e-13 of one process's.
fn solve_agrees(name: &str, n: usize, r: f64, args: &[&str]) {
    solve_agrees_in(name, n, r, "", args)
}

/// [`solve_agrees`] with `extra` TOML in the scene.
fn solve_agrees_in(name: &str, n: usize, r: f64, extra: &str, args: &[&str]) {
    let dir = scratch(name);
    let scene = polydisperse_scene(&dir, n, r, extra);
    let scene = scene.to_str().unwrap();
    let csv = |ranks: usize| dir.join(format!("out_{ranks}.csv"));
    let mut reference = None;
    for ranks in [0, 2, 3] {
        let out = csv(ranks);
        let mut all = vec!["solve", scene, "--output", out.to_str().unwrap()];
        all.extend_from_slice(args);
        let output = sediment(ranks, &all);
        let values = numbers(&out);
        match &reference {
            None => reference = Some(values),
            Some(one) => {
                let e = relative_difference(&values, one);
                assert!(e <= 1e-13, "{name}: {ranks} ranks differ by {e:e}");
                // Only rank 0 prints: one copy of each warning at most.
                let stderr = String::from_utf8_lossy(&output.stderr);
                assert!(
                    stderr.matches("warning:").count() <= 1,
                    "{name}: more than one rank printed: {stderr}"
                );
            }
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn mobility_exact_with_rotation_agrees() {
    solve_agrees(
        "mobility-exact",
        1500,
        25.0,
        &["--far-field", "exact", "--rotation"],
    );
}

#[test]
fn mobility_above_a_floor_agrees() {
    // The floor just below the ball's lowest sphere: every pair's image
    // terms, summed by the ranks that hold either sphere.
    let floor = "\n[domain]\nfloor = -26.6\n";
    for far_field in ["exact", "tree"] {
        solve_agrees_in(
            &format!("mobility-floor-{far_field}"),
            1500,
            25.0,
            floor,
            &["--far-field", far_field, "--accuracy", "1e-6", "--rotation"],
        );
    }
}

#[test]
fn mobility_tree_agrees() {
    solve_agrees(
        "mobility-tree",
        3000,
        32.0,
        &["--far-field", "tree", "--accuracy", "1e-6", "--rotation"],
    );
}

#[test]
fn resistance_exact_and_tree_agree() {
    // About 10% volume fraction: GMRES needs tens of iterations, each a
    // shared product, with the preconditioner replicated.
    solve_agrees(
        "resistance-exact",
        1000,
        11.0,
        &["--problem", "resistance", "--far-field", "exact"],
    );
    solve_agrees(
        "resistance-tree",
        1000,
        11.0,
        &[
            "--problem",
            "resistance",
            "--far-field",
            "tree",
            "--accuracy",
            "1e-6",
            "--rotation",
        ],
    );
}

/// `sediment run` of `scene` into `dir` with `args` on `ranks`.
fn run(ranks: usize, scene: &Path, dir: &Path, args: &[&str]) {
    let mut all = vec![
        "run",
        scene.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ];
    all.extend_from_slice(args);
    sediment(ranks, &all);
}

#[test]
fn runs_agree_and_resume_on_another_number_of_ranks() {
    let dir = scratch("run");
    let scene = polydisperse_scene(
        &dir,
        400,
        14.0,
        "\n[run]\nt_end = 0.6\noutput_interval = 0.2\n\n[solver]\nfar_field = \"tree\"\n\
         accuracy = 1e-6\n",
    );
    let (one, two, resumed) = (dir.join("one"), dir.join("two"), dir.join("resumed"));
    run(0, &scene, &one, &[]);
    run(2, &scene, &two, &[]);
    let reference = numbers(&one.join("trajectory.csv"));
    let e = relative_difference(&numbers(&two.join("trajectory.csv")), &reference);
    assert!(e <= 1e-12, "2 ranks' trajectory differs by {e:e}");
    // Rank 0 alone writes: one summary, naming both ranks.
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(two.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["ranks"]["size"], 2);
    assert_eq!(summary["status"], "finished");

    // Stopped at t = 0.2 on 3 ranks, continued to the end on 2.
    run(3, &scene, &resumed, &["--t-end", "0.2"]);
    run(2, &scene, &resumed, &["--resume"]);
    let e = relative_difference(&numbers(&resumed.join("trajectory.csv")), &reference);
    assert!(e <= 1e-12, "the resumed trajectory differs by {e:e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
