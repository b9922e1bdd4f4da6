"""Reading a run directory's trajectory.csv and diagnostics.csv into numpy
arrays."""

import os

import numpy as np

#: The fixed header of DIR/trajectory.csv (docs/SCENES.md, "sediment run").
HEADER = "t,id,x,y,z,vx,vy,vz,wx,wy,wz"

#: The fixed first columns of DIR/diagnostics.csv (docs/SCENES.md).
DIAGNOSTICS_HEADER = "t,cx,cy,cz,vx,vy,vz,rg"


def _whole_rows(out, name, expected, what):
    """The path, the header and the whole (newline-ended) rows of the CSV
    ``name`` in the run directory ``out`` (or of the file ``out`` itself),
    whose header must begin ``expected``; a ``ValueError`` naming the
    argument otherwise."""
    path = os.fspath(out)
    if os.path.isdir(path):
        path = os.path.join(path, name)
    with open(path, encoding="utf-8") as f:
        header = f.readline().strip()
        if not header.startswith(expected):
            raise ValueError(
                f"out: {path} is not {what} (header {header!r}, "
                f"expected it to begin {expected!r})"
            )
        return path, header, [line for line in f if line.endswith("\n")]


def load_trajectory(out):
    """The frames of the run in directory ``out`` (or of the trajectory CSV
    ``out`` itself) as a dict of numpy arrays:

    - ``t``: ``(F,)`` frame times;
    - ``ids``: ``(N,)`` sphere ids (0 to N - 1, in scene order);
    - ``positions``, ``velocities``, ``angular_velocities``: ``(F, N, 3)``.

    Only whole frames are returned, so a run that is still writing (or was
    stopped mid-frame) can be read at any time.
    """
    path, _, rows = _whole_rows(out, "trajectory.csv", HEADER, "a sediment trajectory")
    table = np.loadtxt(rows, delimiter=",", ndmin=2, usecols=range(11)) if rows else np.empty((0, 11))
    ids = table[:, 1].astype(np.int64)
    n = int(ids.max()) + 1 if len(ids) else 0
    frames = len(table) // n if n else 0
    table = table[: frames * n].reshape(frames, n, 11)
    if frames and not np.array_equal(table[:, :, 1], np.broadcast_to(np.arange(n), (frames, n))):
        raise ValueError(f"out: {path} does not list every sphere once per frame, in id order")
    return {
        "t": table[:, 0, 0].copy(),
        "ids": np.arange(n),
        "positions": table[:, :, 2:5].copy(),
        "velocities": table[:, :, 5:8].copy(),
        "angular_velocities": table[:, :, 8:11].copy(),
    }


def load_diagnostics(out):
    """What the cloud of the run in directory ``out`` (or of the diagnostics
    CSV ``out`` itself) did, frame by frame, as a dict of ``(F,)`` numpy
    arrays keyed by the file's columns: ``t``, the centroid ``cx, cy, cz``
    of the cloud's spheres, its velocity ``vx, vy, vz``, the radius of
    gyration ``rg``, ``cloud_radius``, ``aspect_ratio``, ``members``,
    ``left`` (spheres farther than 2 R_c), ``fallen`` (distance fallen in
    initial cloud radii), ``core`` (the cloud's share within R_c/2 of its
    centroid over a ball's: 0 for a torus) and ``clusters`` (the groups of a
    tenth of the spheres or more it has broken into); docs/MODEL.md §1
    defines them. Only whole rows are returned.
    """
    _, header, rows = _whole_rows(
        out, "diagnostics.csv", DIAGNOSTICS_HEADER, "a sediment diagnostics file"
    )
    names = header.split(",")
    table = np.loadtxt(rows, delimiter=",", ndmin=2) if rows else np.empty((0, len(names)))
    return {name: table[:, k].copy() for k, name in enumerate(names)}
