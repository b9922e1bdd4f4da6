"""An independent check, in numpy, of the fluctuations in docs/VALIDATION.md
("A cloud at the start"): the r.m.s. vertical velocity about the point-cloud
mean field for N = 1000 unit spheres at volume fraction 1%, (a) with each
sphere's partners placed independently of one another (the assumption of
the theory in src/validation/cloud_start.rs) and (b) in clouds placed by
random sequential addition, as `sediment`'s generator does (gaps >= 0.01).

    python docs/cloud_start_check.py

Velocities are the RPY far form (Oseen plus the a^3/r^3 term) of unit
weights, in units of an isolated sphere's speed; no code of `sediment` is
used.
"""

import numpy as np

N, FRACTION, A, D = 1000, 0.01, 1.0, 2.01
R = (N / FRACTION) ** (1 / 3) - 1.0  # the ball the centres fill


def ball(rng, m):
    x = rng.normal(size=(m, 3))
    x /= np.linalg.norm(x, axis=1)[:, None]
    return x * R * rng.random(m)[:, None] ** (1 / 3)


def mean_field(x, partners):
    u = x / R
    return partners * (A / R) * (1.5 - 0.6 * (u[..., 0] ** 2 + u[..., 1] ** 2) - 0.3 * u[..., 2] ** 2)


def independent_partners(tests=4000, seed=4):
    rng = np.random.default_rng(seed)
    residuals = []
    for _ in range(tests):
        xi = ball(rng, 1)[0]
        y = ball(rng, int((N - 1) * 1.3))
        y = y[np.linalg.norm(y - xi, axis=1) > D][: N - 1]
        r = xi - y
        rr = np.linalg.norm(r, axis=1)
        c = r[:, 2] / rr
        vz = np.sum((3 * A / (4 * rr)) * (1 + c**2))
        residuals.append(vz - mean_field(xi, N - 1))
    return np.sqrt(np.mean(np.square(residuals)))


def sequential_clouds(clouds=8, seed=2):
    rng = np.random.default_rng(seed)
    rms = []
    for _ in range(clouds):
        points = []
        while len(points) < N:
            p = rng.uniform(-R, R, 3)
            if p @ p > R * R:
                continue
            if points and np.min(np.linalg.norm(np.array(points) - p, axis=1)) < D:
                continue
            points.append(p)
        x = np.array(points)
        d = x[:, None, :] - x[None, :, :]
        r = np.linalg.norm(d, axis=2)
        np.fill_diagonal(r, np.inf)
        c = d[:, :, 2] / r
        vz = ((3 * A / (4 * r)) * (1 + c**2) + (A**3 / (2 * r**3)) * (1 - 3 * c**2)).sum(1)
        m = mean_field(x, vz.mean() / (1.2 * A / R))
        rms.append(np.sqrt(np.mean((vz - m) ** 2)))
    rms = np.array(rms)
    return rms.mean(), rms.std() / np.sqrt(len(rms))


if __name__ == "__main__":
    print(f"independent partners: {independent_partners():.3f}")
    mean, error = sequential_clouds()
    print(f"random sequential clouds: {mean:.3f} +- {error:.3f}")
