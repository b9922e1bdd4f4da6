//! Runs above the floor (docs/MODEL.md §11): a cloud dropped onto it comes
//! to rest on it, held off it by the contact springs.

use sediment::dynamics::model::Model;
use sediment::dynamics::simulation::Progress;
use sediment::dynamics::simulation::{RunOptions, Simulation};
use sediment::scene::Scene;
use std::path::Path;

/// Runs `scene` to its end, handing every frame's velocities to `frame`.
fn run_to_end(scene: &Scene, mut frame: impl FnMut(&[f64])) -> Progress {
    let sim = Simulation::new(scene, Model::choose(scene), RunOptions::from_scene(scene)).unwrap();
    let mut progress = sim.start();
    sim.advance(
        &mut progress,
        |f, _| {
            frame(f.v);
            Ok(())
        },
        || false,
    )
    .unwrap();
    progress
}

/// The target of issue 16: scenarios/floor_cloud_300.toml, 300 spheres
/// dropped onto the floor, runs to rest with no sphere sinking into the
/// floor by more than a tenth of its radius over any accepted step. At
/// rest each sphere presses on the floor with its weight (1 in scene
/// units) against the spring (k = 1000), an overlap of 1e-3 of its radius,
/// and the speeds fall to round-off; "at rest" is asserted as every speed
/// below 1e-6 single-sphere speeds at the end (a sphere still sliding on
/// the floor moves at ≥ 1e-3).
#[test]
fn a_cloud_dropped_onto_the_floor_comes_to_rest_above_it() {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/floor_cloud_300.toml"
    ));
    let scene = Scene::load(path).unwrap();
    let mut last = Vec::new();
    let progress = run_to_end(&scene, |v| last = v.to_vec());
    let overlap = progress.work.max_floor_overlap;
    assert!(
        overlap > 0.0 && overlap < 0.1,
        "largest overlap with the floor {overlap}"
    );
    let fastest = last
        .chunks_exact(3)
        .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
        .fold(0.0, f64::max);
    assert!(fastest < 1e-6, "still moving at {fastest}");
    let heights: Vec<f64> = progress
        .state
        .positions()
        .chunks_exact(3)
        .map(|x| x[2])
        .collect();
    assert!(
        heights.iter().all(|&z| z > 0.9),
        "a sphere sank into the floor"
    );
}

/// A sphere dropped onto one resting on the floor and another landing
/// beside it, at a loose step tolerance (0.2 a): an explicit step's error
/// estimate does not see a contact's onset, and without the onset guard a
/// step overshot into the floor by 29% of a radius (measured). With it the
/// steps that end past an onset by more than 2% of the radius are rejected
/// and shrunk, and no overlap exceeds 5% (measured 1.4%, Bogacki–Shampine
/// throughout: the explicit steps whose estimates miss onsets; under
/// `auto` the Rosenbrock–W steps of the lasting contacts at this loose a
/// tolerance let the lower sphere sink 9% of its radius into the floor,
/// within the 0.2 a asked per step).
#[test]
fn steps_past_a_contact_s_onset_are_rejected_at_a_loose_tolerance() {
    let text = "[run]\nt_end = 30.0\noutput_interval = 1.0\ntolerance = 0.2\n\
                integrator = \"bogacki_shampine\"\n\
                [domain]\nfloor = 0.0\n\
                [[particle]]\nposition = [0.0, 0.0, 1.0]\n\
                [[particle]]\nposition = [0.4, 0.0, 12.0]\n\
                [[particle]]\nposition = [6.0, 0.0, 8.0]\n";
    let scene = Scene::parse(text, Path::new("drop.toml")).unwrap();
    let progress = run_to_end(&scene, |_| ());
    let work = &progress.work;
    assert!(work.onset_rejections > 0, "the guard never fired");
    assert!(
        work.max_floor_overlap < 0.05 && work.max_overlap < 0.05,
        "overlaps {} (floor) and {} (pairs)",
        work.max_floor_overlap,
        work.max_overlap
    );
}
