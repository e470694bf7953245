"""Joint refinement against depth: a cabinet's door and drawer, sampled as surface points in
both states, with the fit's joint perturbed by errors typical of a low-resolution fit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from helpers.surface_points import box_surface as _box_surface
from structuregs.articulate.refine import (
    RefineConfig,
    RefineConfigError,
    Refinement,
    clouds_from_points,
    refine_joint_motion,
)
from structuregs.geometry import axis_angle_matrix
from structuregs.model.types import OrientedBox, RigidMotion


def _cabinet(rng, n=60000):
    """Body: an open-front shell 0.6 x 0.4 x 0.8 m (back, sides, top, bottom); the part is its
    front panel (door or drawer front with a handle)."""
    body = []
    for c, h in (
        ((0, 0.19, 0.4), (0.3, 0.01, 0.4)),  # back
        ((-0.29, 0, 0.4), (0.01, 0.2, 0.4)),  # left
        ((0.29, 0, 0.4), (0.01, 0.2, 0.4)),  # right
        ((0, 0, 0.79), (0.3, 0.2, 0.01)),  # top
        ((0, 0, 0.01), (0.3, 0.2, 0.01)),  # bottom
        ((0, 0.0, 0.4), (0.28, 0.01, 0.01)),  # a shelf edge inside
    ):
        body.append(_box_surface(rng, c, h, n // 6))
    panel = np.concatenate(
        [
            _box_surface(rng, (0, -0.21, 0.4), (0.28, 0.01, 0.38), n // 2),
            _box_surface(rng, (0.2, -0.24, 0.5), (0.01, 0.02, 0.08), n // 20),  # handle
        ]
    )
    box = OrientedBox(np.array([0, -0.215, 0.4]), np.eye(3), np.array([0.285, 0.035, 0.385]))
    return np.concatenate(body), panel, box


def _views(body, panel, motion, rng, drop=0.3):
    """Both states' clouds: each keeps a random 70 % (as depth maps see part of a surface)."""
    s0 = np.concatenate([body, panel])
    s1 = np.concatenate([body, motion.apply(panel)])
    keep0 = rng.random(len(s0)) > drop
    keep1 = rng.random(len(s1)) > drop
    return s0[keep0] + rng.normal(0, 5e-4, (keep0.sum(), 3)), s1[keep1]


def _pulled_clouds(seed, axis, travel, handle=True):
    """The depth clouds of the cabinet with its front (with or without a handle) pulled out by
    ``travel`` along ``axis``, and the front's box."""
    rng = np.random.default_rng(seed)
    body, panel, box = _cabinet(rng)
    if not handle:
        panel = _box_surface(rng, (0, -0.21, 0.4), (0.28, 0.01, 0.38), 30000)
    p0, p1 = _views(body, panel, RigidMotion(np.eye(3), travel * axis), rng)
    return clouds_from_points(p0, p1), box


def _line_distance(u, p, q, at):
    """Distance between the axis lines (u, p) and (u, q) at the point ``at``."""
    f0 = p + u * (u @ (at - p))
    f1 = q + u * (u @ (at - q))
    return float(np.linalg.norm(f1 - f0))


def test_door_pivot_and_angle_reach_the_millimetre():
    rng = np.random.default_rng(0)
    body, panel, box = _cabinet(rng)
    axis, pivot, angle = np.array([0, 0, 1.0]), np.array([-0.29, -0.22, 0.0]), math.radians(-50)
    R = axis_angle_matrix(axis, angle)
    p0, p1 = _views(body, panel, RigidMotion(R, pivot - R @ pivot), rng)
    clouds = clouds_from_points(p0, p1)
    # the fit's joint: axis 1.5 deg off, pivot 9 mm off, angle 2 deg off
    tilt = axis_angle_matrix(np.array([1.0, 0, 0]), math.radians(1.5))
    a0 = tilt @ axis
    q0 = pivot + np.array([0.006, -0.007, 0.0])
    motion, rec = refine_joint_motion(
        clouds, "revolute", a0, q0, angle + math.radians(2), box, RefineConfig()
    )
    assert rec.used, rec.reason
    assert rec.score_after < rec.score_before
    from structuregs.geometry import rotation_axis_angle

    u, theta = rotation_axis_angle(motion.R)
    u = u if u @ axis > 0 else -u
    theta = theta if u @ axis > 0 else -theta
    err_axis = math.degrees(math.acos(min(1.0, abs(u @ axis))))
    p_ref = np.linalg.lstsq(motion.R - np.eye(3), -motion.t, rcond=None)[0]
    assert err_axis < 0.3, err_axis
    assert _line_distance(axis, pivot, p_ref, box.center) < 0.002
    assert abs(abs(math.degrees(theta)) - 50) < 0.3


