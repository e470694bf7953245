"""`structuregs articulate FIT --capture CAPTURE` on the built-in laptop (a flat lid on a hinge at
the back edge of the base), rendered with and without depth maps: a fit whose hinge pivot slid
2 cm along the lid comes out with the pivot the silhouettes show, within 3 mm; with depth, the
depth gives the lid's angle and its pivot across the lid and the silhouettes its slide along
the lid, the one direction the depth does not observe."""

from __future__ import annotations

import math

import numpy as np
import pytest
from typer.testing import CliRunner

from helpers.joint_eval import estimate_errors
from helpers.oracle import oracle_fit
from structuregs.articulate import joint_motion, read_joints
from structuregs.capture.io import read_capture
from structuregs.capture.render import RenderConfig, render_capture
from structuregs.cli import app
from structuregs.geometry import axis_angle_matrix
from structuregs.model.io import save_fit
from structuregs.model.types import RigidMotion

VIEWS, SIZE = 40, 128


def _slid(fit, gt):
    """The oracle fit with the hinge's pivot 20 mm along the closed lid towards its front and
    4 mm up, the axis 0.6 deg off (tilted about y, so that the skew lines' distance sees the
    slide)."""
    (p,) = fit.movable
    j = gt.joint(next(g for g in gt.parts if g.name == p.name).joint)
    axis = axis_angle_matrix([0.0, 1.0, 0.0], math.radians(0.6)) @ np.asarray(j.axis, float)
    pivot = np.asarray(j.pivot, float) + [0.0, -0.020, 0.004]
    m = joint_motion("revolute", axis, pivot, j.amount)
    p.motion = RigidMotion(m.R, m.t)
    return fit


@pytest.mark.slow
@pytest.mark.parametrize("depth", [False, True])
def test_the_silhouettes_put_the_laptop_hinge_back(depth, tmp_path):
    cap_dir = render_capture(
        "builtin:laptop",
        tmp_path / "cap",
        RenderConfig(views=VIEWS, width=SIZE, height=SIZE, depth=depth, progress=False),
    )
    cap = read_capture(cap_dir)
    save_fit(tmp_path / "fit", _slid(oracle_fit(cap, gaussians_per_part=800), cap.gt))
    runner = CliRunner()
    out = {}
    for name, extra in (("off", ["--set", "joints.refine.silhouette=off"]), ("on", [])):
        res = runner.invoke(
            app,
            [
                "articulate",
                str(tmp_path / "fit"),
                "--out",
                str(tmp_path / name),
                "--capture",
                str(cap_dir),
                *extra,
            ],
        )
        assert res.exit_code == 0, res.output
        out[name] = estimate_errors(read_joints(tmp_path / name / "joints.json"), cap.gt)[0]
    (j,) = read_joints(tmp_path / "on" / "joints.json")
    print(out, j.refinement, sep="\n")
    assert out["on"]["type_ok"]
    assert out["on"]["pivot_err_m"] < 0.003, out
    # at the hinge's middle too (the built-in's ground-truth pivot), not only where the skew
    # lines pass closest
    assert out["on"]["pivot_at_gt_m"] < 0.003, out
    assert out["on"]["axis_err_deg"] < (0.3 if depth else 0.61), out
    assert j.refinement.silhouette_used
    if not depth:  # without depth nothing else moves the fit's hinge
        assert out["off"]["pivot_err_m"] > 0.015, out
        return
    # the depth step measures the lid's angle and its pivot across the lid, and says that it
    # does not observe the lid's slide along itself; the silhouettes decide that one
    assert j.refinement.used and j.refinement.unobserved
    assert "direction(s) the depth does not observe" in j.refinement.silhouette_reason
    assert out["on"]["pivot_at_gt_m"] < 0.002 and out["on"]["axis_err_deg"] < 0.05, out
