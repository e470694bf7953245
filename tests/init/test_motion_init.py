"""Motions measured on two point clouds (structuregs.model.motion_init) on synthetic surfaces."""

import math

import numpy as np
import pytest

from structuregs.geometry import axis_angle_matrix
from structuregs.model.init import fit_box
from structuregs.model.motion_init import estimate_motions


def _plate(rng, n, x=(0.0, 1.0), z=(0.0, 1.0), y=0.0):
    return np.stack([rng.uniform(*x, n), np.full(n, y), rng.uniform(*z, n)], 1)


def _box_surface(rng, n, lo, hi, skip_face=None):
    """Points on the faces of an axis-aligned box, without face ``skip_face`` = (axis, side)."""
    pts = []
    for axis in range(3):
        for side in (0, 1):
            if skip_face == (axis, side):
                continue
            p = rng.uniform(lo, hi, (n, 3))
            p[:, axis] = (lo, hi)[side][axis]
            pts.append(p)
    return np.concatenate(pts)


def _scene(motion, rng):
    """Cabinet [0,1]^2 x [0,1] open at y = 0, a door/drawer front there; state 1 = opened."""
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0])
    base = _box_surface(rng, 1500, lo, hi, skip_face=(1, 0))
    front = _plate(rng, 1500)
    front1 = motion(front)
    clouds = (np.concatenate([base, front]), np.concatenate([base, front1]))
    labels = (
        np.r_[np.zeros(len(base), int), -np.ones(len(front), int)],
        np.r_[np.zeros(len(base), int), np.ones(len(front), int)],
    )
    boxes = [fit_box(base), fit_box(front1, pad=0.01)]
    return clouds, labels, boxes


def _line_distance(p, a, q, b):
    n = np.cross(a, b)
    if np.linalg.norm(n) < 1e-6:
        d = q - p
        return float(np.linalg.norm(d - (d @ a) * a))
    return float(abs((q - p) @ n) / np.linalg.norm(n))


@pytest.mark.parametrize("angle_deg", [40.0, 72.0])
def test_door_angle_and_hinge_are_recovered(angle_deg):
    rng = np.random.default_rng(0)
    hinge = np.array([0.0, 0.0, 0.0])
    R = axis_angle_matrix([0.0, 0.0, 1.0], -math.radians(angle_deg))  # swings outward (towards -y)
    clouds, labels, boxes = _scene(lambda p: (p - hinge) @ R.T + hinge, rng)
    motions, report = estimate_motions(clouds, labels, boxes, moving_state=1, spacing=0.02)
    assert report[0]["accepted"], report
    M = motions[1]  # state 1 -> 0: closes the door
    R10 = M.R
    angle = math.degrees(math.acos(np.clip((np.trace(R10) - 1) / 2, -1, 1)))
    assert abs(angle - angle_deg) < 1.5, report
    w, V = np.linalg.eig(R10)
    axis = np.real(V[:, np.argmin(np.abs(w - 1))])
    assert abs(abs(axis[2]) - 1) < 1e-3
    pivot = np.linalg.lstsq(R10 - np.eye(3), -M.t, rcond=None)[0]
    assert _line_distance(pivot, axis, hinge, np.array([0, 0, 1.0])) < 0.01


def test_drawer_travel_is_recovered():
    rng = np.random.default_rng(1)
    travel = np.array([0.0, -0.35, 0.0])
    clouds, labels, boxes = _scene(lambda p: p + travel, rng)
    motions, report = estimate_motions(clouds, labels, boxes, moving_state=1, spacing=0.02)
    assert report[0]["accepted"], report
    assert np.allclose(motions[1].R, np.eye(3), atol=0.01)
    assert np.linalg.norm(motions[1].t + travel) < 0.01


