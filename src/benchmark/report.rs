//! docs/PERFORMANCE.md and its plots from one run of every measurement of
//! this module's siblings, on the sizes of a [`Sets`] (the default set, or
//! `--quick` for a smoke run).

use super::accuracy::{
    AccuracyPoint, TreePoint, TreeScale, far_field_at_accuracies, gmres_tolerance,
    tree_against_direct, tree_pareto, tree_resistance, tree_scaling,
};
use super::hard::{cluster_row, resistance_rows, stokes_rows};
use super::long_runs::{INERTIAL_STOKES, Setting, inertial_against_overdamped, long_runs};
use super::resistance::{
    Path as SolverPath, SolveRow, compare, crossover, lu_extrapolated, lu_memory_limit, warm_up,
};
use super::scaling::{MAGMA, RUN_FRACTION, run_cloud};
use super::{Machine, python};
use crate::plot::{LinePlot, Series};
use plotters::prelude::SeriesLabelPosition;
use sediment::error::Error;
use sediment::operator::{Blocks, far_field};
use sediment::validation::power_fit;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

/// The sizes measured. Chosen so that the default set takes well under 20
/// minutes on 2 cores and the quick set seconds.
pub struct Sets {
    pub name: &'static str,
    /// Sizes solved by LU and GMRES (direct), 3N and 6N.
    pub lu_3n: Vec<usize>,
    pub lu_6n: Vec<usize>,
    /// Larger sizes for GMRES alone (direct sum).
    pub gmres_3n: Vec<usize>,
    pub gmres_6n: Vec<usize>,
    /// Sizes for GMRES with the tree (3N): beside LU (for its error), and
    /// beside GMRES on the direct sum or alone.
    pub tree_with_lu: Vec<usize>,
    pub tree_gmres: Vec<usize>,
    /// Volume fraction of the GMRES–LU comparison.
    pub fraction: f64,
    /// Iterations against volume fraction: fractions and sizes (6N).
    pub fractions: Vec<f64>,
    pub fraction_sizes: Vec<usize>,
    /// The tree's accuracy in resistance solves: size (3N, against LU) and
    /// accuracies.
    pub tree_solve_n: usize,
    pub tree_accuracies: Vec<f64>,
    /// GMRES tolerance study: size (6N, against LU) and tolerances.
    pub tolerance_n: usize,
    pub tolerances: Vec<f64>,
    /// The tree at asked accuracies: size and accuracies.
    pub accuracy_n: usize,
    pub accuracies: Vec<f64>,
    /// Tree error against time: sizes, orders, θ.
    pub pareto_sizes: Vec<usize>,
    pub orders: Vec<u8>,
    pub thetas: Vec<f64>,
    /// Where the tree overtakes the direct sum: sizes and asked accuracies.
    pub crossover_sizes: Vec<usize>,
    pub crossover_accuracies: Vec<f64>,
    /// Tree at the accuracy control's θ: sizes, and the largest with the
    /// direct sum for the true error.
    pub tree_sizes: Vec<usize>,
    pub tree_direct_up_to: usize,
    /// `sediment run` clouds: (N, simulated span).
    pub runs: Vec<(usize, f64)>,
    /// Long cloud runs: N, the fall in R₀, and the settings compared.
    pub long_runs: Vec<(usize, f64, Vec<Setting>)>,
    /// Inertial clouds against their overdamped runs: N, the span in R₀ of
    /// the overdamped magma cloud, the step tolerance.
    pub inertial_runs: Vec<(usize, f64, f64)>,
    /// Sparse spheres around the hard cases' tight cluster.
    pub cluster_sparse: usize,
    /// Sizes of the floor's direct-sum products.
    pub floor_sizes: Vec<usize>,
    /// Sizes, asked accuracies and blocks of the tree above the floor.
    pub floor_tree: Vec<(usize, f64, Blocks)>,
    /// The ranks' strong scaling: spheres of the solves, of the resistance
    /// solve and of the run.
    pub ranks_sizes: (usize, usize, usize),
    /// Sizes of the tree solves whose replicated share is measured.
    pub ranks_replicated: Vec<usize>,
    pub stokes: Vec<f64>,
    /// scipy LU sizes, numpy direct-sum sizes, FMM3D sizes (among
    /// `tree_sizes`).
    pub python_lu: Vec<usize>,
    pub python_direct: Vec<usize>,
    pub python_fmm: Vec<usize>,
}

impl Sets {
    pub fn default_set() -> Self {
        Self {
            name: "default",
            lu_3n: vec![25, 50, 100, 200, 500, 1000, 2000, 4000, 8000],
            lu_6n: vec![25, 50, 100, 200, 500, 1000, 2000, 4000],
            gmres_3n: vec![10_000, 20_000],
            gmres_6n: vec![5_000, 10_000],
            tree_with_lu: vec![2000, 4000],
            tree_gmres: vec![20_000, 100_000],
            fraction: 0.1,
            fractions: vec![0.01, 0.1, 0.3],
            fraction_sizes: vec![100, 300, 1000, 3000, 10_000],
            tree_solve_n: 4000,
            tree_accuracies: vec![1e-2, 1e-3, 1e-4, 1e-5, 1e-6],
            tolerance_n: 1000,
            tolerances: vec![1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-8, 1e-10, 1e-12],
            accuracy_n: 100_000,
            accuracies: vec![1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-8, 1e-10],
            pareto_sizes: vec![100_000],
            orders: vec![2, 4, 6, 8, 10, 14],
            thetas: vec![0.4, 0.5, 0.6, 0.7],
            crossover_sizes: vec![2_000, 4_000, 8_000, 16_000, 32_000, 64_000],
            crossover_accuracies: vec![1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-8],
            tree_sizes: vec![1_000, 10_000, 100_000, 1_000_000, 10_000_000],
            tree_direct_up_to: 100_000,
            runs: vec![(1_000, 0.5), (10_000, 0.1), (100_000, 0.05)],
            long_runs: vec![
                (
                    10_000,
                    1.0,
                    vec![
                        setting("dormand-prince", 1e-6),
                        setting("dormand-prince", 1e-3),
                        setting("bogacki-shampine", 1e-3),
                        setting("auto", 1e-3),
                        setting("dormand-prince", 1e-2),
                        setting("bogacki-shampine", 1e-2),
                        setting("rosenbrock-w", 1e-2),
                        setting("auto", 1e-2),
                    ],
                ),
                (100_000, 0.5, vec![setting("auto", 1e-2)]),
            ],
            inertial_runs: vec![(10_000, 1.0, 1e-3)],
            cluster_sparse: 99_000,
            floor_sizes: vec![2_000, 8_000, 20_000],
            floor_tree: vec![
                (20_000, 1e-3, Blocks::Translation),
                (20_000, 1e-6, Blocks::Translation),
                (100_000, 1e-3, Blocks::Translation),
                (20_000, 1e-3, Blocks::TranslationRotation),
            ],
            ranks_sizes: (20_000, 5_000, 2_000),
            ranks_replicated: vec![20_000, 100_000],
            stokes: vec![1e-6, 1e-3, 1e-1, 1.0, 10.0],
            python_lu: vec![3000, 6000],
            python_direct: vec![1000, 5000],
            python_fmm: vec![100_000],
        }
    }

