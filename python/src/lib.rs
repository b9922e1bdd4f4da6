//! `sediment._sediment`: the native half of the Python package
//! (docs/SCENES.md, "Python"). numpy arrays in and out, shaped `(N, 3)`;
//! every computation runs with the GIL released, in a pool of the asked
//! number of threads; bad input raises `ValueError` naming the argument,
//! a malformed scene `SceneError` naming file, line and key.

use numpy::ndarray::{Array1, Array2};
use numpy::{AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayLike1, PyArrayLike2};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use sediment::domain::Domain;
use sediment::error::Error;
use sediment::operator::{Blocks, DenseMobility};
use sediment::problem::{SolveStats, apply_mobility, solve_resistance};
use sediment::runner::{self, RunRequest, Silent};
use sediment::scene::Scene;
use sediment::settings::{FarField, Method, SolverSettings};
use sediment::solver::lu;
use sediment::{Particles, threads};
use std::path::PathBuf;

pyo3::create_exception!(
    _sediment,
    SceneError,
    PyValueError,
    "A malformed scene file: the message names the file, the line and the key."
);

/// A library error as the Python exception a user expects: a scene error
/// as `SceneError`, an argument out of range as `ValueError`, anything
/// else (GMRES short of its tolerance, with the residual it reached; I/O)
/// as `RuntimeError`.
fn to_py(e: Error) -> PyErr {
    match e {
        Error::Scene(e) => SceneError::new_err(e.to_string()),
        e @ (Error::InvalidArgument { .. } | Error::TreeWithLu) => {
            PyValueError::new_err(e.to_string())
        }
        e => PyRuntimeError::new_err(e.to_string()),
    }
}

fn value_error(name: &str, expected: &str) -> PyErr {
    PyValueError::new_err(format!("{name}: expected {expected}"))
}

/// `(N, 3)` floats from any array-like, finite, as a flat `3N` vector.
fn triples(name: &str, value: &Bound<'_, PyAny>, n: Option<usize>) -> PyResult<Vec<f64>> {
    let shape = match n {
        Some(n) => format!("an ({n}, 3) array of finite numbers"),
        None => "an (N, 3) array of finite numbers".to_owned(),
    };
    let array: PyArrayLike2<'_, f64, AllowTypeChange> =
        value.extract().map_err(|_| value_error(name, &shape))?;
    let view = array.as_array();
    let rows = view.nrows();
    if view.ncols() != 3 || n.is_some_and(|n| n != rows) {
        return Err(value_error(
            name,
            &format!("{shape}, found shape {:?}", view.shape()),
        ));
    }
    let flat: Vec<f64> = view.iter().copied().collect();
    if let Some(k) = flat.iter().position(|x| !x.is_finite()) {
        return Err(value_error(
            name,
            &format!("{shape}, found {} in row {}", flat[k], k / 3),
        ));
    }
    Ok(flat)
}

/// The radii: one number for every sphere, or an `(N,)` array; each > 0.
fn radii(value: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<f64>> {
    let expected = format!("a number > 0 or an ({n},) array of numbers > 0");
    let radii = match value.extract::<f64>() {
        Ok(a) => vec![a; n],
        Err(_) => {
            let array: PyArrayLike1<'_, f64, AllowTypeChange> = value
                .extract()
                .map_err(|_| value_error("radii", &expected))?;
            let v = array.as_array().to_vec();
            if v.len() != n {
                return Err(value_error(
                    "radii",
                    &format!("{expected}, found {} radii", v.len()),
                ));
            }
            v
        }
    };
    if let Some(a) = radii.iter().find(|a| !(a.is_finite() && **a > 0.0)) {
        return Err(value_error("radii", &format!("{expected}, found {a}")));
    }
    Ok(radii)
}

fn far_field(name: &str) -> PyResult<FarField> {
    match name {
        "exact" => Ok(FarField::Exact),
        "tree" => Ok(FarField::Tree),
        "auto" => Ok(FarField::Auto),
        other => Err(value_error(
            "far_field",
            &format!("\"exact\", \"tree\" or \"auto\", found {other:?}"),
        )),
    }
}

fn method(name: &str) -> PyResult<Method> {
    match name {
        "gmres" => Ok(Method::Gmres),
        "lu" => Ok(Method::Lu),
        other => Err(value_error(
            "method",
            &format!("\"gmres\" or \"lu\", found {other:?}"),
        )),
    }
}

/// `floor`: none (unbounded fluid), or a finite height below every sphere
/// (centres `x`, radii `a`).
fn domain(floor: Option<f64>, x: &[f64], a: &[f64]) -> PyResult<Domain> {
    let Some(z) = floor else {
        return Ok(Domain::Unbounded);
    };
    if !z.is_finite() {
        return Err(value_error("floor", &format!("a finite height, found {z}")));
    }
    match (0..a.len()).find(|&k| x[3 * k + 2] - z < a[k]) {
        Some(k) => Err(value_error(
            "positions",
            &format!(
                "every sphere above floor={z}: sphere {k} (z = {}, radius {}) reaches below it",
                x[3 * k + 2],
                a[k]
            ),
        )),
        None => Ok(Domain::Floor { z }),
    }
}

fn unit_interval(name: &str, v: f64) -> PyResult<f64> {
    runner::in_unit_interval(name, v).map_err(to_py)
}

/// `(N, 3)` numpy array from a flat `3N` slice.
fn to_array<'py>(py: Python<'py>, flat: &[f64]) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_vec((flat.len() / 3, 3), flat.to_vec())
        .expect("a 3N vector has N rows of 3")
        .into_pyarray(py)
}

