"""Carving parent hulls so moving parts clear them (exporters.clearance)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from exporters.asset import Joint, JointLimits
from exporters.clearance import Box, carve, carve_clearance


def _box(extents, center=(0, 0, 0)):
    m = trimesh.creation.box(extents=extents)
    m.apply_translation(center)
    return m


def _separated_from(piece, box, gap):
    """Some face plane of the grown box has the whole piece outside."""
    v = piece.vertices
    for i in range(3):
        for s in (1, -1):
            n = s * box.axes[:, i]
            if (v @ n).min() >= n @ box.center + box.half[i] + gap - 1e-9:
                return True
    return False


def test_carve_box_out_of_box_is_exact():
    hull = _box((1.0, 1.0, 1.0))
    inner = Box(np.array([0.2, 0.0, 0.0]), np.eye(3), np.array([0.2, 0.2, 0.2]))
    pieces = carve(hull, inner, gap=0.01)
    assert 2 <= len(pieces) <= 6
    assert all(p.is_convex and _separated_from(p, inner, 0.01) for p in pieces)
    union = trimesh.boolean.union(pieces, engine="manifold")
    assert union.volume == pytest.approx(1.0 - 0.42**3, rel=1e-5)


def test_disjoint_and_grazing_boxes():
    hull = _box((1.0, 1.0, 1.0))
    far = Box(np.array([3.0, 0, 0]), np.eye(3), np.full(3, 0.2))
    assert carve(hull, far, 0.01) == [hull]
    graze = Box(np.array([0.0, 0.0, 0.7]), np.eye(3), np.array([2.0, 2.0, 0.25]))  # skims the top
    pieces = carve(hull, graze, 0.01)
    assert len(pieces) == 1 and pieces[0].volume == pytest.approx(0.5 + 0.45 - 0.01, rel=1e-6)


def test_drawer_sweep_and_door_swing_are_cleared():
    body = [_box((0.6, 0.6, 0.6), (0, 0, 0.3))]  # solid, like a coarse CoACD hull
    drawer = [_box((0.4, 0.5, 0.2), (0.08, 0, 0.4))]  # inside the body, slides along +x
    door = [_box((0.02, 0.6, 0.6), (0.31, 0, 0.3))]  # on the front face
    # frames: the drawer link at its centroid, the door link on its hinge (x=0.32, y=-0.3)
    T_drawer = np.eye(4)
    T_drawer[:3, 3] = [0.08, 0, 0.4]
    T_door = np.eye(4)
    T_door[:3, 3] = [0.32, -0.3, 0.3]
    hulls = {
        "body": body,
        "drawer": [h.copy().apply_translation(-T_drawer[:3, 3]) for h in drawer],
        "door": [h.copy().apply_translation(-T_door[:3, 3]) for h in door],
    }
    joints = [
        Joint(
            "slide",
            "prismatic",
            "body",
            "drawer",
            T_drawer,
            np.array([1.0, 0, 0]),
            JointLimits(0.0, 0.3),
        ),
        # about -z the door (along +y from the hinge) swings outward, to +x
        Joint(
            "hinge",
            "revolute",
            "body",
            "door",
            T_door,
            np.array([0, 0, -1.0]),
            JointLimits(0.0, 1.5),
        ),
    ]
    out, report = carve_clearance(hulls, joints, clearance=0.005)
    assert report.carved["body"][0] == 1 and report.carved["body"][1] >= 2
    assert out["drawer"] == hulls["drawer"] and out["door"] == hulls["door"]
    carved = out["body"]

    # sample the moving parts over their ranges: no point of them is inside a body piece
    def inside(points):
        return any(trimesh.convex.is_convex(p) and np.any(p.contains(points)) for p in carved)

    for q in np.linspace(0, 0.3, 7):
        pts = drawer[0].sample(400, seed=1) + [q, 0, 0]
        assert not inside(pts), q
    for q in np.linspace(0, 1.5, 16):
        c, s = np.cos(-q), np.sin(-q)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        pts = (door[0].sample(400, seed=2) - T_door[:3, 3]) @ R.T + T_door[:3, 3]
        assert not inside(pts), q
    # ... and the body keeps what the drawer's sweep (0.425 x 0.51 x 0.21 m with the clearance)
    # does not take; the door swings outside it
    volume = trimesh.boolean.union(carved, engine="manifold").volume
    assert volume == pytest.approx(0.6**3 - 0.425 * 0.51 * 0.21, rel=0.02)


def test_tilted_drawer_sweep_is_cleared():
    """A fitted drawer box is rarely parallel to its slide: copies of its tilted box along the
    slide leave wedges of the sweep uncovered (a MuJoCo reachability failure on PartNet 40147)."""
    body = [_box((0.6, 0.6, 0.6), (0, 0, 0.3))]
    tilt = trimesh.transformations.rotation_matrix(np.radians(6.0), [0, 1, 0])
    drawer = _box((0.4, 0.5, 0.15))
    drawer.apply_transform(tilt)
    drawer.apply_translation([0.08, 0, 0.4])
    T = np.eye(4)
    T[:3, 3] = [0.08, 0, 0.4]
    hulls = {"body": body, "drawer": [drawer.copy().apply_translation(-T[:3, 3])]}
    joint = Joint(
        "slide", "prismatic", "body", "drawer", T, np.array([1.0, 0, 0]), JointLimits(0.0, 0.3)
    )
    out, _ = carve_clearance(hulls, [joint], clearance=0.002)
    pts = drawer.sample(4000, seed=3)
    for q in np.linspace(0, 0.3, 31):
        moved = pts + [q, 0, 0]
        assert not any(np.any(p.contains(moved)) for p in out["body"]), q
    # one box along the slide: the body keeps its top, bottom and sides around the drawer
    volume = trimesh.boolean.union(out["body"], engine="manifold").volume
    assert volume > 0.6**3 - 0.43 * 0.51 * 0.2