    pub fn quick() -> Self {
        Self {
            name: "quick",
            lu_3n: vec![25, 50, 100, 200],
            lu_6n: vec![25, 50, 100],
            gmres_3n: vec![1000],
            gmres_6n: vec![500],
            tree_with_lu: vec![200],
            tree_gmres: vec![1000],
            fraction: 0.1,
            fractions: vec![0.01, 0.1, 0.3],
            fraction_sizes: vec![100, 300],
            tree_solve_n: 300,
            tree_accuracies: vec![1e-3],
            tolerance_n: 200,
            tolerances: vec![1e-3, 1e-6, 1e-10],
            accuracy_n: 10_000,
            accuracies: vec![1e-2, 1e-4],
            pareto_sizes: vec![10_000],
            orders: vec![2, 4],
            thetas: vec![0.5, 0.7],
            crossover_sizes: vec![1_000, 4_000],
            crossover_accuracies: vec![1e-3],
            tree_sizes: vec![1_000, 10_000],
            tree_direct_up_to: 10_000,
            runs: vec![(200, 0.5), (1_000, 0.1)],
            long_runs: vec![(
                1_000,
                0.5,
                vec![
                    setting("dormand-prince", 1e-6),
                    setting("bogacki-shampine", 1e-2),
                    setting("rosenbrock-w", 1e-2),
                    setting("auto", 1e-2),
                ],
            )],
            inertial_runs: vec![(1_000, 0.5, 1e-3)],
            cluster_sparse: 19_000,
            floor_sizes: vec![500, 2_000],
            floor_tree: vec![
                (5_000, 1e-3, Blocks::Translation),
                (2_000, 1e-3, Blocks::TranslationRotation),
            ],
            ranks_sizes: (2_000, 500, 200),
            ranks_replicated: vec![2_000],
            stokes: vec![1e-3, 1.0],
            python_lu: vec![1000],
            python_direct: vec![1000],
            python_fmm: vec![10_000],
        }
    }
}

/// Markdown and plots being written, with the stamp every table carries.
struct Report<'a> {
    md: String,
    dir: &'a Path,
    stamp: String,
    clock: Instant,
}

impl Report<'_> {
    fn section(&mut self, title: &str) {
        say!(
            "bench: [{:>6.1} s] {title}",
            self.clock.elapsed().as_secs_f64()
        );
        let _ = write!(self.md, "\n## {title}\n\n");
    }

    fn text(&mut self, text: &str) {
        let _ = writeln!(self.md, "{}\n", text.trim());
    }

    fn table(&mut self, header: &[&str], rows: &[Vec<String>]) {
        let _ = writeln!(self.md, "| {} |", header.join(" | "));
        let _ = writeln!(self.md, "|{}", " --- |".repeat(header.len()));
        for row in rows {
            let _ = writeln!(self.md, "| {} |", row.join(" | "));
        }
        let _ = writeln!(self.md, "\n*{}*\n", self.stamp);
    }

    fn plot(&mut self, stem: &str, plot: &LinePlot) -> Result<(), Error> {
        plot.save(&self.dir.join("performance").join(stem))?;
        let _ = writeln!(
            self.md,
            "![{}](performance/{stem}.svg) ([PNG](performance/{stem}.png))\n",
            plot.title
        );
        Ok(())
    }
}

fn secs(s: f64) -> String {
    if !s.is_finite() {
        "—".into()
    } else if s >= 100.0 {
        format!("{s:.0}")
    } else if s >= 1.0 {
        format!("{s:.2}")
    } else if s >= 1e-3 {
        format!("{s:.4}")
    } else {
        format!("{s:.1e}")
    }
}

fn sci(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.1e}")
    } else {
        "—".into()
    }
}

fn blocks_name(b: Blocks) -> &'static str {
    match b {
        Blocks::Translation => "3N",
        Blocks::TranslationRotation => "6N",
    }
}

/// One section of the report, to run alone (`sediment bench --only`); the
/// comparison with scipy, numpy and FMM3D stands on the accuracy section's
/// trees and runs only with the whole report.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Section {
    Resistance,
    Accuracy,
    Scaling,
    LongRuns,
    Hard,
    Floor,
    Ranks,
}

impl Section {
    /// Its `--only` value.
    pub fn name(self) -> String {
        clap::ValueEnum::to_possible_value(&self).map_or(String::new(), |v| v.get_name().to_owned())
    }
}

/// Runs every measurement of `sets` (or the section `only`) and writes
/// `dir`/PERFORMANCE.md with its plots in `dir`/performance; `work` holds the
/// runs' scratch files.
pub fn write(
    sets: &Sets,
    machine: &Machine,
    command: &str,
    dir: &Path,
    work: &Path,
    python: bool,
    only: Option<Section>,
) -> Result<(), Error> {
    let plots = dir.join("performance");
    std::fs::create_dir_all(&plots).map_err(Error::io(&plots))?;
    let mut r = Report {
        md: String::new(),
        dir,
        stamp: format!("`{command}` · {}", machine.stamp()),
        clock: Instant::now(),
    };
    let _ = write!(
        r.md,
        "# Performance\n\n\
         Generated by `{command}` ({} set{}) on {}: every table and plot below \
         comes from that one run. Regenerate with\n\n    \
         cargo run --release -- bench --out docs\n\n\
         (`--quick` for a smoke run of seconds; `--threads` sets the worker \
         count, 2 by default: the target machine's cores; `--only SECTION` runs \
         one section). The machine is \
         shared, so single timings carry noise of ±25%; comparisons are made \
         within the run, as ratios. Criterion micro-benchmarks of the kernels \
         (`cargo bench`) and the history of the speed-ups, measured on an \
         earlier machine, are in [PERFORMANCE_HISTORY.md](PERFORMANCE_HISTORY.md).\n",
        sets.name,
        only.map_or(String::new(), |s| format!(
            ", only the section `{}`",
            s.name()
        )),
        machine.stamp()
    );
    match only {
        Some(Section::Resistance) => resistance_section(&mut r, sets, machine)?,
        Some(Section::Accuracy) => drop(accuracy_section(&mut r, sets)?),
        Some(Section::Scaling) => scaling_section(&mut r, sets, machine, work)?,
        Some(Section::LongRuns) => long_runs_section(&mut r, sets, machine, work)?,
        Some(Section::Hard) => hard_section(&mut r, sets),
        Some(Section::Floor) => floor_section(&mut r, sets),
        Some(Section::Ranks) => ranks_section(&mut r, sets, work)?,
        None => {
            resistance_section(&mut r, sets, machine)?;
            let (tree, at_accuracy) = accuracy_section(&mut r, sets)?;
            scaling_section(&mut r, sets, machine, work)?;
            long_runs_section(&mut r, sets, machine, work)?;
            hard_section(&mut r, sets);
            floor_section(&mut r, sets);
            ranks_section(&mut r, sets, work)?;
            python_section(&mut r, sets, machine, work, python, &tree, &at_accuracy)?;
        }
    }
    let _ = writeln!(
        r.md,
        "---\n\nThe whole run took {:.0} s.",
        r.clock.elapsed().as_secs_f64()
    );
    let path = dir.join("PERFORMANCE.md");
    std::fs::write(&path, &r.md).map_err(Error::io(&path))
}