/// The grand mobility of `N` spheres at fixed positions:
/// `U = M F` (`apply`), `M F = U` (`solve`), the matrix itself (`dense`).
#[pyclass(module = "sediment")]
struct Mobility {
    particles: Particles,
    blocks: Blocks,
    settings: SolverSettings,
    threads: Option<usize>,
    /// What the last call did.
    info: Py<PyDict>,
}

impl Mobility {
    /// The generalised vector `[A; B]` of the `(N, 3)` arrays `a` and `b`
    /// (`b` required with rotation and refused without).
    fn generalised(
        &self,
        names: [&str; 2],
        a: &Bound<'_, PyAny>,
        b: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Vec<f64>> {
        let n = self.particles.len();
        let mut v = triples(names[0], a, Some(n))?;
        match (self.blocks.rotation(), b) {
            (true, Some(b)) => v.extend(triples(names[1], b, Some(n))?),
            (true, None) => {
                return Err(value_error(
                    names[1],
                    &format!("an ({n}, 3) array: this mobility has rotation=True"),
                ));
            }
            (false, Some(_)) => {
                return Err(value_error(
                    names[1],
                    "nothing: this mobility has rotation=False (make it with rotation=True)",
                ));
            }
            (false, None) => {}
        }
        Ok(v)
    }

    /// `(N, 3)` or the pair `((N, 3), (N, 3))` with rotation.
    fn split<'py>(&self, py: Python<'py>, v: &[f64]) -> PyResult<Bound<'py, PyAny>> {
        let n = self.particles.len();
        if self.blocks.rotation() {
            let pair = (to_array(py, &v[..3 * n]), to_array(py, &v[3 * n..]));
            Ok(PyTuple::new(py, [pair.0.into_any(), pair.1.into_any()])?.into_any())
        } else {
            Ok(to_array(py, v).into_any())
        }
    }

    /// Runs `f` without the GIL in the instance's thread pool.
    fn compute<T: Send>(
        &self,
        py: Python<'_>,
        f: impl FnOnce() -> Result<T, Error> + Send,
    ) -> PyResult<T> {
        let threads = self.threads;
        py.detach(|| threads::with_threads("threads", threads, f))
            .map_err(to_py)?
            .0
            .map_err(to_py)
    }

    fn record(&mut self, py: Python<'_>, stats: &SolveStats) -> PyResult<()> {
        let info = PyDict::new(py);
        info.set_item("iterations", stats.iterations)?;
        info.set_item("residual", stats.residual)?;
        info.set_item("setup_seconds", stats.setup_seconds)?;
        info.set_item("solve_seconds", stats.solve_seconds)?;
        info.set_item("seconds", stats.setup_seconds + stats.solve_seconds)?;
        info.set_item("preconditioner", &stats.preconditioner)?;
        if let Some(far) = &stats.far_field {
            let used = match far.used {
                FarField::Tree => "tree",
                _ => "exact",
            };
            info.set_item("far_field", used)?;
            info.set_item("far_field_reason", &far.reason)?;
            info.set_item("theta", far.theta)?;
            info.set_item("order", far.order)?;
            info.set_item("estimated_error", far.estimated_error)?;
        }
        if let Some(f) = &stats.force_accuracy {
            let accuracy = PyDict::new(py);
            accuracy.set_item("asked", f.asked)?;
            accuracy.set_item("condition_estimate", f.condition_estimate)?;
            accuracy.set_item("amplification", f.amplification)?;
            accuracy.set_item("operator_amplification", f.operator_amplification)?;
            accuracy.set_item("tolerance", f.tolerance)?;
            accuracy.set_item("operator_accuracy", f.operator_accuracy)?;
            accuracy.set_item("error_estimate", f.error_estimate)?;
            accuracy.set_item("stages", f.stages)?;
            info.set_item("force_accuracy", accuracy)?;
        }
        self.info = info.unbind();
        Ok(())
    }
}

