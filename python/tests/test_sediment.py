"""The Python contract (docs/SCENES.md, "Python"), checked against the dense
matrix, the command line and the physics it must reproduce."""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import sediment

REPO = pathlib.Path(__file__).resolve().parents[2]

#: A polydisperse cloud (radii 0.5 to 2) with rotation: every block of the
#: grand mobility, unequal radii in the size terms.
CLOUD = """\
name = "polydisperse cloud"
[physics]
rotation = true
[[cloud]]
count = 120
cloud_radius = 18.0
radius_range = [0.5, 2.0]
seed = 7
"""


def binary():
    """The command-line program built by `cargo test --release` or `cargo
    build --release` (SEDIMENT_BIN overrides)."""
    path = pathlib.Path(os.environ.get("SEDIMENT_BIN", REPO / "target" / "release" / "sediment"))
    if not path.exists():
        pytest.skip(f"no sediment binary at {path}: build it with `cargo build --release`")
    return path


@pytest.fixture
def cloud(tmp_path):
    path = tmp_path / "cloud.toml"
    path.write_text(CLOUD)
    return path


def relative(a, b):
    return np.linalg.norm(np.ravel(a) - np.ravel(b)) / np.linalg.norm(np.ravel(b))


def test_apply_equals_the_dense_matrix_with_rotation(cloud):
    s = sediment.load_scene(cloud)
    m = sediment.Mobility(s["positions"], s["radii"], rotation=True, far_field="exact")
    rng = np.random.default_rng(3)
    F, T = rng.standard_normal((2, len(s["radii"]), 3))
    U, W = m.apply(F, T)
    M = m.dense()
    assert M.shape == (6 * 120, 6 * 120)
    expected = M @ np.concatenate([F.ravel(), T.ravel()])
    # Both sides sum the same 720 terms of O(1) in different orders:
    # rounding alone, about sqrt(720) ulps of the largest term.
    assert relative(np.concatenate([U.ravel(), W.ravel()]), expected) < 1e-12
    # The layout: forces then torques, sphere by sphere, each a symmetric
    # positive definite whole.
    assert np.allclose(M, M.T, rtol=0, atol=1e-15)
    assert np.linalg.eigvalsh(M).min() > 0
    assert M[0, 0] == pytest.approx(1 / s["radii"][0], rel=1e-15)


def test_apply_agrees_with_the_command_line(cloud, tmp_path):
    out = tmp_path / "velocities.csv"
    subprocess.run(
        [binary(), "solve", cloud, "--far-field", "exact", "--output", out],
        check=True,
        capture_output=True,
    )
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    s = sediment.load_scene(cloud)
    m = sediment.Mobility(s["positions"], s["radii"], rotation=True, far_field="exact")
    U, W = m.apply(s["weights"], np.zeros_like(s["weights"]))
    np.testing.assert_array_equal(table[:, 1:4], s["positions"])
    # The command line and the package call the same library function on
    # the same numbers; the CSV prints shortest round-trip decimals.
    assert relative(U, table[:, 5:8]) < 1e-12
    assert relative(W, table[:, 8:11]) < 1e-12
    np.testing.assert_allclose(table[:, 11:14], s["weights"], rtol=0, atol=0)


def test_resistance_by_gmres_and_lu_agree_with_numpy(cloud):
    s = sediment.load_scene(cloud)
    m = sediment.Mobility(s["positions"], s["radii"], rotation=True, far_field="exact")
    n = len(s["radii"])
    U = np.tile([0.0, 0.0, -1.0], (n, 1))
    W = np.zeros((n, 3))
    expected = np.linalg.solve(m.dense(), np.concatenate([U.ravel(), W.ravel()]))
    F_lu, T_lu = m.solve(U, W, method="lu")
    assert m.info["iterations"] == 0
    assert relative(np.concatenate([F_lu.ravel(), T_lu.ravel()]), expected) < 1e-12
    F, T = m.solve(U, W, tolerance=1e-12)
    # GMRES stops at a relative residual of 1e-12; the error is at most
    # that times the condition number (tens here).
    assert m.info["iterations"] > 0
    assert m.info["residual"] <= 1e-12
    assert relative(np.concatenate([F.ravel(), T.ravel()]), expected) < 1e-9


