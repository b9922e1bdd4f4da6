//! From the raw file to a [`Scene`]: defaults, ranges, generators, and the
//! overlap check, each failure naming the file, line and key.

use super::error::{SceneError, Source};
use super::format::{Inertia, RawCloud, RawFromFile, RawLattice, RawScene, Vec3};
use super::from_file;
use super::generate;
use super::{
    DEFAULT_RUN_TOLERANCE, DEFAULT_STIFFNESS, Fluid, Integrator, Physics, RunSettings, Scene,
    SolverSettings,
};
use crate::domain::Domain;
use crate::neighbors::overlapping_pairs;
use crate::particles::Particles;
use std::ops::Range;
use std::path::PathBuf;
use toml::Spanned;

/// Spheres that touch to within this relative gap are not an overlap:
/// positions are written to about 16 digits, so a lattice of touching spheres
/// (spacing = 2a) lands within a few ulp of contact.
const TOUCH_TOLERANCE: f64 = 1e-12;

type Result<T> = std::result::Result<T, SceneError>;

/// Where a sphere came from, for errors about it.
struct Origin {
    /// Its table in the scene file.
    span: Range<usize>,
    key: String,
    /// The file and line of a sphere read by `[[from_file]]`.
    row: Option<(PathBuf, usize)>,
}

/// Spheres collected so far, in id order.
#[derive(Default)]
struct Spheres {
    particles: Particles,
    density_ratio: Vec<f64>,
    velocity: Vec<[f64; 3]>,
    angular_velocity: Vec<[f64; 3]>,
    origin: Vec<Origin>,
}

impl Spheres {
    fn push(
        &mut self,
        centre: [f64; 3],
        radius: f64,
        gamma: f64,
        v: [f64; 3],
        w: [f64; 3],
        origin: Origin,
    ) {
        self.particles.push(centre, radius);
        self.density_ratio.push(gamma);
        self.velocity.push(v);
        self.angular_velocity.push(w);
        self.origin.push(origin);
    }
}

struct Checker<'a> {
    src: Source<'a>,
}

impl Checker<'_> {
    fn err(&self, span: Range<usize>, key: &str, message: impl Into<String>) -> SceneError {
        self.src.error(Some(span), key, message)
    }

    fn finite(&self, v: &Spanned<f64>, key: &str) -> Result<f64> {
        let x = *v.get_ref();
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.err(
                v.span(),
                key,
                format!("expected a finite number, found {x}"),
            ))
        }
    }

    fn positive(&self, v: &Spanned<f64>, key: &str) -> Result<f64> {
        let x = self.finite(v, key)?;
        if x > 0.0 {
            Ok(x)
        } else {
            Err(self.err(v.span(), key, format!("expected a number > 0, found {x}")))
        }
    }

    fn non_negative(&self, v: &Spanned<f64>, key: &str) -> Result<f64> {
        let x = self.finite(v, key)?;
        if x >= 0.0 {
            Ok(x)
        } else {
            Err(self.err(v.span(), key, format!("expected a number ≥ 0, found {x}")))
        }
    }

    fn unit_interval(&self, v: &Spanned<f64>, key: &str) -> Result<f64> {
        let x = self.finite(v, key)?;
        if x > 0.0 && x < 1.0 {
            Ok(x)
        } else {
            Err(self.err(
                v.span(),
                key,
                format!("expected a number strictly between 0 and 1, found {x}"),
            ))
        }
    }

    fn vec3(&self, v: &Vec3, key: &str) -> Result<[f64; 3]> {
        let x = v.get_ref().0;
        if x.iter().all(|c| c.is_finite()) {
            Ok(x)
        } else {
            Err(self.err(
                v.span(),
                key,
                format!("expected three finite numbers, found {x:?}"),
            ))
        }
    }

    fn opt_vec3(&self, v: &Option<Vec3>, key: &str) -> Result<[f64; 3]> {
        v.as_ref().map_or(Ok([0.0; 3]), |v| self.vec3(v, key))
    }

    /// Refuses a generator that would take the scene past [`MAX_SPHERES`],
    /// or past the memory available, before anything is allocated.
    fn room_for(&self, have: u64, more: u64, span: Range<usize>, key: &str) -> Result<()> {
        let total = have.saturating_add(more);
        let needed = total.saturating_mul(BYTES_PER_SPHERE);
        if let Some(available) =
            crate::memory::meminfo_bytes("MemAvailable:").filter(|&available| needed > available)
        {
            return Err(self.err(
                span,
                key,
                format!(
                    "{total} spheres need about {:.1} GiB to load and solve ({BYTES_PER_SPHERE} \
                     bytes each), and the system has {:.1} GiB available",
                    needed as f64 / GIB,
                    available as f64 / GIB
                ),
            ));
        }
        if total > MAX_SPHERES {
            return Err(self.err(
                span,
                key,
                format!(
                    "{more} more spheres would make {} in all, beyond the {MAX_SPHERES} this version supports",
                    have.saturating_add(more)
                ),
            ));
        }
        Ok(())
    }

    fn opt_positive(&self, v: &Option<Spanned<f64>>, key: &str, default: f64) -> Result<f64> {
        v.as_ref().map_or(Ok(default), |v| self.positive(v, key))
    }
}

