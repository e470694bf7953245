"""A table-top object from photos: a 16 cm box with a hinged lid on a desk
(``render --scene desk``), a 5 cm marker beside it on the desk top, hand-held photos from
30-40 cm all round, through ``structuregs run PHOTOS`` with no cameras and no masks given.

The support plane is the desk top, not the room's floor 0.75 m below: the marker lies on it and
the frame takes its normal. Acceptance bounds: every photo registered, the lid found as a
revolute joint, axis < 2 deg, pivot < 5 mm, angle < 5 %, the simulation checks passing.
"""

import json

import pytest

from helpers.joint_eval import estimate_errors
from helpers.photo_bed import render_photo_bed, run_photos

MARKER = "DICT_4X4_50:0:0.05"


def _run_and_check(tmp_path, effects: str, views: int) -> None:
    from structuregs.articulate import read_joints
    from structuregs.capture.io import read_capture

    truth = render_photo_bed(
        "builtin:small_box",
        tmp_path / "truth",
        views=views,
        scene="desk",
        effects=effects,
        marker=MARKER,
    )
    out = tmp_path / "out"
    run_photos(truth / "photos", out, num_parts=2, marker=MARKER)
    rep = json.loads((out / "capture" / "sfm.json").read_text())
    assert rep["registered"] == {"start": [views, views], "end": [views, views]}
    frame = rep["frame"]
    assert frame["source"] == "marker" and frame["z_from"] == "support plane", frame
    assert frame["marker_off_plane_sides"] < 0.25  # the plane found is the desk top
    rows = estimate_errors(read_joints(out / "articulate" / "joints.json"), read_capture(truth).gt)
    print(*rows, sep="\n")
    (row,) = rows
    assert row["type_ok"], row
    assert row["axis_err_deg"] < 2.0, row
    assert row["pivot_err_m"] < 0.005, row
    assert row["amount_rel_err"] < 0.05, row
    check = json.loads((out / "check" / "report.json").read_text())
    assert check["counts"]["fail"] == 0, check["counts"]


@pytest.mark.slow
def test_small_box_on_a_desk_from_clean_photos(tmp_path):
    _run_and_check(tmp_path, "", 24)


@pytest.mark.slow
def test_small_box_on_a_desk_from_phone_photos(tmp_path):
    """What the phone does to the photos (exposure, vignetting, noise, blur, JPEG, the lens) at
    30 photos per state; the desk top keeps its marks, and no clutter, hand or lamp (the room
    scene's CI setting)."""
    _run_and_check(tmp_path, "phone,floor=0,clutter=0,hand=0,light=0", 30)
