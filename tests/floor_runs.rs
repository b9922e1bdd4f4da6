//! Runs above the floor (docs/MODEL.md §11): a cloud dropped onto it comes
//! to rest on it, held off it by the contact springs.

use sediment::dynamics::model::Model;
use sediment::dynamics::simulation::{RunOptions, Simulation};
use sediment::scene::Scene;
use std::path::Path;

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
    let sim = Simulation::new(
        &scene,
        Model::choose(&scene),
        RunOptions::from_scene(&scene),
    )
    .unwrap();
    let mut progress = sim.start();
    let mut last = Vec::new();
    sim.advance(
        &mut progress,
        |frame, _| {
            last = frame.v.to_vec();
            Ok(())
        },
        || false,
    )
    .unwrap();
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