/// The most spheres a scene may hold: the tree operator alone needs about
/// 1.3 GB per million spheres (docs/PERFORMANCE.md, tree scaling), 130 GB at 10⁸, so the
/// cap costs no real scene and turns an absurd count into an error instead
/// of an allocation failure.
pub const MAX_SPHERES: u64 = 100_000_000;

/// Memory a sphere needs to be loaded, checked and solved for: measured,
/// `sediment solve` of a 10⁶-sphere lattice (tree far field, 2 threads)
/// peaks at 766 MB resident. A scene that needs more than the system has
/// available is refused before its spheres are made.
pub const BYTES_PER_SPHERE: u64 = 800;

const GIB: f64 = (1u64 << 30) as f64;

pub fn parse(src: Source<'_>) -> Result<Scene> {
    let raw: RawScene = toml::from_str(src.text).map_err(|e| src.toml_error(e))?;
    let c = Checker { src };

    let fluid = fluid(&c, &raw)?;
    let physics = physics(&c, &raw)?;
    let solver = solver(&c, &raw)?;
    let run = run(&c, &raw)?;

    let mut spheres = Spheres::default();
    for (k, p) in raw.particle.iter().enumerate() {
        let key = format!("particle[{k}]");
        let raw = p.get_ref();
        let centre = c.vec3(&raw.position, &format!("{key}.position"))?;
        let radius = c.opt_positive(&raw.radius, &format!("{key}.radius"), 1.0)?;
        let gamma = c.opt_positive(
            &raw.density_ratio,
            &format!("{key}.density_ratio"),
            fluid.density_ratio,
        )?;
        let v = c.opt_vec3(&raw.velocity, &format!("{key}.velocity"))?;
        let w = c.opt_vec3(&raw.angular_velocity, &format!("{key}.angular_velocity"))?;
        spheres.push(
            centre,
            radius,
            gamma,
            v,
            w,
            Origin {
                span: raw.position.span(),
                key: format!("{key}.position"),
                row: None,
            },
        );
    }
    for (k, l) in raw.lattice.iter().enumerate() {
        lattice(&c, k, l, fluid.density_ratio, &mut spheres)?;
    }
    for (k, cl) in raw.cloud.iter().enumerate() {
        cloud(
            &c,
            k,
            cl,
            fluid.density_ratio,
            physics.two_dimensional,
            &mut spheres,
        )?;
    }
    for (k, f) in raw.from_file.iter().enumerate() {
        rows_of_file(&c, k, f, fluid.density_ratio, &mut spheres)?;
    }
    if spheres.particles.is_empty() {
        return Err(SceneError {
            path: c.src.path.to_path_buf(),
            position: Some((1, 1)),
            key: None,
            message: "the scene has no spheres: add a [[particle]], [[lattice]], [[cloud]] or \
                      [[from_file]]"
                .into(),
        });
    }
    reject_unresolvable(&c, &spheres)?;
    if physics.two_dimensional {
        reject_off_plane(&c, &spheres)?;
    }
    if !physics.allow_overlap {
        reject_overlaps(&c, &spheres)?;
    }
    let domain = domain(&c, &raw)?;
    if let Domain::Floor { z } = domain {
        reject_below_floor(&c, &spheres, z, physics.allow_overlap)?;
    }
    spheres.particles.domain = domain;
    Ok(Scene {
        path: c.src.path.to_path_buf(),
        name: raw.name,
        description: raw.description,
        fluid,
        physics,
        solver,
        run,
        particles: spheres.particles,
        density_ratio: spheres.density_ratio,
        velocity: spheres.velocity,
        angular_velocity: spheres.angular_velocity,
    })
}