fn resistance_section(r: &mut Report, sets: &Sets, machine: &Machine) -> Result<(), Error> {
    r.section("Resistance problem: GMRES against dense LU");
    warm_up();
    let fraction = sets.fraction;
    let mut rows: Vec<SolveRow> = Vec::new();
    use SolverPath::{GmresDirect, GmresTree, GmresTreeTight, Lu};
    for (rotation, lu, gmres) in [
        (false, &sets.lu_3n, &sets.gmres_3n),
        (true, &sets.lu_6n, &sets.gmres_6n),
    ] {
        let tree = |n: &usize, listed: &[usize]| !rotation && listed.contains(n);
        for n in lu {
            let paths: &[SolverPath] = if tree(n, &sets.tree_with_lu) {
                &[Lu, GmresDirect, GmresTree]
            } else {
                &[Lu, GmresDirect]
            };
            rows.extend(compare(*n, fraction, rotation, paths));
        }
        for n in gmres {
            let paths: &[SolverPath] = if tree(n, &sets.tree_gmres) {
                &[GmresDirect, GmresTree]
            } else {
                &[GmresDirect]
            };
            rows.extend(compare(*n, fraction, rotation, paths));
        }
        if !rotation {
            for &n in sets.tree_gmres.iter().filter(|n| !gmres.contains(n)) {
                rows.extend(compare(n, fraction, false, &[GmresTreeTight, GmresTree]));
            }
        }
    }
    r.text(&format!(
        "`M F = U` for a cloud of N unit spheres at random in a ball at volume \
         fraction {:.0}%, every sphere moving down at unit speed (and, for 6N, \
         spinning at 0.1 about x). Each time is one whole `problem::solve` call: \
         LU = dense assembly (the set-up) + faer factorisation + solve; GMRES = \
         set-up (the operator, with the tree's build and accuracy control, and \
         the preconditioner: above 64 spheres the two-level one, whose coarse \
         matrix is summed group to group through nested cells) + iterations, to a \
         relative residual of {:.0e} on the direct sum, or on the tree until \
         its estimate of the forces' relative error (`estimate`) is within the \
         asked 1e-3 or 1e-6 (src/resistance.rs: it chooses the GMRES tolerance \
         and the tree's accuracy, and refines once; its residual is that of the \
         tree's own operator). Memory is the \
         peak heap memory the call allocated beyond what existed before it \
         (every allocation is counted, after a warm-up LU so that faer's \
         per-thread packing buffers, about 1 GB of address space it never \
         touches in full, are not). `error` is ‖F − F_ref‖/‖F_ref‖ against \
         LU on the same cloud, or (marked †) against GMRES on the direct sum at \
         1e-10 where LU did not run, or (marked ‡) against the tree's forces to \
         1e-6 where neither ran.",
        fraction * 100.0,
        super::resistance::GMRES_TOLERANCE
    ));
    let table: Vec<Vec<String>> = rows
        .iter()
        .map(|row| {
            vec![
                row.n.to_string(),
                blocks_name(row.blocks).into(),
                row.path.label().into(),
                secs(row.seconds),
                secs(row.setup_seconds),
                secs(row.solve_seconds),
                if row.path == SolverPath::Lu {
                    "—".into()
                } else {
                    row.iterations.to_string()
                },
                sci(row.residual),
                format!("{:.1}", row.peak_mib),
                match row.error {
                    None => "—".into(),
                    Some((e, SolverPath::Lu)) => sci(e),
                    Some((e, SolverPath::GmresDirect)) => format!("{} †", sci(e)),
                    Some((e, _)) => format!("{} ‡", sci(e)),
                },
                row.error_estimate.map_or("—".into(), sci),
            ]
        })
        .collect();
    r.table(
        &[
            "N",
            "unknowns",
            "path",
            "seconds",
            "of which set-up",
            "of which iterations",
            "GMRES iterations",
            "residual",
            "memory MiB",
            "error",
            "estimate",
        ],
        &table,
    );
    let mut summary = Vec::new();
    let mut series = Vec::new();
    let mut memory = Vec::new();
    for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
        let limit = lu_memory_limit(machine.memory, blocks);
        let name = blocks_name(blocks);
        let crossing = match crossover(&rows, blocks) {
            Ok(n) => format!(
                "GMRES overtakes LU for good at N ≈ {n:.0} (interpolated between the \
                 sizes around the last at which LU was not slower)"
            ),
            Err(Some(n0)) => format!("GMRES is faster at every size measured, from N = {n0}"),
            Err(None) => "GMRES did not stay faster than LU at the sizes measured".into(),
        };
        let largest_lu = rows
            .iter()
            .filter(|x| x.blocks == blocks && x.path == SolverPath::Lu)
            .map(|x| x.n)
            .max()
            .unwrap_or(0);
        let at_limit = lu_extrapolated(&rows, blocks, limit).unwrap_or(f64::NAN);
        summary.push(format!(
            "- **{name}**: {crossing}. LU ran to N = {largest_lu}; its matrix fits \
             in this machine's memory up to N = {limit} ({:.1} GiB), where c·N³ \
             from the largest run puts it at {} s ({:.1} h).",
            (blocks.dim(limit) as f64).powi(2) * 8.0 / (1u64 << 30) as f64,
            secs(at_limit),
            at_limit / 3600.0
        ));
        for path in [
            SolverPath::Lu,
            SolverPath::GmresDirect,
            SolverPath::GmresTree,
        ] {
            let points: Vec<(f64, f64)> = rows
                .iter()
                .filter(|x| x.blocks == blocks && x.path == path)
                .map(|x| (x.n as f64, x.seconds))
                .collect();
            let mem: Vec<(f64, f64)> = rows
                .iter()
                .filter(|x| x.blocks == blocks && x.path == path)
                .map(|x| (x.n as f64, x.peak_mib.max(0.05)))
                .collect();
            if !points.is_empty() {
                series.push(Series::new(format!("{}, {name}", path.label()), points));
                memory.push(Series::new(format!("{}, {name}", path.label()), mem));
            }
        }
        if largest_lu > 0 {
            let steps = 12;
            let extrapolated: Vec<(f64, f64)> = (0..=steps)
                .map(|k| {
                    let n = largest_lu as f64
                        * (limit as f64 / largest_lu as f64).powf(k as f64 / steps as f64);
                    (
                        n,
                        lu_extrapolated(&rows, blocks, n as usize).unwrap_or(f64::NAN),
                    )
                })
                .collect();
            series.push(
                Series::new(
                    format!("dense LU, {name}: c·N³ to the memory limit"),
                    extrapolated,
                )
                .dashed(),
            );
            let bytes: Vec<(f64, f64)> = [largest_lu, limit]
                .iter()
                .map(|&n| {
                    (
                        n as f64,
                        (blocks.dim(n) as f64).powi(2) * 8.0 / (1u64 << 20) as f64,
                    )
                })
                .collect();
            memory
                .push(Series::new(format!("dense matrix, {name}: 8·(dim)² bytes"), bytes).dashed());
        }
    }
    r.text(&summary.join("\n"));
    r.plot(
        "gmres_vs_lu_time",
        &LinePlot {
            title: "Resistance problem: time against N (2 threads)".into(),
            x_label: "spheres N".into(),
            y_label: "wall time per solve (s)".into(),
            log_x: true,
            log_y: true,
            series,
            legend: SeriesLabelPosition::UpperLeft,
        },
    )?;
    r.plot(
        "gmres_vs_lu_memory",
        &LinePlot {
            title: "Resistance problem: memory added by the solve".into(),
            x_label: "spheres N".into(),
            y_label: "peak memory added (MiB)".into(),
            log_x: true,
            log_y: true,
            series: memory,
            legend: SeriesLabelPosition::UpperLeft,
        },
    )?;

    r.section("GMRES iterations against N and volume fraction");
    let mut by_fraction: Vec<(f64, Vec<SolveRow>)> = Vec::new();
    for &phi in &sets.fractions {
        let solved: Vec<SolveRow> = sets
            .fraction_sizes
            .iter()
            .flat_map(|&n| compare(n, phi, true, &[SolverPath::GmresDirect]))
            .collect();
        by_fraction.push((phi, solved));
    }
    r.text(
        "The same resistance problem with rotation (6N), GMRES on the direct sum \
         with the default two-level preconditioner, relative residual 1e-10, at \
         three volume fractions (random sequential addition; 30% is close to its \
         jamming limit of about 38%, so neighbours there are a few hundredths of a \
         radius apart):",
    );
    let mut header = vec!["N".to_string()];
    header.extend(
        by_fraction
            .iter()
            .map(|(phi, _)| format!("φ = {:.0}%", phi * 100.0)),
    );
    let table: Vec<Vec<String>> = sets
        .fraction_sizes
        .iter()
        .map(|&n| {
            let mut row = vec![n.to_string()];
            for (_, solved) in &by_fraction {
                row.push(solved.iter().find(|x| x.n == n).map_or("—".into(), |x| {
                    format!("{} ({} s)", x.iterations, secs(x.seconds))
                }));
            }
            row
        })
        .collect();
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    r.table(&header, &table);
    r.plot(
        "gmres_iterations",
        &LinePlot {
            title: "GMRES iterations (6N, residual 1e-10)".into(),
            x_label: "spheres N".into(),
            y_label: "iterations".into(),
            log_x: true,
            log_y: false,
            series: by_fraction
                .iter()
                .map(|(phi, solved)| {
                    Series::new(
                        format!("volume fraction {:.0}%", phi * 100.0),
                        solved
                            .iter()
                            .map(|x| (x.n as f64, x.iterations as f64))
                            .collect(),
                    )
                })
                .collect(),
            legend: SeriesLabelPosition::UpperLeft,
        },
    )
}