def test_unexplained_motion_is_not_accepted():
    """Moving points with nothing like them in the other state: T1 stays the identity."""
    rng = np.random.default_rng(2)
    clouds, labels, boxes = _scene(lambda p: p + [0.0, -0.35, 0.0], rng)
    far = rng.uniform(3, 4, (1500, 3))  # the other state's moved points are elsewhere, shapeless
    c0 = np.concatenate([clouds[0][labels[0] == 0], far])
    motions, report = estimate_motions(
        (c0, clouds[1]), (labels[0], labels[1]), boxes, 1, spacing=0.02
    )
    assert not report[0]["accepted"] and report[0]["score"] < 0.5
    assert np.allclose(motions[1].R, np.eye(3)) and np.allclose(motions[1].t, 0)


def test_nothing_to_explain_needs_a_close_landing():
    """No moving point in the other state (a drawer pushed flush): only the landing term is
    scored, and a shapeless counterpart does not land closely enough to be accepted."""
    rng = np.random.default_rng(3)
    clouds, labels, boxes = _scene(lambda p: p + [0.0, -0.35, 0.0], rng)
    far = rng.uniform(3, 4, (1500, 3))
    c0 = np.concatenate([clouds[0][labels[0] == 0], far])
    motions, report = estimate_motions(
        (c0, clouds[1]), (np.zeros(len(c0), int), labels[1]), boxes, 1, spacing=0.02
    )
    assert not report[0]["accepted"] and np.allclose(motions[1].t, 0)


def test_free_space_counts_points_seen_through():
    """A camera at the origin looking down +z at a wall 2 m away, masked to the left half: in
    front of the wall is seen-empty, on it or behind it is not, off the mask is empty."""
    from structuregs.capture.types import Camera, View
    from structuregs.model.visual_hull import FreeSpace

    K = np.array([[50.0, 0, 32], [0, 50.0, 32], [0, 0, 1]])
    cam = Camera(K=K, viewmat=np.eye(4), width=64, height=64)
    mask = np.zeros((64, 64), bool)
    mask[:, :32] = True
    depth = np.where(mask, 2.0, 0.0).astype(np.float32)
    view = View(name="v", rgb=np.zeros((64, 64, 3), np.uint8), mask=mask, camera=cam, depth=depth)
    free = FreeSpace([view], depth_tol=0.05, pixel_tol=2)
    x = -0.4  # left half (u = 22)
    pts = np.array(
        [
            [x, 0, 1.0],
            [x, 0, 1.97],
            [x, 0, 2.0],
            [x, 0, 3.0],  # front, on (within tol), on, behind
            [0.4, 0, 2.0],  # right half: background
            [0.01, 0, 2.0],  # one pixel right of the mask edge: within the slack
            [5.0, 0, 1.0],
            [x, 0, -1.0],
        ]
    )  # outside the image; behind the camera
    assert free(pts).tolist() == [1, 0, 0, 0, 1, 0, 0, 0]
    assert FreeSpace([view], 0.05, pixel_tol=0)(pts[5:6]).tolist() == [1]


