//! The library as another crate sees it (`default-features = false`): it
//! pulls in none of the application's crates, and a dependent program with
//! a global allocator of its own builds and runs (tests/dependent).

use std::path::Path;
use std::process::Command;

/// The application's crates: none may reach a dependent of the library.
const APPLICATION_CRATES: [&str; 7] = [
    "clap",
    "plotters",
    "indicatif",
    "signal-hook",
    "peak_alloc",
    "dejavu",
    "time",
];

fn cargo(args: &[&str]) -> std::process::Output {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/dependent/Cargo.toml");
    let target = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/dependent");
    Command::new(env!("CARGO"))
        .args(args)
        .arg("--manifest-path")
        .arg(&manifest)
        .env("CARGO_TARGET_DIR", target)
        .output()
        .expect("cargo runs")
}

#[test]
fn a_dependent_crate_gets_none_of_the_application_crates() {
    let out = cargo(&["tree", "--edges", "normal", "--prefix", "none", "--offline"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tree = String::from_utf8(out.stdout).unwrap();
    assert!(tree.lines().any(|l| l.starts_with("sediment v")), "{tree}");
    for name in APPLICATION_CRATES {
        assert!(
            !tree.lines().any(|l| l.split(' ').next() == Some(name)),
            "{name} reaches a dependent crate:\n{tree}"
        );
    }
}

#[test]
fn a_dependent_crate_with_its_own_allocator_builds_and_runs() {
    let out = cargo(&["run", "--release", "--offline", "--quiet"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Two unit spheres four radii apart, side by side: RPY gives
    // 1 + 3/(4·4) + 1/(2·4³) = 1.1953125 exactly.
    assert_eq!(String::from_utf8(out.stdout).unwrap().trim(), "-1.1953125");
}