/// The tree at asked accuracies, without and with rotation: time, achieved
/// errors, work per target and arithmetic rates. Returns the translation
/// rows (the FMM3D comparison sets them beside FMM3D's).
fn asked_accuracy_section(r: &mut Report, sets: &Sets) -> Vec<AccuracyPoint> {
    r.section("The far field at an asked accuracy");
    let translation = asked_accuracy_table(r, sets, Blocks::Translation);
    asked_accuracy_table(r, sets, Blocks::TranslationRotation);
    translation
}

/// One table of [`asked_accuracy_section`].
fn asked_accuracy_table(r: &mut Report, sets: &Sets, blocks: Blocks) -> Vec<AccuracyPoint> {
    let n = sets.accuracy_n;
    let (direct, points) = far_field_at_accuracies(n, &sets.accuracies, blocks);
    let (unknowns, loads) = if blocks.rotation() {
        (
            "translation and rotation (6N)",
            "pseudo-random forces and torques",
        )
    } else {
        ("translation (3N)", "pseudo-random forces")
    };
    r.text(&format!(
        "N = {n} spheres of radii 1 at random in a ball at volume fraction {:.0}%, \
         {unknowns}, the tree as the accuracy control builds it for each asked \
         accuracy (`[solver] accuracy`). Errors: relative 2-norm error of every \
         generalised velocity against the direct sum (one product: {} s), for the \
         settling loads and for {loads}; `sampled`: the control's own estimate \
         on 256 targets. The control's time includes building the tree. Work per \
         target: multipole-to-local conversions and near pairs; rates: the near \
         pairs per second of the leaf stage, and the far stage's arithmetic \
         (conversions × executed multiply-adds × 2 flops) per second of the M2L \
         and L2L stage.",
        super::accuracy::TREE_FRACTION * 100.0,
        secs(direct)
    ));
    let table: Vec<Vec<String>> = points
        .iter()
        .map(|p| {
            let c = &p.counts;
            let far_flops = (c.conversions * c.conversion_multiply_adds * 2) as f64;
            vec![
                sci(p.accuracy),
                format!("{:.1}", p.theta),
                p.order.to_string(),
                secs(p.build_seconds),
                secs(p.control_seconds),
                secs(p.product_seconds),
                sci(p.error_settling),
                sci(p.error_random),
                sci(p.sampled),
                format!("{:.1}", c.conversions as f64 / n as f64),
                format!("{:.0}", c.near_pairs as f64 / n as f64),
                format!(
                    "{} / {} / {}",
                    secs(p.stages.multipoles),
                    secs(p.stages.locals),
                    secs(p.stages.leaves)
                ),
                format!("{:.2}", c.near_pairs as f64 / p.stages.leaves / 1e9),
                format!("{:.1}", far_flops / p.stages.locals / 1e9),
            ]
        })
        .collect();
    r.table(
        &[
            "asked",
            "θ",
            "order",
            "build s",
            "control s (with a build)",
            "product s",
            "error, settling",
            "error, random",
            "sampled",
            "conversions / target",
            "near pairs / target",
            "stages s (multipoles / far / leaves)",
            "near 10⁹ pairs/s",
            "far GFLOP/s",
        ],
        &table,
    );
    points
}

/// Where the tree overtakes the direct sum, by asked accuracy: the
/// measurement behind `far_field = "auto"`.
fn crossover_section(r: &mut Report, sets: &Sets) {
    r.section("Where the tree overtakes the direct sum");
    let points = tree_against_direct(&sets.crossover_sizes, &sets.crossover_accuracies);
    r.text(&format!(
        "Clouds of unit spheres at volume fraction {:.0}%, translation (3N), \
         settling loads: the direct sum's time for one product (operator set-up \
         included) over the tree's (accuracy control with its build, plus one \
         product), by asked accuracy; above 1 the tree is faster. `auto takes the \
         tree from` is the size `far_field = \"auto\"` uses \
         (src/operator/far_field.rs).",
        super::accuracy::TREE_FRACTION * 100.0
    ));
    let mut header = vec!["asked".to_string(), "auto takes the tree from".to_string()];
    header.extend(points.iter().map(|p| format!("N = {}", p.n)));
    let table: Vec<Vec<String>> = sets
        .crossover_accuracies
        .iter()
        .enumerate()
        .map(|(k, &accuracy)| {
            let mut row = vec![sci(accuracy), far_field::tree_from(accuracy).to_string()];
            row.extend(
                points
                    .iter()
                    .map(|p| format!("{:.2}", p.direct_seconds / p.tree_seconds[k])),
            );
            row
        })
        .collect();
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    r.table(&header, &table);
}

