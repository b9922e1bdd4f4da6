//! The time loop: adaptive steps of the chosen integrator from output frame
//! to output frame (docs/MODEL.md §5–§6), with the checks that stop a run that
//! blows up.
//!
//! The loop is a pure function of its [`Progress`] (time, proposed step,
//! state, counters): every derivative it needs is recomputed from the state,
//! and every operator product is bit-identical whatever the thread count, so
//! a run resumed from a saved `Progress` repeats the uninterrupted run
//! exactly.

use super::integrate::{
    Controller, InertialParams, InertialState, START_COLUMNS, Scheme, bogacki_shampine,
    choose_columns, dormand_prince, implicit_drag_extrapolated, inertial_derivative,
    runge_kutta_gill_doubled,
};
use super::model::{Dynamics, Model, rotational_inertia, stokes_numbers};
use super::rosenbrock::{diagonal_step, ros34pw2};
use super::system::{StepContacts, System, WorkStats};
use crate::error::Error;
use crate::operator::Blocks;
use crate::operator::far_field::{FarFieldChoice, FarFieldReport, Operator};
use crate::scene::{Integrator, Scene};
use crate::settings::SolverSettings;
use crate::validation::cloud;
use serde::{Deserialize, Serialize};

/// The integrated variables.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum State {
    /// Positions only (3N): velocities follow from them.
    Overdamped {
        /// Positions, 3N.
        x: Vec<f64>,
    },
    /// Positions and velocities (and angular velocities with rotation).
    Inertial(InertialState),
}

impl State {
    /// The positions, 3N.
    pub fn positions(&self) -> &[f64] {
        match self {
            Self::Overdamped { x } => x,
            Self::Inertial(s) => &s.x,
        }
    }
}

/// Step counts and sizes, for the summary.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepStats {
    /// Steps accepted.
    pub accepted: u64,
    /// Steps rejected by the error control.
    pub rejected: u64,
    /// Smallest and largest accepted step (0 before the first).
    pub smallest: f64,
    /// Largest accepted step (0 before the first).
    pub largest: f64,
    /// Steps accepted from the Rosenbrock–W method.
    #[serde(default)]
    pub rosenbrock: u64,
    /// Steps accepted from Bogacki–Shampine.
    #[serde(default)]
    pub bogacki_shampine: u64,
}

impl StepStats {
    fn accept(&mut self, h: f64) {
        self.smallest = if self.accepted == 0 {
            h
        } else {
            self.smallest.min(h)
        };
        self.largest = self.largest.max(h);
        self.accepted += 1;
    }
}

/// Everything the loop needs to continue: what a checkpoint saves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// The time reached.
    pub t: f64,
    /// The step the controller proposes next.
    pub h: f64,
    /// Index of the next frame to write (frame k is at `k · output_interval`).
    pub next_frame: u64,
    /// Extrapolation columns of the next implicit-drag step (inertial).
    pub columns: usize,
    /// The integrated variables at `t`.
    pub state: State,
    /// Step counts and sizes so far.
    pub steps: StepStats,
    /// Operator products, solver iterations and overlaps so far.
    pub work: WorkStats,
    /// Where the steps' tree was built (`None`: at the scene's starting
    /// positions, or exact sums): the tree is rebuilt from it on resume.
    pub tree_anchor: Option<Vec<f64>>,
}

/// One output frame: positions, velocities and angular velocities (zeros
/// where rotation is not modelled), each 3N.
pub struct Frame<'a> {
    /// The frame's index, 0 at t = 0.
    pub index: u64,
    /// Its time.
    pub t: f64,
    /// Positions, 3N.
    pub x: &'a [f64],
    /// Velocities, 3N.
    pub v: &'a [f64],
    /// Angular velocities, 3N (zeros without rotation).
    pub w: &'a [f64],
}

