"""The directions of a joint that the depth's point-to-plane residual does not observe: a flat
lid turned about a hinge leaves its slide along the lid (and its spin in its own plane) to the
part's edges, a thick block leaves none."""

from __future__ import annotations

import math

import numpy as np

from structuregs.articulate.refine_search import _JointParams, _unobserved
from structuregs.geometry import axis_angle_matrix
from structuregs.model.types import RigidMotion

HINGE = np.array([0.0, 0.11, 0.022])
AXIS = np.array([-1.0, 0.0, 0.0])
ANGLE = 1.0


def _box_surface_with_normals(rng, center, half, n):
    """n points on an axis-aligned box's faces (each by its area) and the faces' normals."""
    half = np.asarray(half, float)
    areas = 2 * np.array([half[1] * half[2], half[0] * half[2], half[0] * half[1]])
    face = rng.choice(3, size=n, p=areas / areas.sum())
    side = rng.choice([-1.0, 1.0], size=n)
    pts = rng.uniform(-1, 1, size=(n, 3)) * half
    pts[np.arange(n), face] = side * half[face]
    normals = np.zeros((n, 3))
    normals[np.arange(n), face] = side
    return pts + np.asarray(center, float), normals


def _pairs(points, normals, motion):
    """Exact correspondences both ways: the state-0 points carried onto the moved surface, and
    the moved points carried back."""
    moved = motion.apply(points)
    return [(points, moved, normals @ motion.R.T), (moved, points, normals)]


def _hinge() -> RigidMotion:
    R = axis_angle_matrix(AXIS, ANGLE)
    return RigidMotion(R, HINGE - R @ HINGE)


def test_a_flat_lid_leaves_its_slide_along_the_lid_to_the_edges():
    rng = np.random.default_rng(0)
    # a lid 320 x 220 x 12 mm closed on the base, hinged at its back edge
    pts, nrm = _box_surface_with_normals(rng, (0.0, 0.0, 0.028), (0.16, 0.11, 0.006), 20000)
    start = _JointParams("revolute", AXIS, HINGE, ANGLE)
    voxel = 0.0018
    dirs, seen, _ = _unobserved(start, np.zeros(5), _pairs(pts, nrm, _hinge()), voxel, 0.2, 0.1)
    assert len(dirs) == 2, seen
    assert np.all(seen < 0.06), seen
    # one of them moves the pivot along the bisector of the lid's two planes (z and R z),
    # across the axis: the lid slides within both planes
    n0, n1 = np.array([0.0, 0.0, 1.0]), _hinge().R @ np.array([0.0, 0.0, 1.0])
    bisector = (n0 + n1) / np.linalg.norm(n0 + n1)
    pivots = [d[2] * start.e1 + d[3] * start.e2 for d in dirs]
    slide = max(pivots, key=np.linalg.norm)
    assert abs(slide @ bisector) / np.linalg.norm(slide) > 0.99
    assert abs(slide @ AXIS) < 1e-9
    # each row moves the points by one voxel (RMS)
    for d in dirs:
        x = np.asarray(d, float)
        m = start.motion(x)
        rms = np.sqrt(np.mean(np.sum((m.apply(pts) - _hinge().apply(pts)) ** 2, axis=1)))
        assert math.isclose(rms, voxel, rel_tol=0.05), rms


def test_a_block_leaves_nothing_free():
    rng = np.random.default_rng(1)
    pts, nrm = _box_surface_with_normals(rng, (0.0, 0.0, 0.1), (0.1, 0.08, 0.08), 20000)
    start = _JointParams("revolute", AXIS, HINGE, ANGLE)
    dirs, seen, _ = _unobserved(start, np.zeros(5), _pairs(pts, nrm, _hinge()), 0.002, 0.15, 0.1)
    assert len(dirs) == 0, seen


def test_the_move_along_the_free_directions_is_measured():
    """A fit whose pivot lies 20 mm along the lid from the hinge: the free directions hold
    nearly all of that move, the block's none."""
    rng = np.random.default_rng(2)
    pts, nrm = _box_surface_with_normals(rng, (0.0, 0.0, 0.028), (0.16, 0.11, 0.006), 20000)
    n0, n1 = np.array([0.0, 0.0, 1.0]), _hinge().R @ np.array([0.0, 0.0, 1.0])
    bisector = (n0 + n1) / np.linalg.norm(n0 + n1)
    fit = _JointParams("revolute", AXIS, HINGE + 0.02 * bisector, ANGLE)
    # the parameters of the true hinge around the fit's joint, and the move to them
    d = HINGE - fit.p0
    move = np.array([0.0, 0.0, d @ fit.e1, d @ fit.e2, 0.0])
    _, _, along = _unobserved(fit, move, _pairs(pts, nrm, _hinge()), 0.0018, 0.2, 0.1, move=move)
    # the lid's points move by |(I - R) d| = 2 sin(q / 2) |d| under that change
    expected = 2 * math.sin(ANGLE / 2) * 0.02
    assert math.isclose(along, expected, rel_tol=0.05), (along, expected)
