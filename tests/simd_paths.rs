//! The kernels' vector paths (`SEDIMENT_SIMD`, docs/SCENES.md) give the same
//! velocities: AVX-512's inverse square root (an estimate and two Newton
//! steps) against AVX2's correctly rounded one and the portable code, for
//! the direct sum and the tree, with rotation, on unequal radii.

use std::process::Command;

/// The velocity and angular velocity columns of `sediment solve` with the
/// vector path `path`.
fn velocities(scene: &str, path: &str, far_field: &str) -> Vec<f64> {
    let o = Command::new(env!("CARGO_BIN_EXE_sediment"))
        .args(["solve", scene, "--far-field", far_field, "--rotation"])
        .env("SEDIMENT_SIMD", path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .skip(1)
        .flat_map(|row| {
            let v: Vec<f64> = row.split(',').map(|x| x.parse().unwrap()).collect();
            v[5..11].to_vec()
        })
        .collect()
}

fn relative(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    let n: f64 = b.iter().map(|y| y * y).sum();
    (d / n).sqrt()
}

#[test]
fn every_vector_path_gives_the_same_velocities() {
    let dir = std::env::temp_dir().join(format!("sediment-simd-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("cloud.toml");
    std::fs::write(
        &scene,
        "[[cloud]]\ncount = 3000\ncloud_radius = 40.0\nradius_range = [0.5, 1.5]\nseed = 5\n",
    )
    .unwrap();
    let scene = scene.to_str().unwrap();
    for far_field in ["exact", "tree"] {
        let portable = velocities(scene, "portable", far_field);
        for path in ["avx2", "avx512"] {
            let v = velocities(scene, path, far_field);
            // Each pair term differs by a few ulp between the paths (fused
            // multiply-adds, the inverse square root); sums of 3000 such
            // terms of both signs stay within 1e-14 of each other.
            let e = relative(&v, &portable);
            assert!(e < 1e-14, "{far_field}, {path}: {e:e}");
        }
    }
}
