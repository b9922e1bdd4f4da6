//! The floor's validation (docs/VALIDATION.md, "The floor"): one sphere's
//! mobilities against the exact solutions and the far series, a sphere
//! settling onto the floor against its exact approach, the pair whose
//! rotation the floor reverses, and a cloud landing and spreading.

use super::write;
use crate::plot::{LinePlot, Series};
use plotters::prelude::SeriesLabelPosition;
use sediment::error::Error;
use sediment::scene::Scene;
use sediment::validation::floor::{
    approach_against_exact, brenner_normal_mobility, far_series, model_mobilities,
    side_by_side_near_floor,
};
use sediment::validation::parallel_wall::oneill_parallel_mobility;
use sediment::validation::trajectories;
use std::fmt::Write as _;
use std::path::Path;

/// Heights of the single-sphere table, in radii: the points docs/MODEL.md
/// §11 quotes (cosh α for α = 1, 2) among a spread from near contact out.
const HEIGHTS: [f64; 12] = [
    1.05, 1.1, 1.2, 1.3, 1.543, 2.0, 2.5, 3.0, 3.7622, 5.0, 10.0, 20.0,
];

/// Heights of the side-by-side pair (distance 6) above the floor.
const PAIR_HEIGHTS: [f64; 8] = [2.0, 2.5, 3.0, 4.0, 6.0, 10.0, 20.0, 50.0];

pub fn validate_floor(out: &Path) -> Result<(), Error> {
    single_sphere(out)?;
    approach(out)?;
    pair(out)?;
    cloud_landing(out)
}

fn single_sphere(out: &Path) -> Result<(), Error> {
    let mut csv = String::from(
        "h_over_a,model_normal,brenner_normal,normal_excess,lorentz_series,\
         model_parallel,oneill_parallel,parallel_excess,faxen_series\n",
    );
    let (mut model_n, mut exact_n, mut model_p, mut exact_p, mut faxen) =
        (vec![], vec![], vec![], vec![], vec![]);
    for h in HEIGHTS {
        let (normal, parallel) = model_mobilities(h, 1.0);
        let exact = brenner_normal_mobility(h);
        let exact_parallel = oneill_parallel_mobility(h);
        let (lorentz, fax) = far_series(1.0 / h);
        let _ = writeln!(
            csv,
            "{h},{normal:.6},{exact:.6},{:.4},{lorentz:.6},{parallel:.6},{exact_parallel:.6},{:.4},\
             {fax:.6}",
            normal / exact - 1.0,
            parallel / exact_parallel - 1.0
        );
        model_n.push((h, normal));
        exact_n.push((h, exact));
        model_p.push((h, parallel));
        exact_p.push((h, exact_parallel));
        faxen.push((h, fax));
    }
    write(&out.join("floor_sphere.csv"), &csv)?;
    LinePlot {
        title: "One sphere near the floor: mobility / free mobility".into(),
        x_label: "h / a (centre height over radius)".into(),
        y_label: "mobility / free mobility".into(),
        log_x: true,
        log_y: false,
        series: vec![
            Series::new("normal, RPY-Blake (model)", model_n),
            Series::new("normal, exact (Brenner 1961)", exact_n).dashed(),
            Series::new("parallel, RPY-Blake (model)", model_p),
            Series::new("parallel, exact (O'Neill 1964)", exact_p).dashed(),
            Series::new("parallel, Faxén series", faxen).dashed(),
        ],
        legend: SeriesLabelPosition::LowerRight,
    }
    .save(&out.join("floor_sphere"))?;
    Ok(())
}

fn approach(out: &Path) -> Result<(), Error> {
    let text = include_str!("../../../scenarios/floor_sphere_approach.toml");
    let scene = Scene::parse(text, Path::new("scenarios/floor_sphere_approach.toml"))?;
    let frames = approach_against_exact(&scene)?;
    let mut csv = String::from("t,h_run,h_exact,difference\n");
    let mut worst = 0.0f64;
    for &(t, run, exact) in &frames {
        let _ = writeln!(csv, "{t},{run:.9},{exact:.9},{:.2e}", run - exact);
        worst = worst.max((run - exact).abs());
    }
    write(&out.join("floor_approach.csv"), &csv)?;
    show!(
        "floor: a sphere settling from h = 10 follows the exact approach to {worst:.1e} a over \
         {} frames before contact",
        frames.len()
    );
    LinePlot {
        title: "A sphere settling onto the floor from h = 10".into(),
        x_label: "t".into(),
        y_label: "h (centre height, radii)".into(),
        log_x: false,
        log_y: false,
        series: vec![
            Series::new("run", frames.iter().map(|&(t, run, _)| (t, run)).collect()),
            Series::new(
                "exact, t = ∫ dh / μ⊥(h)",
                frames.iter().map(|&(t, _, exact)| (t, exact)).collect(),
            )
            .dashed(),
        ],
        legend: SeriesLabelPosition::UpperRight,
    }
    .save(&out.join("floor_approach"))?;
    Ok(())
}

fn pair(out: &Path) -> Result<(), Error> {
    let (free, _) = side_by_side_near_floor(6.0, None)?;
    let mut csv = String::from("h,spin_left,spin_left_free,sideways_left\n");
    for h in PAIR_HEIGHTS {
        let (spin, sideways) = side_by_side_near_floor(6.0, Some(h))?;
        let _ = writeln!(csv, "{h},{spin:.6},{free:.6},{sideways:.6}");
    }
    write(&out.join("floor_pair.csv"), &csv)?;
    let (near, _) = side_by_side_near_floor(6.0, Some(2.0))?;
    show!(
        "floor: side-by-side pair at distance 6, left sphere's ω_y {near:.5} at h = 2 against \
         {free:.5} in unbounded fluid (the floor reverses its sense)"
    );
    Ok(())
}

/// Frames of the landing cloud kept for its spreading radius.
const LANDING_END: f64 = 30.0;

fn cloud_landing(out: &Path) -> Result<(), Error> {
    let text = include_str!("../../../scenarios/floor_cloud_1000.toml");
    let mut scene = Scene::parse(text, Path::new("scenarios/floor_cloud_1000.toml"))?;
    scene.run.t_end = LANDING_END;
    let frames = trajectories(&scene)?;
    let mut csv = String::from("t,horizontal_rms_radius,height_of_centroid,lowest_gap\n");
    let (mut radius, mut height) = (vec![], vec![]);
    for frame in &frames {
        let n = frame.len() as f64;
        let t = frame[0].0;
        let (cx, cy, cz) = frame.iter().fold((0.0, 0.0, 0.0), |(x, y, z), (_, p)| {
            (x + p[0] / n, y + p[1] / n, z + p[2] / n)
        });
        let rms = (frame
            .iter()
            .map(|(_, p)| (p[0] - cx).powi(2) + (p[1] - cy).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        let lowest = frame
            .iter()
            .map(|(_, p)| p[2] - 1.0)
            .fold(f64::MAX, f64::min);
        let _ = writeln!(csv, "{t},{rms:.4},{cz:.4},{lowest:.4}");
        radius.push((t, rms));
        height.push((t, cz));
    }
    write(&out.join("floor_cloud_landing.csv"), &csv)?;
    LinePlot {
        title: "1000 spheres landing on the floor".into(),
        x_label: "t".into(),
        y_label: "radii".into(),
        log_x: false,
        log_y: false,
        series: vec![
            Series::new("horizontal RMS radius of the spheres", radius),
            Series::new("height of the centroid", height),
        ],
        legend: SeriesLabelPosition::UpperRight,
    }
    .save(&out.join("floor_cloud_landing"))?;
    Ok(())
}
