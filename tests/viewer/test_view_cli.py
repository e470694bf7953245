"""`structuregs view` on a machine without a display serves the web viewer until Ctrl-C."""

from __future__ import annotations

import os
import urllib.request
from pathlib import Path

from helpers.viewer_run import make_viewer_run, view_cli
from structuregs.viewer.server import free_port

REPO = Path(__file__).resolve().parents[2]


def test_view_serves_the_page_headless(tmp_path):
    run = make_viewer_run(tmp_path / "run", gaussians_per_part=50)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    port = free_port()
    with view_cli(run, env, port) as (_, url, lines):
        assert url == f"http://127.0.0.1:{port}"
        page = urllib.request.urlopen(url, timeout=30).read()
    assert b"<html" in page.lower()
    out = "".join(lines)
    assert "1 joints" in out and "Gaussians of 2 links" in out and "8 cameras" in out