/// The tree and GMRES-tolerance sections; returns the tree-scaling rows
/// and the tree at asked accuracies (the FMM3D comparison sets them beside
/// FMM3D's).
fn accuracy_section(
    r: &mut Report,
    sets: &Sets,
) -> Result<(Vec<TreeScale>, Vec<AccuracyPoint>), Error> {
    let at_accuracy = asked_accuracy_section(r, sets);
    crossover_section(r, sets);
    r.section("Speed against error: the far-field tree");
    r.text(&format!(
        "Clouds of unit spheres at random in a ball at volume fraction {:.0}%, \
         loads = weights plus a 10% pseudo-random sideways part, translation \
         (3N), the tree at every (order, θ) of the table. Error: relative 2-norm \
         error of all velocities against the exact direct sum; time: building \
         the tree plus one product.",
        super::accuracy::TREE_FRACTION * 100.0
    ));
    for &n in &sets.pareto_sizes {
        let points = tree_pareto(n, &sets.orders, &sets.thetas);
        let direct = points.first().map_or(f64::NAN, |p| p.direct_seconds);
        let table: Vec<Vec<String>> = points
            .iter()
            .map(|p| {
                vec![
                    p.order.to_string(),
                    format!("{:.2}", p.theta),
                    secs(p.build_seconds),
                    secs(p.product_seconds),
                    sci(p.error),
                    format!(
                        "{:.1}",
                        p.direct_seconds / (p.build_seconds + p.product_seconds)
                    ),
                ]
            })
            .collect();
        r.text(&format!(
            "N = {n}: the direct sum's product takes {} s.",
            secs(direct)
        ));
        r.table(
            &[
                "order",
                "θ",
                "build s",
                "product s",
                "error",
                "speed-up over direct",
            ],
            &table,
        );
        let series = sets
            .orders
            .iter()
            .map(|&order| {
                let curve: Vec<(f64, f64)> = points
                    .iter()
                    .filter(|p: &&TreePoint| p.order == order)
                    .map(|p| (p.build_seconds + p.product_seconds, p.error))
                    .collect();
                Series::new(format!("order {order}, θ = {:?}", sets.thetas), curve)
            })
            .collect();
        r.plot(
            &format!("tree_pareto_{n}"),
            &LinePlot {
                title: format!(
                    "Tree, N = {n}: error against time (direct sum {} s)",
                    secs(direct)
                ),
                x_label: "build + product time (s)".into(),
                y_label: "relative error of the velocities".into(),
                log_x: true,
                log_y: true,
                series,
                legend: SeriesLabelPosition::LowerLeft,
            },
        )?;
    }
    r.text(
        "At a fixed θ the error falls about as θ^(p+1) with the order p, and the \
         time grows as the conversions' Σ_d (2d + 1)(p − d + 1)² terms; the accuracy control \
         (`[solver] accuracy`) takes the widest θ that reaches the asked accuracy \
         at a moderate order (docs/MODEL.md §8). At accuracy 1e-3 from 10³ \
         spheres up:",
    );
    let scale: Vec<_> = sets
        .tree_sizes
        .iter()
        .map(|&n| tree_scaling(n, 1e-3, n <= sets.tree_direct_up_to))
        .collect();
    let table: Vec<Vec<String>> = scale
        .iter()
        .map(|s| {
            vec![
                s.n.to_string(),
                format!("{:.3}", s.theta),
                secs(s.choose_seconds),
                secs(s.build_seconds),
                secs(s.product_seconds),
                s.direct_seconds.map_or("—".into(), secs),
                format!(
                    "{} ({})",
                    sci(s.error),
                    if s.error_exact { "exact" } else { "sampled" }
                ),
                s.direct_seconds.map_or("—".into(), |d| {
                    format!("{:.1}", d / (s.build_seconds + s.product_seconds))
                }),
                format!("{:.0}", s.peak_mib),
            ]
        })
        .collect();
    r.table(
        &[
            "N",
            "θ",
            "accuracy control s",
            "build s",
            "product s",
            "direct product s",
            "error",
            "speed-up",
            "memory MiB",
        ],
        &table,
    );
    r.plot(
        "tree_scaling",
        &LinePlot {
            title: "Tree at accuracy 1e-3 against the direct sum (one product)".into(),
            x_label: "spheres N".into(),
            y_label: "seconds".into(),
            log_x: true,
            log_y: true,
            series: vec![
                Series::new(
                    "tree build + product",
                    scale
                        .iter()
                        .map(|s| (s.n as f64, s.build_seconds + s.product_seconds))
                        .collect(),
                ),
                Series::new(
                    "direct sum product",
                    scale
                        .iter()
                        .filter_map(|s| Some((s.n as f64, s.direct_seconds?)))
                        .collect(),
                ),
            ],
            legend: SeriesLabelPosition::UpperLeft,
        },
    )?;

    r.text(&format!(
        "In a resistance solve the tree's error and GMRES's residual are both \
         amplified in the forces, the residual most (it lies along the slow, \
         collective modes: about a hundred times for a 10% cloud of a few \
         thousand spheres). `accuracy` is therefore the forces' relative error \
         (src/resistance.rs): the solve measures both amplifications as it goes \
         (`a` of what GMRES's residual and the tree's error leave, `b` of the \
         tree's sampled error, by one correction solve, which then refines the \
         forces), chooses from them \
         the GMRES tolerance and the tree's accuracy, and stops when its \
         estimate of the error is within the asked accuracy; κ is the Arnoldi \
         estimate of the preconditioned operator's condition number. Forces of \
         the rigid-motion problem (3N, N = {}, volume fraction {:.0}%) against \
         LU's, for each asked accuracy:",
        sets.tree_solve_n,
        sets.fraction * 100.0
    ));
    let (lu_seconds, points) =
        tree_resistance(sets.tree_solve_n, sets.fraction, &sets.tree_accuracies);
    let table: Vec<Vec<String>> = points
        .iter()
        .map(|p| {
            let f = &p.force_accuracy;
            vec![
                sci(p.accuracy),
                format!("{:.1}", p.theta),
                p.order.to_string(),
                sci(f.tolerance),
                sci(f.operator_accuracy),
                format!("{:.0}", f.amplification),
                format!("{:.1}", f.operator_amplification),
                format!("{:.0}", f.condition_estimate),
                f.stages.to_string(),
                p.iterations.to_string(),
                secs(p.seconds),
                sci(f.error_estimate),
                sci(p.error),
            ]
        })
        .collect();
    r.table(
        &[
            "asked",
            "θ",
            "order",
            "GMRES tolerance",
            "tree accuracy",
            "a",
            "b",
            "κ",
            "stages",
            "GMRES iterations",
            "seconds",
            "estimate",
            "force error vs LU",
        ],
        &table,
    );
    r.text(&format!(
        "(LU: {} s.) The iterations include the correction solve.",
        secs(lu_seconds)
    ));

    r.section("Speed against error: the GMRES tolerance");
    let points = gmres_tolerance(sets.tolerance_n, sets.fraction, &sets.tolerances);
    r.text(&format!(
        "The resistance problem with rotation for N = {} at volume fraction \
         {:.0}%, GMRES on the direct sum at each relative-residual tolerance; \
         error = ‖F − F_LU‖/‖F_LU‖ against dense LU on the same cloud. The error \
         follows the tolerance to within the condition number of the \
         preconditioned system; each extra digit costs a few iterations:",
        sets.tolerance_n,
        sets.fraction * 100.0
    ));
    let table: Vec<Vec<String>> = points
        .iter()
        .map(|p| {
            vec![
                sci(p.tolerance),
                p.iterations.to_string(),
                secs(p.seconds),
                sci(p.error),
            ]
        })
        .collect();
    r.table(
        &["tolerance", "iterations", "seconds", "error vs LU"],
        &table,
    );
    r.plot(
        "gmres_tolerance",
        &LinePlot {
            title: format!("GMRES, N = {} (6N): error against time", sets.tolerance_n),
            x_label: "solve time (s)".into(),
            y_label: "relative error of the forces vs LU".into(),
            log_x: true,
            log_y: true,
            series: vec![Series::new(
                "tolerances 1e-2 … 1e-12",
                points
                    .iter()
                    .map(|p| (p.seconds, p.error.max(1e-17)))
                    .collect(),
            )],
            legend: SeriesLabelPosition::LowerLeft,
        },
    )?;
    Ok((scale, at_accuracy))
}