#[pymethods]
impl Mobility {
    #[new]
    #[pyo3(signature = (positions, radii=None, rotation=false, far_field="auto", accuracy=1e-3, floor=None, threads=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        positions: &Bound<'_, PyAny>,
        radii: Option<&Bound<'_, PyAny>>,
        rotation: bool,
        far_field: &str,
        accuracy: f64,
        floor: Option<f64>,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        let x = triples("positions", positions, None)?;
        let n = x.len() / 3;
        if n == 0 {
            return Err(value_error("positions", "at least one sphere"));
        }
        let a = match radii {
            Some(r) => self::radii(r, n)?,
            None => vec![1.0; n],
        };
        let domain = self::domain(floor, &x, &a)?;
        if let Some(t) = threads.filter(|t| !(1..=threads::MAX_THREADS).contains(t)) {
            return Err(value_error(
                "threads",
                &format!(
                    "a whole number from 1 to {}, found {t}",
                    threads::MAX_THREADS
                ),
            ));
        }
        let settings = SolverSettings {
            far_field: self::far_field(far_field)?,
            accuracy: unit_interval("accuracy", accuracy)?,
            ..SolverSettings::default()
        };
        Ok(Self {
            particles: Particles::from_spheres(
                (0..n).map(|k| ([x[3 * k], x[3 * k + 1], x[3 * k + 2]], a[k])),
            )
            .in_domain(domain),
            blocks: Blocks::from_rotation(rotation),
            settings,
            threads,
            info: PyDict::new(py).unbind(),
        })
    }

    /// `U = M F`: the velocities (and, with rotation, angular velocities)
    /// of the spheres under forces `F` (and torques `T`) on the fluid.
    #[pyo3(signature = (F, T=None))]
    #[allow(non_snake_case)]
    fn apply<'py>(
        &mut self,
        py: Python<'py>,
        F: &Bound<'py, PyAny>,
        T: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let loads = self.generalised(["F", "T"], F, T)?;
        let (p, blocks, settings) = (&self.particles, self.blocks, &self.settings);
        let (velocities, stats) =
            self.compute(py, || apply_mobility(p, blocks, settings, &loads))?;
        self.record(py, &stats)?;
        self.split(py, &velocities)
    }

    /// `M F = U`: the forces (and torques) on the fluid that give the
    /// spheres velocities `U` (and angular velocities `W`), by GMRES (the
    /// matrix-free operator) or dense LU. On exact sums GMRES stops at
    /// `tolerance`; on the tree the forces meet the `accuracy` the
    /// operator was made with, and the solve chooses its own tolerance
    /// (`info["force_accuracy"]` says which, and its error estimate).
    #[pyo3(signature = (U, W=None, method="gmres", tolerance=1e-10, max_iterations=1000))]
    #[allow(non_snake_case)]
    fn solve<'py>(
        &mut self,
        py: Python<'py>,
        U: &Bound<'py, PyAny>,
        W: Option<&Bound<'py, PyAny>>,
        method: &str,
        tolerance: f64,
        max_iterations: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let velocities = self.generalised(["U", "W"], U, W)?;
        let mut settings = self.settings.clone();
        settings.method = self::method(method)?;
        settings.gmres.tolerance = unit_interval("tolerance", tolerance)?;
        if max_iterations == 0 {
            return Err(value_error("max_iterations", "a whole number ≥ 1, found 0"));
        }
        settings.gmres.max_iterations = max_iterations;
        let (p, blocks) = (&self.particles, self.blocks);
        let (loads, stats) =
            self.compute(py, || solve_resistance(p, blocks, &settings, &velocities))?;
        self.record(py, &stats)?;
        self.split(py, &loads)
    }

    /// The grand mobility as a dense `(3N, 3N)` or `(6N, 6N)` matrix,
    /// forces then torques (docs/MODEL.md §3).
    fn dense<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (p, blocks) = (&self.particles, self.blocks);
        let dim = blocks.dim(p.len());
        let matrix = self.compute(py, || {
            lu::check_fits(DenseMobility::required_bytes(p.len(), blocks))?;
            Ok(DenseMobility::assemble(p, blocks).into_column_major())
        })?;
        // Column-major entries are the row-major entries of the transpose.
        let transposed = Array2::from_shape_vec((dim, dim), matrix).expect("dim × dim entries");
        Ok(transposed
            .reversed_axes()
            .as_standard_layout()
            .to_owned()
            .into_pyarray(py))
    }

    /// What the last `apply` or `solve` did: iterations, residual,
    /// far_field (and the tree's theta, order and sampled error), seconds.
    #[getter]
    fn info(&self, py: Python<'_>) -> Py<PyDict> {
        self.info.clone_ref(py)
    }

    fn __len__(&self) -> usize {
        self.particles.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Mobility({} spheres, rotation={}, far_field={:?}, accuracy={:e}, floor={})",
            self.particles.len(),
            if self.blocks.rotation() {
                "True"
            } else {
                "False"
            },
            format!("{:?}", self.settings.far_field).to_lowercase(),
            self.settings.accuracy,
            self.particles
                .domain
                .floor()
                .map_or("None".to_owned(), |z| z.to_string())
        )
    }
}

