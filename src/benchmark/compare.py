"""What a user would pick instead, timed for `sediment bench` (src/benchmark/python.rs).

Reads a JSON request on stdin:
  {"lu_sizes": [n, ...],
   "clouds": [{"positions": "file", "forces": "file", "out": "file"}, ...],
   "fmm": [{"positions": "file", "forces": "file"}, ...]}
and prints one JSON object: scipy's LU (`scipy.linalg.lu_factor`) on an n x n
diagonally dominant pseudo-random matrix; a vectorised numpy direct sum of
the RPY mobility of unit spheres (docs/MODEL.md section 3, far form,
translation only) for each cloud, whose velocities it writes to "out" so that
the caller can check them against its own; and, where fmm3dpy is installed,
FMM3D's Stokes FMM (`stfmm3d`, Stokeslets only) at eps 1e-1 ... 1e-6 on each
"fmm" cloud with its error against a direct Stokeslet sum on 200 targets.
SEDIMENT_FMM3D_PATH, if set, is a folder holding an fmm3dpy built with
OpenMP (shared/tools/build_fmm3d_omp.sh), imported before the installed one.
Thread counts come from the environment (OPENBLAS_NUM_THREADS,
OMP_NUM_THREADS and friends), set by the caller.
"""

import json
import os
import sys
import time

import numpy as np
import scipy
import scipy.linalg

FMM3D_PATH = os.environ.get("SEDIMENT_FMM3D_PATH")
if FMM3D_PATH:
    sys.path.insert(0, FMM3D_PATH)
try:
    import fmm3dpy
except ImportError:
    fmm3dpy = None

FMM_EPS = [1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6]


def lu_seconds(n):
    rng = np.random.default_rng(1)
    a = rng.uniform(-1.0, 1.0, (n, n))
    a[np.diag_indices(n)] += n
    start = time.perf_counter()
    scipy.linalg.lu_factor(a, overwrite_a=True, check_finite=False)
    return time.perf_counter() - start


def rpy_direct_sum(x, f, block=256):
    """U_i = F_i + sum_{j != i} [3/(4r) (I + rr) + 1/(2r^3) (I - 3rr)] F_j, a = 1."""
    n = len(x)
    u = f.copy()
    for s in range(0, n, block):
        d = x[s:s + block, None, :] - x[None, :, :]
        r2 = np.einsum("ijk,ijk->ij", d, d)
        idx = np.arange(s, min(s + block, n))
        r2[idx - s, idx] = np.inf
        inv = 1.0 / np.sqrt(r2)
        inv3 = inv ** 3
        df = np.einsum("ijk,jk->ij", d, f)
        a = 0.75 * inv + 0.5 * inv3
        b = (0.75 * inv3 - 1.5 * inv3 * inv * inv) * df
        u[s:s + block] += np.einsum("ij,jk->ik", a, f) + np.einsum("ij,ijk->ik", b, d)
    return u


def stokeslets(x, f, count):
    """(I/r + r r^T/r^3) f summed over all other sources, first `count` targets."""
    out = np.zeros((count, 3))
    for i in range(count):
        d = x[i] - x
        r2 = np.einsum("jk,jk->j", d, d)
        r2[i] = np.inf
        inv = 1.0 / np.sqrt(r2)
        dot = np.einsum("jk,jk->j", d, f)
        out[i] = (f * inv[:, None] + d * (dot * inv ** 3)[:, None]).sum(axis=0)
    return out


def fmm_points(cloud):
    x = np.loadtxt(cloud["positions"], delimiter=",", ndmin=2)
    f = np.loadtxt(cloud["forces"], delimiter=",", ndmin=2)
    fmm3dpy.stfmm3d(eps=1e-3, sources=x[:1000].T.copy(), stoklet=f[:1000].T.copy(), ifppreg=1)
    check = 200
    exact = stokeslets(x, f, check)
    points = []
    for eps in FMM_EPS:
        start = time.perf_counter()
        out = fmm3dpy.stfmm3d(eps=eps, sources=x.T.copy(), stoklet=f.T.copy(), ifppreg=1)
        seconds = time.perf_counter() - start
        approx = np.asarray(out.pot).reshape(3, -1).T[:check]
        # FMM3D's Stokeslet carries its own constant factor (1/2 in its
        # documentation): fit it, then compare.
        scale = np.sum(approx * exact) / np.sum(exact * exact)
        error = np.linalg.norm(approx - scale * exact) / np.linalg.norm(scale * exact)
        points.append({"n": len(x), "eps": eps, "seconds": seconds, "error": error})
    return points


def main():
    request = json.load(sys.stdin)
    out = {"numpy": np.__version__, "scipy": scipy.__version__, "lu": [], "direct": []}
    if fmm3dpy is not None:
        out["fmm3dpy"] = getattr(fmm3dpy, "__version__", "installed")
        out["fmm3d_build"] = "openmp" if FMM3D_PATH else "wheel"
    for n in request["lu_sizes"]:
        out["lu"].append({"n": n, "seconds": lu_seconds(n)})
    for cloud in request["clouds"]:
        x = np.loadtxt(cloud["positions"], delimiter=",", ndmin=2)
        f = np.loadtxt(cloud["forces"], delimiter=",", ndmin=2)
        start = time.perf_counter()
        u = rpy_direct_sum(x, f)
        seconds = time.perf_counter() - start
        np.savetxt(cloud["out"], u, delimiter=",", fmt="%.17g")
        out["direct"].append({"n": len(x), "seconds": seconds})
    if fmm3dpy is None:
        out["fmm"] = None
    else:
        out["fmm"] = [p for c in request.get("fmm", []) for p in fmm_points(c)]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