fn scaling_section(
    r: &mut Report,
    sets: &Sets,
    machine: &Machine,
    work: &Path,
) -> Result<(), Error> {
    r.section("Scaling runs: `sediment run`");
    let mut points = Vec::new();
    for &(n, span) in &sets.runs {
        say!("bench: sediment run, N = {n}, {span} time units");
        points.push(run_cloud(n, span, MAGMA, machine.threads, work, &[])?);
    }
    r.text(&format!(
        "`sediment run` (a child process each, `--threads {}`) on clouds of unit \
         spheres at volume fraction {:.1}% (as scenarios/cloud_1000.toml), \
         overdamped (chosen by `auto`: St ≈ 10⁻⁴), at the default step tolerance, \
         with the integrator and far field `auto` picks (the tree from {} spheres; \
         at the default step tolerance Dormand–Prince while no spheres touch, \
         Bogacki–Shampine while any do). \
         Memory is the run's peak resident memory (from its summary.json).",
        machine.threads,
        RUN_FRACTION * 100.0,
        sediment::operator::far_field::tree_from(1e-3)
    ));
    let table: Vec<Vec<String>> = points
        .iter()
        .map(|p| {
            vec![
                p.n.to_string(),
                p.far_field.clone(),
                p.theta.map_or("—".into(), |t| format!("{t:.3}")),
                p.integrator.clone(),
                format!("{}", p.span),
                secs(p.wall_seconds),
                p.steps.to_string(),
                p.products.to_string(),
                secs(p.seconds_per_time_unit()),
                secs(p.wall_seconds / p.products.max(1) as f64),
                format!("{:.0}", p.peak_mib),
            ]
        })
        .collect();
    r.table(
        &[
            "N",
            "far field",
            "θ",
            "integrator",
            "span",
            "wall s",
            "steps",
            "products",
            "s per time unit",
            "s per product",
            "memory MiB",
        ],
        &table,
    );
    let per_unit: Vec<(f64, f64)> = points
        .iter()
        .map(|p| (p.n as f64, p.seconds_per_time_unit()))
        .collect();
    let per_product: Vec<(f64, f64)> = points
        .iter()
        .map(|p| (p.n as f64, p.wall_seconds / p.products.max(1) as f64))
        .collect();
    if points.len() >= 2 {
        let (a, _) = power_fit(&per_unit);
        let (b, _) = power_fit(&per_product);
        let local: Vec<String> = per_unit
            .windows(2)
            .map(|w| format!("{:.2} from N = {} to {}", power_fit(w).0, w[0].0, w[1].0))
            .collect();
        r.text(&format!(
            "Fitted cost ∝ N^a over these sizes: **a = {a:.2}** per simulated time \
             unit (between neighbouring sizes: {}), a = {b:.2} per mobility \
             product. The product alone would give N² (direct sum) and about \
             N log N (tree, which `auto` takes from 20000 spheres); the steps per \
             time unit also change with N, as bigger clouds fall faster.",
            local.join(", ")
        ));
    }
    r.plot(
        "run_scaling",
        &LinePlot {
            title: "sediment run: cost against N".into(),
            x_label: "spheres N".into(),
            y_label: "wall seconds".into(),
            log_x: true,
            log_y: true,
            series: vec![
                Series::new("per simulated time unit", per_unit),
                Series::new("per mobility product", per_product),
            ],
            legend: SeriesLabelPosition::UpperLeft,
        },
    )
}

/// A setting of the long runs.
fn setting(integrator: &'static str, tolerance: f64) -> Setting {
    Setting {
        integrator,
        tolerance,
    }
}

fn long_runs_section(
    r: &mut Report,
    sets: &Sets,
    machine: &Machine,
    work: &Path,
) -> Result<(), Error> {
    r.section("Long cloud runs: cost per cloud radius fallen");
    r.text(&format!(
        "`sediment run` (a child process each, `--threads {}`) on the clouds of the \
         scaling runs (unit spheres, volume fraction {:.1}%, starting gaps ≥ 0.1, \
         overdamped, contacts k = 1000, far field `auto`), followed from t = 0 for \
         the fall given in initial cloud radii R₀ (measured: the centroid's drop in \
         DIR/diagnostics.csv over R₀ = √(5/3) × the r.m.s. radius at t = 0), with \
         each integrator (`--integrator`; `auto` takes, while no spheres touch, \
         Dormand–Prince 5(4) below step tolerance 1e-3 and Bogacki–Shampine 3(2) from \
         it on, Bogacki–Shampine 3(2) while any do, Rosenbrock–W while stiff contacts \
         last) and step tolerance \
         (`--step-tolerance`, a_ref per step; 1e-6 is the default). `direct products \
         per R₀` is the wall time per R₀ over one exact direct product of the same \
         cloud timed in this run; `100 R₀` extrapolates the rate per R₀, which \
         grows over the first R₀ as contacts form (none at t = 0).",
        machine.threads,
        RUN_FRACTION * 100.0
    ));
    let mut rows = Vec::new();
    for (n, radii, settings) in &sets.long_runs {
        for p in long_runs(*n, *radii, settings, machine.threads, work)? {
            let run = &p.run;
            rows.push(vec![
                n.to_string(),
                run.far_field.clone(),
                p.setting.integrator.to_owned(),
                format!("{:.0e}", run.tolerance),
                format!("{:.2}", run.fallen),
                format!("{} ({})", run.steps, run.rejected),
                format!("{:.0}", p.per_radius(run.steps + run.rejected)),
                format!("{:.0}", p.per_radius(run.products)),
                run.trees_rebuilt.to_string(),
                run.max_contact_pairs.to_string(),
                format!("{:.1e}", run.max_overlap),
                secs(run.wall_seconds),
                secs(p.seconds_per_radius()),
                secs(p.direct_product),
                format!("{:.0}", p.direct_products_per_radius()),
                format!("{:.2}", 100.0 * p.seconds_per_radius() / 3600.0),
            ]);
        }
    }
    r.table(
        &[
            "N",
            "far field",
            "integrator",
            "step tolerance",
            "fallen R₀",
            "steps (rejected)",
            "tries per R₀",
            "products per R₀",
            "trees rebuilt",
            "most touching pairs",
            "largest overlap",
            "wall s",
            "s per R₀",
            "direct product s",
            "direct products per R₀",
            "100 R₀ h",
        ],
        &rows,
    );
    inertial_table(r, sets, machine, work)
}

/// Inertial clouds at St = 0.1 beside the same clouds overdamped.
fn inertial_table(
    r: &mut Report,
    sets: &Sets,
    machine: &Machine,
    work: &Path,
) -> Result<(), Error> {
    r.text(&format!(
        "Inertial clouds: the same clouds at Stokes number {INERTIAL_STOKES} \
         (Re = 9 St / 1.7), run overdamped and then inertial (`[physics] inertia`, \
         the default integrators: implicit drag with extrapolation when inertial, its \
         GMRES solves stopped where their residual cannot move the positions by a \
         tenth of the step tolerance, docs/MODEL.md §6) over the same span in time \
         (that of the magma cloud's fall of the R₀ given), at one step tolerance. The \
         inertial spheres start from rest. `× overdamped` is the wall-time ratio."
    ));
    let mut rows = Vec::new();
    for &(n, radii, tolerance) in &sets.inertial_runs {
        let [overdamped, inertial] =
            inertial_against_overdamped(n, radii, tolerance, machine.threads, work)?;
        for (model, run) in [("overdamped", &overdamped), ("inertial", &inertial)] {
            rows.push(vec![
                n.to_string(),
                model.to_owned(),
                run.far_field.clone(),
                run.integrator.clone(),
                format!("{:.0e}", run.tolerance),
                format!("{:.3}", run.span),
                format!("{:.2}", run.fallen),
                format!("{} ({})", run.steps, run.rejected),
                run.products.to_string(),
                run.gmres_iterations.to_string(),
                secs(run.wall_seconds),
                format!("{:.2}", run.wall_seconds / overdamped.wall_seconds),
            ]);
        }
    }
    r.table(
        &[
            "N",
            "model",
            "far field",
            "integrator",
            "step tolerance",
            "time units",
            "fallen R₀",
            "steps (rejected)",
            "products",
            "GMRES iterations",
            "wall s",
            "× overdamped",
        ],
        &rows,
    );
    Ok(())
}

