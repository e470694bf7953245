"""`structuregs articulate FIT --capture CAPTURE` on rendered captures with depth maps: fits whose
joints carry the errors of a low-resolution fit (axis 1.5 deg, pivot or travel about 1 cm,
amount 2 deg / 1 cm off) come out with the joints the depth shows."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from helpers.joint_eval import estimate_errors
from helpers.oracle import oracle_fit
from helpers.perturb import perturbed as _perturbed
from structuregs.articulate import joint_motion, read_joints
from structuregs.capture.io import read_capture
from structuregs.capture.render import RenderConfig, render_capture
from structuregs.cli import app
from structuregs.model.io import save_fit
from structuregs.model.types import RigidMotion

VIEWS, SIZE = 16, 128


@pytest.mark.parametrize("asset", ["builtin:laptop", "builtin:drawer"])
def test_articulate_refines_against_rendered_depth(asset, tmp_path):
    cap_dir = render_capture(
        asset,
        tmp_path / "cap",
        RenderConfig(views=VIEWS, width=SIZE, height=SIZE, depth=True, progress=False),
    )
    cap = read_capture(cap_dir)
    fit = _perturbed(oracle_fit(cap, gaussians_per_part=500), cap.gt)
    save_fit(tmp_path / "fit", fit)
    runner = CliRunner()
    res = runner.invoke(app, ["articulate", str(tmp_path / "fit"), "--out", str(tmp_path / "j0")])
    assert res.exit_code == 0, res.output
    res = runner.invoke(
        app,
        [
            "articulate",
            str(tmp_path / "fit"),
            "--out",
            str(tmp_path / "j1"),
            "--capture",
            str(cap_dir),
        ],
    )
    assert res.exit_code == 0, res.output
    assert "refined against depth" in res.output
    before = estimate_errors(read_joints(tmp_path / "j0" / "joints.json"), cap.gt)
    joints = read_joints(tmp_path / "j1" / "joints.json")
    after = estimate_errors(joints, cap.gt)
    print(*before, *after, *(j.refinement for j in joints), sep="\n")
    (b,), (a,) = before, after
    assert a["type_ok"]
    assert b["axis_err_deg"] > 1.0 and a["axis_err_deg"] < 0.3
    assert a["amount_rel_err"] < 0.01 < b["amount_rel_err"]
    if a["gt_type"] == "revolute":
        assert b["pivot_err_m"] > 0.005 and a["pivot_err_m"] < 0.002
    rec = json.loads((tmp_path / "j1" / "joints.json").read_text())["joints"][0]["refinement"]
    assert rec["used"] and rec["score_after"] < rec["score_before"]
    assert not joints[0].confidence.doubtful
    if asset != "builtin:laptop":
        return
    # with the axis bound below the fit's 1.5 deg error, the depth shows the hinge elsewhere:
    # the fit's joint stays, and the run says it is doubtful
    res = runner.invoke(
        app,
        [
            "articulate",
            str(tmp_path / "fit"),
            "--out",
            str(tmp_path / "j2"),
            "--capture",
            str(cap_dir),
            "--set",
            "joints.refine.max_axis_change_deg=0.5",
        ],
    )
    assert res.exit_code == 0, res.output
    (j,) = read_joints(tmp_path / "j2" / "joints.json")
    assert not j.refinement.used and j.refinement.beyond_bound, j.refinement
    assert j.refinement.reason.startswith("axis moved")
    assert j.confidence.doubtful
    assert any("farther from the fit's" in r for r in j.confidence.reasons)
    assert "DOUBTFUL" in res.output and "max_axis_change_deg" in res.output
    assert estimate_errors([j], cap.gt)[0]["axis_err_deg"] > 1.0  # the fit's joint, kept


def test_articulate_without_depth_keeps_the_fit(tmp_path):
    """A capture without depth maps and the silhouette step off: the joints are the fit's, and
    no refinement is recorded."""
    cap_dir = render_capture(
        "builtin:laptop",
        tmp_path / "cap",
        RenderConfig(views=8, width=64, height=64, depth=False, progress=False),
    )
    cap = read_capture(cap_dir)
    fit = _perturbed(oracle_fit(cap, gaussians_per_part=300), cap.gt)
    save_fit(tmp_path / "fit", fit)
    res = CliRunner().invoke(
        app,
        [
            "articulate",
            str(tmp_path / "fit"),
            "--out",
            str(tmp_path / "j"),
            "--capture",
            str(cap_dir),
            "--set",
            "joints.refine.silhouette=off",
        ],
    )
    assert res.exit_code == 0, res.output
    (j,) = read_joints(tmp_path / "j" / "joints.json")
    assert j.refinement is None
    assert estimate_errors([j], cap.gt)[0]["axis_err_deg"] > 1.0


def test_a_drawer_fitted_as_a_turn_about_a_far_line_becomes_a_slide(tmp_path):
    """The drawer's fit turned it 8 deg about a vertical line far behind it (as a fit can when
    the photos tell the two types apart poorly): the depth does not confirm the turn, the part
    tried as a slide lands, and the joint comes out prismatic with the true axis and travel;
    with the retype off it stays a revolute."""
    cap_dir = render_capture(
        "builtin:drawer",
        tmp_path / "cap",
        RenderConfig(views=VIEWS, width=SIZE, height=SIZE, depth=True, progress=False),
    )
    cap = read_capture(cap_dir)
    fit = oracle_fit(cap, gaussians_per_part=500)
    (p,) = fit.movable
    part = next(g for g in cap.gt.parts if g.name == p.name)
    j = cap.gt.joint(part.joint)
    axis, travel = np.asarray(j.axis, float), float(j.amount)
    c = np.asarray(p.box.center, float)
    # a vertical line on the side of the part, at the distance that turns the center by the travel
    side = np.cross([0.0, 0.0, 1.0], axis)
    angle = math.radians(8.0)
    radius = travel / (2 * math.sin(angle / 2))
    pivot = c + radius * side
    m = joint_motion("revolute", np.array([0.0, 0.0, 1.0]), pivot, angle)
    if np.linalg.norm(m.apply(c[None])[0] - c - travel * axis) > 0.5 * travel:
        m = joint_motion("revolute", np.array([0.0, 0.0, 1.0]), pivot, -angle)
    p.motion = RigidMotion(m.R, m.t)
    save_fit(tmp_path / "fit", fit)
    runs = {}
    for name, extra in (("on", []), ("off", ["--set", "joints.refine.retype_share=0"])):
        res = CliRunner().invoke(
            app,
            ["articulate", str(tmp_path / "fit"), "--out", str(tmp_path / name)]
            + ["--capture", str(cap_dir), *extra],
        )
        assert res.exit_code == 0, res.output
        runs[name] = read_joints(tmp_path / name / "joints.json")
    assert runs["off"][0].type == "revolute"
    (est,) = runs["on"]
    assert est.type == "prismatic", est.refinement
    assert est.refinement.used and est.refinement.retyped_from == "revolute"
    (row,) = estimate_errors([est], cap.gt)
    assert row["axis_err_deg"] < 0.5 and row["amount_rel_err"] < 0.02, row