def test_drawer_travel_and_axis():
    axis, travel = np.array([0, -1.0, 0]), 0.25
    clouds, box = _pulled_clouds(1, axis, travel)
    tilt = axis_angle_matrix(np.array([0, 0, 1.0]), math.radians(2.0))
    motion, rec = refine_joint_motion(
        clouds, "prismatic", tilt @ axis, box.center, travel - 0.012, box, RefineConfig()
    )
    assert rec.used, rec.reason
    t = motion.t
    assert abs(np.linalg.norm(t) - travel) < 0.002
    assert math.degrees(math.acos(min(1.0, t @ axis / np.linalg.norm(t)))) < 0.5


def test_the_search_on_the_truncated_distance_sharpens_the_icp():
    """The Nelder-Mead search after the ICP: a drawer whose fitted slide is tilted 2 deg about
    the vertical comes out with an axis several times closer to the truth, and a lower
    truncated distance, than with the ICP alone."""
    axis, travel = np.array([0, -1.0, 0]), 0.25
    clouds, box = _pulled_clouds(1, axis, travel)
    tilt = axis_angle_matrix(np.array([0, 0, 1.0]), math.radians(2.0))
    errs, scores = {}, {}
    for evals in (0, 400):
        motion, rec = refine_joint_motion(
            clouds,
            "prismatic",
            tilt @ axis,
            box.center,
            travel - 0.012,
            box,
            RefineConfig(polish_evals=evals),
        )
        assert rec.used, rec.reason
        t = motion.t
        errs[evals] = math.degrees(math.acos(min(1.0, t @ axis / np.linalg.norm(t))))
        scores[evals] = rec.score_after
        assert abs(np.linalg.norm(t) - travel) < 0.001
    assert errs[400] < 0.5 * errs[0] and errs[400] < 0.015, errs
    assert scores[400] < scores[0]


def test_a_part_that_did_not_move_in_the_depth_is_not_refined():
    """The fit says the door opened, but both clouds show it closed: no moved points."""
    rng = np.random.default_rng(2)
    body, panel, box = _cabinet(rng)
    p0, p1 = _views(body, panel, RigidMotion.identity(), rng)
    clouds = clouds_from_points(p0, p1)
    motion, rec = refine_joint_motion(
        clouds, "revolute", np.array([0, 0, 1.0]), np.array([-0.29, -0.22, 0]), 0.8, box
    )
    assert motion is None and not rec.used
    assert "too few moved depth points" in rec.reason


def test_a_change_beyond_the_bounds_is_refused():
    """Depth showing a door opened 50 deg while the fit's joint says 44: within the default
    bounds the refinement takes it; with no relative allowance for the angle (2 deg left) the
    fit's joint stays and the record says why."""
    rng = np.random.default_rng(3)
    body, panel, box = _cabinet(rng)
    axis, pivot = np.array([0, 0, 1.0]), np.array([-0.29, -0.22, 0.0])
    R = axis_angle_matrix(axis, math.radians(-50))
    p0, p1 = _views(body, panel, RigidMotion(R, pivot - R @ pivot), rng)
    clouds = clouds_from_points(p0, p1)
    args = (clouds, "revolute", axis, pivot, math.radians(-44), box)
    motion, rec = refine_joint_motion(*args, RefineConfig())
    assert rec.used, rec.reason
    assert abs(math.degrees(rec.amount_change) + 6) < 0.3
    assert not rec.beyond_bound
    motion, rec = refine_joint_motion(*args, RefineConfig(max_amount_change=0.0))
    assert motion is None and not rec.used
    assert rec.reason.startswith("amount changed by")
    assert rec.beyond_bound  # the depth showed it elsewhere: the joint will be flagged
    assert Refinement.from_dict(rec.to_dict()).beyond_bound