fn floor_section(r: &mut Report, sets: &Sets) {
    r.section("The floor: the direct sum and the tree with its image terms");
    r.text(
        "One direct-sum product of the bench cloud (unit spheres, volume fraction 5%) \
         above a no-slip floor (docs/MODEL.md §11: every source's image on every \
         target, vectorised as the free-space sum is) against the same product in \
         unbounded fluid, timed alternately, medians of 7. Both are exact (the floor's \
         blocks are checked against surface quadrature of Blake's tensor and the \
         direct sum against the dense matrix to 1e-12), so the ratio is at equal error.",
    );
    let mut rows = Vec::new();
    for &n in &sets.floor_sizes {
        for blocks in [Blocks::Translation, Blocks::TranslationRotation] {
            let row = super::floor::floor_products(n, blocks);
            rows.push(vec![
                row.n.to_string(),
                blocks_name(row.blocks).into(),
                secs(row.free_seconds),
                secs(row.floor_seconds),
                format!("{:.2}", row.floor_seconds / row.free_seconds),
            ]);
        }
    }
    r.table(
        &[
            "spheres",
            "unknowns",
            "unbounded s",
            "above the floor s",
            "ratio",
        ],
        &rows,
    );
    r.text(
        "The tree above the floor (docs/MODEL.md §11: every sphere's image a source of \
         its own, in the tree's cells mirrored): the same cloud with its \
         lowest sphere one radius above the floor, weights for loads (with rotation, \
         torques of a tenth of a weight's size too). The accuracy \
         control chooses θ and the order for the asked accuracy above the floor (its \
         time, `choose`, includes the builds and the sampled exact sums); one product of \
         that tree, of the tree it chooses for the same cloud in unbounded fluid and of \
         the exact sum above the floor, timed alternately, medians of 3; the tree's \
         error is against the exact sum over every sphere.",
    );
    let mut rows = Vec::new();
    for &(n, accuracy, blocks) in &sets.floor_tree {
        let row = super::floor::floor_tree(n, accuracy, blocks);
        rows.push(vec![
            row.n.to_string(),
            blocks_name(row.blocks).into(),
            format!("{:.0e}", row.accuracy),
            format!("{:.2} / {}", row.theta, row.order),
            format!("{:.1e}", row.error),
            secs(row.choose_seconds),
            secs(row.tree_seconds),
            secs(row.free_tree_seconds),
            secs(row.exact_seconds),
            format!("{:.2}", row.tree_seconds / row.exact_seconds),
        ]);
    }
    r.table(
        &[
            "spheres",
            "unknowns",
            "asked",
            "θ / order",
            "error",
            "choose s",
            "tree above floor s",
            "tree unbounded s",
            "exact above floor s",
            "tree / exact",
        ],
        &rows,
    );
}

fn ranks_section(r: &mut Report, sets: &Sets, work: &Path) -> Result<(), Error> {
    r.section("Ranks: the same commands under mpirun");
    let (n, n_resistance, n_run) = sets.ranks_sizes;
    let Some(rows) = super::ranks::ranks_rows(work, n, n_resistance, n_run)? else {
        r.text(
            "Not measured: this binary was built without `--features mpi`, or `mpirun` \
             is not on the PATH.",
        );
        return Ok(());
    };
    r.text(
        "The same `sediment solve` or `sediment run` on one process with 2 threads and \
         under `mpirun` with one thread per rank (docs/MODEL.md §12; 3 and 4 ranks \
         oversubscribe the 2 cores), the fastest of 2 alternating repeats. Clouds of \
         unit spheres at volume fraction 10%; the resistance problem moves every \
         sphere down at unit speed. `wall` is the whole command, MPI's start-up \
         included; `set-up` and `solve` are the summary's (for the run, `solve` is \
         its wall time); `gather` is rank 0's time in the gathers, waiting for the \
         slowest rank included; `vs 1 process` is the relative 2-norm difference of \
         the answer (velocities, forces, trajectory) from the one process's (0: \
         bitwise equal), so every row is at equal error; `ratio` is the wall time and \
         `compute ratio` the set-up and solve against the first row's.",
    );
    let mut table = Vec::new();
    let (mut first_wall, mut first_compute) = (f64::NAN, f64::NAN);
    let zero_or = |v: f64, text: String| if v == 0.0 { "0".into() } else { text };
    for row in &rows {
        let compute = row.setup_seconds + row.solve_seconds;
        if row.layout.ranks == 0 {
            (first_wall, first_compute) = (row.wall_seconds, compute);
        }
        table.push(vec![
            row.case.clone(),
            row.layout.name(),
            secs(row.wall_seconds),
            secs(row.setup_seconds),
            secs(row.solve_seconds),
            zero_or(row.communication_seconds, secs(row.communication_seconds)),
            zero_or(row.difference, format!("{:.0e}", row.difference)),
            format!("{:.2}", row.wall_seconds / first_wall),
            format!("{:.2}", compute / first_compute),
        ]);
    }
    r.table(
        &[
            "case",
            "processes",
            "wall s",
            "set-up s",
            "solve s",
            "gather s",
            "vs 1 process",
            "ratio",
            "compute ratio",
        ],
        &table,
    );
    r.text(
        "What every rank repeats: a tree solve (set-up and one product) on one thread \
         of this process, settling loads, translation. The set-up (the tree's build \
         and its accuracy control) and the product's multipoles (P2M, M2M) are \
         replicated; the local expansions (M2L, L2L) are computed by each rank for the \
         cells above its own leaves, counted here as shared; the leaves' sums (L2P, \
         near field) are shared. `replicated` is the first two's share of the solve, \
         `of a product` the multipoles' share of one product alone (what counts where \
         one set-up serves many products: GMRES, a run), and the bounds are Amdahl's \
         on the speed-up of a solve on 2 and 8 ranks over one.",
    );
    let mut table = Vec::new();
    let mut worst_replicated: Option<(usize, f64, super::ranks::Replicated)> = None;
    for &n in &sets.ranks_replicated {
        for accuracy in [1e-3, 1e-6] {
            let m = super::ranks::replicated(n, accuracy)?;
            let fraction = m.fraction();
            table.push(vec![
                n.to_string(),
                format!("{accuracy:.0e}"),
                secs(m.setup_seconds),
                secs(m.stages.multipoles),
                secs(m.stages.locals),
                secs(m.stages.leaves),
                format!("{:.0}%", 100.0 * m.fraction()),
                format!("{:.0}%", 100.0 * m.product_fraction()),
                format!("{:.2}", m.bound(2)),
                format!("{:.2}", m.bound(8)),
            ]);
            if worst_replicated
                .as_ref()
                .is_none_or(|w| fraction > w.2.fraction())
            {
                worst_replicated = Some((n, accuracy, m));
            }
        }
    }
    r.table(
        &[
            "spheres",
            "asked",
            "set-up s",
            "multipoles s",
            "locals s",
            "leaves s",
            "replicated",
            "of a product",
            "bound, 2 ranks",
            "bound, 8 ranks",
        ],
        &table,
    );
    if let Some(worst) = worst_replicated {
        let _ = write!(
            r.md,
            "So the replicated work, not the gathers (the `gather` column above: \
             6N numbers per product, 0.5 MB at 10⁴ spheres), is what stops the \
             ranks' speed-up: at {} spheres asked {:.0e}, {:.0}% of a tree solve is \
             repeated by every rank, and no number of ranks makes it more than {:.1}× \
             faster than one (8 ranks: {:.2}×). A distributed tree — each rank owning a \
             spatial domain of the Morton order, building only its part of the tree and \
             its multipoles, and receiving from the others the multipoles of the cells \
             its own cells convert (the locally essential tree, as kifmm and PVFMM \
             exchange it) — would share the set-up and the multipoles as the leaves are \
             shared today, leaving the exchange of those multipoles (a surface's worth \
             of cells per rank) as the communication; it would also divide the memory, \
             where today every rank holds every sphere (56 bytes each: 56 MB at 10⁶) \
             and the whole tree. Replicated GMRES (O(N·m) vector work per iteration, \
             m the Krylov dimension) is the next limit after those.\n\n",
            worst.0,
            worst.1,
            100.0 * worst.2.fraction(),
            1.0 / worst.2.fraction(),
            worst.2.bound(8),
        );
    }
    Ok(())
}

