"""`structuregs render --scene wall`: a built-in unit against a wall, photos from its front."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from structuregs.capture.io import read_capture
from structuregs.capture.room import FRONT_HALF_ANGLE_DEG
from structuregs.cli import app

MARKER = "DICT_4X4_50:0:0.2"


@pytest.fixture(scope="module")
def bed(tmp_path_factory):
    out = tmp_path_factory.mktemp("wall") / "bed"
    r = CliRunner().invoke(
        app,
        [
            "render",
            "builtin:kitchen_unit",
            "--scene",
            "wall",
            "--marker",
            MARKER,
            "--views",
            "5",
            "--width",
            "160",
            "--height",
            "120",
            "--quiet",
            "-o",
            str(out),
        ],
    )
    assert r.exit_code == 0, r.output
    return out


def test_cameras_stay_in_the_front_half_space_at_two_heights(bed):
    cap = read_capture(bed)
    meta = json.loads((bed / "capture.json").read_text())
    c = np.asarray(meta["object_center"])
    nx, ny, nz, d = meta["wall"]
    assert (nx, ny, nz) == (0.0, -1.0, 0.0)  # the wall faces -y, the object's front
    for st in cap.states:
        eyes = np.array([v.camera.center for v in st.views])
        rel = eyes - c
        az = np.degrees(np.arctan2(rel[:, 1], rel[:, 0]))  # the front normal is at -90
        assert np.all(np.abs(az + 90.0) <= FRONT_HALF_ANGLE_DEG + 1e-6), az
        assert np.ptp(az) > 60.0  # an arc, not one place
        assert np.all(eyes @ np.array([nx, ny, nz]) + d > 0.5 * meta["object_radius"])
        elev = np.degrees(np.arctan2(rel[:, 2], np.linalg.norm(rel[:, :2], axis=1)))
        assert elev.min() < 25.0 < 30.0 < elev.max()  # a low pass and a high one
    assert len(list((bed / "photos" / "start").glob("*.jpg"))) == 5


def test_the_unit_stands_on_the_floor_flush_with_the_wall(bed):
    import trimesh

    meta = json.loads((bed / "capture.json").read_text())
    wall_y = meta["wall"][3]
    cab = trimesh.load(bed / "gt_meshes" / "base.obj", force="mesh")
    lo, hi = cab.bounds
    assert lo[2] == pytest.approx(0.0, abs=1e-6)
    assert hi[1] == pytest.approx(wall_y, abs=2e-3)  # its back against the wall
    assert meta["scene"]["kind"] == "wall"


def test_ground_truth_joints_are_written_in_the_scene_frame(bed):
    gt = read_capture(bed).gt
    by_type = {j.type: j for j in gt.joints}
    assert sorted(by_type) == ["prismatic", "revolute"]
    slide, hinge = by_type["prismatic"], by_type["revolute"]
    assert np.allclose(slide.axis, [0, -1, 0]) and slide.amount == pytest.approx(0.18)
    assert np.allclose(np.abs(hinge.axis), [0, 0, 1]) and hinge.amount == pytest.approx(0.8)
    meta = json.loads((bed / "capture.json").read_text())
    # the hinge is on the unit's front, in front of the wall by the carcass' depth and the door
    assert meta["wall"][3] - hinge.pivot[1] == pytest.approx(0.45 + 0.018, abs=3e-3)
    assert hinge.pivot[2] == pytest.approx(0.0, abs=1e-6)
