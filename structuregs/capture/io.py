"""Capture folders on disk: which layout a folder holds, and the one reader entry point.

Layouts: our format (read + write, :mod:`structuregs.capture.our_format`), PARIS
(:mod:`structuregs.capture.paris`), NeRF-synthetic (:mod:`structuregs.capture.nerf`) and COLMAP
models (:mod:`structuregs.capture.colmap`). Every reader returns the one in-memory ``Capture``
(OpenCV cameras, world-to-camera); frame conversions happen in the reader, once
(:mod:`structuregs.capture.view_files` for the Blender/OpenGL layouts). This module keeps the
readers' and writers' public names importable.
"""

from __future__ import annotations

from pathlib import Path

from structuregs.capture.nerf import read_nerf
from structuregs.capture.our_format import (
    FORMAT_NAME,
    FORMAT_VERSION,
    GT_FORMAT_NAME,
    POINTS_FILE,
    _read_ours,
    gt_to_json,
    read_gt,
    save_rgba,
    view_record,
    write_capture,
)
from structuregs.capture.paris import read_paris, read_paris_cameras, read_paris_gt
from structuregs.capture.types import STATE_NAMES, Capture
from structuregs.capture.view_files import GL_TO_CV, cv_w2c_to_gl_c2w, gl_c2w_to_cv_w2c
from structuregs.errors import CaptureError

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "GL_TO_CV",
    "GT_FORMAT_NAME",
    "POINTS_FILE",
    "cv_w2c_to_gl_c2w",
    "detect_format",
    "gl_c2w_to_cv_w2c",
    "gt_to_json",
    "read_capture",
    "read_gt",
    "read_nerf",
    "read_paris",
    "read_paris_cameras",
    "read_paris_gt",
    "save_rgba",
    "view_record",
    "write_capture",
]


def detect_format(path: Path | str) -> str:
    """-> "structuregs" | "paris" | "nerf" | "colmap". Raises CaptureError listing what was looked for."""
    root = Path(path)
    if root.is_file():
        root = root.parent
    if not root.is_dir():
        raise CaptureError(f"capture folder {root} not found")
    if (root / "capture.json").is_file() or (root / "start" / "cameras.json").is_file():
        return "structuregs"
    if (
        any((root / s / "camera_train.json").is_file() for s in STATE_NAMES)
        or (root / "camera_train.json").is_file()
    ):
        return "paris"
    if any(root.glob("start/transforms_*.json")):
        return "nerf"
    from structuregs.capture.colmap import is_colmap_capture

    if is_colmap_capture(root):
        return "colmap"
    raise CaptureError(
        f"{root} is not a capture: expected capture.json or start/cameras.json (ours), "
        "start/camera_train.json (PARIS), start/transforms_train.json (NeRF-synthetic) or "
        "sparse/0/ with images/start/ and images/end/ (COLMAP)"
    )


def read_capture(
    path: Path | str, split: str = "train", trans: Path | None = None, colmap: dict | None = None
) -> Capture:
    """Read a two-state capture, detecting its layout (ours, PARIS, NeRF-synthetic, COLMAP).

    ``split`` selects the PARIS/NeRF split; ``trans`` points to a PARIS trans.json kept elsewhere;
    ``colmap``: options of :func:`structuregs.capture.colmap.read_colmap` (``scale``, ``up``,
    ``recenter``), overriding the capture's colmap.json. Empty masks are accepted here (the
    trainer rejects them).
    """
    root = Path(path)
    if root.is_file():
        root = root.parent
    fmt = detect_format(root)
    if colmap and fmt != "colmap":
        raise CaptureError(
            f"{root} is a {fmt!r} capture, not a COLMAP one: COLMAP options {sorted(colmap)} "
            "do not apply"
        )
    if fmt == "colmap":
        from structuregs.capture.colmap import read_colmap

        return read_colmap(root, **(colmap or {}))
    if fmt == "structuregs":
        return _read_ours(root)
    if fmt == "paris":
        return read_paris(root, split=split, trans=trans)
    return read_nerf(root, split=split)
