//! `sediment run` as scripts use it (docs/SCENES.md): the trajectory and
//! summary files, refusal to overwrite, resume after a shorter run and
//! after Ctrl-C, a blow-up that keeps its frames, extra frame formats.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn sediment(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sediment"))
        .args(args)
        .output()
        .expect("run sediment")
}

/// A fresh directory for one test.
fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sediment-run-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn write_scene(dir: &Path, text: &str) -> String {
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap()
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&read(&dir.join("summary.json"))).unwrap()
}

const SQUARE: &str = "[physics]\ninertia = \"overdamped\"\nrotation = true\n\
                      [run]\nt_end = 20.0\noutput_interval = 2.0\n\
                      [[lattice]]\ncounts = [2, 1, 2]\nspacing = 4.0\n";

#[test]
fn run_streams_the_fixed_trajectory_and_a_summary() {
    let dir = temp("basic");
    let scene = write_scene(&dir, SQUARE);
    let out = dir.join("out");
    let o = sediment(&["run", &scene, "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = read(&out.join("trajectory.csv"));
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("t,id,x,y,z,vx,vy,vz,wx,wy,wz"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    // Frames at t = 0, 2, …, 20, four spheres each, ids in order.
    assert_eq!(rows.len(), 11 * 4);
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row.len(), 11);
        assert_eq!(row[0], 2.0 * (k / 4) as f64);
        assert_eq!(row[1], (k % 4) as f64);
    }
    let s = summary(&out);
    for key in [
        "inertia",
        "rotation",
        "model_reason",
        "far_field",
        "integrator",
        "tolerance",
        "steps_accepted",
        "steps_rejected",
        "gmres_iterations",
        "max_overlap",
        "wall_seconds",
    ] {
        assert!(s.get(key).is_some(), "summary lacks {key}: {s}");
    }
    assert_eq!(s["status"], "finished");
    assert_eq!(s["inertia"], "overdamped");
    assert_eq!(s["integrator"], "dormand_prince");
    // The terminal is told what was chosen and why.
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("model Overdamped") && stderr.contains("asked for"));

    // A second run into the same directory is refused, not overwritten.
    let again = sediment(&["run", &scene, "--out", out.to_str().unwrap()]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--resume"));
    assert_eq!(read(&out.join("trajectory.csv")), csv);
}

/// SQUARE run whole into `whole`, and into `part` to `t_end`, then
/// resumed there to the scene's end: returns both directories.
fn whole_and_resumed(name: &str, t_end: &str) -> (PathBuf, PathBuf) {
    let dir = temp(name);
    let scene = write_scene(&dir, SQUARE);
    let (whole, part) = (dir.join("whole"), dir.join("part"));
    assert!(
        sediment(&["run", &scene, "--out", whole.to_str().unwrap()])
            .status
            .success()
    );
    let p = part.to_str().unwrap();
    assert!(
        sediment(&["run", &scene, "--out", p, "--t-end", t_end])
            .status
            .success()
    );
    let last = read(&part.join("trajectory.csv"))
        .lines()
        .last()
        .unwrap()
        .to_owned();
    assert!(last.starts_with(&format!("{t_end}.0,")), "{last}");
    let o = sediment(&["run", &scene, "--out", p, "--resume"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (whole, part)
}

#[test]
fn a_shorter_run_resumed_to_the_end_equals_the_whole_run() {
    let (whole, part) = whole_and_resumed("extend", "8");
    assert_eq!(
        read(&part.join("trajectory.csv")),
        read(&whole.join("trajectory.csv"))
    );
    // A changed scene is not resumed.
    let other = write_scene(
        part.parent().unwrap(),
        &SQUARE.replace("spacing = 4.0", "spacing = 5.0"),
    );
    let o = sediment(&["run", &other, "--out", part.to_str().unwrap(), "--resume"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("differ"));
}

/// Spheres of the interrupted runs: enough, with contacts, for a run of a
/// few seconds.
const INTERRUPTED_SPHERES: usize = 300;

/// The interrupted runs' scene run whole into `whole`, then started again
/// into `cut` (its stderr to `stderr`) and awaited until `frames` frames of
/// it are on disk: returns the scene, both directories and the running child.
fn started_beside_a_whole_run(
    name: &str,
    stderr: Stdio,
    frames: usize,
) -> (String, PathBuf, PathBuf, std::process::Child) {
    let dir = temp(name);
    let scene = write_scene(
        &dir,
        &format!(
            "[physics]\ninertia = \"overdamped\"\n[run]\nt_end = 6.0\noutput_interval = 0.25\n\
             [[cloud]]\ncount = {INTERRUPTED_SPHERES}\ncloud_radius = 25.0\nseed = 2\n"
        ),
    );
    let (whole, cut) = (dir.join("whole"), dir.join("cut"));
    assert!(
        sediment(&["run", &scene, "--out", whole.to_str().unwrap()])
            .status
            .success()
    );
    let child = Command::new(env!("CARGO_BIN_EXE_sediment"))
        .args(["run", &scene, "--out", cut.to_str().unwrap()])
        .stderr(stderr)
        .spawn()
        .unwrap();
    let trajectory = cut.join("trajectory.csv");
    let deadline = Instant::now() + Duration::from_secs(120);
    while std::fs::read_to_string(&trajectory).map_or(0, |t| t.lines().count())
        < 1 + frames * INTERRUPTED_SPHERES
    {
        assert!(Instant::now() < deadline, "no frames appeared");
        std::thread::sleep(Duration::from_millis(10));
    }
    (scene, whole, cut, child)
}

/// `--resume` of the run in `cut` finishes it with the whole run's frames
/// and diagnostics, byte for byte.
fn resume_equals_whole(scene: &str, cut: &Path, whole: &Path) {
    let o = sediment(&["run", scene, "--out", cut.to_str().unwrap(), "--resume"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for file in ["trajectory.csv", "diagnostics.csv"] {
        assert_eq!(read(&cut.join(file)), read(&whole.join(file)), "{file}");
    }
}

#[test]
fn ctrl_c_leaves_a_run_that_resumes_to_the_same_trajectory() {
    let (scene, whole, cut, child) = started_beside_a_whole_run("interrupt", Stdio::piped(), 3);
    // A few frames are written: interrupt as a terminal's Ctrl-C would.
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success(),
        "the run ended before the interrupt: {stderr}"
    );
    assert!(stderr.contains("--resume"), "{stderr}");
    assert_eq!(summary(&cut)["status"], "interrupted");

    resume_equals_whole(&scene, &cut, &whole);
}

#[test]
fn a_blow_up_stops_with_a_clear_error_and_keeps_its_frames() {
    let dir = temp("blowup");
    // Without contacts a heavy sphere falls through a light one below it.
    let scene = write_scene(
        &dir,
        "[physics]\ninertia = \"overdamped\"\ncontacts = false\n[run]\nt_end = 100.0\n\
         [[particle]]\nposition = [0.0, 0.0, 0.0]\ndensity_ratio = 1.05\n\
         [[particle]]\nposition = [0.0, 0.0, 5.0]\ndensity_ratio = 2.0\n",
    );
    let out = dir.join("out");
    let o = sediment(&["run", &scene, "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("the run stopped at t =") && stderr.contains("overlap"),
        "{stderr}"
    );
    let frames = read(&out.join("trajectory.csv")).lines().count() - 1;
    assert!(
        frames >= 2 * 2,
        "frames before the blow-up are kept: {frames} rows"
    );
    assert_eq!(summary(&out)["status"], "failed");
}

#[test]
fn frames_also_as_extended_xyz_and_vtk() {
    let dir = temp("formats");
    let scene = write_scene(&dir, SQUARE);
    let out = dir.join("out");
    let o = sediment(&[
        "run",
        &scene,
        "--out",
        out.to_str().unwrap(),
        "--format",
        "xyz,vtk",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let xyz = read(&out.join("trajectory.xyz"));
    // 11 frames of a count line, a comment line and four sphere lines.
    assert_eq!(xyz.lines().count(), 11 * 6);
    // OVITO tracks particles by the `id` column, which counts from 0 in
    // the scene's order on every frame.
    assert!(
        xyz.lines()
            .nth(1)
            .unwrap()
            .contains("Properties=species:S:1:id:I:1:pos:R:3:radius:R:1")
    );
    let ids: Vec<&str> = xyz
        .lines()
        .skip(2)
        .take(4)
        .map(|l| l.split(' ').nth(1).unwrap())
        .collect();
    assert_eq!(ids, ["0", "1", "2", "3"]);
    let vtk = read(&out.join("vtk/frame_000010.vtk"));
    for field in [
        "POINTS 4 double",
        "SCALARS id int",
        "SCALARS radius",
        "VECTORS velocity",
        "VECTORS angular_velocity",
    ] {
        assert!(vtk.contains(field), "{field}");
    }
    // The series index lists every frame with its physical time, so
    // ParaView plays the run with the run's clock (the square's frames are
    // two time units apart).
    let series: serde_json::Value =
        serde_json::from_str(&read(&out.join("vtk/frames.vtk.series"))).unwrap();
    assert_eq!(series["file-series-version"], "1.0");
    let files = series["files"].as_array().unwrap();
    assert_eq!(files.len(), 11);
    for (k, file) in files.iter().enumerate() {
        assert_eq!(file["name"], format!("frame_{k:06}.vtk"));
        assert_eq!(file["time"].as_f64().unwrap(), 2.0 * k as f64);
        assert!(
            out.join("vtk")
                .join(file["name"].as_str().unwrap())
                .exists()
        );
    }
}

#[test]
fn kill_9_keeps_every_checkpointed_frame_and_resumes_exactly() {
    let (scene, whole, cut, mut child) = started_beside_a_whole_run("kill9", Stdio::null(), 4);
    let trajectory = cut.join("trajectory.csv");
    child.kill().unwrap(); // SIGKILL: no handler runs, nothing is tidied up.
    let status = child.wait().unwrap();
    assert!(!status.success(), "the run ended before the kill");

    // Every frame the checkpoint counts is complete and parses.
    let checkpoint: serde_json::Value =
        serde_json::from_str(&read(&cut.join("checkpoint.json"))).unwrap();
    let kept = checkpoint["payload"]["saved"]["trajectory_bytes"]
        .as_u64()
        .unwrap() as usize;
    let text = read(&trajectory);
    assert!(text.len() >= kept);
    let lines: Vec<&str> = text[..kept].lines().collect();
    assert_eq!(lines[0], "t,id,x,y,z,vx,vy,vz,wx,wy,wz");
    assert_eq!(
        (lines.len() - 1) % INTERRUPTED_SPHERES,
        0,
        "whole frames only"
    );
    for line in &lines[1..] {
        let fields: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(fields.len(), 11);
    }

    resume_equals_whole(&scene, &cut, &whole);
}

#[test]
fn an_unwritable_output_directory_fails_before_any_work() {
    let dir = temp("unwritable");
    let scene = write_scene(&dir, SQUARE);
    // A regular file where the directory should be: it cannot be created.
    let blocked = dir.join("blocked");
    std::fs::write(&blocked, "not a directory").unwrap();
    let out = blocked.join("out");
    let o = sediment(&["run", &scene, "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("blocked"), "{stderr}");
    // Nothing ran: the model is announced only once the directory is ready.
    assert!(!stderr.contains("sediment run:"), "{stderr}");
}

// Reliability 2: each finding of the hostile try, pinned by a test named
// after what it keeps from happening again.

/// A run of the interrupted runs' cloud into `out`, started and awaited
/// until its first frame is on disk.
fn started_run(dir: &Path, out: &Path) -> (String, std::process::Child) {
    let scene = write_scene(
        dir,
        &format!(
            "[physics]\ninertia = \"overdamped\"\n[run]\nt_end = 60.0\noutput_interval = 0.25\n\
             [[cloud]]\ncount = {INTERRUPTED_SPHERES}\ncloud_radius = 25.0\nseed = 2\n"
        ),
    );
    let child = Command::new(env!("CARGO_BIN_EXE_sediment"))
        .args(["run", &scene, "--out", out.to_str().unwrap()])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    while !Path::new(&out.join("checkpoint.json")).exists() {
        assert!(Instant::now() < deadline, "no checkpoint appeared");
        std::thread::sleep(Duration::from_millis(10));
    }
    (scene, child)
}

#[test]
fn a_second_run_into_a_directory_in_use_is_refused() {
    let dir = temp("locked");
    let out = dir.join("out");
    let (scene, mut child) = started_run(&dir, &out);
    let o = sediment(&["run", &scene, "--out", out.to_str().unwrap(), "--force"]);
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("in use by another sediment run"),
        "{stderr}"
    );
    // The first run's frames are untouched by the refused one.
    let text = read(&out.join("trajectory.csv"));
    assert!(text.starts_with("t,id,x,y,z"));
    assert!(!text.contains('\0'));
}

#[test]
fn a_frame_count_beyond_the_limit_is_refused_before_any_work() {
    let dir = temp("frames");
    let scene = write_scene(&dir, SQUARE);
    let out = dir.join("out");
    for extra in [vec!["--t-end", "1e20"], vec![]] {
        let scene = if extra.is_empty() {
            write_scene(
                &dir,
                &SQUARE.replace("output_interval = 2.0", "output_interval = 1e-300"),
            )
        } else {
            scene.clone()
        };
        let mut args = vec!["run", &scene, "--out", out.to_str().unwrap(), "--force"];
        args.extend(extra);
        let o = sediment(&args);
        assert!(!o.status.success());
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(
            stderr.contains("frames") && stderr.contains("output_interval"),
            "{stderr}"
        );
        assert!(!stderr.contains("done"), "{stderr}");
    }
}

#[test]
fn resuming_past_an_end_off_the_frame_grid_equals_the_whole_run() {
    // t_end = 9 is off the grid of frames every 2: its last frame is at 9,
    // which the whole run does not have.
    let (whole, part) = whole_and_resumed("offgrid", "9");
    assert_eq!(
        read(&part.join("trajectory.csv")),
        read(&whole.join("trajectory.csv"))
    );
}

#[test]
fn sigterm_and_sighup_save_a_checkpoint_and_exit_128_plus_the_signal() {
    for (signal, code) in [("-TERM", 143), ("-HUP", 129), ("-INT", 130)] {
        let (scene, whole, cut, child) =
            started_beside_a_whole_run(&format!("signal{code}"), Stdio::piped(), 3);
        let killed = Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status()
            .unwrap();
        assert!(killed.success());
        let o = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "{signal}: {stderr}");
        assert!(stderr.contains("--resume"), "{stderr}");
        assert_eq!(summary(&cut)["status"], "interrupted");
        resume_equals_whole(&scene, &cut, &whole);
    }
}

#[test]
fn a_stderr_that_cannot_be_written_does_not_panic() {
    let dir = temp("devfull");
    let scene = write_scene(&dir, SQUARE);
    let out = dir.join("out");
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let status = Command::new(env!("CARGO_BIN_EXE_sediment"))
        .args(["run", &scene, "--out", out.to_str().unwrap()])
        .stderr(full)
        .status()
        .unwrap();
    // A panic exits with 101; the run itself must finish.
    assert!(status.success(), "{status}");
    assert_eq!(summary(&out)["status"], "finished");
}

#[test]
fn an_edited_checkpoint_is_refused() {
    let dir = temp("edited");
    let scene = write_scene(&dir, SQUARE);
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    assert!(
        sediment(&["run", &scene, "--out", o, "--t-end", "8"])
            .status
            .success()
    );
    let path = out.join("checkpoint.json");
    let original = read(&path);
    // One flipped digit of the saved state.
    let at = original.find("\"x\":[").unwrap() + 6;
    let mut edited = original.clone().into_bytes();
    edited[at] = if edited[at] == b'1' { b'2' } else { b'1' };
    std::fs::write(&path, &edited).unwrap();
    let r = sediment(&["run", &scene, "--out", o, "--resume"]);
    assert!(!r.status.success());
    assert!(
        String::from_utf8_lossy(&r.stderr).contains("digest"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    // A trajectory changed under the checkpoint so that its length no
    // longer ends a line.
    std::fs::write(&path, &original).unwrap();
    let trajectory = out.join("trajectory.csv");
    let mut text = read(&trajectory).into_bytes();
    let last = text.len() - 1;
    text[last] = b'7';
    std::fs::write(&trajectory, &text).unwrap();
    let r = sediment(&["run", &scene, "--out", o, "--resume"]);
    assert!(!r.status.success());
    assert!(
        String::from_utf8_lossy(&r.stderr).contains("end of a line"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
}

#[test]
fn force_removes_every_file_of_the_replaced_run() {
    let dir = temp("force");
    let scene = write_scene(&dir, SQUARE);
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    assert!(
        sediment(&["run", &scene, "--out", o, "--format", "xyz,vtk"])
            .status
            .success()
    );
    assert!(out.join("vtk/frame_000010.vtk").exists());
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    // Replaced by a shorter run without the extra formats, which fails
    // before its summary would be rewritten... it must leave no old file.
    assert!(
        sediment(&["run", &scene, "--out", o, "--force", "--t-end", "4"])
            .status
            .success()
    );
    assert!(!out.join("trajectory.xyz").exists());
    assert!(!out.join("vtk/frame_000010.vtk").exists());
    assert!(!out.join("vtk/frames.vtk.series").exists());
    assert_eq!(summary(&out)["t_end"], 4.0);
    assert_eq!(
        read(&out.join("notes.txt")),
        "mine",
        "files not of the run stay"
    );
}

#[test]
fn a_run_killed_before_its_first_checkpoint_is_advised_to_use_force() {
    let dir = temp("nocheckpoint");
    let scene = write_scene(&dir, SQUARE);
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("trajectory.csv"), "t,id,x,y,z,vx,vy,vz,wx,wy,wz\n").unwrap();
    let o = out.to_str().unwrap();
    for extra in [None, Some("--resume")] {
        let mut args = vec!["run", &scene, "--out", o];
        args.extend(extra);
        let r = sediment(&args);
        assert!(!r.status.success());
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert!(
            stderr.contains("no checkpoint") && stderr.contains("--force"),
            "{stderr}"
        );
    }
    assert!(
        sediment(&["run", &scene, "--out", o, "--force"])
            .status
            .success()
    );
}

#[test]
fn a_file_size_limit_reports_the_failed_frame_and_leaves_whole_frames() {
    let dir = temp("ulimit");
    let scene = write_scene(
        &dir,
        &SQUARE.replace("output_interval = 2.0", "output_interval = 0.01"),
    );
    let out = dir.join("out");
    // 16 KiB: the trajectory outgrows it after some tens of frames, while
    // the summary still fits.
    let o = Command::new("sh")
        .args([
            "-c",
            &format!(
                "ulimit -f 16; exec {} run {scene} --out {}",
                env!("CARGO_BIN_EXE_sediment"),
                out.display()
            ),
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert_eq!(o.status.code(), Some(1), "killed by a signal? {stderr}");
    assert!(stderr.contains("trajectory.csv"), "{stderr}");
    let text = read(&out.join("trajectory.csv"));
    assert!(text.ends_with('\n'), "a torn last row");
    assert_eq!((text.lines().count() - 1) % 4, 0, "whole frames only");
}

/// `cloud_reynolds` in summary.json (docs/SCENES.md): Re · U_c · R_c from
/// the settling velocities at the start, which an overdamped run writes as
/// its frame 0; above 0.1 the run warns.
#[test]
fn a_cloud_beyond_stokes_flow_is_reported_and_warned_about() {
    let dir = temp("cloudre");
    let scene = write_scene(
        &dir,
        "[physics]\ninertia = \"overdamped\"\n[run]\nt_end = 0.1\noutput_interval = 0.1\n\
         [[cloud]]\ncount = 500\ncloud_radius = 20.0\nseed = 9\n",
    );
    let out = dir.join("out");
    let o = sediment(&["run", &scene, "--out", out.to_str().unwrap()]);
    assert!(o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("warning: the cloud's Reynolds number"),
        "{stderr}"
    );
    let rows: Vec<Vec<f64>> = read(&out.join("trajectory.csv"))
        .lines()
        .skip(1)
        .take(500)
        .map(|r| r.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let mean = |c: usize| rows.iter().map(|r| r[c]).sum::<f64>() / 500.0;
    let (cx, cy, cz) = (mean(2), mean(3), mean(4));
    let msd = rows
        .iter()
        .map(|r| (r[2] - cx).powi(2) + (r[3] - cy).powi(2) + (r[4] - cz).powi(2))
        .sum::<f64>()
        / 500.0;
    let speed = (mean(5).powi(2) + mean(6).powi(2) + mean(7).powi(2)).sqrt();
    let expected = 0.0038 * speed * (5.0 / 3.0 * msd).sqrt();
    let reported = summary(&out)["cloud_reynolds"].as_f64().unwrap();
    // The same numbers summed in other orders: rounding.
    assert!(
        (reported - expected).abs() < 1e-12 * expected,
        "{reported} vs {expected}"
    );
    // A dilute cloud's is about 1.2 N Re (docs/MODEL.md §1): 2.3 here.
    assert!(reported > 1.0 && reported < 4.0, "{reported}");
}

/// Issue 15: DIR/diagnostics.csv has a row per frame with the contract's
/// columns first; its centroid, velocity and radius of gyration are those of
/// the frame's spheres in trajectory.csv (no sphere has left a cloud this
/// young), and `sediment plot DIR` draws it; a malformed file is an error
/// naming the file, the line and the column.
#[test]
fn diagnostics_follow_the_cloud_and_plot() {
    let dir = temp("diagnostics");
    let scene = write_scene(
        &dir,
        "[physics]\ninertia = \"overdamped\"\n[run]\nt_end = 0.2\noutput_interval = 0.1\n\
         [[cloud]]\ncount = 300\ncloud_radius = 20.0\nseed = 3\n",
    );
    let out = dir.join("out");
    let o = sediment(&["run", &scene, "--out", out.to_str().unwrap(), "--plot"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = read(&out.join("diagnostics.csv"));
    let mut lines = text.lines();
    assert!(lines.next().unwrap().starts_with("t,cx,cy,cz,vx,vy,vz,rg,"));
    let rows: Vec<Vec<f64>> = lines
        .map(|r| r.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 3, "a row per frame");
    let frames: Vec<Vec<f64>> = read(&out.join("trajectory.csv"))
        .lines()
        .skip(1)
        .map(|r| r.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    for (f, row) in rows.iter().enumerate() {
        let spheres = &frames[300 * f..300 * (f + 1)];
        let mean = |c: usize| spheres.iter().map(|r| r[c]).sum::<f64>() / 300.0;
        let centroid = [mean(2), mean(3), mean(4)];
        let rg = (spheres
            .iter()
            .map(|r| {
                (0..3)
                    .map(|d| (r[2 + d] - centroid[d]).powi(2))
                    .sum::<f64>()
            })
            .sum::<f64>()
            / 300.0)
            .sqrt();
        // The same sums in another order: rounding of 300 terms.
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + b.abs());
        for d in 0..3 {
            assert!(close(row[1 + d], centroid[d]), "frame {f} centroid");
            assert!(close(row[4 + d], mean(5 + d)), "frame {f} velocity");
        }
        assert!(close(row[7], rg), "frame {f}: rg {} vs {rg}", row[7]);
        assert_eq!((row[10], row[11]), (300.0, 0.0), "frame {f}: members, left");
    }
    // It falls: the last row has fallen a positive distance in R₀.
    assert!(rows[0][12] == 0.0 && rows[2][12] > 0.0);
    for ext in ["svg", "png"] {
        assert!(out.join(format!("diagnostics.{ext}")).exists());
    }
    // A malformed row is named by file, line and column.
    std::fs::write(
        out.join("diagnostics.csv"),
        format!(
            "{}\n0.0,0,0,0,0,0,x,1,1,1,300,0,0\n",
            text.lines().next().unwrap()
        ),
    )
    .unwrap();
    let o = sediment(&["plot", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("diagnostics.csv") && stderr.contains(":2") && stderr.contains("vz"),
        "{stderr}"
    );
}

/// `sediment validate --long-runs`: every run followed until its cloud has
/// fallen the distance asked, one row per run; run again, the finished runs
/// are kept (not run anew), and `--tabulate` writes the same tables from
/// them without running anything.
#[test]
fn long_run_ensembles_stop_at_the_fall_asked_and_keep_their_runs() {
    let out = temp("long_runs");
    let dir = out.to_str().unwrap();
    let args = [
        "validate",
        "--long-runs",
        "--out",
        dir,
        "--sizes",
        "30",
        "--fractions",
        "0.05",
        "--seeds",
        "2",
        "--radii",
        "3",
        "--threads",
        "2",
    ];
    let first = sediment(&args);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let table = read(&out.join("long_runs.csv"));
    let rows: Vec<&str> = table.lines().skip(1).collect();
    assert_eq!(rows.len(), 2, "{table}");
    for row in &rows {
        let fallen: f64 = row.split(',').nth(3).unwrap().parse().unwrap();
        // Stopped at the first frame past 3 R₀ (a frame per R₀ or so).
        assert!((3.0..5.0).contains(&fallen), "{row}");
    }
    let trajectory = out.join("runs/n30_phi0.05_seed1/run/trajectory.csv");
    let written = std::fs::metadata(&trajectory).unwrap().modified().unwrap();
    let again = sediment(&args);
    assert!(again.status.success());
    assert_eq!(
        std::fs::metadata(&trajectory).unwrap().modified().unwrap(),
        written,
        "a finished run was run again"
    );
    let mut tabulate = args.to_vec();
    tabulate.push("--tabulate");
    assert!(sediment(&tabulate).status.success());
    assert_eq!(read(&out.join("long_runs.csv")), table);
    assert!(out.join("long_runs_left.svg").exists());
    // A longer fall continues the runs from where they stopped.
    let mut longer = args.to_vec();
    longer[11] = "6";
    let further = sediment(&longer);
    assert!(
        further.status.success(),
        "{}",
        String::from_utf8_lossy(&further.stderr)
    );
    let table = read(&out.join("long_runs.csv"));
    for row in table.lines().skip(1) {
        let fallen: f64 = row.split(',').nth(3).unwrap().parse().unwrap();
        assert!((6.0..8.0).contains(&fallen), "{row}");
    }
}