/// How a call to [`Simulation::advance`] ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Every frame up to `t_end` was handed out.
    Finished,
    /// The caller asked to stop; the progress is consistent and resumable.
    Interrupted,
}

/// Settings of a run, from the scene's `[run]` and `[solver]` keys and the
/// command line.
#[derive(Clone, Debug, PartialEq)]
pub struct RunOptions {
    /// End time.
    pub t_end: f64,
    /// Time between frames.
    pub output_interval: f64,
    /// The integrator asked for (`Auto`: chosen by the model).
    pub integrator: Integrator,
    /// Largest estimated position error per step, in a_ref.
    pub tolerance: f64,
    /// Method, far field, accuracy and GMRES parameters of every solve.
    pub solver: SolverSettings,
}

impl RunOptions {
    /// The scene's `[run]` and `[solver]` settings.
    pub fn from_scene(scene: &Scene) -> Self {
        Self {
            t_end: scene.run.t_end,
            output_interval: scene.run.output_interval,
            integrator: scene.run.integrator,
            tolerance: scene.run.tolerance,
            solver: scene.solver.clone(),
        }
    }
}

/// The most frames a run may write: `t_end / output_interval` beyond this
/// is a typing slip (`output_interval = 1e-9`, `--t-end 1e20`) that would
/// fill a disk or overflow the frame counter, refused before any work.
pub const MAX_FRAMES: u64 = 10_000_000;

/// About how many bytes a sphere's row of trajectory.csv takes (11 numbers
/// in shortest round-trip form), for the estimate in the refusal.
const CSV_ROW_BYTES: f64 = 200.0;

/// A step below this fraction of the current time scale (1 + t) is taken as
/// the controller failing: at 1e-12 the step is within a few thousand ulps
/// of `t` and a position update would be lost in rounding.
const SMALLEST_RELATIVE_STEP: f64 = 1e-12;

/// A step whose end has a new contact deeper than this share of the smaller
/// radius is rejected and shrunk, even within its error tolerance: the
/// explicit error estimate does not see a contact's onset (the spring
/// switches on inside the step), and a dilute cloud's collisions were
/// measured to overshoot by up to 0.2 a at step tolerance 1e-3. Twenty
/// times the overlap a unit sphere's weight holds against the default
/// spring (10⁻³ a), so resting contacts never trigger it.
const ONSET_OVERLAP: f64 = 0.02;

/// An overlap of this fraction of the smaller radius means one centre has
/// reached the other sphere's surface: the contact springs have lost, and
/// the run cannot be trusted.
const RUNAWAY_OVERLAP: f64 = 1.0;

/// A scene set up for time integration.
pub struct Simulation<'a> {
    system: System<'a>,
    /// The model chosen for the scene, and why.
    pub model: Model,
    /// The integrator chosen (under `auto` with contacts, that of the steps
    /// while no spheres touch; `scheme_for` chooses each step's).
    pub scheme: Scheme,
    /// One sentence: why this integrator.
    pub scheme_reason: String,
    /// Whether the scheme is chosen step by step from the contacts (`auto`,
    /// overdamped, contacts on; [`scheme_for`]).
    pub by_contacts: bool,
    /// The run's settings.
    pub options: RunOptions,
    /// The far field used, and why.
    pub far_field: FarFieldReport,
    blocks: Blocks,
    /// Diagonal inertia of the inertial model: `St_k` on translation rows,
    /// `J_k` on rotation rows (docs/MODEL.md §2, §5).
    inertia: Vec<f64>,
}

