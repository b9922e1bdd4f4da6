//! Strong scaling over the ranks of `mpirun` (docs/MODEL.md §12): the same
//! `sediment solve` and `sediment run` on one process with 2 threads and on
//! 1 to 4 ranks with one thread each (3 and 4 oversubscribed on 2 cores),
//! this binary started as a child process, each layout's answer checked
//! against the one process's.

use super::cloud;
use sediment::error::Error;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// Each layout is timed this many times, alternating; the fastest counts.
const REPEATS: usize = 2;

/// How the processes are laid out: `ranks == 0` is one process without
/// `mpirun`.
#[derive(Clone, Copy, Debug)]
pub struct Layout {
    pub ranks: usize,
    pub threads: usize,
}

/// The layouts compared: one process with 2 threads, then 1 to 4 ranks of
/// one thread.
pub const LAYOUTS: [Layout; 5] = [
    Layout {
        ranks: 0,
        threads: 2,
    },
    Layout {
        ranks: 1,
        threads: 1,
    },
    Layout {
        ranks: 2,
        threads: 1,
    },
    Layout {
        ranks: 3,
        threads: 1,
    },
    Layout {
        ranks: 4,
        threads: 1,
    },
];

impl Layout {
    pub fn name(self) -> String {
        match self.ranks {
            0 => format!("1 process × {} threads", self.threads),
            k => format!("mpirun -np {k} × {} thread", self.threads),
        }
    }
}

/// One case on one layout: the fastest of [`REPEATS`].
pub struct RanksRow {
    pub case: String,
    pub layout: Layout,
    /// The whole command, MPI's start-up included.
    pub wall_seconds: f64,
    /// The summary's operator set-up and solve (for a run: its wall time
    /// as `solve_seconds`, no set-up).
    pub setup_seconds: f64,
    pub solve_seconds: f64,
    /// Rank 0's seconds in the gathers.
    pub communication_seconds: f64,
    /// Relative 2-norm difference of the answer from the one process's.
    pub difference: f64,
}

/// A case: the `sediment` arguments (the output file is added), and
/// whether it is a run (a directory) or a solve (a CSV).
struct Case {
    name: String,
    args: Vec<String>,
    run: bool,
}

/// The cases: solves of `n` spheres at volume fraction 10% by the direct
/// sum and the tree (asked 1e-3), a resistance solve of `n_resistance`
/// (GMRES on exact sums), and a run of `n_run` spheres.
fn cases(work: &Path, n: usize, n_resistance: usize, n_run: usize) -> Result<Vec<Case>, Error> {
    let scene = |n: usize, moving: bool| -> Result<PathBuf, Error> {
        let s = cloud(n, 0.1, 3);
        let path = work.join(format!("ranks_{n}_{moving}.csv"));
        let mut csv = String::from("x,y,z,vx,vy,vz\n");
        for k in 0..s.len() {
            let p = &s.particles;
            let vz = if moving { -1.0 } else { 0.0 };
            csv += &format!("{},{},{},0,0,{vz}\n", p.x[k], p.y[k], p.z[k]);
        }
        std::fs::write(&path, csv).map_err(Error::io(&path))?;
        let toml = work.join(format!("ranks_{n}_{moving}.toml"));
        let text = format!(
            "[fluid]\ndensity_ratio = 1.2\n\n[run]\nt_end = 0.2\noutput_interval = 0.1\n\n\
             [[from_file]]\npath = \"{}\"\n",
            path.file_name().unwrap_or_default().to_string_lossy()
        );
        std::fs::write(&toml, text).map_err(Error::io(&toml))?;
        Ok(toml)
    };
    let (solve, resistance, run) = (
        scene(n, false)?,
        scene(n_resistance, true)?,
        scene(n_run, false)?,
    );
    // `sediment COMMAND SCENE FLAGS…`, a run when COMMAND is `run`.
    let case = |name: String, command: &str, scene: &Path, flags: &[&str]| Case {
        name,
        args: [command.to_string(), scene.display().to_string()]
            .into_iter()
            .chain(flags.iter().map(|f| f.to_string()))
            .collect(),
        run: command == "run",
    };
    let exact = ["--far-field", "exact"];
    Ok(vec![
        case(
            format!("solve, {n} spheres, exact sums"),
            "solve",
            &solve,
            &exact,
        ),
        case(
            format!("solve, {n} spheres, tree at 1e-3"),
            "solve",
            &solve,
            &["--far-field", "tree", "--accuracy", "1e-3"],
        ),
        case(
            format!("resistance, {n_resistance} spheres, GMRES on exact sums"),
            "solve",
            &resistance,
            &["--problem", "resistance", "--far-field", "exact"],
        ),
        case(
            format!("run to t = 0.2, {n_run} spheres, exact sums"),
            "run",
            &run,
            &exact,
        ),
    ])
}

