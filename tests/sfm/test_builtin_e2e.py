"""Built-in furniture from photos: a kitchen unit against a wall (``render --scene wall``),
photographed from its front half-space only (+-70 deg), the marker on the floor in front,
through ``structuregs run PHOTOS`` with no cameras and no masks given.

The sfm stage must see that the photos cover the front only, find the wall behind the unit
and bound the object by it; the carcass is the fixed base; the drawer and the door are found
from the two states. Acceptance bounds: every photo registered, the wall within 1 cm, joint
types right, axis < 2 deg, pivot < 2 cm, travel/angle < 5 %.
"""

import json

import pytest

from helpers.joint_eval import estimate_errors, joints_ok
from helpers.photo_bed import render_photo_bed, run_photos


def _run(tmp_path, effects: str, views: int):
    truth = render_photo_bed(
        "builtin:kitchen_unit", tmp_path / "truth", views=views, scene="wall", effects=effects
    )
    run_photos(truth / "photos", tmp_path / "out", num_parts=3)
    return truth, tmp_path / "out"


def _check(truth, out, views: int) -> None:
    from structuregs.articulate import read_joints
    from structuregs.capture.io import read_capture

    rep = json.loads((out / "capture" / "sfm.json").read_text())
    assert rep["registered"] == {"start": [views, views], "end": [views, views]}
    assert rep["setting"] == "built-in"
    true_wall = json.loads((truth / "capture.json").read_text())["wall"]
    got_wall = rep["wall"]["plane"]
    assert abs(got_wall[3] - true_wall[3]) < 0.01, (got_wall, true_wall)
    gt = read_capture(truth).gt
    rows = estimate_errors(read_joints(out / "articulate" / "joints.json"), gt)
    print(*rows, sep="\n")
    assert len(rows) == 2 and joints_ok(rows), rows


@pytest.mark.slow
def test_kitchen_unit_from_clean_photos(tmp_path):
    truth, out = _run(tmp_path, "", 20)
    _check(truth, out, 20)


@pytest.mark.slow
def test_kitchen_unit_from_phone_photos(tmp_path):
    """All the phone's effects, the plainer floor included, at 30 photos per state."""
    truth, out = _run(tmp_path, "phone", 30)
    _check(truth, out, 30)