def test_bad_options_name_the_key():
    with pytest.raises(RefineConfigError, match="joints.refine.mode"):
        RefineConfig(mode="always")
    with pytest.raises(RefineConfigError, match="voxel_fraction"):
        RefineConfig(voxel_fraction=0)
    with pytest.raises(RefineConfigError, match="joints.refine.polish_evals"):
        RefineConfig(polish_evals=-1)


def _slide_evidence(seed, axis, travel, handle):
    """``_pulled_clouds``, with the moved points of both states in the part's box (as the
    refinement finds them)."""
    from structuregs.articulate.refine_search import _moved_points

    clouds, box = _pulled_clouds(seed, axis, travel, handle)
    cfg, pad = RefineConfig(), 3.0 * clouds.voxel
    moved_box = OrientedBox(box.center + travel * axis, box.rotation, box.half_extents)
    src = (_moved_points(clouds, 0, box, pad, cfg), _moved_points(clouds, 1, moved_box, pad, cfg))
    return clouds, src, box


def test_a_slide_is_squared_to_its_flat_front():
    """A drawer's closed front is one flat face: a slide 3 deg off its normal (as the depth of a
    front alone can leave it) takes the normal as its axis, with the travel searched again; one
    0.5 deg off (already as good as the face's own normal) or 10 deg off (beyond front_snap_deg)
    is left alone."""
    from structuregs.articulate.refine_search import _JointParams, _snap_to_front

    axis, travel = np.array([0, -1.0, 0]), 0.2
    clouds, src, box = _slide_evidence(4, axis, travel, handle=False)
    # of the closed panel, cameras see the outer face (the rest is inside the cabinet)
    src = (src[0][src[0][:, 1] < -0.215], src[1])
    cfg = RefineConfig()
    cap = 2.0 * clouds.voxel
    for deg, snaps in ((3.0, True), (0.5, False), (10.0, False)):
        tilted = axis_angle_matrix(np.array([1.0, 0, 0]), math.radians(deg)) @ axis
        start = _JointParams("prismatic", tilted, box.center, travel - 0.005)
        x, turned = _snap_to_front(clouds, src, start, np.zeros(3), cap, cfg)
        assert (turned > 0) == snaps, (deg, turned)
        u, _, q = start.unpack(x)
        if snaps:
            assert turned == pytest.approx(deg, abs=0.2)
            assert math.degrees(math.acos(min(1.0, float(u @ axis)))) < 0.2
            assert abs(q - travel) < 0.002
        else:
            assert np.array_equal(x, np.zeros(3))


def test_the_snap_weighs_the_open_points_of_both_boxes():
    """With the part's box, the snap compares the two slides on the open state's moved points
    of both carried boxes (the fit's tilted one and the snapped one): a slide 4 deg off its
    front squares to it, to within 0.2 deg, with the travel found."""
    from structuregs.articulate.refine_search import (
        _JointParams,
        _moved_box,
        _moved_points,
        _snap_to_front,
    )

    axis, travel = np.array([0, -1.0, 0]), 0.2
    clouds, box = _pulled_clouds(4, axis, travel, handle=False)
    cfg, pad = RefineConfig(), 3.0 * clouds.voxel
    tilted = axis_angle_matrix(np.array([1.0, 0, 0]), math.radians(4.0)) @ axis
    start = _JointParams("prismatic", tilted, box.center, travel)
    closed = _moved_points(clouds, 0, box, pad, cfg)
    src = (
        closed[closed[:, 1] < -0.215],  # the closed panel's outer face, as cameras see it
        _moved_points(clouds, 1, _moved_box(box, start.motion(np.zeros(3))), pad, cfg),
    )
    x, turned = _snap_to_front(clouds, src, start, np.zeros(3), 2.0 * clouds.voxel, cfg, box=box)
    u, _, q = start.unpack(x)
    assert turned == pytest.approx(4.0, abs=0.2)
    assert math.degrees(math.acos(min(1.0, float(u @ axis)))) < 0.2
    assert abs(q - travel) < 0.002


