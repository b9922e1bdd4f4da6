"""Settling velocities of a random cloud of spheres, and a picture of them.

    python python/examples/settling_cloud.py [N] [--plot FILE.png]

Places N unit spheres (default 500) at random in a ball at volume fraction
5%, applies the RPY mobility to their weights, and reports how much faster
the cloud falls than one sphere alone. With matplotlib installed it plots
each sphere's fall speed against its distance from the cloud's centre: the
spheres near the centre fall fastest, as in a drop of heavy fluid.
"""

import argparse

import numpy as np

import sediment


def random_cloud(n, fraction, rng):
    """n unit-sphere centres in a ball at volume fraction `fraction`, none
    overlapping (rejection sampling)."""
    radius = (n / fraction) ** (1 / 3)
    centres = []
    while len(centres) < n:
        x = rng.uniform(-radius, radius, 3)
        if np.linalg.norm(x) <= radius - 1 and all(np.linalg.norm(x - c) >= 2 for c in centres):
            centres.append(x)
    return np.array(centres), radius


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("n", nargs="?", type=int, default=500)
    parser.add_argument("--plot", default="settling_cloud.png")
    args = parser.parse_args()

    x, radius = random_cloud(args.n, 0.05, np.random.default_rng(1))
    weights = np.tile([0.0, 0.0, -1.0], (args.n, 1))  # unit buoyant weights, on the fluid
    mobility = sediment.Mobility(x)
    U = mobility.apply(weights)
    fall = -U[:, 2]
    print(f"{args.n} spheres in a ball of radius {radius:.1f}: mean fall speed "
          f"{fall.mean():.3f} U0 (one sphere alone: 1), far field {mobility.info['far_field']}, "
          f"{mobility.info['seconds'] * 1e3:.1f} ms")

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot")
        return
    r = np.linalg.norm(x - x.mean(axis=0), axis=1)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.scatter(r / radius, fall, s=6)
    ax.set_xlabel("distance from the centre / cloud radius")
    ax.set_ylabel("fall speed / U0")
    ax.set_title(f"Settling cloud of {args.n} spheres (RPY)")
    fig.tight_layout()
    fig.savefig(args.plot, dpi=120)
    print(f"plot in {args.plot}")


if __name__ == "__main__":
    main()