/// `[domain]`: unbounded, or a floor.
fn domain(c: &Checker, raw: &RawScene) -> Result<Domain> {
    let Some(floor) = raw.domain.as_ref().and_then(|d| d.floor.as_ref()) else {
        return Ok(Domain::Unbounded);
    };
    Ok(Domain::Floor {
        z: c.finite(floor, "domain.floor")?,
    })
}

/// With a floor, every sphere must lie above it: its lowest point at or
/// above the plane (within [`TOUCH_TOLERANCE`] of its radius), or with
/// `allow_overlap` at least its centre.
fn reject_below_floor(
    c: &Checker,
    spheres: &Spheres,
    floor: f64,
    allow_overlap: bool,
) -> Result<()> {
    let p = &spheres.particles;
    let below = |k: usize| {
        let lowest = if allow_overlap {
            0.0
        } else {
            p.radius[k] * (1.0 - TOUCH_TOLERANCE)
        };
        p.z[k] - floor < lowest
    };
    match (0..p.len()).find(|&k| below(k)) {
        None => Ok(()),
        Some(k) if allow_overlap => Err(sphere_error(
            c,
            spheres,
            k,
            format!(
                "sphere {k}'s centre, at z = {}, is below the floor at z = {floor}: even with \
                 allow_overlap a centre must be in the fluid",
                p.z[k]
            ),
        )),
        Some(k) => Err(sphere_error(
            c,
            spheres,
            k,
            format!(
                "sphere {k} (centre z = {}, radius {}) reaches below the floor at z = {floor}: \
                 raise it to z ≥ {}, or set [physics] allow_overlap = true",
                p.z[k],
                p.radius[k],
                floor + p.radius[k]
            ),
        )),
    }
}

fn fluid(c: &Checker, raw: &RawScene) -> Result<Fluid> {
    let mut fluid = Fluid {
        density_ratio: 1.2,
        reynolds: 0.0038,
    };
    if let Some(f) = &raw.fluid {
        if let Some(g) = &f.density_ratio {
            fluid.density_ratio = c.positive(g, "fluid.density_ratio")?;
            if fluid.density_ratio == 1.0 {
                return Err(c.err(
                    g.span(),
                    "fluid.density_ratio",
                    "the reference density ratio cannot be exactly 1: a neutrally buoyant reference sphere \
                     has no settling speed to scale the units by (docs/MODEL.md §2)",
                ));
            }
        }
        if let Some(re) = &f.reynolds {
            fluid.reynolds = c.non_negative(re, "fluid.reynolds")?;
        }
    }
    Ok(fluid)
}

fn physics(c: &Checker, raw: &RawScene) -> Result<Physics> {
    let p = raw.physics.as_ref();
    let stiffness = match p.and_then(|p| p.stiffness.as_ref()) {
        Some(k) => c.positive(k, "physics.stiffness")?,
        None => DEFAULT_STIFFNESS,
    };
    Ok(Physics {
        inertia: p.and_then(|p| p.inertia).unwrap_or(Inertia::Auto),
        rotation: p.and_then(|p| p.rotation).unwrap_or(false),
        contacts: p.and_then(|p| p.contacts).unwrap_or(true),
        stiffness,
        two_dimensional: p.and_then(|p| p.two_dimensional).unwrap_or(false),
        allow_overlap: p.and_then(|p| p.allow_overlap).unwrap_or(false),
    })
}

fn solver(c: &Checker, raw: &RawScene) -> Result<SolverSettings> {
    let mut s = SolverSettings::default();
    if let Some(r) = &raw.solver {
        s.method = r.method.unwrap_or(s.method);
        if let Some(t) = &r.tolerance {
            s.gmres.tolerance = c.unit_interval(t, "solver.tolerance")?;
        }
        if let Some(f) = &r.far_field {
            s.far_field = *f.get_ref();
        }
        if let Some(a) = &r.accuracy {
            s.accuracy = c.unit_interval(a, "solver.accuracy")?;
        }
        for (value, key, target) in [
            (&r.restart, "solver.restart", &mut s.gmres.restart),
            (
                &r.max_iterations,
                "solver.max_iterations",
                &mut s.gmres.max_iterations,
            ),
        ] {
            if let Some(v) = value {
                if *v.get_ref() == 0 {
                    return Err(c.err(v.span(), key, "expected a whole number ≥ 1, found 0"));
                }
                *target = *v.get_ref() as usize;
            }
        }
    }
    Ok(s)
}