def test_face_normal_only_of_a_flat_face():
    """The plane of a front holds its normal even with a handle's points off it (a fit to all
    the points tilts); a box's surface or a handful of points give none."""
    from structuregs.articulate.refine_search import _face_normal

    rng = np.random.default_rng(5)
    flat = rng.uniform(-1, 1, (500, 3)) * np.array([0.3, 0.002, 0.2])
    n = _face_normal(flat, 0.004, 0.8)
    assert n is not None and abs(abs(n[1]) - 1.0) < 1e-3
    # a handle: 10 % more points up to 3 cm in front of the face's top half, off to one side
    handle = rng.uniform(0, 1, (50, 3)) * np.array([0.05, -0.03, 0.1]) + [0.2, 0.0, 0.05]
    front = np.concatenate([flat, handle])
    n = _face_normal(front, 0.004, 0.8)
    assert n is not None and math.degrees(math.acos(abs(n[1]))) < 0.1
    c = front - front.mean(axis=0)  # the principal axes of all the points tilt
    tilted = np.linalg.eigh(c.T @ c)[1][:, 0]
    assert math.degrees(math.acos(abs(tilted[1]))) > 0.5
    assert _face_normal(_box_surface(rng, (0, 0, 0), (0.2, 0.2, 0.2), 2000), 0.004, 0.8) is None
    assert _face_normal(flat[:5], 0.004, 0.8) is None


def test_the_travel_is_searched_again_along_the_axis():
    """A slide whose travel is a centimetre short (where a drawer's front rests on the edge of
    its frame): the grid search along the axis finds the travel to the millimetre."""
    from structuregs.articulate.refine_search import _JointParams, _search_travel

    axis, travel = np.array([0, -1.0, 0]), 0.2
    clouds, src, box = _slide_evidence(6, axis, travel, handle=True)
    start = _JointParams("prismatic", axis, box.center, travel - 0.012)
    x, score = _search_travel(clouds, src, start, np.zeros(3), 2.0 * clouds.voxel, RefineConfig())
    assert score < 0.5 * clouds.voxel
    assert abs(start.unpack(x)[2] - travel) < 0.001
    assert np.array_equal(x[:2], np.zeros(2))


def test_the_distance_to_surface_discs_ripples_less_than_to_points():
    """A plane sampled on a grid (as the clouds are thinned on voxels): a point slid in the
    plane by half a grid step is half a step from the nearest sample, but only a quarter step
    beyond the rim of a quarter-step disc; the gap along the normal is measured whole."""
    from scipy.spatial import cKDTree

    from structuregs.articulate.refine_search import _surface_distance

    v = 0.01
    i, j = np.meshgrid(np.arange(-10, 11), np.arange(-10, 11), indexing="ij")
    grid = np.stack([i.ravel() * v, j.ravel() * v, np.zeros(i.size)], axis=1)
    surface = (grid, np.tile([0.0, 0.0, 1.0], (len(grid), 1)), cKDTree(grid))
    inner = grid[(np.abs(grid[:, 0]) < 0.05) & (np.abs(grid[:, 1]) < 0.05)]
    cap = 2 * v
    for f, expect_point, expect_disc in ((0.0, 0.0, 0.0), (0.2, 0.2, 0.0), (0.5, 0.5, 0.25)):
        q = inner + [f * v, 0.0, 0.0]
        assert _surface_distance(surface, q, cap, 0.0) == pytest.approx(expect_point * v)
        assert _surface_distance(surface, q, cap, 0.25 * v) == pytest.approx(expect_disc * v)
    lifted = inner + [0.0, 0.0, 0.3 * v]
    assert _surface_distance(surface, lifted, cap, 0.25 * v) == pytest.approx(0.3 * v)
    far = inner + [0.0, 0.0, 5 * v]
    assert np.all(_surface_distance(surface, far, cap, 0.25 * v) == cap)
    beyond_edge = np.array([[0.1 + 0.5 * v, 0.0, 0.0]])  # half a step past the plane's edge
    assert _surface_distance(surface, beyond_edge, cap, 0.25 * v)[0] == pytest.approx(0.25 * v)