impl<'a> Simulation<'a> {
    /// Chooses the model and the integrator for `scene`; refuses an
    /// integrator that does not fit the model.
    pub fn new(scene: &'a Scene, model: Model, options: RunOptions) -> Result<Self, Error> {
        let blocks = Blocks::from_rotation(model.rotation);
        let (far_field, first) = choose_far_field(scene, &options.solver, blocks);
        let (mut scheme, mut scheme_reason) = choose_scheme(
            scene,
            options.integrator,
            model.dynamics,
            far_field.is_tree(),
        )?;
        let by_contacts = options.integrator == Integrator::Auto
            && model.dynamics == Dynamics::Overdamped
            && scene.physics.contacts;
        if by_contacts {
            let untouched = if options.tolerance < LOW_ORDER_FROM_TOLERANCE {
                "Dormand–Prince 5(4) while no spheres touch (at step tolerances below \
                 1e-3, where the fifth order pays in a smooth field)"
            } else {
                scheme = Scheme::BogackiShampine;
                "Bogacki–Shampine 3(2) from the start (at step tolerances from 1e-3 on a \
                 fifth order does not pay, and a settling cloud's first contacts come \
                 within its first steps)"
            };
            scheme_reason = format!(
                "auto: {untouched}; Bogacki–Shampine 3(2) while any touch, since contact \
                 onsets then set the step of every order alike and the lower one takes it \
                 for half the products; Rosenbrock–W ROS34PW2 3(2) for the steps over which \
                 the touching pairs stay the same and their springs would hold an explicit \
                 step at its stability limit"
            );
        }
        let frames = options.t_end / options.output_interval + 2.0;
        if frames > MAX_FRAMES as f64 {
            return Err(Error::TooManyFrames {
                frames,
                bytes: frames * scene.len() as f64 * CSV_ROW_BYTES,
            });
        }
        let inertia = match model.dynamics {
            Dynamics::Overdamped => Vec::new(),
            Dynamics::Inertial => {
                let mut s: Vec<f64> = stokes_numbers(scene)
                    .into_iter()
                    .flat_map(|st| [st; 3])
                    .collect();
                if model.rotation {
                    s.extend(rotational_inertia(scene).into_iter().flat_map(|j| [j; 3]));
                }
                s
            }
        };
        Ok(Self {
            far_field: far_field.report.clone(),
            system: System::new(scene, far_field, first),
            model,
            scheme,
            scheme_reason,
            by_contacts,
            options,
            blocks,
            inertia,
        })
    }

    /// Re · U_c · R_c / a_ref of the cloud at the start (docs/SCENES.md),
    /// U_c the speed of its centroid settling under the scene's forces:
    /// the overdamped velocities whatever the model (an inertial run may
    /// start from rest). One mobility product.
    pub fn cloud_reynolds(&self) -> f64 {
        let scene = self.scene();
        let x = scene.particles.positions();
        let settling = self
            .system
            .overdamped_velocity(&x, None, &mut WorkStats::default());
        cloud::cloud_reynolds(&scene.particles, &settling, scene.fluid.reynolds)
    }