def test_two_spheres_side_by_side_fall_faster_than_one():
    # RPY for two unit spheres 4 apart broadside: 1 + 3/(4·4) + 1/(2·4³)
    # = 1.1953125 exactly (docs/MODEL.md §3).
    m = sediment.Mobility([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
    U = m.apply([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
    assert U.shape == (2, 3)
    assert U[:, 2] == pytest.approx([-1.1953125, -1.1953125], rel=1e-15)


def test_the_tree_meets_its_accuracy_on_a_large_cloud():
    rng = np.random.default_rng(11)
    n = 3000
    x = rng.uniform(-60, 60, (n, 3))
    F = np.tile([0.0, 0.0, -1.0], (n, 1))
    exact = sediment.Mobility(x, far_field="exact").apply(F)
    tree = sediment.Mobility(x, far_field="tree", accuracy=1e-3)
    U = tree.apply(F)
    assert tree.info["far_field"] == "tree"
    assert tree.info["estimated_error"] <= 1e-3
    assert relative(U, exact) <= 1e-3


def test_forces_on_the_tree_meet_the_asked_accuracy():
    # Random points at least 2.2 apart (no overlaps), every sphere falling:
    # on the tree, accuracy is that of the forces solved for, against LU.
    rng = np.random.default_rng(12)
    x = np.empty((0, 3))
    while len(x) < 1200:
        p = rng.uniform(-25, 25, 3)
        if len(x) == 0 or np.min(np.linalg.norm(x - p, axis=1)) >= 2.2:
            x = np.vstack([x, p])
    U = np.tile([0.0, 0.0, -1.0], (len(x), 1))
    exact = sediment.Mobility(x, far_field="exact").solve(U, method="lu")
    tree = sediment.Mobility(x, far_field="tree", accuracy=1e-4)
    F = tree.solve(U)
    report = tree.info["force_accuracy"]
    assert report["asked"] == 1e-4
    assert report["error_estimate"] <= 1e-4
    assert relative(F, exact) <= 1e-4


@pytest.mark.parametrize(
    "call, argument",
    [
        (lambda: sediment.Mobility(np.zeros((3, 2))), "positions"),
        (lambda: sediment.Mobility([[0.0, 0.0, np.nan]]), "positions"),
        (lambda: sediment.Mobility(np.zeros((0, 3))), "positions"),
        (lambda: sediment.Mobility([[0, 0, 0], [3, 0, 0]], radii=[1.0, 0.0]), "radii"),
        (lambda: sediment.Mobility([[0, 0, 0], [3, 0, 0]], radii=[1.0]), "radii"),
        (lambda: sediment.Mobility([[0, 0, 0]], radii=-1.0), "radii"),
        (lambda: sediment.Mobility([[0, 0, 0]], far_field="fmm"), "far_field"),
        (lambda: sediment.Mobility([[0, 0, 0]], accuracy=2.0), "accuracy"),
        (lambda: sediment.Mobility([[0, 0, 0]], threads=0), "threads"),
        (lambda: sediment.Mobility([[0, 0, 0]]).apply([[0, 0]]), "F"),
        (lambda: sediment.Mobility([[0, 0, 0]]).apply([[0, 0, np.inf]]), "F"),
        (lambda: sediment.Mobility([[0, 0, 0]]).apply([[0, 0, 1]], [[0, 0, 1]]), "T"),
        (lambda: sediment.Mobility([[0, 0, 0]], rotation=True).apply([[0, 0, 1]]), "T"),
        (lambda: sediment.Mobility([[0, 0, 0]]).solve([[0, 0, 1]], method="qr"), "method"),
        (lambda: sediment.Mobility([[0, 0, 0]]).solve([[0, 0, 1]], tolerance=0.0), "tolerance"),
        (lambda: sediment.Mobility([[0, 0, 5]], floor=np.nan), "floor"),
        (lambda: sediment.Mobility([[0, 0, 5], [0, 0, 0.5]], floor=0.0), "positions"),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument(call, argument):
    with pytest.raises(ValueError, match=argument):
        call()


def test_a_sphere_above_the_floor_settles_at_the_wall_corrected_speed():
    # docs/MODEL.md §11: normal self mobility (1 − 9ξ/8 + ξ³/2 − ξ⁵/8)/a,
    # ξ = a/h; a handful of roundings, so 1e-14.
    for h in [1.0, 1.5, 4.0]:
        m = sediment.Mobility([[0.0, 0.0, h + 2.0]], floor=2.0)
        xi = 1.0 / h
        expected = 1 - 9 * xi / 8 + xi**3 / 2 - xi**5 / 8
        U = m.apply([[0.0, 0.0, 1.0]])
        assert abs(U[0, 2] - expected) < 1e-14
        assert abs(U[0, 0]) < 1e-15


def test_the_floor_mobility_is_symmetric_and_apply_equals_dense(cloud):
    s = sediment.load_scene(cloud)
    x, a = s["positions"], s["radii"]
    assert s["domain"]["floor"] is None
    floor = float((x[:, 2] - a).min()) - 0.5
    m = sediment.Mobility(x, a, rotation=True, floor=floor)
    assert "floor=" in repr(m)
    M = m.dense()
    assert np.abs(M - M.T).max() <= 1e-14 * np.abs(M).max()
    assert np.linalg.eigvalsh(M).min() > 0
    rng = np.random.default_rng(3)
    F, T = rng.standard_normal(x.shape), rng.standard_normal(x.shape)
    U, W = m.apply(F, T)
    dense = M @ np.concatenate([F.ravel(), T.ravel()])
    assert relative(np.concatenate([U.ravel(), W.ravel()]), dense) < 1e-12
    assert m.info["far_field"] == "exact"


def test_the_tree_above_the_floor_meets_its_accuracy(cloud):
    # docs/MODEL.md §11: the tree carries the floor's images; the contract
    # is the relative 2-norm error of the generalised velocity.
    s = sediment.load_scene(cloud)
    x, a = s["positions"], s["radii"]
    floor = float((x[:, 2] - a).min()) - 0.5
    rng = np.random.default_rng(5)
    F, T = rng.standard_normal(x.shape), rng.standard_normal(x.shape)
    exact = sediment.Mobility(x, a, rotation=True, floor=floor, far_field="exact")
    tree = sediment.Mobility(x, a, rotation=True, floor=floor, far_field="tree", accuracy=1e-6)
    stacked = lambda m: np.concatenate([v.ravel() for v in m.apply(F, T)])
    assert relative(stacked(tree), stacked(exact)) <= 1e-6
    assert tree.info["far_field"] == "tree"


def test_gmres_short_of_its_tolerance_raises_with_the_residual(cloud):
    s = sediment.load_scene(cloud)
    m = sediment.Mobility(s["positions"], s["radii"], far_field="exact")
    with pytest.raises(RuntimeError, match=r"relative residual \d\.\d+e-\d+ after 2 iterations"):
        m.solve(s["weights"], tolerance=1e-14, max_iterations=2)


def test_a_malformed_scene_names_file_line_and_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[[particle]]\nposition = [0.0, 0.0, 0.0]\nradius = -2.0\n")
    with pytest.raises(sediment.SceneError) as raised:
        sediment.load_scene(path)
    message = str(raised.value)
    assert f"{path}:3:" in message
    assert "particle[0].radius" in message
    assert isinstance(raised.value, ValueError)


def test_run_writes_what_load_trajectory_reads(tmp_path):
    scene = REPO / "scenarios" / "square_vertical.toml"
    out = tmp_path / "run"
    summary = sediment.run(scene, out, t_end=10.0, threads=1)
    assert summary["status"] == "finished"
    assert summary["t_reached"] == 10.0
    assert json.loads((out / "summary.json").read_text()) == summary
    tr = sediment.load_trajectory(out)
    assert tr["t"].tolist() == [float(k) for k in range(11)]
    assert tr["positions"].shape == (11, 4, 3)
    np.testing.assert_array_equal(tr["positions"][0], sediment.load_scene(scene)["positions"])
    # The overdamped spheres fall: every one lower at t = 10.
    assert np.all(tr["positions"][-1, :, 2] < tr["positions"][0, :, 2] - 10)
    with pytest.raises(RuntimeError, match="already holds a run"):
        sediment.run(scene, out, t_end=10.0)
    again = sediment.run(scene, out, t_end=10.0, force=True)
    assert again["steps_accepted"] == summary["steps_accepted"]


def test_run_writes_what_load_diagnostics_reads(tmp_path):
    scene = REPO / "scenarios" / "square_vertical.toml"
    out = tmp_path / "run"
    sediment.run(scene, out, t_end=10.0, threads=1)
    d = sediment.load_diagnostics(out)
    tr = sediment.load_trajectory(out)
    np.testing.assert_array_equal(d["t"], tr["t"])
    # Four spheres, none left: the centroid and its velocity are the means.
    np.testing.assert_allclose(d["cz"], tr["positions"][:, :, 2].mean(axis=1), rtol=1e-12)
    np.testing.assert_allclose(d["vz"], tr["velocities"][:, :, 2].mean(axis=1), rtol=1e-12)
    assert d["members"].tolist() == [4.0] * 11 and d["left"].tolist() == [0.0] * 11
    assert d["fallen"][0] == 0.0 and d["fallen"][-1] > 0.0
    with pytest.raises(ValueError, match="not a sediment diagnostics file"):
        sediment.load_diagnostics(out / "trajectory.csv")


def test_load_trajectory_returns_only_whole_frames(tmp_path):
    path = tmp_path / "trajectory.csv"
    rows = ["t,id,x,y,z,vx,vy,vz,wx,wy,wz"]
    for t in range(3):
        for k in range(2):
            rows.append(f"{t}.0,{k},{k}.0,0.0,{-t}.0,0.0,0.0,-1.0,0.0,0.0,0.0")
    # A third frame cut after its first sphere, and a torn last line.
    path.write_text("\n".join(rows[:-1]) + "\n" + rows[-1][:10])
    tr = sediment.load_trajectory(path)
    assert tr["t"].tolist() == [0.0, 1.0]
    assert tr["positions"].shape == (2, 2, 3)


def test_the_example_runs(tmp_path):
    example = REPO / "python" / "examples" / "settling_cloud.py"
    plot = tmp_path / "cloud.png"
    done = subprocess.run(
        [sys.executable, example, "60", "--plot", plot], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert "60 spheres" in done.stdout
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        assert "no plot" in done.stdout
    else:
        assert plot.stat().st_size > 0
