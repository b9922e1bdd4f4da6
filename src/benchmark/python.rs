//! The comparison with what a user would pick instead, in the same run:
//! LAPACK's LU through `scipy.linalg.lu_factor` and a vectorised numpy
//! direct sum (compare.py), beside faer's LU and our direct product on the
//! same sizes and clouds. Skipped, with the reason, when python3, numpy or
//! scipy is missing.

use super::accuracy::{TREE_FRACTION, settling_loads};
use super::{cloud, relative_error, timed};
use sediment::operator::{Blocks, DirectMobility};
use sediment::solver::LinearOperator;
use sediment::solver::lu::DenseLu;
use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

const SCRIPT: &str = include_str!("compare.py");

/// LU of one size, both libraries.
#[derive(Clone, Debug)]
pub struct LuPair {
    pub n: usize,
    pub faer_seconds: f64,
    pub scipy_seconds: f64,
}

/// The direct sum on one cloud, both codes.
#[derive(Clone, Debug)]
pub struct DirectPair {
    pub n: usize,
    pub ours_seconds: f64,
    pub numpy_seconds: f64,
    /// ‖U_numpy − U_ours‖/‖U_ours‖: that both computed the same thing.
    pub difference: f64,
}

/// FMM3D's Stokes FMM on one of the tree's clouds.
#[derive(Clone, Debug)]
pub struct FmmPoint {
    pub n: usize,
    pub eps: f64,
    pub seconds: f64,
    /// Against a direct Stokeslet sum on 200 targets.
    pub error: f64,
}

#[derive(Clone, Debug)]
pub struct Comparison {
    pub versions: String,
    pub lu: Vec<LuPair>,
    pub direct: Vec<DirectPair>,
    /// `None` when fmm3dpy is not installed.
    pub fmm: Option<Vec<FmmPoint>>,
    /// Which FMM3D: the OpenMP build or the PyPI wheel.
    pub fmm_build: String,
}

/// faer's LU of the same kind of matrix as compare.py's (diagonally
/// dominant, pseudo-random), factorisation alone.
fn faer_lu_seconds(n: usize) -> f64 {
    let mut state = 1u64;
    let mut data: Vec<f64> = (0..n * n)
        .map(|_| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        })
        .collect();
    for k in 0..n {
        data[k * n + k] += n as f64;
    }
    timed(|| DenseLu::factor(data, n).expect("the test matrix is regular")).1
}

fn write_rows(path: &Path, values: &[f64]) -> Result<(), String> {
    let text: String = values
        .chunks_exact(3)
        .map(|c| format!("{:?},{:?},{:?}\n", c[0], c[1], c[2]))
        .collect();
    std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}

fn read_rows(path: &Path) -> Result<Vec<f64>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    text.split([',', '\n'])
        .filter(|s| !s.trim().is_empty())
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .map_err(|e| format!("{}: {e}", path.display()))
        })
        .collect()
}

/// Runs the comparison (FMM3D on the tree's clouds of `fmm_sizes`, the
/// same positions as [`super::accuracy::tree_scaling`]'s); `Err` carries the
/// reason it was skipped.
pub fn compare(
    lu_sizes: &[usize],
    direct_sizes: &[usize],
    fmm_sizes: &[usize],
    threads: usize,
    work: &Path,
) -> Result<Comparison, String> {
    let mut fmm = Vec::new();
    for &n in fmm_sizes {
        let p = cloud(n, TREE_FRACTION, 1).particles;
        let positions = p.positions();
        let names = ["fmm_positions", "fmm_forces"].map(|s| work.join(format!("{s}_{n}.csv")));
        write_rows(&names[0], &positions)?;
        write_rows(&names[1], &settling_loads(n))?;
        fmm.push(serde_json::json!({ "positions": names[0], "forces": names[1] }));
    }
    let mut clouds = Vec::new();
    let mut ours = Vec::new();
    for &n in direct_sizes {
        let p = cloud(n, 0.05, 3).particles;
        let positions = p.positions();
        let forces = settling_loads(n);
        let mut u = vec![0.0; 3 * n];
        let op = DirectMobility::new(&p, Blocks::Translation);
        let ((), seconds) = timed(|| op.apply(&forces, &mut u));
        let names =
            ["positions", "forces", "velocities"].map(|s| work.join(format!("{s}_{n}.csv")));
        write_rows(&names[0], &positions)?;
        write_rows(&names[1], &forces)?;
        clouds.push(serde_json::json!({
            "positions": names[0], "forces": names[1], "out": names[2],
        }));
        ours.push((n, seconds, u, names[2].clone()));
    }
    let request = serde_json::json!({ "lu_sizes": lu_sizes, "clouds": clouds, "fmm": fmm });
    let t = threads.to_string();
    let mut child = Command::new("python3")
        .arg("-c")
        .arg(SCRIPT)
        .envs([
            ("OPENBLAS_NUM_THREADS", &t),
            ("OMP_NUM_THREADS", &t),
            ("MKL_NUM_THREADS", &t),
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("python3 could not be started ({e})"))?;
    child
        .stdin
        .take()
        .ok_or("python3 has no stdin")?
        .write_all(request.to_string().as_bytes())
        .map_err(|e| format!("writing to python3: {e}"))?;
    let output = child
        .wait_with_output()
        .map_err(|e| format!("python3 did not finish: {e}"))?;
    if !output.status.success() {
        let err = String::from_utf8_lossy(&output.stderr);
        let last = err.lines().last().unwrap_or("no message");
        return Err(format!(
            "python3 failed ({last}); `pip install numpy scipy` enables it"
        ));
    }
    let reply: serde_json::Value = serde_json::from_slice(&output.stdout)
        .map_err(|e| format!("python3's reply is not JSON: {e}"))?;
    let lu = reply["lu"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|r| {
            let n = r["n"].as_u64().unwrap_or(0) as usize;
            LuPair {
                n,
                faer_seconds: faer_lu_seconds(n),
                scipy_seconds: r["seconds"].as_f64().unwrap_or(f64::NAN),
            }
        })
        .collect();
    let mut direct = Vec::new();
    for ((n, ours_seconds, u, out), r) in ours
        .into_iter()
        .zip(reply["direct"].as_array().into_iter().flatten())
    {
        let theirs = read_rows(&out)?;
        direct.push(DirectPair {
            n,
            ours_seconds,
            numpy_seconds: r["seconds"].as_f64().unwrap_or(f64::NAN),
            difference: relative_error(&theirs, &u),
        });
    }
    let fmm = reply["fmm"].as_array().map(|points| {
        points
            .iter()
            .map(|r| FmmPoint {
                n: r["n"].as_u64().unwrap_or(0) as usize,
                eps: r["eps"].as_f64().unwrap_or(f64::NAN),
                seconds: r["seconds"].as_f64().unwrap_or(f64::NAN),
                error: r["error"].as_f64().unwrap_or(f64::NAN),
            })
            .collect()
    });
    Ok(Comparison {
        versions: format!(
            "numpy {}, scipy {}{}",
            reply["numpy"].as_str().unwrap_or("?"),
            reply["scipy"].as_str().unwrap_or("?"),
            reply["fmm3dpy"]
                .as_str()
                .map_or(String::new(), |v| format!(", fmm3dpy {v}"))
        ),
        lu,
        direct,
        fmm,
        fmm_build: match reply["fmm3d_build"].as_str() {
            Some("openmp") => {
                format!("built with OpenMP by shared/tools/build_fmm3d_omp.sh, {threads} threads")
            }
            _ => "the PyPI wheel, single-threaded".into(),
        },
    })
}
