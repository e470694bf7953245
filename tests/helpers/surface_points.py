"""Points sampled on box surfaces: the depth clouds of the joint-refinement tests."""

from __future__ import annotations

import numpy as np


def box_surface(rng: np.random.Generator, center, half, n: int) -> np.ndarray:
    """n points uniformly on the surface of an axis-aligned box (each face by its area)."""
    half = np.asarray(half, float)
    areas = np.array([half[1] * half[2], half[0] * half[2], half[0] * half[1]]) * 2
    face = rng.choice(3, size=n, p=areas / areas.sum())
    pts = rng.uniform(-1, 1, size=(n, 3)) * half
    side = rng.choice([-1.0, 1.0], size=n)
    pts[np.arange(n), face] = side * half[face]
    return pts + np.asarray(center, float)
