"""`structuregs articulate FIT --capture CAPTURE --set joints.refine.stereo=auto` on a colour-only
render of the built-in laptop: the joint refinement runs on plane-sweep stereo depth from the
views, and takes a fit whose hinge carries a low-resolution fit's errors (axis 1.5 deg, pivot
about 1 cm, angle 2 deg off) near the truth. (The drawer from the same 24 views came out worse
on the stereo, axis 1.5 -> 2.9 deg: the option is off by default.)"""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from helpers.joint_eval import estimate_errors
from helpers.oracle import oracle_fit
from helpers.perturb import perturbed as _perturbed
from structuregs.articulate import read_joints
from structuregs.capture.io import read_capture
from structuregs.capture.render import RenderConfig, render_capture
from structuregs.cli import app
from structuregs.model.io import save_fit


@pytest.mark.slow
def test_a_colour_only_laptop_refines_against_stereo_depth(tmp_path):
    cap_dir = render_capture(
        "builtin:laptop",
        tmp_path / "cap",
        RenderConfig(views=24, width=160, height=160, depth=False, progress=False),
    )
    cap = read_capture(cap_dir)
    save_fit(tmp_path / "fit", _perturbed(oracle_fit(cap, gaussians_per_part=500), cap.gt))
    runner = CliRunner()
    rows = {}
    for name, extra in (("off", []), ("auto", ["--set", "joints.refine.stereo=auto"])):
        res = runner.invoke(
            app,
            ["articulate", str(tmp_path / "fit"), "--out", str(tmp_path / name)]
            + ["--capture", str(cap_dir), *extra],
        )
        assert res.exit_code == 0, res.output
        (j,) = read_joints(tmp_path / name / "joints.json")
        rows[name] = (estimate_errors([j], cap.gt)[0], j.refinement)
    print(rows)
    (off, _), (auto, rec) = rows["off"], rows["auto"]
    assert rec.used and rec.depth_from == "stereo", rec
    assert "stereo depth" in rec.summary()
    # 24 views at 160 px: the axis from 1.5 to 0.6 deg, the hinge from 8 to 2 mm at its middle
    assert auto["axis_err_deg"] < 0.8 < off["axis_err_deg"], rows
    assert auto["pivot_at_gt_m"] < 0.003 < off["pivot_at_gt_m"], rows
    assert auto["amount_rel_err"] < 0.01 < off["amount_rel_err"], rows
