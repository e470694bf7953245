"""`structuregs render --scene desk`: a table-top object on a desk, photographed close."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from structuregs.capture.io import read_capture
from structuregs.capture.room import (
    DESK_HEIGHT,
    DESK_MIN_HALF,
    ROOM_MIN_HALF,
    desk_texture,
    room_layout,
)
from structuregs.cli import app

MARKER = "DICT_4X4_50:0:0.05"


@pytest.fixture(scope="module")
def bed(tmp_path_factory):
    out = tmp_path_factory.mktemp("desk") / "bed"
    args = ["render", "builtin:small_box", "--scene", "desk", "--marker", MARKER]
    args += ["--effects", "hand"]  # its geoms wait far under the floor: the near plane's test
    args += ["--views", "4", "--width", "160", "--height", "120", "--quiet", "-o", str(out)]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    return out


def test_the_small_box_is_a_table_top_object():
    from structuregs.capture.builtins import get_builtin

    obj = get_builtin("small_box")
    assert "0.16 x 0.11 x 0.08 m" in obj.description
    (hinge,) = obj.joints
    assert hinge.type == "revolute" and hinge.origin == pytest.approx((0.0, 0.055, 0.08))


def test_ground_truth_is_in_the_desk_frame(bed):
    """The desk top is z = 0, the marker's centre the origin; the hinge is the box's back top
    edge, 8 cm above the desk, behind the marker; the room's floor is 0.75 m below."""
    import trimesh

    gt = read_capture(bed).gt
    (j,) = gt.joints
    meta = json.loads((bed / "capture.json").read_text())
    assert j.type == "revolute" and np.allclose(j.axis, [-1, 0, 0])
    assert j.amount == pytest.approx(0.95)
    box = trimesh.load(bed / "gt_meshes" / "base.obj", force="mesh")
    lo, hi = box.bounds
    assert lo[2] == pytest.approx(0.0, abs=1e-6) and hi[2] == pytest.approx(0.08, abs=1e-6)
    assert hi[0] - lo[0] == pytest.approx(0.16, abs=1e-6)
    assert j.pivot[2] == pytest.approx(0.08, abs=1e-6) and j.pivot[1] == pytest.approx(hi[1])
    assert lo[1] > 0.05 * 0.75  # clear of the marker and its white border at the origin
    scene = meta["scene"]
    assert scene["kind"] == "desk" and scene["floor_z"] == 0.0
    assert scene["room_floor_z"] == pytest.approx(-DESK_HEIGHT)
    cx, cy, hx, hy = scene["desk"]
    assert hx >= DESK_MIN_HALF[0] and hy >= DESK_MIN_HALF[1]
    assert abs(cy - 0.0) <= hy and abs(cy - j.pivot[1]) <= hy  # marker and box on the desk


def test_cameras_walk_around_the_object_close(bed):
    """A small object is photographed from 2.2-3.0 of its radii (30-40 cm), at two heights,
    all round, always above the desk top."""
    cap = read_capture(bed)
    meta = json.loads((bed / "capture.json").read_text())
    c, r = np.asarray(meta["object_center"]), meta["object_radius"]
    assert 0.09 < r < 0.15
    for st in cap.states:
        eyes = np.array([v.camera.center for v in st.views])
        dist = np.linalg.norm(eyes - c, axis=1)
        assert np.all((dist > 2.0 * r) & (dist < 3.2 * r)) and dist.max() < 0.5, dist
        assert np.all(eyes[:, 2] > 0.02)
        rel = eyes - c
        elev = np.degrees(np.arctan2(rel[:, 2], np.linalg.norm(rel[:, :2], axis=1)))
        assert elev[:2].max() < 25.0 < 30.0 < elev[2:].min()  # a low loop, then a high one
        az = np.degrees(np.arctan2(rel[:, 1], rel[:, 0]))
        assert np.ptp(np.unwrap(np.radians(az))) > np.radians(90)
    assert len(list((bed / "photos" / "start").glob("*.jpg"))) == 4


def test_the_near_plane_does_not_clip_the_close_object(bed):
    """Every view shows the whole box: none of its silhouette is cut by the near plane."""
    cap = read_capture(bed)
    for st in cap.states:
        for v in st.views:
            share = v.mask.mean()
            assert 0.05 < share < 0.6, (v.name, share)


def test_near_plane_follows_the_object_not_the_room():
    from dataclasses import replace

    from structuregs.capture.assets import load_asset

    lay = replace(room_layout(np.array([0.0, 0.0, 0.04]), 0.12, 0.0, None, desk=True), hand=1.0)
    m = load_asset("builtin:small_box", 64, 48, room=lay).model
    assert m.stat.extent > 10.0  # the hand's hiding place far under the floor
    assert m.vis.map.znear * m.stat.extent < 0.1 * 0.12


def test_the_room_around_the_desk_has_real_size():
    lay = room_layout(np.array([0.0, 0.0, 0.05]), 0.12, 0.0, None, desk=True)
    assert lay.half_size >= ROOM_MIN_HALF and lay.height > 2.0
    assert lay.floor_z == -DESK_HEIGHT and lay.desk is not None
    plain = room_layout(np.array([0.0, 0.0, 0.05]), 0.12, 0.0, None)
    assert plain.desk is None and plain.floor_z == 0.0 and plain.half_size == pytest.approx(0.72)


def test_desk_texture_is_seeded_textured_and_plainer_with_the_floor_effect():
    a, b = desk_texture(3, size=256), desk_texture(3, size=256)
    assert a.shape == (256, 256, 3) and np.array_equal(a, b)
    assert not np.array_equal(a, desk_texture(4, size=256))
    gray = a.astype(float).mean(axis=2)
    plain = desk_texture(3, size=256, plain=1.0).astype(float).mean(axis=2)
    assert gray.std() > 1.5 * plain.std() > 0
    # wood grain: the texture varies more across the grain (y) than along it (x)
    assert np.abs(np.diff(gray, axis=0)).mean() > np.abs(np.diff(gray, axis=1)).mean()