    /// The scene being integrated.
    pub fn scene(&self) -> &'a Scene {
        self.system.scene
    }

    /// Number of spheres.
    pub fn len(&self) -> usize {
        self.system.len()
    }

    /// Whether the scene has no spheres.
    pub fn is_empty(&self) -> bool {
        self.system.is_empty()
    }

    /// Whether `progress` (from a checkpoint) can continue this run: a
    /// state of this model and size, finite, with a positive step, at a
    /// time that fits its frame counter. `Err` says what is wrong.
    pub fn check_resumable(&self, progress: &Progress) -> Result<(), String> {
        let n = self.len();
        let velocities = self.blocks.dim(n);
        let (x, v) = match (&progress.state, self.model.dynamics) {
            (State::Overdamped { x }, Dynamics::Overdamped) => (x, None),
            (State::Inertial(s), Dynamics::Inertial) => (&s.x, Some(&s.v)),
            _ => return Err("the saved state is of another model".into()),
        };
        if x.len() != 3 * n || v.is_some_and(|v| v.len() != velocities) {
            return Err(format!(
                "the saved state has {} positions{} where the scene has {n} spheres",
                x.len(),
                v.map_or(String::new(), |v| format!(" and {} velocities", v.len()))
            ));
        }
        if !x
            .iter()
            .chain(v.into_iter().flatten())
            .all(|c| c.is_finite())
        {
            return Err("the saved state is not finite".into());
        }
        if !(progress.h.is_finite() && progress.h > 0.0) {
            return Err(format!(
                "the saved step {} is not a positive number",
                progress.h
            ));
        }
        // The time of a checkpoint lies after its last frame ((k − 1) Δ, or a
        // final frame before it) and before the next one (k Δ).
        let (t, k, dt) = (
            progress.t,
            progress.next_frame as f64,
            self.options.output_interval,
        );
        let fits = progress.next_frame >= 1
            && t.is_finite()
            && t >= 0.0
            && t > (k - 2.0) * dt
            && t < k * dt;
        if !fits {
            return Err(format!(
                "the saved time {t} does not fit its frame counter {} (frames every {dt})",
                progress.next_frame
            ));
        }
        if !(1..=START_COLUMNS).contains(&progress.columns) {
            return Err(format!(
                "the saved extrapolation columns {} are out of range",
                progress.columns
            ));
        }
        Ok(())
    }

    /// Frames written by a complete run: t = 0, every `output_interval`, and
    /// `t_end` itself if it is not a multiple (within rounding).
    pub fn frame_count(&self) -> u64 {
        let ratio = self.options.t_end / self.options.output_interval;
        let whole = (ratio + 1e-9).floor();
        let partial = ratio - whole > 1e-9;
        whole as u64 + 1 + u64::from(partial)
    }

    /// Time of frame `k`.
    pub fn frame_time(&self, k: u64) -> f64 {
        (k as f64 * self.options.output_interval).min(self.options.t_end)
    }

    /// The state at t = 0 from the scene's positions and velocities.
    pub fn start(&self) -> Progress {
        let scene = self.system.scene;
        let n = scene.len();
        let x = scene.particles.positions();
        let state = match self.model.dynamics {
            Dynamics::Overdamped => State::Overdamped { x },
            Dynamics::Inertial => {
                let mut v: Vec<f64> = scene.velocity.iter().flatten().copied().collect();
                if self.model.rotation {
                    v.extend(scene.angular_velocity.iter().flatten());
                }
                self.system.confine(&mut v[..3 * n], true);
                if self.model.rotation {
                    self.system.confine(&mut v[3 * n..], false);
                }
                State::Inertial(InertialState::new(x, v))
            }
        };
        Progress {
            t: 0.0,
            // The controller grows a step 5× per accepted step, so a small
            // first step costs a few steps, while a large one could be
            // accepted by luck on a poor error estimate.
            h: 1e-3 * self.options.output_interval.min(1.0),
            next_frame: 0,
            columns: START_COLUMNS,
            state,
            steps: StepStats::default(),
            work: WorkStats::default(),
            tree_anchor: None,
        }
    }

    /// Integrates from `progress` to `t_end`, calling `on_frame` at every
    /// output time and `stop` before every step. On error, `progress` holds
    /// the last accepted state and every earlier frame has been handed out.
    pub fn advance(
        &self,
        progress: &mut Progress,
        mut on_frame: impl FnMut(&Frame, &Progress) -> Result<(), Error>,
        stop: impl Fn() -> bool,
    ) -> Result<Outcome, Error> {
        let frames = self.frame_count();
        // The derivative at the current state (overdamped), reused across
        // rejected steps and handed on by Dormand–Prince.
        let mut derivative: Option<Vec<f64>> = None;
        loop {
            if progress.next_frame < frames && progress.t >= self.frame_time(progress.next_frame) {
                self.emit_frame(progress, &mut derivative, &mut on_frame)?;
                continue;
            }
            if progress.next_frame >= frames {
                return Ok(Outcome::Finished);
            }
            if stop() {
                return Ok(Outcome::Interrupted);
            }
            let target = self.frame_time(progress.next_frame);
            let h = progress.h.min(target - progress.t);
            let reaches = h >= target - progress.t;
            let (trial, error) = self.try_step(progress, &mut derivative, h)?;
            match &trial.errors {
                Some(errors) => {
                    (progress.h, progress.columns) = choose_columns(h, errors, progress.columns)
                }
                None => {
                    let controller = Controller {
                        scheme: trial.scheme,
                    };
                    progress.h = controller.next(h, error);
                }
            }
            if error <= 1.0 {
                self.check_sane(progress.t + h, &trial, &mut progress.work)?;
                progress.t = if reaches { target } else { progress.t + h };
                progress.state = trial.state;
                derivative = trial.derivative;
                progress.steps.accept(h);
                match trial.scheme {
                    Scheme::RosenbrockW => progress.steps.rosenbrock += 1,
                    Scheme::BogackiShampine => progress.steps.bogacki_shampine += 1,
                    _ => {}
                }
            } else {
                progress.steps.rejected += 1;
                let smallest = SMALLEST_RELATIVE_STEP * (1.0 + progress.t.abs());
                if progress.h < smallest {
                    return Err(Error::Diverged {
                        t: progress.t,
                        why: format!(
                            "the step size fell below {smallest:.1e} (last error estimate \
                             {error:.3e} of the tolerance {:.1e}); the equations have become \
                             too stiff or non-finite",
                            self.options.tolerance
                        ),
                    });
                }
            }
        }
    }

    /// Tries one step of size `h`; returns it with its scaled error.
    fn try_step(
        &self,
        progress: &mut Progress,
        derivative: &mut Option<Vec<f64>>,
        h: f64,
    ) -> Result<(Accepted, f64), Error> {
        let tolerance = self.options.tolerance;
        let Progress {
            state,
            work,
            columns,
            tree_anchor,
            ..
        } = progress;
        match state {
            State::Overdamped { x } => {
                // With the tree, one structure serves the whole step (and
                // the next ones, while it is accurate enough); a derivative
                // carried over from another tree is evaluated anew.
                let (step, rebuilt) =
                    match self.system.step_tree(x, Blocks::Translation, tree_anchor) {
                        Some((tree, rebuilt)) => (Some(tree), rebuilt),
                        None => (None, false),
                    };
                work.trees_rebuilt += u64::from(rebuilt);
                let mut f = |y: &[f64]| Ok(self.system.overdamped_velocity(y, step.as_ref(), work));
                let k1 = match derivative.take() {
                    Some(k) if !rebuilt => k,
                    _ => f(x)?,
                };
                let scheme = match self.by_contacts {
                    true => scheme_for(self.system.step_contacts(x, &k1, h), h, self.scheme),
                    false => self.scheme,
                };
                let trial = match scheme {
                    Scheme::RungeKuttaGill => {
                        runge_kutta_gill_doubled(&mut f, x, &k1, h, tolerance, x.len())?
                    }
                    Scheme::BogackiShampine => bogacki_shampine(&mut f, x, &k1, h, tolerance)?,
                    Scheme::RosenbrockW => {
                        let step = self.system.contact_jacobian(x).factor(diagonal_step(h))?;
                        let mut solve = |r: &[f64]| Ok(step.solve(r));
                        ros34pw2(&mut f, &mut solve, x, &k1, h, tolerance)?
                    }
                    Scheme::DormandPrince | Scheme::ImplicitDrag => {
                        dormand_prince(&mut f, x, &k1, h, tolerance)?
                    }
                };
                let mut error = trial.error;
                let onset = self.system.onset_overlap(x, &trial.y);
                if error <= 1.0 && onset > ONSET_OVERLAP {
                    // An error that makes the controller shrink the step by
                    // ONSET_OVERLAP / onset (the overshoot is about linear
                    // in the step past the onset).
                    error = Controller { scheme }.error_shrinking_by(ONSET_OVERLAP / onset);
                    work.onset_rejections += 1;
                }
                let accepted = Accepted {
                    state: State::Overdamped { x: trial.y },
                    derivative: trial.derivative,
                    errors: None,
                    scheme,
                };
                // A rejected step keeps the derivative at the current state.
                if error > 1.0 || !error.is_finite() {
                    *derivative = Some(k1);
                }
                Ok((accepted, finite_or_infinite(error)))
            }
            State::Inertial(s) => {
                let params = InertialParams {
                    blocks: self.blocks,
                    method: self.options.solver.method,
                    inertia: &self.inertia,
                    gmres: &self.options.solver.gmres,
                    tolerance,
                };
                if self.scheme == Scheme::RungeKuttaGill {
                    return self.runge_kutta_gill_inertial(s, h, &params, tree_anchor, work);
                }
                let (next, errors) = implicit_drag_extrapolated(
                    &self.system,
                    s,
                    h,
                    *columns,
                    &params,
                    tree_anchor,
                    work,
                )?;
                let error = finite_or_infinite(errors.last().copied().unwrap_or(f64::INFINITY));
                Ok((
                    Accepted {
                        state: State::Inertial(next),
                        derivative: None,
                        errors: Some(errors),
                        scheme: Scheme::ImplicitDrag,
                    },
                    error,
                ))
            }
        }
    }

    /// One Runge–Kutta–Gill step with step doubling of the inertial model
    /// (the thesis's scheme for it, §3.3), explicit in the drag: one
    /// resistance solve per stage ([`inertial_derivative`]), the error
    /// measured on the positions.
    fn runge_kutta_gill_inertial(
        &self,
        s: &InertialState,
        h: f64,
        params: &InertialParams,
        tree_anchor: &mut Option<Vec<f64>>,
        work: &mut WorkStats,
    ) -> Result<(Accepted, f64), Error> {
        let (step, rebuilt) = match self.system.step_tree(&s.x, self.blocks, tree_anchor) {
            Some((tree, rebuilt)) => (Some(tree), rebuilt),
            None => (None, false),
        };
        work.trees_rebuilt += u64::from(rebuilt);
        let mut f = |y: &[f64]| inertial_derivative(&self.system, y, step.as_ref(), params, work);
        let y = [s.x.as_slice(), &s.v].concat();
        let k1 = f(&y)?;
        let trial = runge_kutta_gill_doubled(&mut f, &y, &k1, h, params.tolerance, s.x.len())?;
        let (x, v) = trial.y.split_at(s.x.len());
        let error = finite_or_infinite(trial.error);
        Ok((
            Accepted {
                state: State::Inertial(InertialState::new(x.to_vec(), v.to_vec())),
                derivative: None,
                errors: None,
                scheme: Scheme::RungeKuttaGill,
            },
            error,
        ))
    }

    /// Stops a run whose new state is non-finite or whose spheres have run
    /// through each other.
    fn check_sane(&self, t: f64, trial: &Accepted, work: &mut WorkStats) -> Result<(), Error> {
        let finite = match &trial.state {
            State::Overdamped { x } => x.iter().all(|c| c.is_finite()),
            State::Inertial(s) => s.x.iter().chain(&s.v).all(|c| c.is_finite()),
        };
        if !finite {
            return Err(Error::Diverged {
                t,
                why: "positions or velocities became non-finite".into(),
            });
        }
        let (delta, overlap, pairs) = self.system.overlaps(trial.state.positions());
        let floor_overlap = self.system.floor_overlap(trial.state.positions());
        if floor_overlap >= RUNAWAY_OVERLAP {
            return Err(Error::Diverged {
                t,
                why: format!(
                    "a sphere's centre reached the floor (it overlaps the floor by {:.0}% of its \
                     radius): raise [physics] stiffness or lower [run] tolerance",
                    100.0 * floor_overlap
                ),
            });
        }
        work.max_floor_overlap = work.max_floor_overlap.max(floor_overlap);
        work.max_overlap = work.max_overlap.max(delta);
        work.max_contact_pairs = work.max_contact_pairs.max(pairs as u64);
        if overlap >= RUNAWAY_OVERLAP {
            let physics = &self.system.scene.physics;
            let why = match physics.contacts {
                true => format!(
                    "the contact springs (stiffness {}) cannot hold them apart; raise [physics] \
                     stiffness or lower [run] tolerance",
                    physics.stiffness
                ),
                false => "contacts are off ([physics] contacts = false), so nothing keeps \
                          spheres apart; turn them on to model collisions"
                    .to_owned(),
            };
            return Err(Error::Diverged {
                t,
                why: format!(
                    "two spheres overlap by {:.0}% of the smaller radius: {why}",
                    100.0 * overlap
                ),
            });
        }
        Ok(())
    }

    /// Hands frame `progress.next_frame` (at the current state) to
    /// `on_frame`, with the progress already counting it as written.
    fn emit_frame(
        &self,
        progress: &mut Progress,
        derivative: &mut Option<Vec<f64>>,
        on_frame: &mut impl FnMut(&Frame, &Progress) -> Result<(), Error>,
    ) -> Result<(), Error> {
        let n = self.len();
        let (v, w) = match &progress.state {
            State::Overdamped { x } => {
                let v = match derivative.take() {
                    Some(v) => v,
                    None => {
                        let step = self
                            .system
                            .step_tree(x, Blocks::Translation, &mut progress.tree_anchor)
                            .map(|(tree, rebuilt)| {
                                progress.work.trees_rebuilt += u64::from(rebuilt);
                                tree
                            });
                        self.system
                            .overdamped_velocity(x, step.as_ref(), &mut progress.work)
                    }
                };
                let w = if self.model.rotation {
                    self.system
                        .overdamped_angular_velocity(x, &mut progress.work)
                } else {
                    vec![0.0; 3 * n]
                };
                *derivative = Some(v.clone());
                (v, w)
            }
            State::Inertial(s) => {
                let w = if self.model.rotation {
                    s.v[3 * n..].to_vec()
                } else {
                    vec![0.0; 3 * n]
                };
                (s.v[..3 * n].to_vec(), w)
            }
        };
        let index = progress.next_frame;
        progress.next_frame += 1;
        let frame = Frame {
            index,
            t: progress.t,
            x: progress.state.positions(),
            v: &v,
            w: &w,
        };
        on_frame(&frame, progress)
    }
}

