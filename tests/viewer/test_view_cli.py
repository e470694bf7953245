"""`structuregs view` on a machine without a display serves the web viewer until Ctrl-C."""

from __future__ import annotations

import os
import re
import urllib.request
from pathlib import Path

from helpers.viewer_run import make_viewer_run, view_cli

REPO = Path(__file__).resolve().parents[2]


def test_view_serves_the_page_headless(tmp_path):
    run = make_viewer_run(tmp_path / "run", gaussians_per_part=50)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    with view_cli(run, env, 0) as (_, url, lines):  # port 0: any free one, printed
        assert re.fullmatch(r"http://127\.0\.0\.1:\d+", url) and not url.endswith(":0")
        page = urllib.request.urlopen(url, timeout=30).read()
    assert b"<html" in page.lower()
    out = "".join(lines)
    assert "1 joints" in out and "Gaussians of 2 links" in out and "8 cameras" in out
