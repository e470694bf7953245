"""End to end from a COLMAP capture, the way a phone user runs it: images + masks + one joint
sparse model of both states, no depth maps. ``structuregs run`` reads it, the init uses the SfM
points (hull+sfm), and the fitted joints are checked against the rendered ground truth.

Slow (about 5 minutes on 2 CPU cores): ``pytest -m slow tests/pipeline/test_colmap_e2e.py``.
"""

import json

import pytest

from helpers.colmap_model import capture_to_colmap
from helpers.joint_eval import joint_errors, joints_ok


@pytest.mark.slow
def test_run_on_a_colmap_capture_of_two_doors(tmp_path):
    """builtin:two_door: with the hull alone its doors merge into one cluster; with SfM points
    (synthetic: depth samples, 4,000 per state, 2 mm noise) both doors come out revolute within
    the acceptance bounds (axis < 2 deg, pivot < 2 cm, angle < 5 %)."""
    from typer.testing import CliRunner

    from structuregs.capture.io import read_capture
    from structuregs.capture.render import RenderConfig, render_capture
    from structuregs.cli import app
    from structuregs.model.init import _resolve_source
    from structuregs.model.io import load_fit

    rendered = read_capture(
        render_capture(
            "builtin:two_door",
            tmp_path / "render",
            RenderConfig(views=40, width=160, height=160, progress=False, depth=True),
        )
    )
    capture_to_colmap(rendered, tmp_path / "colmap", binary=True, n_points=4000, noise=0.002)
    # keep COLMAP's world as the rendered one, so that the fit compares with the ground truth
    (tmp_path / "colmap" / "colmap.json").write_text(
        json.dumps({"scale": 1.0, "up": None, "recenter": False})
    )
    cap = read_capture(tmp_path / "colmap")
    assert cap.meta["format"] == "colmap" and all(
        v.depth is None for st in cap.states for v in st.views
    )
    assert _resolve_source(cap, "auto") == "hull+sfm"
    res = CliRunner().invoke(
        app,
        [
            "run",
            str(tmp_path / "colmap"),
            "--out",
            str(tmp_path / "out"),
            "--preset",
            "quick",
            "--num-parts",
            "3",
        ],
    )
    assert res.exit_code == 0, res.output
    rows = joint_errors(load_fit(tmp_path / "out" / "fit", with_gaussians=False), rendered.gt)
    print(*rows, sep="\n")
    assert len(rows) == 2 and joints_ok(rows), rows