/// Every case on every layout of [`LAYOUTS`]; `None` where `mpirun` is
/// missing or this binary was built without the `mpi` feature.
pub fn ranks_rows(
    work: &Path,
    n: usize,
    n_resistance: usize,
    n_run: usize,
) -> Result<Option<Vec<RanksRow>>, Error> {
    let launcher = Command::new("mpirun").arg("--version").output();
    if !cfg!(feature = "mpi") || !launcher.is_ok_and(|o| o.status.success()) {
        return Ok(None);
    }
    let exe = std::env::current_exe().map_err(Error::io(Path::new("<this program>")))?;
    let mut rows = Vec::new();
    for case in cases(work, n, n_resistance, n_run)? {
        let mut best: Vec<Option<RanksRow>> = LAYOUTS.iter().map(|_| None).collect();
        let mut reference: Option<Vec<f64>> = None;
        for _ in 0..REPEATS {
            for (slot, &layout) in best.iter_mut().zip(&LAYOUTS) {
                let row = measure(&exe, work, &case, layout, &mut reference)?;
                if slot
                    .as_ref()
                    .is_none_or(|b| row.wall_seconds < b.wall_seconds)
                {
                    *slot = Some(row);
                }
            }
        }
        rows.extend(best.into_iter().flatten());
    }
    Ok(Some(rows))
}

/// One command of `case` on `layout`; the first answer becomes `reference`.
fn measure(
    exe: &Path,
    work: &Path,
    case: &Case,
    layout: Layout,
    reference: &mut Option<Vec<f64>>,
) -> Result<RanksRow, Error> {
    let out = work.join(format!("ranks_out_{}", layout.ranks));
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_file(&out);
    let summary = work.join("ranks_summary.json");
    let mut command = match layout.ranks {
        0 => Command::new(exe),
        k => {
            let mut c = Command::new("mpirun");
            c.args(["-np", &k.to_string(), "--oversubscribe"])
                .arg(exe)
                .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
                .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1");
            c
        }
    };
    command
        .args(&case.args)
        .args(["--threads", &layout.threads.to_string()]);
    if case.run {
        command.arg("--out").arg(&out).arg("--force");
    } else {
        command
            .arg("--output")
            .arg(&out)
            .arg("--summary")
            .arg(&summary);
    }
    let clock = Instant::now();
    let status = command.output().map_err(Error::io(Path::new("mpirun")))?;
    let wall_seconds = clock.elapsed().as_secs_f64();
    if !status.status.success() {
        return Err(Error::Ranks {
            why: format!(
                "{} on {} failed: {}",
                case.name,
                layout.name(),
                String::from_utf8_lossy(&status.stderr)
            ),
        });
    }
    let (table, summary) = match case.run {
        true => (out.join("trajectory.csv"), out.join("summary.json")),
        false => (out.clone(), summary),
    };
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&summary).map_err(Error::io(&summary))?)
            .unwrap_or_default();
    let answer = numbers(&table)?;
    let difference = match reference {
        Some(one) => super::relative_error(&answer, one),
        None => {
            *reference = Some(answer);
            0.0
        }
    };
    let seconds = |key: &str| json[key].as_f64().unwrap_or(0.0);
    Ok(RanksRow {
        case: case.name.clone(),
        layout,
        wall_seconds,
        setup_seconds: seconds("setup_seconds"),
        solve_seconds: if case.run {
            seconds("wall_seconds")
        } else {
            seconds("solve_seconds")
        },
        communication_seconds: json["ranks"]["communication_seconds"]
            .as_f64()
            .unwrap_or(0.0),
        difference,
    })
}

/// Every number of a CSV file after its header.
fn numbers(path: &Path) -> Result<Vec<f64>, Error> {
    let text = std::fs::read_to_string(path).map_err(Error::io(path))?;
    Ok(text
        .lines()
        .skip(1)
        .flat_map(|line| line.split(','))
        .filter_map(|v| v.parse().ok())
        .collect())
}

/// What of a tree solve every rank repeats, measured on one thread in this
/// process: the set-up (build and accuracy control) and a product's
/// multipoles are replicated, its local expansions in part (the cells
/// above each rank's leaves), its leaves' sums are shared.
pub struct Replicated {
    pub setup_seconds: f64,
    pub stages: sediment::operator::StageSeconds,
}

impl Replicated {
    /// The share of one solve (set-up and one product) that every rank
    /// repeats, counting the local expansions as shared.
    pub fn fraction(&self) -> f64 {
        let s = &self.stages;
        let replicated = self.setup_seconds + s.multipoles;
        replicated / (replicated + s.locals + s.leaves)
    }

    /// The share of one product alone that every rank repeats (its
    /// multipoles): what counts where one set-up serves many products (a
    /// run, GMRES).
    pub fn product_fraction(&self) -> f64 {
        let s = &self.stages;
        s.multipoles / (s.multipoles + s.locals + s.leaves)
    }

    /// Amdahl's bound on the speed-up of `ranks` ranks over one.
    pub fn bound(&self, ranks: usize) -> f64 {
        let f = self.fraction();
        1.0 / (f + (1.0 - f) / ranks as f64)
    }
}

/// [`Replicated`] for the bench cloud of `n` at volume fraction 10%,
/// settling loads, the tree at `accuracy`, one thread.
pub fn replicated(n: usize, accuracy: f64) -> Result<Replicated, Error> {
    use sediment::operator::Blocks;
    use sediment::operator::far_field::tree_for_accuracy;
    let p = cloud(n, 0.1, 3).particles;
    let blocks = Blocks::Translation;
    let mut settling = vec![0.0; 3 * n];
    for k in 0..n {
        settling[3 * k + 2] = -1.0;
    }
    let (measured, _) = sediment::threads::with_threads("threads", Some(1), || {
        let clock = Instant::now();
        let (tree, _) = tree_for_accuracy(&p, blocks, accuracy, &[&settling], String::new());
        let setup_seconds = clock.elapsed().as_secs_f64();
        Replicated {
            setup_seconds,
            stages: tree.stage_seconds(&settling),
        }
    })?;
    Ok(measured)
}
