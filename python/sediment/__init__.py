"""sediment: clouds of spheres settling through a viscous fluid.

Rotne–Prager–Yamakawa hydrodynamics of N spheres, applied matrix-free (a
parallel direct sum, or an octree with cell–cell expansions for large clouds), with GMRES
for resistance problems and dense LU as the reference. The contract of
this package is docs/SCENES.md ("Python") in the sediment repository.

    >>> import numpy as np, sediment
    >>> x = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
    >>> m = sediment.Mobility(x)
    >>> U = m.apply(np.array([[0.0, 0.0, -1.0]] * 2))   # two spheres falling side by side
"""

from ._sediment import Mobility, SceneError, load_scene, run
from ._trajectory import load_diagnostics, load_trajectory

__all__ = ["Mobility", "SceneError", "load_scene", "run", "load_trajectory", "load_diagnostics"]