/// The scene at `path`, validated: positions, radii, density ratios,
/// velocities and the scene's settings.
#[pyfunction]
fn load_scene<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let scene = py
        .detach(|| Scene::load(&path))
        .map_err(|e| to_py(e.into()))?;
    let p = &scene.particles;
    let positions = p.positions();
    let d = PyDict::new(py);
    d.set_item("path", scene.path.display().to_string())?;
    d.set_item("name", scene.name.clone())?;
    d.set_item("description", scene.description.clone())?;
    d.set_item("positions", to_array(py, &positions))?;
    d.set_item("radii", PyArray1::from_vec(py, p.radius.clone()))?;
    d.set_item(
        "density_ratios",
        Array1::from_vec(scene.density_ratio.clone()).into_pyarray(py),
    )?;
    let flat = |v: &[[f64; 3]]| -> Vec<f64> { v.iter().flatten().copied().collect() };
    d.set_item("velocities", to_array(py, &flat(&scene.velocity)))?;
    d.set_item(
        "angular_velocities",
        to_array(py, &flat(&scene.angular_velocity)),
    )?;
    d.set_item("weights", to_array(py, &scene.weights()))?;
    let fluid = PyDict::new(py);
    fluid.set_item("density_ratio", scene.fluid.density_ratio)?;
    fluid.set_item("reynolds", scene.fluid.reynolds)?;
    d.set_item("fluid", fluid)?;
    let physics = PyDict::new(py);
    let ph = &scene.physics;
    physics.set_item("inertia", format!("{:?}", ph.inertia).to_lowercase())?;
    physics.set_item("rotation", ph.rotation)?;
    physics.set_item("contacts", ph.contacts)?;
    physics.set_item("stiffness", ph.stiffness)?;
    physics.set_item("two_dimensional", ph.two_dimensional)?;
    physics.set_item("allow_overlap", ph.allow_overlap)?;
    d.set_item("physics", physics)?;
    let solver = PyDict::new(py);
    let s = &scene.solver;
    solver.set_item("method", format!("{:?}", s.method).to_lowercase())?;
    solver.set_item("far_field", format!("{:?}", s.far_field).to_lowercase())?;
    solver.set_item("accuracy", s.accuracy)?;
    solver.set_item("tolerance", s.gmres.tolerance)?;
    solver.set_item("restart", s.gmres.restart)?;
    solver.set_item("max_iterations", s.gmres.max_iterations)?;
    d.set_item("solver", solver)?;
    let run = PyDict::new(py);
    run.set_item("t_end", scene.run.t_end)?;
    run.set_item("output_interval", scene.run.output_interval)?;
    run.set_item("tolerance", scene.run.tolerance)?;
    d.set_item("run", run)?;
    let domain = PyDict::new(py);
    domain.set_item("floor", scene.particles.domain.floor())?;
    d.set_item("domain", domain)?;
    Ok(d)
}

/// Runs the scene at `path` into the directory `out`, as `sediment run`
/// does, and returns its summary.json as a dict.
#[pyfunction]
#[pyo3(signature = (path, out, t_end=None, threads=None, force=false, resume=false))]
fn run(
    py: Python<'_>,
    path: PathBuf,
    out: PathBuf,
    t_end: Option<f64>,
    threads: Option<usize>,
    force: bool,
    resume: bool,
) -> PyResult<Py<PyAny>> {
    if force && resume {
        return Err(value_error(
            "force",
            "False when resume=True: a run is either continued or replaced",
        ));
    }
    let request = RunRequest {
        scene: path,
        out,
        t_end,
        threads,
        force,
        resume,
        ..RunRequest::default()
    };
    let summary = py
        .detach(|| runner::run(&request, &mut Silent))
        .map_err(to_py)?;
    let json = py.import("json")?;
    Ok(json.call_method1("loads", (summary.to_string(),))?.unbind())
}

#[pymodule]
fn _sediment(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Mobility>()?;
    m.add_function(wrap_pyfunction!(load_scene, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add("SceneError", m.py().get_type::<SceneError>())?;
    Ok(())
}