def test_free_space_slack_in_metres_scales_with_the_image():
    """The same scene photographed at 64 and at 320 px: a point 1.2 cm beside the silhouette
    (2 m away) is 0.3 px out at 64 px and 1.5 px at 320 px, inside the 2 px slack at both; at
    5 cm it is 6.25 px out at 320 px, seen empty with the pixel slack alone and not with a
    slack of 6 cm at the object's distance (8 px at 320 px; at 64 px that is 2 px, so
    the 2 px minimum stays)."""
    from structuregs.capture.types import Camera, View
    from structuregs.model.visual_hull import FreeSpace

    def view(n):
        f = 50.0 * n / 64
        K = np.array([[f, 0, n / 2], [0, f, n / 2], [0, 0, 1]])
        mask = np.zeros((n, n), bool)
        mask[:, : n // 2] = True
        cam = Camera(K=K, viewmat=np.eye(4), width=n, height=n)
        return View(name="v", rgb=np.zeros((n, n, 3), np.uint8), mask=mask, camera=cam)

    center = np.array([0.0, 0.0, 2.0])
    pts = np.array([[0.012, 0, 2.0], [0.05, 0, 2.0]])
    small, large = view(64), view(320)
    assert FreeSpace([large], 0.05, 2)(pts).tolist() == [0, 1]
    wide = FreeSpace([large], 0.05, 2, slack_m=0.06, center=center)
    assert wide.pixel_tols == [8] and wide(pts).tolist() == [0, 0]
    assert FreeSpace([small], 0.05, 2, slack_m=0.06, center=center).pixel_tols == [2]


def test_free_space_with_noisy_depth_takes_the_views_majority():
    """Five views of a wall 2 m away (one camera), two of them with a stereo outlier at 3 m
    where the point is: read as exact depth the point on the wall is seen through twice, with
    ``noisy_depth`` the three views that put the wall there win. A point in front of the wall
    is seen through by all five either way. On a sparse map, a depth beside the point's pixel
    (none at it) empties the point only when read as exact depth."""
    from structuregs.capture.types import Camera, View
    from structuregs.model.visual_hull import FreeSpace

    K = np.array([[50.0, 0, 32], [0, 50.0, 32], [0, 0, 1]])
    cam = Camera(K=K, viewmat=np.eye(4), width=64, height=64)
    mask = np.ones((64, 64), bool)
    x = -0.4  # pixel (22, 32)

    def view(depth):
        return View(name="v", rgb=np.zeros((64, 64, 3), np.uint8), mask=mask, camera=cam,
                    depth=depth.astype(np.float32))  # fmt: skip

    wall = np.full((64, 64), 2.0)
    outlier = wall.copy()
    outlier[30:35, 20:25] = 3.0
    views = [view(wall)] * 3 + [view(outlier)] * 2
    pts = np.array([[x, 0, 2.0], [x, 0, 1.0]])
    assert FreeSpace(views, 0.05, 2)(pts).tolist() == [2, 5]
    assert FreeSpace(views, 0.05, 2, noisy_depth=True)(pts).tolist() == [0, 5]
    sparse = np.zeros((64, 64))
    sparse[32, 23] = 3.0  # one pixel right of the point's, nothing at it
    assert FreeSpace([view(sparse)], 0.05, 2)(pts[:1]).tolist() == [1]
    assert FreeSpace([view(sparse)], 0.05, 2, noisy_depth=True)(pts[:1]).tolist() == [0]


def test_motion_into_seen_empty_space_is_refused():
    """The door's closing motion is right by the points, but the other state's views saw empty
    space where it would put the door: refused (and ranked after any consistent motion)."""
    rng = np.random.default_rng(0)
    R = axis_angle_matrix([0.0, 0.0, 1.0], -math.radians(40.0))
    clouds, labels, boxes = _scene(lambda p: p @ R.T, rng)
    free_none = estimate_motions(
        clouds, labels, boxes, 1, spacing=0.02, free_space=lambda p: np.zeros(len(p), bool)
    )
    assert free_none[1][0]["accepted"] and free_none[1][0]["free"] == 0.0

    def seen_empty_at_front(p):  # "the views saw through the cabinet's front plane"
        return np.abs(p[:, 1]) < 0.05

    motions, report = estimate_motions(
        clouds, labels, boxes, 1, spacing=0.02, free_space=seen_empty_at_front
    )
    assert not report[0]["accepted"] and np.allclose(motions[1].t, 0), report
    closing = [o for o in report[0]["options"] if abs(o["rotation_deg"] - 40.0) < 1.0]
    assert closing and all(o["free"] == 1.0 for o in closing)
    # the consistent options come first; the right one, inconsistent here, after them
    frees = [o["free"] for o in report[0]["options"]]
    assert frees[0] <= 0.1 and frees.index(1.0) > 0 and abs(report[0]["rotation_deg"] - 40.0) > 1.0
