"""Camera helpers: OpenCV look-at and orbits of views around an object (tests, virtual views)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from structuregs.capture.types import Camera
from structuregs.geometry import look_at
from structuregs.model.types import RigidMotion

look_at_viewmat = look_at  # kept name for callers of structuregs.mesh


def intrinsics(width: int, height: int, fov_deg: float) -> np.ndarray:
    """K [3, 3] of a pinhole with horizontal field of view ``fov_deg``, centered principal point
    (pixel centers at +0.5, so the image center is (width / 2, height / 2))."""
    f = 0.5 * width / math.tan(math.radians(fov_deg) / 2)
    return np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]])


def orbit_cameras(
    n: int,
    center: Sequence[float] = (0.0, 0.0, 0.0),
    radius: float = 2.0,
    width: int = 64,
    height: int = 64,
    fov_deg: float = 40.0,
    min_elevation_deg: float = 10.0,
    max_elevation_deg: float = 80.0,
) -> list[Camera]:
    """``n`` cameras looking at ``center`` from a sphere band (Fibonacci spiral, deterministic).

    The default band is the upper hemisphere (10-80 deg elevation), as in PARIS-style
    captures; pass min_elevation_deg=-80 for views all around.
    """
    c = np.asarray(center, float)
    K = intrinsics(width, height, fov_deg)
    s0, s1 = math.sin(math.radians(min_elevation_deg)), math.sin(math.radians(max_elevation_deg))
    golden = math.pi * (3 - math.sqrt(5))
    cams = []
    for i in range(n):
        s = s0 + (s1 - s0) * (i + 0.5) / n  # uniform in sin(elevation) = uniform area
        el, az = math.asin(s), i * golden
        eye = c + radius * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), s])
        cams.append(Camera(K=K, viewmat=look_at_viewmat(eye, c), width=width, height=height))
    return cams


def hemisphere_cameras(n: int, center=(0.0, 0.0, 0.0), radius: float = 2.0, **kw) -> list[Camera]:
    """``n`` views on the upper hemisphere around ``center`` (see ``orbit_cameras``)."""
    return orbit_cameras(n, center, radius, **kw)


def state1_camera_in_state0(camera: Camera, motion: RigidMotion) -> Camera:
    """A state-1 camera seen from the part's state-0 frame.

    A part point x0 is at x1 = T1 x0 in state 1, so the state-1 camera sees it at
    V1 T1 x0: rendering the state-0 Gaussians with viewmat V1 @ T1 gives that camera's view of
    the part.
    """
    return Camera(
        K=camera.K,
        viewmat=camera.viewmat @ motion.matrix(),
        width=camera.width,
        height=camera.height,
    )


def scaled_camera(camera: Camera, max_size: int) -> Camera:
    """The camera at a resolution whose longest side is at most ``max_size`` (K scaled)."""
    s = max_size / max(camera.width, camera.height)
    if s >= 1.0:
        return camera
    w, h = max(1, round(camera.width * s)), max(1, round(camera.height * s))
    K = camera.K.copy()
    K[0] *= w / camera.width
    K[1] *= h / camera.height
    return Camera(K=K, viewmat=camera.viewmat, width=w, height=h)
