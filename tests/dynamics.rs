//! Time integration against the thesis's observations (docs/MODEL.md §9, thesis
//! §4) and against exact solutions, and the guarantees of a run: resume
//! repeats an uninterrupted run bit for bit.

use sediment::dynamics::model::{Model, stokes_numbers};
use sediment::dynamics::simulation::{Outcome, Progress, RunOptions, Simulation};
use sediment::scene::Scene;
use std::cell::Cell;
use std::path::Path;

/// One output frame, copied out of the run.
#[derive(Clone, Debug, PartialEq)]
struct Frame {
    t: f64,
    x: Vec<[f64; 3]>,
    v: Vec<[f64; 3]>,
    w: Vec<[f64; 3]>,
}

fn triples(v: &[f64]) -> Vec<[f64; 3]> {
    v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

fn scene(text: &str) -> Scene {
    Scene::parse(text, Path::new("test.toml")).expect("a valid test scene")
}

/// Runs `scene` from `progress` (or its start) and returns the frames.
fn frames_from(
    scene: &Scene,
    progress: Option<Progress>,
    stop_after: Option<usize>,
) -> (Vec<Frame>, Progress, Outcome) {
    let sim = Simulation::new(scene, Model::choose(scene), RunOptions::from_scene(scene)).unwrap();
    let mut progress = progress.unwrap_or_else(|| sim.start());
    let mut frames = Vec::new();
    let calls = Cell::new(0);
    let outcome = sim
        .advance(
            &mut progress,
            |f, _| {
                frames.push(Frame {
                    t: f.t,
                    x: triples(f.x),
                    v: triples(f.v),
                    w: triples(f.w),
                });
                Ok(())
            },
            || {
                calls.set(calls.get() + 1);
                stop_after.is_some_and(|n| calls.get() > n)
            },
        )
        .unwrap();
    (frames, progress, outcome)
}

fn frames(text: &str) -> Vec<Frame> {
    frames_from(&scene(text), None, None).0
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Positions relative to the centroid.
fn shape(f: &Frame) -> Vec<[f64; 3]> {
    let n = f.x.len() as f64;
    let c = [0, 1, 2].map(|i| f.x.iter().map(|p| p[i]).sum::<f64>() / n);
    f.x.iter()
        .map(|p| [p[0] - c[0], p[1] - c[1], p[2] - c[2]])
        .collect()
}

/// Largest change of any sphere's position relative to the centroid.
fn shape_change(a: &Frame, b: &Frame) -> f64 {
    shape(a)
        .iter()
        .zip(shape(b))
        .map(|(p, q)| distance(*p, q))
        .fold(0.0, f64::max)
}

#[test]
fn one_sphere_falls_at_minus_one() {
    let f = frames(
        "[physics]\ninertia = \"overdamped\"\n[run]\nt_end = 10.0\n\
         [[particle]]\nposition = [0.0, 0.0, 0.0]\n",
    );
    assert_eq!(f.len(), 11);
    for frame in &f {
        // Constant velocity −1: every Runge–Kutta stage is exact, so only
        // rounding of t (≤ 11 steps of O(1)) separates z from −t.
        assert!((frame.x[0][2] + frame.t).abs() < 1e-12, "{frame:?}");
        assert_eq!(frame.v[0], [0.0, 0.0, -1.0]);
    }
}

/// Both inertial integrators: implicit drag, and Runge–Kutta–Gill with step
/// doubling (the thesis's scheme for its inertial model, explicit in the
/// drag).
#[test]
fn inertial_sphere_reaches_minus_one_on_the_stokes_time() {
    for integrator in ["implicit_drag", "runge_kutta_gill"] {
        inertial_sphere_with(integrator);
    }
}

fn inertial_sphere_with(integrator: &str) {
    // A sphere from rest: St dV/dt = −1 − V, so V(t) = −(1 − e^{−t/St}) and
    // z(t) = −t + St (1 − e^{−t/St}).
    let text = format!(
        "[physics]\ninertia = \"inertial\"\n[run]\nt_end = 0.01\n\
         output_interval = 0.0007177777777777777\ntolerance = 1e-9\n\
         integrator = \"{integrator}\"\n\
         [[particle]]\nposition = [0.0, 0.0, 0.0]\n"
    );
    let s = scene(&text);
    let st = stokes_numbers(&s)[0];
    assert!((st - 0.0007177777777777777).abs() < 1e-18);
    let f = frames(&text);
    for frame in &f {
        let decay = (-frame.t / st).exp();
        let v = -(1.0 - decay);
        let z = -frame.t + st * (1.0 - decay);
        // Position errors are controlled to 1e-9 per step (a few hundred
        // steps); velocities follow from positions over steps ~St, so they
        // carry the position tolerance divided by the step, ~1e-5.
        assert!(
            (frame.x[0][2] - z).abs() < 1e-7,
            "{integrator}: z {} vs {z}",
            frame.x[0][2]
        );
        assert!(
            (frame.v[0][2] - v).abs() < 1e-4,
            "{integrator}: v {} vs {v}",
            frame.v[0][2]
        );
    }
    // After 13.9 Stokes times the sphere is at terminal speed to 1e-6.
    assert!((f.last().unwrap().v[0][2] + 1.0).abs() < 1e-4);
}

#[test]
fn pair_at_45_degrees_keeps_its_separation_and_tilts_3_67_degrees() {
    let r = 4.0 / 2f64.sqrt();
    let f = frames(&format!(
        "[physics]\ninertia = \"overdamped\"\nrotation = true\n[run]\nt_end = 50.0\n\
         output_interval = 10.0\n[[particle]]\nposition = [0.0, 0.0, 0.0]\n\
         [[particle]]\nposition = [{r:?}, 0.0, {r:?}]\n"
    ));
    for frame in &f {
        // Both spheres have the same velocity by symmetry, so every stage
        // moves them alike: the separation changes only by rounding of
        // O(50) position updates of size O(1).
        assert!((distance(frame.x[0], frame.x[1]) - 4.0).abs() < 1e-12);
        let v = frame.v[0];
        let tilt = (v[0] / v[2]).atan().to_degrees().abs();
        // docs/MODEL.md §9 gives 3.67° (rounded to two decimals).
        assert!((tilt - 3.67).abs() < 0.005, "tilt {tilt}");
        // Rotation sense of §9: |ω| = 3 sin θ / (4 r²) to the RPY far form's
        // accuracy at r = 4 (the exact two-sphere value differs at O(r⁻⁴)).
        let w = frame.w[0][1].abs();
        assert!((w - 3.0 * (0.5f64).sqrt() / 64.0).abs() < 1e-3, "ω {w}");
    }
}

#[test]
fn three_on_a_vertical_line_split_into_a_pair_and_a_straggler() {
    let f = frames(
        "[physics]\ninertia = \"overdamped\"\n[run]\nt_end = 60.0\noutput_interval = 60.0\n\
         [[particle]]\nposition = [0.0, 0.0, 0.0]\n[[particle]]\nposition = [0.0, 0.0, 4.0]\n\
         [[particle]]\nposition = [0.0, 0.0, 8.0]\n",
    );
    let end = f.last().unwrap();
    let lower_gap = end.x[1][2] - end.x[0][2];
    let upper_gap = end.x[2][2] - end.x[1][2];
    // The middle sphere catches the bottom one (gap below 4, down to contact)
    // while the top one is left behind (gap above 4).
    assert!(lower_gap < 3.0, "lower gap {lower_gap}");
    assert!(upper_gap > 5.0, "upper gap {upper_gap}");
}

#[test]
fn three_on_a_horizontal_line_middle_leads_and_outer_pair_closes_in() {
    let f = frames(
        "[physics]\ninertia = \"overdamped\"\n[run]\nt_end = 13.0\noutput_interval = 13.0\n\
         [[particle]]\nposition = [-4.0, 0.0, 0.0]\n[[particle]]\nposition = [0.0, 0.0, 0.0]\n\
         [[particle]]\nposition = [4.0, 0.0, 0.0]\n",
    );
    let end = f.last().unwrap();
    assert!(end.x[1][2] < end.x[0][2] - 0.1, "{end:?}");
    assert!(end.x[2][0] - end.x[0][0] < 8.0 - 0.01, "{end:?}");
}

/// Horizontal regular polygons keep their shape; each sphere rotates so
/// that its surface on the side of the others' centroid moves down
/// (thesis figs. 13, 18: "toward the others").
fn assert_polygon_keeps_shape_and_rotates_inward(corners: usize) {
    let side = 4.0;
    let radius = side / (2.0 * (std::f64::consts::PI / corners as f64).sin());
    let mut text = "[physics]\ninertia = \"overdamped\"\nrotation = true\n[run]\nt_end = 30.0\n\
                    output_interval = 10.0\n"
        .to_string();
    for k in 0..corners {
        let phi = 2.0 * std::f64::consts::PI * k as f64 / corners as f64;
        text += &format!(
            "[[particle]]\nposition = [{:?}, {:?}, 0.0]\n",
            radius * phi.cos(),
            radius * phi.sin()
        );
    }
    let f = frames(&text);
    let first = &f[0];
    for frame in &f {
        // By symmetry every sphere moves alike up to rounding; a drift of the
        // shape above 1e-9 (≫ 30 steps × 1e-16) would be a broken symmetry.
        assert!(shape_change(first, frame) < 1e-9, "{frame:?}");
        for (x, w) in shape(frame).iter().zip(&frame.w) {
            let inward = [-x[0], -x[1], 0.0];
            // Velocity of the inward surface point: ω × d̂ (z component).
            let down = w[0] * inward[1] - w[1] * inward[0];
            assert!(down < -1e-4, "ω {w:?} at {x:?}");
        }
    }
}

#[test]
fn horizontal_triangle_keeps_its_shape_and_rotates_toward_the_others() {
    assert_polygon_keeps_shape_and_rotates_inward(3);
}

#[test]
fn horizontal_square_keeps_its_shape_and_rotates_toward_the_others() {
    assert_polygon_keeps_shape_and_rotates_inward(4);
}

fn vertical_square(raise: f64) -> String {
    format!(
        "[physics]\ninertia = \"overdamped\"\n[run]\nt_end = 420.0\noutput_interval = 1.0\n\
         [[particle]]\nposition = [-2.0, 0.0, -2.0]\n[[particle]]\nposition = [2.0, 0.0, -2.0]\n\
         [[particle]]\nposition = [-2.0, 0.0, {:?}]\n[[particle]]\nposition = [2.0, 0.0, 2.0]\n",
        2.0 + raise
    )
}

#[test]
fn vertical_square_orbits_periodically_and_breaks_up_when_displaced() {
    let f = frames(&vertical_square(0.0));
    // The upper pair (2, 3) overtakes the lower pair (0, 1) …
    let passed = f
        .iter()
        .position(|fr| fr.x[2][2] < fr.x[0][2])
        .expect("overtakes");
    // … and the square returns to its starting shape: the first return after
    // the passing, where the shape changes least.
    let (back, change) = f[passed..]
        .iter()
        .map(|fr| (fr.t, shape_change(&f[0], fr)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    let widest = f
        .iter()
        .map(|fr| shape_change(&f[0], fr))
        .fold(0.0, f64::max);
    // Back to within 2% of the largest excursion (frames are 1 apart, so the
    // closest frame misses the return by up to half a time unit).
    assert!(
        change < 0.02 * widest,
        "returns at t = {back} to {change} (widest {widest})"
    );
    assert!((150.0..300.0).contains(&back), "period {back}");

    // Raising one sphere by 0.1 breaks it: two lead, two straggle, and the
    // group spreads far beyond the square's size.
    let g = frames(&vertical_square(0.1));
    let end = g.last().unwrap();
    let mut z: Vec<f64> = end.x.iter().map(|p| p[2]).collect();
    z.sort_by(f64::total_cmp);
    assert!(z[3] - z[0] > 30.0, "spread {z:?}");
    let undisturbed = f.last().unwrap();
    let spread: f64 = undisturbed.x.iter().map(|p| p[2]).fold(f64::MIN, f64::max)
        - undisturbed.x.iter().map(|p| p[2]).fold(f64::MAX, f64::min);
    assert!(
        spread < 8.0,
        "the undisturbed square stays together: {spread}"
    );
}

#[test]
fn planar_motion_stays_in_the_xz_plane() {
    let f = frames(
        "[physics]\ninertia = \"overdamped\"\ntwo_dimensional = true\nrotation = true\n\
         [run]\nt_end = 20.0\noutput_interval = 20.0\n\
         [[cloud]]\ncount = 12\ncloud_radius = 12.0\nseed = 3\n",
    );
    for frame in &f {
        assert!(frame.x.iter().all(|p| p[1] == 0.0));
        assert!(frame.v.iter().all(|v| v[1] == 0.0));
        assert!(frame.w.iter().all(|w| w[0] == 0.0 && w[2] == 0.0));
    }
}

/// Largest position difference between the inertial and the overdamped
/// vertical square after 100 time units, at Reynolds number `re`.
fn inertial_lag(re: f64) -> (f64, f64) {
    let text = |inertia: &str| {
        format!(
            "[fluid]\nreynolds = {re:?}\n[physics]\ninertia = \"{inertia}\"\n[run]\n\
             t_end = 100.0\noutput_interval = 100.0\ntolerance = 1e-8\n\
             [[lattice]]\ncounts = [2, 1, 2]\nspacing = 4.0\n"
        )
    };
    let a = frames(&text("overdamped"));
    let b = frames(&text("inertial"));
    let st = stokes_numbers(&scene(&text("inertial")))[0];
    let lag = a
        .last()
        .unwrap()
        .x
        .iter()
        .zip(&b.last().unwrap().x)
        .map(|(p, q)| distance(*p, *q))
        .fold(0.0, f64::max);
    (lag, st)
}

#[test]
fn inertial_and_overdamped_runs_differ_by_order_stokes() {
    let (lag, st) = inertial_lag(0.0038);
    // The inertial spheres lag by about the distance covered while their
    // velocity relaxes, St · |U| with |U| ≈ 1.75: O(St), not o(St) or O(1).
    assert!(lag > 0.1 * st && lag < 5.0 * st, "lag {lag}, St {st}");
    // Ten times the Stokes number, ten times the lag (to 20%: the O(St²)
    // terms are 1% of it at St ≈ 7e-3).
    let (lag10, st10) = inertial_lag(0.038);
    let ratio = (lag10 / lag) / (st10 / st);
    assert!((ratio - 1.0).abs() < 0.2, "lag ratio {ratio}");
}

#[test]
fn resumed_run_repeats_the_uninterrupted_run_exactly() {
    for inertia in ["overdamped", "inertial"] {
        let s = scene(&format!(
            "[physics]\ninertia = \"{inertia}\"\nrotation = true\n[run]\nt_end = 30.0\n\
             output_interval = 1.0\n[[cloud]]\ncount = 8\ncloud_radius = 8.0\nseed = 5\n"
        ));
        let (whole, _, outcome) = frames_from(&s, None, None);
        assert_eq!(outcome, Outcome::Finished);
        // Stop mid-frame, save the progress as a checkpoint does, resume.
        let (mut first, progress, outcome) = frames_from(&s, None, Some(17));
        assert_eq!(outcome, Outcome::Interrupted);
        let saved = serde_json::to_string(&progress).unwrap();
        let restored: Progress = serde_json::from_str(&saved).unwrap();
        assert_eq!(restored, progress, "the checkpoint round trip is exact");
        let (rest, _, outcome) = frames_from(&s, Some(restored), None);
        assert_eq!(outcome, Outcome::Finished);
        first.extend(rest);
        assert_eq!(first, whole, "{inertia}");
    }
}

/// The same with the tree, whose tree is kept over steps: a resumed run
/// rebuilds it from where it was built, so the run repeats to the bit.
#[test]
fn resumed_run_on_the_tree_repeats_the_uninterrupted_run_exactly() {
    let s = scene(
        "[physics]\ninertia = \"overdamped\"\n[solver]\nfar_field = \"tree\"\naccuracy = 1e-2\n\
         [run]\nt_end = 0.6\noutput_interval = 0.05\ntolerance = 1e-3\n\
         [[cloud]]\ncount = 400\ncloud_radius = 16.0\nmin_gap = 0.1\nseed = 2\n",
    );
    let (whole, end, outcome) = frames_from(&s, None, None);
    assert_eq!(outcome, Outcome::Finished);
    let steps = end.steps.accepted as usize;
    let (mut first, progress, outcome) = frames_from(&s, None, Some(steps / 2));
    assert_eq!(outcome, Outcome::Interrupted);
    let restored: Progress =
        serde_json::from_str(&serde_json::to_string(&progress).unwrap()).unwrap();
    let (rest, _, outcome) = frames_from(&s, Some(restored), None);
    assert_eq!(outcome, Outcome::Finished);
    first.extend(rest);
    assert_eq!(first, whole);
}

/// A kept tree is rebuilt once the spheres have moved too far for it (here
/// the cloud stretched to twice its height, which its cells' lists no
/// longer fit), the anchor moves to where it was rebuilt, and a second
/// system given that anchor (a resumed run) builds the same tree: the same
/// velocities to the bit.
#[test]
fn a_kept_tree_is_rebuilt_when_needed_and_again_from_its_anchor() {
    use sediment::dynamics::system::System;
    use sediment::operator::Blocks;
    use sediment::operator::far_field::FarFieldChoice;
    use sediment::solver::LinearOperator;
    let s = scene(
        "[solver]\nfar_field = \"tree\"\naccuracy = 1e-3\n\
         [[cloud]]\ncount = 2000\ncloud_radius = 30.0\nseed = 4\n",
    );
    let blocks = Blocks::Translation;
    let weights = s.weights();
    let system = || {
        let (far_field, first) =
            FarFieldChoice::choose(&s.particles, blocks, &s.solver, &[&weights]);
        System::new(&s, far_field, first)
    };
    let run = system();
    let start = s.particles.positions();
    let mut anchor = None;
    let (_, rebuilt) = run.step_tree(&start, blocks, &mut anchor).unwrap();
    assert!(
        !rebuilt && anchor.is_none(),
        "the first tree serves the start"
    );
    let stretched: Vec<f64> = start
        .iter()
        .enumerate()
        .map(|(i, v)| if i % 3 == 2 { 2.0 * v } else { *v })
        .collect();
    let (tree, rebuilt) = run.step_tree(&stretched, blocks, &mut anchor).unwrap();
    assert!(rebuilt, "the stretched cloud needs a new tree");
    assert_eq!(anchor.as_deref(), Some(&stretched[..]));
    let resumed = system();
    let mut again = anchor.clone();
    let (same, rebuilt) = resumed.step_tree(&stretched, blocks, &mut again).unwrap();
    assert!(!rebuilt && again == anchor);
    let p = run.particles(&stretched);
    let velocities = |t: &sediment::operator::TreeMobility| {
        let mut u = vec![0.0; weights.len()];
        t.refit(&p).apply(&weights, &mut u);
        u
    };
    assert_eq!(velocities(&tree), velocities(&same));
}

/// Reliability 2, finding 8: a checkpoint's state is checked against the
/// run before it is resumed: its model and size, finite values, a positive
/// step, a time that fits its frame counter.
#[test]
fn a_saved_state_that_cannot_continue_the_run_is_refused() {
    use sediment::dynamics::simulation::State;
    let scene = Scene::parse(
        "[physics]\ninertia = \"overdamped\"\n[run]\noutput_interval = 2.0\n\
         [[lattice]]\ncounts = [2, 1, 2]\nspacing = 4.0\n",
        Path::new("square.toml"),
    )
    .unwrap();
    let simulation = Simulation::new(
        &scene,
        Model::choose(&scene),
        RunOptions::from_scene(&scene),
    )
    .unwrap();
    // A state as a checkpoint holds it: after frame 0 (t = 0, next frame 1).
    let mut good = simulation.start();
    good.next_frame = 1;
    assert_eq!(simulation.check_resumable(&good), Ok(()));
    let refused = |edit: &dyn Fn(&mut sediment::dynamics::simulation::Progress), words: &str| {
        let mut p = good.clone();
        edit(&mut p);
        let why = simulation.check_resumable(&p).unwrap_err();
        assert!(why.contains(words), "{why}");
    };
    refused(
        &|p| p.state = State::Overdamped { x: vec![0.0; 9] },
        "9 positions",
    );
    refused(&|p| p.h = 0.0, "step");
    refused(&|p| p.h = f64::NAN, "step");
    refused(&|p| p.t = 7.0, "frame counter");
    refused(&|p| p.next_frame = 0, "frame counter");
    refused(
        &|p| {
            if let State::Overdamped { x } = &mut p.state {
                x[4] = f64::INFINITY;
            }
        },
        "not finite",
    );
}

/// The steps accepted and the final frame of `text`, which has a `[run]`
/// table, run with `integrator`.
fn run_with(text: &str, integrator: &str) -> (u64, Frame) {
    let s = scene(&text.replacen(
        "[run]\n",
        &format!("[run]\nintegrator = \"{integrator}\"\n"),
        1,
    ));
    let (frames, progress, outcome) = frames_from(&s, None, None);
    assert_eq!(outcome, Outcome::Finished);
    (progress.steps.accepted, frames.last().unwrap().clone())
}

/// Issue 15, contacts that do not set the step: a heavy sphere catches up
/// with a light one below it and the two fall on in contact. An explicit
/// step must resolve the spring's relaxation time ~ 1/(k m), so
/// Dormand–Prince takes about ten times the steps at ten times the
/// stiffness; the Rosenbrock–W method, contacts linearly implicit, takes
/// about as many at either (on this machine: 683 and 6773 steps against 23
/// and 21). At each k both end in the same state, to the global error of
/// the steps at tolerance 1e-5.
#[test]
fn contacts_do_not_set_the_rosenbrock_step() {
    let pair = |k: f64| {
        format!(
            "[physics]\ninertia = \"overdamped\"\nstiffness = {k:?}\n\
             [[particle]]\nposition = [0.0, 0.0, 0.0]\ndensity_ratio = 1.2\n\
             [[particle]]\nposition = [0.0, 0.0, 2.05]\ndensity_ratio = 3.0\n\
             [run]\nt_end = 3.0\noutput_interval = 3.0\ntolerance = 1e-5"
        )
    };
    let mut steps = Vec::new();
    for k in [1e3, 1e4] {
        let (explicit, a) = run_with(&pair(k), "dormand_prince");
        let (implicit, b) = run_with(&pair(k), "rosenbrock_w");
        // In contact at the end (δ > 0), and the same state from both: the
        // global error of about a hundred steps at tolerance 1e-5.
        assert!(distance(a.x[0], a.x[1]) < 2.0, "k = {k}: not in contact");
        for s in 0..2 {
            let d = distance(a.x[s], b.x[s]);
            assert!(d < 1e-3, "k = {k}: sphere {s} differs by {d}");
        }
        steps.push((explicit, implicit));
    }
    let (dp, ros) = (
        (steps[1].0 as f64) / (steps[0].0 as f64),
        (steps[1].1 as f64) / (steps[0].1 as f64),
    );
    assert!(
        dp > 5.0,
        "Dormand–Prince steps grew only {dp}× with k: {steps:?}"
    );
    assert!(
        ros < 1.5,
        "Rosenbrock–W steps grew {ros}× with k: {steps:?}"
    );
}

/// Issue 15, work matched to accuracy: the third-order pairs keep the
/// trajectory within the step tolerance. Three spheres on a horizontal
/// line (thesis §4.3; smooth, no contact) against Dormand–Prince at
/// tolerance 1e-12: after n accepted steps at tolerance τ the error is at
/// most n τ (each step's local error is within τ, and the motion does not
/// amplify errors over this span: the spheres fall nearly together).
#[test]
fn third_order_pairs_keep_the_trajectory_within_the_step_tolerance() {
    let line = |tolerance: f64| {
        format!(
            "[physics]\ninertia = \"overdamped\"\n\
             [[particle]]\nposition = [-4.0, 0.0, 0.0]\n[[particle]]\nposition = [0.0, 0.0, 0.0]\n\
             [[particle]]\nposition = [4.0, 0.0, 0.0]\n\
             [run]\nt_end = 20.0\noutput_interval = 20.0\ntolerance = {tolerance:e}"
        )
    };
    let (_, reference) = run_with(&line(1e-12), "dormand_prince");
    for integrator in ["bogacki_shampine", "rosenbrock_w"] {
        let tolerance = 1e-6;
        let (steps, end) = run_with(&line(tolerance), integrator);
        let error = (0..3)
            .map(|s| distance(end.x[s], reference.x[s]))
            .fold(0.0, f64::max);
        assert!(
            error <= steps as f64 * tolerance,
            "{integrator}: error {error:e} after {steps} steps"
        );
        // And the error is not trivially small: these are third-order steps.
        assert!(error > 1e-12, "{integrator}: error {error:e}");
    }
}

/// Issue 15, inertial clouds: the implicit-drag solves stop where their
/// residual cannot move the positions by a tenth of the step tolerance
/// (docs/MODEL.md §6), and the trajectory stays within the step tolerance
/// of the same run with every solve exact (dense LU): after n accepted
/// steps at tolerance τ the two differ by at most n τ (each step's local
/// error, solves included, within τ; a settling cloud over two of its
/// Stokes times does not amplify errors).
#[test]
fn inertial_solves_matched_to_the_step_keep_the_trajectory_within_its_tolerance() {
    let cloud = |method: &str| {
        format!(
            "[fluid]\nreynolds = 0.5294117647058824\n[physics]\ninertia = \"inertial\"\n\
             [solver]\nmethod = \"{method}\"\n\
             [[cloud]]\ncount = 30\ncloud_radius = 7.0\nmin_gap = 0.5\nseed = 3\n\
             [run]\nt_end = 0.2\noutput_interval = 0.2\ntolerance = 1e-5"
        )
    };
    let (_, exact) = run_with(&cloud("lu"), "implicit_drag");
    let (steps, matched) = run_with(&cloud("gmres"), "implicit_drag");
    let error = (0..30)
        .map(|s| distance(matched.x[s], exact.x[s]))
        .fold(0.0, f64::max);
    assert!(
        error <= steps as f64 * 1e-5,
        "error {error:e} after {steps} steps"
    );
}

/// Issue 15 (thesis fidelity): a run without contacts whose spheres run
/// into each other stops, and says that contacts are off rather than
/// blaming springs it does not have.
#[test]
fn a_run_without_contacts_that_collides_says_contacts_are_off() {
    let s = scene(
        "[physics]\ninertia = \"overdamped\"\ncontacts = false\n\
         [[particle]]\nposition = [0.0, 0.0, 0.0]\ndensity_ratio = 1.2\n\
         [[particle]]\nposition = [0.0, 0.0, 2.5]\ndensity_ratio = 3.0\n\
         [run]\nt_end = 20.0\noutput_interval = 20.0\n",
    );
    let sim = Simulation::new(&s, Model::choose(&s), RunOptions::from_scene(&s)).unwrap();
    let mut progress = sim.start();
    let e = sim
        .advance(&mut progress, |_, _| Ok(()), || false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("contacts are off"), "{e}");
    assert!(!e.contains("springs"), "{e}");
}

/// Issue 15, work per step matched to the accuracy: with contacts on,
/// `auto` takes Bogacki–Shampine before any spheres touch at step
/// tolerances from `LOW_ORDER_FROM_TOLERANCE` (1e-3) on, and
/// Dormand–Prince below it; three spheres apart, none ever touching.
#[test]
fn auto_takes_the_lower_order_before_contacts_at_loose_tolerances() {
    let text = |tolerance: f64| {
        format!(
            "[physics]\ninertia = \"overdamped\"\n\
             [[particle]]\nposition = [0.0, 0.0, 0.0]\n\
             [[particle]]\nposition = [6.0, 0.0, 1.0]\n\
             [[particle]]\nposition = [0.0, 7.0, -1.0]\n\
             [run]\nt_end = 20.0\noutput_interval = 20.0\ntolerance = {tolerance:e}\n"
        )
    };
    for (tolerance, low_order) in [(1e-2, true), (1e-3, true), (1e-4, false), (1e-6, false)] {
        let s = scene(&text(tolerance));
        let (_, progress, outcome) = frames_from(&s, None, None);
        assert_eq!(outcome, Outcome::Finished);
        let steps = &progress.steps;
        assert_eq!(steps.rosenbrock, 0);
        let expected = if low_order { steps.accepted } else { 0 };
        assert_eq!(
            steps.bogacki_shampine, expected,
            "tolerance {tolerance:e}: {} of {} steps Bogacki–Shampine",
            steps.bogacki_shampine, steps.accepted
        );
    }
}

/// Issue 15: `auto` hands a lasting contact to the Rosenbrock–W method. In
/// scenarios/triangle_vertical.toml (thesis §5) the lower pair comes into
/// contact and stays; Dormand–Prince alone is then held to the springs'
/// relaxation time, `auto` is not, and both end in the same state (to the
/// global error of their steps at the default tolerance 1e-6).
#[test]
fn auto_takes_lasting_contacts_implicitly() {
    let text = include_str!("../scenarios/triangle_vertical.toml");
    let (explicit, a) = run_with(text, "dormand_prince");
    let (auto, b) = run_with(text, "auto");
    assert!(
        auto * 10 < explicit,
        "auto took {auto} steps, Dormand–Prince {explicit}"
    );
    for s in 0..3 {
        let d = distance(a.x[s], b.x[s]);
        assert!(d < 1e-3, "sphere {s} differs by {d}");
    }
    assert!(
        (distance(b.x[0], b.x[1]) - 2.0).abs() < 1e-2,
        "the pair touches"
    );
}