/// A scaled error estimate, NaN (a step gone non-finite) read as infinite,
/// so that the step is rejected and shrunk.
fn finite_or_infinite(error: f64) -> f64 {
    if error.is_finite() {
        error
    } else {
        f64::INFINITY
    }
}

/// From this step tolerance on, `auto` with contacts takes
/// Bogacki–Shampine before the first contacts too (docs/MODEL.md §6): the
/// contacts of a settling cloud begin within its first steps, and a fifth
/// order pays only where steps are set by smoothness at tight tolerances.
/// Measured (docs/PERFORMANCE_HISTORY.md, "Bogacki–Shampine before the
/// first contacts"): the 10⁴-sphere cloud over 1 R₀ at step tolerance
/// 1e-2 took 170 products with Dormand–Prince before its first contacts,
/// 131 with Bogacki–Shampine throughout; a dilute cloud that never touches
/// took 151 / 142 products (Dormand–Prince / Bogacki–Shampine) at 1e-3,
/// 151 / 190 at 1e-4 and 265 / 697 at 1e-6.
pub const LOW_ORDER_FROM_TOLERANCE: f64 = 1e-3;

/// The scheme of one step under `auto` with contacts (docs/MODEL.md §6):
/// while no spheres touch, `untouched` ([`Simulation::new`] makes it
/// Dormand–Prince below [`LOW_ORDER_FROM_TOLERANCE`] and Bogacki–Shampine
/// from it on); while any do, Bogacki–Shampine, or the Rosenbrock–W method
/// when the contacts last through the step and `h` times their rate
/// exceeds Bogacki–Shampine's stability limit.
fn scheme_for(contacts: StepContacts, h: f64, untouched: Scheme) -> Scheme {
    let explicit = Scheme::BogackiShampine;
    match contacts {
        StepContacts {
            touching: false, ..
        } => untouched,
        StepContacts {
            lasting_rate: Some(rate),
            ..
        } if h * rate > explicit.stability_limit() => Scheme::RosenbrockW,
        _ => explicit,
    }
}

