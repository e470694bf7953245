"""Ten phone photos per state of the built-in kitchen unit against a wall (every phone effect
on: exposure, white balance, vignetting, noise, blur, JPEG, lens, plain floor, clutter, a
hand, the lamp), through ``structuregs run PHOTOS`` with no cameras and no masks given.

Acceptance: every photo registered; a joint of the wrong type, or outside axis 4 deg / pivot
4 cm, is never reported with high confidence (it must be doubtful, its score under 0.5), so the
run's warnings tell the user which joints to trust; and every joint is of the right type and
within those bounds.
"""

import json

import pytest

from helpers.joint_eval import estimate_errors
from helpers.photo_bed import render_photo_bed, run_photos

VIEWS = 10
LOW_CONFIDENCE = 0.5


@pytest.mark.slow
def test_kitchen_unit_from_ten_phone_photos_per_state(tmp_path):
    from structuregs.articulate import read_joints
    from structuregs.capture.io import read_capture

    truth = render_photo_bed(
        "builtin:kitchen_unit", tmp_path / "truth", views=VIEWS, scene="wall", effects="phone"
    )
    out = tmp_path / "out"
    run_photos(truth / "photos", out, num_parts=3)
    rep = json.loads((out / "capture" / "sfm.json").read_text())
    assert rep["registered"] == {"start": [VIEWS, VIEWS], "end": [VIEWS, VIEWS]}
    joints = read_joints(out / "articulate" / "joints.json")
    conf = {j.child: j.confidence for j in joints}
    rows = estimate_errors(joints, read_capture(truth).gt)
    for r in rows:
        c = conf.get(r.get("part"))
        r["confidence"] = None if c is None else (c.score, c.doubtful)
    print(*rows, sep="\n")
    assert len(rows) == 2 and not any(r.get("missing") for r in rows), rows
    outside = [r for r in rows if not _within(r)]
    for r in outside:  # a joint the user should not trust must say so
        c = conf[r["part"]]
        assert c is not None and c.doubtful and c.score < LOW_CONFIDENCE, r
    assert not outside, outside  # and at ten photos per state, none should be outside


def _within(r: dict) -> bool:
    """Right type, axis within 4 deg and, for a hinge, pivot within 4 cm."""
    if not r["type_ok"] or r["axis_err_deg"] >= 4.0:
        return False
    return r["gt_type"] != "revolute" or r["pivot_err_m"] < 0.04
