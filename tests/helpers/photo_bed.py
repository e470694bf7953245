"""The photo test bed as a user meets it: an object rendered as photos in a room (or against a
wall) with a printed marker, and ``structuregs run PHOTOS`` on the photo folder alone."""

from __future__ import annotations

from pathlib import Path

MARKER = "DICT_4X4_50:0:0.2"


def render_photo_bed(
    obj: str,
    out: Path,
    *,
    views: int,
    scene: str = "room",
    effects: str = "",
    marker: str = MARKER,
) -> Path:
    """Render ``obj`` as ``views`` photos per state at 480 x 360 with the marker; the capture
    folder (photos/, the truth beside them)."""
    from structuregs.capture.render import RenderConfig, render_capture

    cfg = RenderConfig(
        views=views,
        width=480,
        height=360,
        scene=scene,
        marker=marker,
        effects=effects,
        progress=False,
    )
    return render_capture(obj, out, cfg)


def run_photos(photos: Path, out: Path, num_parts: int, marker: str = MARKER) -> str:
    """``structuregs run PHOTOS --preset quick --marker ... --num-parts N``; its output."""
    from typer.testing import CliRunner

    from structuregs.cli import app

    args = ["run", str(photos), "--out", str(out), "--preset", "quick", "--marker", marker]
    res = CliRunner().invoke(app, [*args, "--num-parts", str(num_parts)])
    assert res.exit_code == 0, res.output
    return res.output
