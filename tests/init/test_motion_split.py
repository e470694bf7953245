"""Touching movable parts split by their motions (structuregs.model.motion_split).

Synthetic point sets for the maths, then the built-in four-part cabinet (two doors over two
drawers, all opened and touching) rendered with depth and initialized through the CLI: one
moving cluster without the split, four boxes with it, each on its own part.
"""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from structuregs.model.motion_split import MotionSplitConfig, split_by_motion
from structuregs.model.types import RigidMotion

STEP = 0.01  # grid spacing of the synthetic surfaces (m)


def _face(origin, u, v, nu, nv) -> np.ndarray:
    """Grid points of a rectangle origin + i STEP u + j STEP v."""
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    return np.asarray(origin) + STEP * (i.reshape(-1, 1) * u + j.reshape(-1, 1) * v)


def _drawer(x0, z0, width=30, height=12, depth=15):
    """A drawer's front (y = 0 plane) and its side walls behind it (toward +y), as cameras at
    its height see it pulled out. (Its top, seen from above, turned by 90 deg lands on the
    closed front as well as the slide does: on rendered captures the seen-empty test decides,
    see the cabinet test below.)"""
    ex, ey, ez = np.eye(3)
    front = _face((x0, 0.0, z0), ex, ez, width, height)
    left = _face((x0, STEP, z0), ey, ez, depth, height)
    right = _face((x0 + (width - 1) * STEP, STEP, z0), ey, ez, depth, height)
    return front, np.concatenate([front, left, right])


def _split(X, targets, **kw):
    cfg = MotionSplitConfig(**kw)
    return split_by_motion(X, targets, d=2 * STEP, eps=2 * STEP, min_points=20, cfg=cfg)


def test_two_stacked_drawers_pulled_out_by_different_amounts():
    # closed: the fronts flush at y = 0 (what the other state saw); open: pulled out along -y
    f_top, top = _drawer(0.0, 0.13)
    f_bot, bot = _drawer(0.0, 0.0)
    X = np.concatenate([top + [0, -0.15, 0], bot + [0, -0.10, 0]])
    truth = np.r_[np.zeros(len(top), int), np.ones(len(bot), int)]
    pieces, report = _split(X, np.concatenate([f_top, f_bot]))
    assert len(pieces) == 2, report
    travels = sorted(float(p.motion.t[1]) for p in pieces)
    assert travels == pytest.approx([0.10, 0.15], abs=0.005)
    for p in pieces:  # each piece is one drawer, whole
        labels = truth[p.index]
        assert np.mean(labels == np.bincount(labels).argmax()) > 0.95
        assert len(p.index) > 0.9 * len(top)
        assert np.allclose(p.motion.R, np.eye(3), atol=1e-9)


def test_a_single_drawer_stays_whole():
    f, d = _drawer(0.0, 0.0)
    pieces, report = _split(d + [0, -0.15, 0], f)
    assert len(pieces) == 1, report
    assert len(pieces[0].index) == len(d)
    assert pieces[0].motion.t == pytest.approx([0, 0.15, 0], abs=0.005)


def test_two_doors_turned_opposite_ways_and_no_motion():
    ex, _, ez = np.eye(3)
    left = _face((0.0, 0.0, 0.0), ex, ez, 25, 40)  # closed doors side by side in the y = 0 plane
    right = _face((0.26, 0.0, 0.0), ex, ez, 25, 40)
    hinge_l, hinge_r = np.array([0.0, 0.0, 0.0]), np.array([0.50, 0.0, 0.0])
    open_l = RigidMotion(Rotation.from_rotvec([0, 0, -0.8]).as_matrix(), np.zeros(3))
    open_r = RigidMotion(Rotation.from_rotvec([0, 0, 0.6]).as_matrix(), np.zeros(3))
    X = np.concatenate(
        [open_l.apply(left - hinge_l) + hinge_l, open_r.apply(right - hinge_r) + hinge_r]
    )
    pieces, report = _split(X, np.concatenate([left, right]))
    assert len(pieces) == 2, report
    angles = sorted(np.degrees(Rotation.from_matrix(p.motion.R).magnitude()) for p in pieces)
    assert angles == pytest.approx(sorted(np.degrees([0.8, 0.6])), abs=1.0)
    # points that land nowhere give no piece at all
    none, _ = _split(X + [0, 0, 5.0], np.concatenate([left, right]))
    assert none == []


