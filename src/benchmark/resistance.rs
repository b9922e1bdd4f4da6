//! The resistance problem `M F = U` by dense LU (assembly + factorisation +
//! solve) and by GMRES (direct sum, or the tree), whole `problem::solve`
//! calls timed, with the memory each path adds and the GMRES answer's
//! difference from LU's.

use super::{HeapProbe, relative_error, rigid_motion_problem, timed};
use sediment::operator::{Blocks, DenseMobility};
use sediment::problem::solve;
use sediment::scene::{FarField, Method};
use sediment::solver::lu::DenseLu;

/// The solver paths compared.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Path {
    Lu,
    GmresDirect,
    /// The tree, forces to 1e-3.
    GmresTree,
    /// The tree, forces to 1e-6: the reference of the 1e-3 row where
    /// neither LU nor the direct sum runs.
    GmresTreeTight,
}

impl Path {
    pub fn label(self) -> &'static str {
        match self {
            Path::Lu => "dense LU",
            Path::GmresDirect => "GMRES, direct sum",
            Path::GmresTree => "GMRES, tree (forces to 1e-3)",
            Path::GmresTreeTight => "GMRES, tree (forces to 1e-6)",
        }
    }

    /// The accuracy asked of the forces on the tree.
    fn accuracy(self) -> f64 {
        match self {
            Path::GmresTreeTight => 1e-6,
            _ => 1e-3,
        }
    }

    fn tree(self) -> bool {
        matches!(self, Path::GmresTree | Path::GmresTreeTight)
    }
}

/// One timed solve.
#[derive(Clone, Debug)]
pub struct SolveRow {
    pub n: usize,
    pub blocks: Blocks,
    pub path: Path,
    pub seconds: f64,
    /// Of which set-up: dense assembly, or the operator (with the tree's
    /// accuracy control) and the preconditioner.
    pub setup_seconds: f64,
    /// Of which the factorisation and solve, or the GMRES iterations (with
    /// the tree's corrections).
    pub solve_seconds: f64,
    /// The tree's own estimate of its forces' relative error.
    pub error_estimate: Option<f64>,
    pub iterations: usize,
    /// True relative residual of the solved system.
    pub residual: f64,
    /// Memory the solve added at its peak, MiB.
    pub peak_mib: f64,
    /// ‖F − F_ref‖/‖F_ref‖ against the first path solved on the same cloud
    /// (LU, else GMRES on the direct sum at 1e-10, else the tree at 1e-6),
    /// and which that was.
    pub error: Option<(f64, Path)>,
}

/// GMRES relative residual of the comparison: 1e-10, well below the
/// accuracy anyone needs of forces, so that GMRES's time is not flattered.
pub const GMRES_TOLERANCE: f64 = 1e-10;

/// Solves the cloud of `n` spheres at `fraction` on each of `paths`, the
/// first being the reference of the others' errors.
pub fn compare(n: usize, fraction: f64, rotation: bool, paths: &[Path]) -> Vec<SolveRow> {
    let (scene, base) = rigid_motion_problem(n, fraction, rotation);
    let blocks = Blocks::from_rotation(rotation);
    let mut reference: Option<(Vec<f64>, Path)> = None;
    let mut rows = Vec::new();
    for &path in paths {
        let mut options = base.clone();
        options.solver.gmres.tolerance = GMRES_TOLERANCE;
        options.solver.method = if path == Path::Lu {
            Method::Lu
        } else {
            Method::Gmres
        };
        options.solver.far_field = if path.tree() {
            FarField::Tree
        } else {
            FarField::Exact
        };
        options.solver.accuracy = path.accuracy();
        let probe = HeapProbe::start();
        let (solution, seconds) = timed(|| solve(&scene, &options));
        let peak_mib = probe.peak_mib();
        let Ok(solution) = solution else {
            say!("bench: N = {n} {path:?} failed: {:?}", solution.err());
            continue;
        };
        let error = reference
            .as_ref()
            .map(|(f, by)| (relative_error(&solution.loads, f), *by));
        rows.push(SolveRow {
            n,
            blocks,
            path,
            seconds,
            setup_seconds: solution.stats.setup_seconds,
            solve_seconds: solution.stats.solve_seconds,
            error_estimate: solution
                .stats
                .force_accuracy
                .as_ref()
                .map(|f| f.error_estimate),
            iterations: solution.stats.iterations,
            residual: solution.stats.residual,
            peak_mib,
            error,
        });
        if reference.is_none() {
            reference = Some((solution.loads, path));
        }
    }
    rows
}

/// Two small LU factorisations, so that the per-thread packing buffers of
/// faer's matrix products (about 1 GB of address space, never touched in
/// full) are allocated before any memory is measured.
pub fn warm_up() {
    for _ in 0..2 {
        let n = 600;
        let mut data = vec![0.0; n * n];
        for k in 0..n {
            data[k * n + k] = 1.0;
        }
        DenseLu::factor(data, n).expect("the identity is regular");
    }
}