fn run(c: &Checker, raw: &RawScene) -> Result<RunSettings> {
    let mut run = RunSettings {
        t_end: 100.0,
        output_interval: 1.0,
        tolerance: DEFAULT_RUN_TOLERANCE,
        integrator: Integrator::Auto,
    };
    if let Some(r) = &raw.run {
        if let Some(t) = &r.t_end {
            run.t_end = c.non_negative(t, "run.t_end")?;
        }
        if let Some(dt) = &r.output_interval {
            run.output_interval = c.positive(dt, "run.output_interval")?;
        }
        if let Some(tol) = &r.tolerance {
            run.tolerance = c.unit_interval(tol, "run.tolerance")?;
        }
        if let Some(i) = r.integrator {
            run.integrator = i;
        }
    }
    Ok(run)
}

fn lattice(
    c: &Checker,
    k: usize,
    l: &Spanned<RawLattice>,
    gamma_ref: f64,
    spheres: &mut Spheres,
) -> Result<()> {
    let key = format!("lattice[{k}]");
    let raw = l.get_ref();
    let counts = raw.counts.get_ref().0;
    if counts.contains(&0) {
        return Err(c.err(
            raw.counts.span(),
            &format!("{key}.counts"),
            format!("every count must be ≥ 1, found {counts:?}"),
        ));
    }
    let total: u64 = counts.iter().map(|&n| u64::from(n)).product();
    c.room_for(
        spheres.particles.len() as u64,
        total,
        raw.counts.span(),
        &format!("{key}.counts"),
    )?;
    let spacing = c.positive(&raw.spacing, &format!("{key}.spacing"))?;
    let centre = c.opt_vec3(&raw.center, &format!("{key}.center"))?;
    let radius = c.opt_positive(&raw.radius, &format!("{key}.radius"), 1.0)?;
    let gamma = c.opt_positive(
        &raw.density_ratio,
        &format!("{key}.density_ratio"),
        gamma_ref,
    )?;
    for p in generate::lattice(counts, spacing, centre) {
        spheres.push(
            p,
            radius,
            gamma,
            [0.0; 3],
            [0.0; 3],
            Origin {
                span: l.span(),
                key: key.clone(),
                row: None,
            },
        );
    }
    Ok(())
}

fn cloud(
    c: &Checker,
    k: usize,
    cl: &Spanned<RawCloud>,
    gamma_ref: f64,
    planar: bool,
    spheres: &mut Spheres,
) -> Result<()> {
    let key = format!("cloud[{k}]");
    let raw = cl.get_ref();
    let count = *raw.count.get_ref() as usize;
    c.room_for(
        spheres.particles.len() as u64,
        count as u64,
        raw.count.span(),
        &format!("{key}.count"),
    )?;
    if count == 0 {
        return Err(c.err(
            raw.count.span(),
            &format!("{key}.count"),
            "expected a whole number ≥ 1, found 0",
        ));
    }
    let cloud_radius = c.positive(&raw.cloud_radius, &format!("{key}.cloud_radius"))?;
    let centre = c.opt_vec3(&raw.center, &format!("{key}.center"))?;
    let radii = match (&raw.radius, &raw.radius_range) {
        (Some(r), Some(_)) => {
            return Err(c.err(
                r.span(),
                &format!("{key}.radius"),
                "give either radius or radius_range, not both",
            ));
        }
        (_, Some(range)) => {
            let [lo, hi] = range.get_ref().0;
            let range_key = format!("{key}.radius_range");
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
                return Err(c.err(
                    range.span(),
                    &range_key,
                    format!("expected [smallest, largest] radii with 0 < smallest ≤ largest, found {:?}", [lo, hi]),
                ));
            }
            (lo, hi)
        }
        (r, None) => {
            let a = c.opt_positive(r, &format!("{key}.radius"), 1.0)?;
            (a, a)
        }
    };
    let min_gap = match &raw.min_gap {
        Some(g) => c.non_negative(g, &format!("{key}.min_gap"))?,
        None => 0.0,
    };
    let gamma = c.opt_positive(
        &raw.density_ratio,
        &format!("{key}.density_ratio"),
        gamma_ref,
    )?;
    let spec = generate::CloudSpec {
        count,
        cloud_radius,
        centre,
        radii,
        min_gap,
        seed: raw.seed.unwrap_or(1),
        planar,
    };
    let v = c.opt_vec3(&raw.velocity, &format!("{key}.velocity"))?;
    let w = c.opt_vec3(&raw.angular_velocity, &format!("{key}.angular_velocity"))?;
    let placed = generate::cloud(&spec).map_err(|why| c.err(cl.span(), &key, why))?;
    for (p, a) in placed {
        spheres.push(
            p,
            a,
            gamma,
            v,
            w,
            Origin {
                span: cl.span(),
                key: key.clone(),
                row: None,
            },
        );
    }
    Ok(())
}