def test_side_walls_join_their_own_front_not_the_wall_across_the_gap():
    # two stacked drawers' side walls (strips along y), 1.5 cm apart in z, 1 cm point spacing;
    # the upper wall is seeded whole, the lower one only at its front end (y = 0): growing by
    # hops over the full 2 cm radius would hand the lower wall's back to the upper drawer
    from structuregs.model.motion_split import _grow

    _, ey, ez = np.eye(3)
    lower = _face((0.0, 0.0, 0.0), ey, ez, 20, 3)
    upper = _face((0.0, 0.0, 0.02 + 0.015), ey, ez, 20, 3)
    points = np.concatenate([upper, lower])
    seeds = [np.arange(len(upper)), len(upper) + np.nonzero(lower[:, 1] < 0.005)[0]]
    label = _grow(points, seeds, eps=0.02)
    assert (label[: len(upper)] == 0).all()
    assert (label[len(upper) :] == 1).all()
    # grown by hops over the full radius alone, the lower wall goes to the upper drawer
    hops = _grow(points, seeds, eps=0.02, stages=(1.0,))
    assert np.mean(hops[len(upper) :] == 0) > 0.5


def test_bad_option():
    with pytest.raises(ValueError, match="init.motion_split.mode must be 'auto' or 'off'"):
        MotionSplitConfig(mode="yes")


@pytest.fixture(scope="module")
def cabinet4(tmp_path_factory):
    from structuregs.capture.render import RenderConfig, render_capture

    out = tmp_path_factory.mktemp("cabinet4") / "capture"
    render_capture(
        "builtin:cabinet4",
        out,
        RenderConfig(views=24, width=128, height=128, depth=True, progress=False),
    )
    return out


def _run_init(capture, out, *extra):
    from typer.testing import CliRunner

    from structuregs.cli import app

    res = CliRunner().invoke(app, ["init", str(capture), "--out", str(out), *extra])
    assert res.exit_code == 0, res.output
    return json.loads(out.read_text())


def _state1_part_vertices(capture) -> dict:
    """Each movable part's GT mesh vertices at the capture's second state."""
    import trimesh

    from structuregs.capture.io import read_capture

    gt = read_capture(capture).gt
    out = {}
    for part in gt.parts:
        if not part.movable:
            continue
        j = gt.joint(part.joint)
        v = np.asarray(trimesh.load(part.mesh, force="mesh").vertices)
        if j.type == "prismatic":
            out[part.name] = v + j.amount * j.axis
        else:
            R = Rotation.from_rotvec(j.amount * j.axis).as_matrix()
            out[part.name] = (v - j.pivot) @ R.T + j.pivot
    return out


def test_cabinet4_init_finds_four_parts(cabinet4, tmp_path):
    whole = _run_init(cabinet4, tmp_path / "off.json", "--set", "init.motion_split.mode=off")
    assert len(whole["parts"]) == 2  # the four touching parts are one moving cluster
    split = _run_init(cabinet4, tmp_path / "auto.json")
    parts = split["parts"][1:]
    assert len(parts) == 4, split["diagnostics"]["motion_splits"]
    # every box on a different part: its centre inside that part's (state-1) bounds and
    # outside the others' (the box covers what moved into view: a drawer's pulled-out end)
    found = set()
    for p in parts:
        c = np.asarray(p["center"])
        inside = [
            name
            for name, v in _state1_part_vertices(cabinet4).items()
            if np.all(c > v.min(0) - 0.01) and np.all(c < v.max(0) + 0.01)
        ]
        assert len(inside) == 1, (c, inside)
        found.add(inside[0])
    assert len(found) == 4
