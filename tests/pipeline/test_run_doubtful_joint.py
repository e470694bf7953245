"""``structuregs run`` on a joint built to be doubtful: the built-in drawer pulled out by 2 mm.

The fit is an oracle (Gaussians on the ground-truth meshes, T1 from the ground truth), so the
doubt comes from the motion alone. ``--fail-on-doubt`` turns the warning into exit status 3
after every stage has written its output; without it the run succeeds and says which joint is
doubtful and why. The joint's confidence is in joints.json, pipeline.json and the report.
"""

from __future__ import annotations

import json
import os

import pytest
from typer.testing import CliRunner

from helpers.oracle import oracle_fit
from structuregs.capture.io import read_capture
from structuregs.capture.render import RenderConfig, render_capture
from structuregs.model.io import save_fit


@pytest.fixture
def _coacd_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("STRUCTUREGS_COACD_CACHE", str(tmp_path / "coacd_cache"))


def test_fail_on_doubt_exit_status_and_warning(tmp_path, _coacd_cache):
    from structuregs.cli import app
    from structuregs.pipeline.cli import DOUBT_EXIT_CODE

    cap = render_capture(
        "builtin:drawer",
        tmp_path / "cap",
        RenderConfig(
            views=12, width=48, height=48, seed=0, joint_values=(("drawer_slide", None, 0.002),)
        ),
    )
    out = tmp_path / "out"
    save_fit(out / "fit", oracle_fit(read_capture(cap), gaussians_per_part=1500))
    res = CliRunner().invoke(
        app,
        [
            "run",
            str(cap),
            "--out",
            str(out),
            "--from",
            "articulate",
            "--fail-on-doubt",
            "--mesh-image-size",
            "48",
            "--face-budget",
            "1000",
            "--max-hulls",
            "2",
            "--check-duration",
            "0.3",
        ],
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    assert res.exit_code == DOUBT_EXIT_CODE, res.output
    assert "sim check: pass" in res.output  # the asset itself is fine: only the joint is in doubt
    assert "joint_drawer: prismatic, confidence 0.00, DOUBTFUL: barely moves (2.0 mm" in res.output
    assert (out / "asset" / "model.urdf").is_file() and (out / "report.html").is_file()

    (joint,) = json.loads((out / "articulate" / "joints.json").read_text())["joints"]
    assert joint["confidence"]["doubtful"] and joint["confidence"]["margins"]["motion"] < 1
    (summary,) = json.loads((out / "pipeline.json").read_text())["joints"]
    assert summary["confidence"]["reasons"] == joint["confidence"]["reasons"]
    html = (out / "report.html").read_text()
    assert "DOUBTFUL: barely moves" in html and "<th>confidence</th>" in html

    # without --fail-on-doubt: the same joint is a warning and the run succeeds
    res = CliRunner().invoke(
        app,
        ["run", str(cap), "--out", str(out), "--from", "report"],
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    assert res.exit_code == 0, res.output
    assert "warning: joint joint_drawer" in res.output