fn rows_of_file(
    c: &Checker,
    k: usize,
    f: &Spanned<RawFromFile>,
    gamma_ref: f64,
    spheres: &mut Spheres,
) -> Result<()> {
    let key = format!("from_file[{k}]");
    let raw = f.get_ref();
    let relative = raw.path.get_ref();
    if relative.is_empty() {
        return Err(c.err(
            raw.path.span(),
            &format!("{key}.path"),
            "expected a file name, found \"\"",
        ));
    }
    let path = from_file::resolve(c.src.path, relative);
    let fits =
        crate::memory::meminfo_bytes("MemAvailable:").map_or(MAX_SPHERES, |m| m / BYTES_PER_SPHERE);
    let room = MAX_SPHERES
        .min(fits)
        .saturating_sub(spheres.particles.len() as u64);
    for row in from_file::read(&path, &key, gamma_ref, room)? {
        spheres.push(
            row.centre,
            row.radius,
            row.density_ratio,
            row.velocity,
            row.angular_velocity,
            Origin {
                span: f.span(),
                key: key.clone(),
                row: Some((path.clone(), row.line)),
            },
        );
    }
    Ok(())
}

/// The error about sphere `i`, named where it came from: its table in the
/// scene, or its row of a `[[from_file]]` file.
fn sphere_error(c: &Checker, spheres: &Spheres, i: usize, message: String) -> SceneError {
    let origin = &spheres.origin[i];
    match &origin.row {
        Some((path, line)) => SceneError {
            path: path.clone(),
            position: Some((*line, 1)),
            key: Some(origin.key.clone()),
            message,
        },
        None => c.err(origin.span.clone(), &origin.key, message),
    }
}

/// The largest coordinate a scene may use. Double precision resolves
/// `|x| · 2⁻⁵²`: at 10⁹ that is 2·10⁻⁷ a_ref, below the default step
/// tolerance (10⁻⁶ a_ref), while at 10¹⁵ a step's displacement is rounded
/// away by several percent and from 10¹⁶ the spheres cannot move at all.
pub const MAX_COORDINATE: f64 = 1e9;

/// Refuses centres so far from the origin that their motion (and their
/// distances) would be lost in rounding.
fn reject_unresolvable(c: &Checker, spheres: &Spheres) -> Result<()> {
    let p = &spheres.particles;
    let far = (0..p.len()).find(|&k| {
        [p.x[k], p.y[k], p.z[k]]
            .iter()
            .any(|v| v.abs() > MAX_COORDINATE)
    });
    match far {
        None => Ok(()),
        Some(k) => Err(sphere_error(
            c,
            spheres,
            k,
            format!(
                "sphere {k} is at ({}, {}, {}): coordinates beyond ±{MAX_COORDINATE:e} a_ref lose \
                 the spheres' motion in rounding; move the scene toward the origin",
                p.x[k], p.y[k], p.z[k]
            ),
        )),
    }
}

/// With `two_dimensional`, every sphere must lie in the one x–z plane the
/// motion is confined to: that of sphere 0.
fn reject_off_plane(c: &Checker, spheres: &Spheres) -> Result<()> {
    let y = &spheres.particles.y;
    match (1..y.len()).find(|&k| y[k] != y[0]) {
        None => Ok(()),
        Some(k) => Err(sphere_error(
            c,
            spheres,
            k,
            format!(
                "[physics] two_dimensional confines motion to the x–z plane y = {} of sphere 0, \
                 but sphere {k} is at y = {}: put every sphere on that plane",
                y[0], y[k]
            ),
        )),
    }
}

fn reject_overlaps(c: &Checker, spheres: &Spheres) -> Result<()> {
    let Some(o) = overlapping_pairs(&spheres.particles, 1.0 - TOUCH_TOLERANCE)
        .into_iter()
        .next()
    else {
        return Ok(());
    };
    let a = &spheres.particles.radius;
    let (oi, oj) = (&spheres.origin[o.i], &spheres.origin[o.j]);
    let other = if oi.key == oj.key {
        String::new()
    } else {
        format!(" (from `{}`)", oj.key)
    };
    let message = format!(
        "spheres {} and {}{other} overlap at the start: centre distance {} < {} (sum of radii); \
         move them apart, or set [physics] allow_overlap = true",
        o.i,
        o.j,
        o.distance,
        a[o.i] + a[o.j]
    );
    Err(sphere_error(c, spheres, o.i, message))
}
