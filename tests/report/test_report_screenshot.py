"""The report in headless Chromium (benchmarks/screenshot_report.py), offline. Skipped without
Chromium (Debian: apt-get install -y chromium)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from _report_fixture import write_inputs
from PIL import Image

REPO = Path(__file__).resolve().parents[2]


def _load_script():
    spec = importlib.util.spec_from_file_location(
        "screenshot_report", REPO / "benchmarks" / "screenshot_report.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules["screenshot_report"] = mod
    spec.loader.exec_module(mod)
    return mod


shot = _load_script()
needs_chromium = pytest.mark.skipif(
    shot.find_chromium() is None, reason="Chromium not installed (apt-get install -y chromium)"
)


def test_command_is_offline_and_headless(tmp_path):
    cmd = shot.chromium_command(
        "chromium", tmp_path / "r.html", tmp_path / "o.png", tmp_path / "u", 1280, 4000
    )
    for flag in (
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--window-size=1280,4000",
        f"--screenshot={tmp_path / 'o.png'}",
        f"--user-data-dir={tmp_path / 'u'}",
        "--host-resolver-rules=MAP * ~NOTFOUND",
    ):
        assert flag in cmd
    assert cmd[-1] == (tmp_path / "r.html").resolve().as_uri()


def test_missing_report_exit_code(tmp_path):
    assert shot.main([str(tmp_path / "nope.html"), str(tmp_path / "o.png")]) == 2


@needs_chromium
def test_screenshot_of_synthetic_report(tmp_path):
    from structuregs.report.html import ReportInputs, build_report

    html = build_report(ReportInputs(**write_inputs(tmp_path)), tmp_path / "report.html")
    png = tmp_path / "report.png"
    assert shot.main([str(html), str(png), "--width", "1000", "--height", "3000"]) == 0
    img = np.asarray(Image.open(png).convert("RGB"), int)
    assert img.shape == (3000, 1000, 3)
    dark = img.sum(-1) < 100  # text, input views (black background) and the MuJoCo frames
    # the page was laid out and images decoded: dark pixels in the first screen (title, joints
    # table, input views) and further down (MuJoCo frames), not a blank white page
    assert dark[:1000].mean() > 0.01
    assert dark[1000:].mean() > 0.005
    # the door's red (part color and MuJoCo geom) is on the page: images were drawn
    red = (img[..., 0] > 150) & (img[..., 1] < 90) & (img[..., 2] < 90)
    assert red.sum() > 500