/// The integrator of a run and why (docs/MODEL.md §6). `auto`, overdamped:
/// Dormand–Prince, exact sums or tree alike (the tree is refitted over the
/// steps, so its error is a smooth perturbation of the velocity field that
/// a higher order integrates as well as the exact one). With contacts,
/// [`Simulation::new`] chooses step by step instead ([`scheme_for`]).
fn choose_scheme(
    scene: &Scene,
    integrator: Integrator,
    dynamics: Dynamics,
    tree: bool,
) -> Result<(Scheme, String), Error> {
    Ok(match (integrator, dynamics) {
        (Integrator::Auto, Dynamics::Overdamped) => (
            Scheme::DormandPrince,
            format!(
                "auto: Dormand–Prince 5(4), embedded error estimate, for the smooth overdamped \
                 model{}",
                if tree {
                    " (the tree, refitted over the steps, gives a smooth velocity field)"
                } else {
                    ""
                }
            ),
        ),
        (Integrator::Auto, Dynamics::Inertial) => (
            Scheme::ImplicitDrag,
            "auto: implicit drag, stable for steps far beyond the Stokes number".to_owned(),
        ),
        (Integrator::DormandPrince, Dynamics::Overdamped) => {
            (Scheme::DormandPrince, "asked for".to_owned())
        }
        (Integrator::BogackiShampine, Dynamics::Overdamped) => {
            (Scheme::BogackiShampine, "asked for".to_owned())
        }
        (Integrator::RosenbrockW, Dynamics::Overdamped) => {
            (Scheme::RosenbrockW, "asked for".to_owned())
        }
        (Integrator::RungeKuttaGill, Dynamics::Overdamped) => {
            (Scheme::RungeKuttaGill, "asked for".to_owned())
        }
        (Integrator::ImplicitDrag, Dynamics::Inertial) => {
            (Scheme::ImplicitDrag, "asked for".to_owned())
        }
        (Integrator::RungeKuttaGill, Dynamics::Inertial) => (
            Scheme::RungeKuttaGill,
            "asked for (the thesis's scheme for its inertial model: explicit in the drag, \
             a resistance solve per stage, so its steps stay below about 2.8 times the \
             shortest drag relaxation time, of order St)"
                .to_owned(),
        ),
        (integrator, dynamics) => {
            return Err(Error::IntegratorMismatch {
                scene: scene.path.clone(),
                integrator,
                dynamics,
            });
        }
    })
}

/// The far field of a run: the tree's θ is chosen once, for the weights of
/// the starting configuration with the run's blocks, and kept for the whole
/// run; the operator built for the check serves the first product.
fn choose_far_field(
    scene: &Scene,
    settings: &SolverSettings,
    blocks: Blocks,
) -> (FarFieldChoice, Operator) {
    let mut weights = scene.weights();
    weights.resize(blocks.dim(scene.len()), 0.0);
    FarFieldChoice::choose(&scene.particles, blocks, settings, &[&weights])
}

/// A step's result before the loop accepts it.
struct Accepted {
    state: State,
    derivative: Option<Vec<f64>>,
    /// The extrapolation's error estimates (implicit drag).
    errors: Option<Vec<f64>>,
    /// The scheme that took the step.
    scheme: Scheme,
}
