"""Depth normals that face the cameras: a plate's two faces, 12 mm apart, have opposite
normals, so a joint that carries one face onto the other (a hinge's pivot off by the plate's
thickness) finds no correspondences there, where unoriented normals fit it as well as the
right joint."""

from __future__ import annotations

import numpy as np
import pytest

from structuregs.articulate.refine import (
    RefineConfig,
    RefineConfigError,
    _pairs,
    clouds_from_points,
)
from structuregs.model.types import RigidMotion

THICK = 0.012


def _plate(rng, z0, n=6000):
    """A 0.3 x 0.2 m plate's two faces (z0 and z0 + THICK), and the unit direction towards the
    camera each point was seen from (above the top face, below the bottom one)."""
    xy = rng.uniform([-0.15, -0.1], [0.15, 0.1], size=(2 * n, 2))
    z = np.r_[np.full(n, z0 + THICK), np.full(n, z0)]
    toward = np.zeros((2 * n, 3))
    toward[:n, 2], toward[n:, 2] = 1.0, -1.0
    return np.c_[xy, z], toward


def _clouds(oriented: bool):
    rng = np.random.default_rng(0)
    (p0, d0), (p1, d1) = _plate(rng, 0.0), _plate(rng, 0.1)
    # a base the plate rests on, in both states: the clouds' extent and something static
    base = np.c_[rng.uniform(-0.2, 0.2, (4000, 2)), rng.uniform(-0.1, -0.05, 4000)]
    up = np.tile([0.0, 0.0, 1.0], (len(base), 1))
    p0, p1 = np.r_[p0, base], np.r_[p1, base]
    viewing = (np.r_[d0, up], np.r_[d1, up]) if oriented else None
    return clouds_from_points(p0, p1, viewing=viewing), p0[: len(d0)], p1[: len(d1)]


def test_the_normals_face_the_cameras_that_saw_them():
    clouds, _, _ = _clouds(oriented=True)
    pts, nrm = clouds.points[0], clouds.normals[0]
    top = np.abs(pts[:, 2] - THICK) < 0.002
    bottom = np.abs(pts[:, 2]) < 0.002
    assert clouds.oriented and top.sum() > 100 and bottom.sum() > 100
    # all but a few at the plate's rim, where the neighbourhood turns the corner
    assert np.mean(nrm[top, 2] > 0.9) > 0.99 and np.mean(nrm[bottom, 2] < -0.9) > 0.99


def test_a_face_carried_onto_the_other_face_is_no_match():
    cfg = RefineConfig()
    right = RigidMotion(np.eye(3), np.array([0.0, 0.0, 0.1]))
    # the top face carried onto the moved plate's bottom face, the bottom face onto nothing
    wrong = RigidMotion(np.eye(3), np.array([0.0, 0.0, 0.1 - THICK]))
    matched = {}
    for oriented in (False, True):
        clouds, src0, src1 = _clouds(oriented)
        gate = 2.0 * clouds.voxel
        for name, m in (("right", right), ("wrong", wrong)):
            pairs = _pairs(clouds, (src0, src1), m, gate, cfg)
            matched[oriented, name] = sum(len(p[0]) for p in pairs)
    assert matched[True, "right"] > 0.9 * matched[False, "right"] > 0
    # unoriented, half the plate lands on a face under the wrong joint; oriented, none of it
    assert matched[False, "wrong"] > 0.3 * matched[False, "right"]
    assert matched[True, "wrong"] < 0.02 * matched[True, "right"], matched


def test_stereo_depth_only_where_asked_and_none_is_there():
    """``joints.refine.stereo``: off by default; "auto" skips a capture with depth maps of its
    own and one whose images are under ``stereo_min_size``."""
    from structuregs.articulate.joints import _stereo_states
    from structuregs.capture.types import Camera, View

    K = np.array([[100.0, 0, 8], [0, 100.0, 8], [0, 0, 1]])
    cam = Camera(K=K, viewmat=np.eye(4), width=16, height=16)
    rgb, mask = np.zeros((16, 16, 3), np.uint8), np.ones((16, 16), bool)
    plain = [[View(name="a", rgb=rgb, mask=mask, camera=cam)]] * 2
    deep = [[View(name="a", rgb=rgb, mask=mask, camera=cam, depth=np.ones((16, 16)))]] * 2
    fit = None  # not reached: each case is turned down before the fit's bounds are needed
    assert _stereo_states(fit, plain, RefineConfig()) is None  # off by default
    auto = RefineConfig(stereo="auto")
    assert _stereo_states(fit, deep, auto) is None
    assert _stereo_states(fit, plain, auto) is None  # 16 px < stereo_min_size
    with pytest.raises(RefineConfigError, match="joints.refine.stereo"):
        RefineConfig(stereo="on")  # type: ignore[arg-type]
