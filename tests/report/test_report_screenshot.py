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


@needs_chromium
def test_joint_table_fits_a_1200_px_window(tmp_path):
    """Laid out by Chromium at 1200 px, the joint table of a run with every joint field
    (confidence, depth refinement) is no wider than the page: nothing is cut off."""
    import re
    import subprocess

    from _report_fixture import JOINTS

    from structuregs.report.html import ReportInputs, build_report

    long = {
        **JOINTS[0],
        "confidence": {
            "score": 0.42,
            "doubtful": True,
            "reasons": ["the motion is small for its part", "depth and image disagree"],
            "max_displacement_m": 0.0123,
            "rotational_fraction": 0.97,
            "seen_fraction": 0.66,
        },
        "refinement": {
            "used": True,
            "axis_change_deg": 1.25,
            "shift_m": 0.0031,
            "score_before": 0.0042,
            "score_after": 0.0011,
        },
    }
    joints = [long, {**long, "name": "joint_with_a_rather_long_name_of_a_second_door"}]
    html = build_report(ReportInputs(title="width", joints=joints), tmp_path / "report.html")
    probe = (
        "<script>window.addEventListener('load', () => {"
        "const t = document.querySelector('h2 + div table');"
        "document.body.setAttribute('data-widths', [t.getBoundingClientRect().right,"
        " t.parentElement.clientWidth + t.parentElement.getBoundingClientRect().left,"
        " document.documentElement.scrollWidth].join(' '));});</script>"
    )
    html.write_text(html.read_text().replace("</body>", probe + "</body>"))
    cmd = shot.chromium_command(
        shot.find_chromium(), html, tmp_path / "unused.png", tmp_path / "u", 1200, 900
    )
    cmd = [c for c in cmd if not c.startswith("--screenshot")]
    cmd.insert(-1, "--dump-dom")
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=True).stdout
    match = re.search(r'data-widths="([\d. ]+)"', dom)
    assert match, dom[:500]
    table_right, box_right, page_width = (float(x) for x in match.group(1).split())
    assert table_right <= box_right + 0.5  # the table is not cut by its scrolling box
    assert page_width <= 1200