/// The largest N whose dense 3N or 6N matrix fits in 90% of `memory` bytes.
pub fn lu_memory_limit(memory: u64, blocks: Blocks) -> usize {
    let dim = ((0.9 * memory as f64) / 8.0).sqrt();
    let per_sphere = blocks.dim(1) as f64;
    let mut n = (dim / per_sphere) as usize;
    while n > 0 && DenseMobility::required_bytes(n, blocks) as f64 > 0.9 * memory as f64 {
        n -= 1;
    }
    n
}

/// The N from which on GMRES (direct sum) stays faster than LU: after the
/// largest measured N where LU was not slower, interpolated on log–log axes
/// between it and the next size. `Err(Some(n0))` when GMRES was faster at
/// every size, the smallest being `n0`; `Err(None)` when it never stayed
/// faster (or nothing was measured).
pub fn crossover(rows: &[SolveRow], blocks: Blocks) -> Result<f64, Option<usize>> {
    let mut pairs: Vec<(usize, f64)> = Vec::new();
    for lu in rows
        .iter()
        .filter(|r| r.blocks == blocks && r.path == Path::Lu)
    {
        if let Some(g) = rows
            .iter()
            .find(|r| r.blocks == blocks && r.path == Path::GmresDirect && r.n == lu.n)
        {
            // ln(LU time / GMRES time): positive where GMRES is faster.
            pairs.push((lu.n, (lu.seconds / g.seconds).ln()));
        }
    }
    pairs.sort_by_key(|p| p.0);
    let Some(last_lu_win) = pairs.iter().rposition(|&(_, r)| r <= 0.0) else {
        return Err(pairs.first().map(|p| p.0));
    };
    let Some(&(n1, r1)) = pairs.get(last_lu_win + 1) else {
        return Err(None);
    };
    let (n0, r0) = pairs[last_lu_win];
    let (l0, l1) = ((n0 as f64).ln(), (n1 as f64).ln());
    Ok((l0 + (l1 - l0) * (-r0) / (r1 - r0)).exp())
}

/// LU's time extrapolated as c·N³ from its largest measured size.
pub fn lu_extrapolated(rows: &[SolveRow], blocks: Blocks, n: usize) -> Option<f64> {
    rows.iter()
        .filter(|r| r.blocks == blocks && r.path == Path::Lu)
        .max_by_key(|r| r.n)
        .map(|r| r.seconds * (n as f64 / r.n as f64).powi(3))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(n: usize, path: Path, seconds: f64) -> SolveRow {
        SolveRow {
            n,
            blocks: Blocks::Translation,
            path,
            seconds,
            setup_seconds: 0.0,
            solve_seconds: 0.0,
            error_estimate: None,
            iterations: 0,
            residual: 0.0,
            peak_mib: 0.0,
            error: None,
        }
    }

    #[test]
    fn crossover_interpolates_where_the_time_ratio_passes_one() {
        // LU/GMRES = 0.5 at N = 100 and 2 at N = 400: log ratio −ln2 → +ln2,
        // so the crossing is half way in log N, at N = 200.
        let rows = [
            row(100, Path::Lu, 1.0),
            row(100, Path::GmresDirect, 2.0),
            row(400, Path::Lu, 4.0),
            row(400, Path::GmresDirect, 2.0),
        ];
        let n = crossover(&rows, Blocks::Translation).unwrap();
        assert!((n - 200.0).abs() < 1e-9, "{n}");
        // Faster from the first size: no crossing to interpolate.
        assert_eq!(crossover(&rows[2..], Blocks::Translation), Err(Some(400)));
        assert_eq!(crossover(&rows, Blocks::TranslationRotation), Err(None));
        // A GMRES win at a tiny size before LU wins again does not count:
        // the crossing is after the last LU win.
        let mut noisy = vec![row(50, Path::Lu, 2.0), row(50, Path::GmresDirect, 1.0)];
        noisy.extend_from_slice(&rows);
        let n = crossover(&noisy, Blocks::Translation).unwrap();
        assert!((n - 200.0).abs() < 1e-9, "{n}");
        // LU faster at the largest size: GMRES has not overtaken it.
        let lu_wins = [row(100, Path::Lu, 1.0), row(100, Path::GmresDirect, 2.0)];
        assert_eq!(crossover(&lu_wins, Blocks::Translation), Err(None));
    }

    #[test]
    fn lu_memory_limit_is_the_largest_matrix_that_fits() {
        let memory = 24u64 << 30;
        for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
            let n = lu_memory_limit(memory, blocks);
            let fits = |n| DenseMobility::required_bytes(n, blocks) as f64 <= 0.9 * memory as f64;
            assert!(fits(n) && !fits(n + 1), "{n}");
        }
    }

    #[test]
    fn lu_extrapolates_as_the_cube_of_n() {
        let rows = [row(100, Path::Lu, 0.5), row(200, Path::Lu, 2.0)];
        let t = lu_extrapolated(&rows, Blocks::Translation, 400).unwrap();
        assert!((t - 16.0).abs() < 1e-12);
    }
}