fn hard_section(r: &mut Report, sets: &Sets) {
    r.section("Hard cases");
    r.text(
        "The configurations of src/benchmark/hard_cases.rs (asserted by \
         tests/hard_cases.rs): resistance problems with rotation (6N), GMRES at \
         1e-10 with the default preconditioner, LU by faer; `vs LU` is the \
         relative difference of the forces.",
    );
    let table: Vec<Vec<String>> = resistance_rows()
        .iter()
        .map(|c| {
            vec![
                c.name.clone(),
                c.particles.to_string(),
                c.iterations.to_string(),
                sci(c.residual),
                secs(c.gmres_seconds),
                secs(c.lu_seconds),
                sci(c.gmres_vs_lu),
            ]
        })
        .collect();
    r.table(
        &[
            "case",
            "spheres",
            "GMRES iterations",
            "residual",
            "GMRES s",
            "LU s",
            "vs LU",
        ],
        &table,
    );
    let c = cluster_row(sets.cluster_sparse);
    r.text("A tight cluster (1000 spheres at volume fraction 20%) inside a sparse cloud, the tree at accuracy 1e-3:");
    r.table(
        &[
            "spheres",
            "θ",
            "accuracy control s",
            "product s",
            "sampled error",
        ],
        &[vec![
            c.particles.to_string(),
            format!("{:.3}", c.theta),
            secs(c.build_and_check_seconds),
            secs(c.product_seconds),
            sci(c.sampled_error),
        ]],
    );
    r.text("A vertical pair from rest, inertial model, implicit-drag scheme, for 30 Stokes times (at least 1):");
    let table: Vec<Vec<String>> = stokes_rows(&sets.stokes)
        .iter()
        .map(|s| {
            vec![
                format!("{:e}", s.stokes),
                format!("{}", s.t_end),
                s.steps.to_string(),
                s.rejected.to_string(),
                s.products.to_string(),
                s.gmres_iterations.to_string(),
                secs(s.seconds),
            ]
        })
        .collect();
    r.table(
        &[
            "Stokes number",
            "t_end",
            "steps",
            "rejected",
            "products",
            "GMRES iterations",
            "seconds",
        ],
        &table,
    );
}

fn python_section(
    r: &mut Report,
    sets: &Sets,
    machine: &Machine,
    work: &Path,
    enabled: bool,
    tree: &[TreeScale],
    at_accuracy: &[AccuracyPoint],
) -> Result<(), Error> {
    r.section("Against what a user would pick instead");
    if !enabled {
        r.text("Skipped (`--no-python`).");
        return Ok(());
    }
    let fmm_sizes: Vec<usize> = sets
        .python_fmm
        .iter()
        .copied()
        .filter(|n| tree.iter().any(|t| t.n == *n))
        .collect();
    match python::compare(
        &sets.python_lu,
        &sets.python_direct,
        &fmm_sizes,
        machine.threads,
        work,
    ) {
        Err(reason) => r.text(&format!("Skipped: {reason}.")),
        Ok(c) => {
            r.text(&format!(
                "In the same run, {} with OpenBLAS limited to {} threads: LAPACK's LU \
                 (`scipy.linalg.lu_factor`) against faer's on a diagonally dominant \
                 pseudo-random n × n matrix (factorisation alone), and a vectorised \
                 numpy RPY direct sum (blocks of 256 targets, src/benchmark/compare.py) \
                 against ours on the same cloud (`difference` checks that both \
                 computed the same velocities).",
                c.versions, machine.threads
            ));
            let table: Vec<Vec<String>> =
                c.lu.iter()
                    .map(|l| {
                        vec![
                            l.n.to_string(),
                            secs(l.faer_seconds),
                            secs(l.scipy_seconds),
                            format!("{:.2}", l.scipy_seconds / l.faer_seconds),
                        ]
                    })
                    .collect();
            r.table(&["n", "faer LU s", "scipy LU s", "scipy ÷ faer"], &table);
            let table: Vec<Vec<String>> = c
                .direct
                .iter()
                .map(|d| {
                    vec![
                        d.n.to_string(),
                        secs(d.ours_seconds),
                        secs(d.numpy_seconds),
                        format!("{:.1}", d.numpy_seconds / d.ours_seconds),
                        sci(d.difference),
                    ]
                })
                .collect();
            r.table(
                &[
                    "N",
                    "sediment direct product s",
                    "numpy direct sum s",
                    "numpy ÷ sediment",
                    "difference",
                ],
                &table,
            );
            match &c.fmm {
                None => r.text("FMM3D: skipped (`pip install fmm3dpy` enables it)."),
                Some(points) => fmm_table(r, points, at_accuracy, sets, &c.fmm_build)?,
            }
        }
    }
    Ok(())
}

/// FMM3D at every eps beside the tree at every asked accuracy, as a table
/// and as error against time.
fn fmm_table(
    r: &mut Report,
    points: &[python::FmmPoint],
    at_accuracy: &[AccuracyPoint],
    sets: &Sets,
    build: &str,
) -> Result<(), Error> {
    r.text(&format!(
        "FMM3D's Stokes FMM (`fmm3dpy.stfmm3d`, {build}) on the same clouds and \
         settling loads as the tree, at eps 1e-1 … 1e-6. FMM3D evaluates bare \
         Stokeslets (no RPY size terms, overlaps or rotation); its error is \
         measured on 200 targets against a direct Stokeslet sum. Compare at equal \
         achieved error: the tree's rows are those of the tables above (build, \
         accuracy control and product for the asked accuracies)."
    ));
    let table: Vec<Vec<String>> = points
        .iter()
        .map(|f| vec![f.n.to_string(), sci(f.eps), secs(f.seconds), sci(f.error)])
        .collect();
    r.table(&["N", "FMM3D eps", "FMM3D s", "FMM3D error"], &table);
    let n = sets.accuracy_n;
    let ours = |error: fn(&AccuracyPoint) -> f64| -> Vec<(f64, f64)> {
        at_accuracy
            .iter()
            .map(|p| (p.control_seconds + p.product_seconds, error(p)))
            .collect()
    };
    let mut series = vec![
        Series::new("sediment tree, settling loads", ours(|p| p.error_settling)),
        Series::new("sediment tree, random loads", ours(|p| p.error_random)),
        Series::new(
            "FMM3D stfmm3d",
            points
                .iter()
                .filter(|f| f.n == n)
                .map(|f| (f.seconds, f.error))
                .collect(),
        ),
    ];
    series.retain(|s| !s.points.is_empty());
    r.plot(
        &format!("fmm3d_{n}"),
        &LinePlot {
            title: format!("N = {n}: error against time, sediment's tree and FMM3D"),
            x_label: "seconds (tree: build + control + product; FMM3D: one call)".into(),
            y_label: "relative error of the velocities".into(),
            log_x: true,
            log_y: true,
            series,
            legend: SeriesLabelPosition::UpperRight,
        },
    )
}
