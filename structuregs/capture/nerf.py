"""NeRF-synthetic captures: ``start/transforms_<split>.json`` and ``end/...`` with RGBA images."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from structuregs.capture.fields import _load_json, _matrix, _number, _pixels
from structuregs.capture.images import read_image as _read_image
from structuregs.capture.types import STATE_NAMES, Capture, StateCapture
from structuregs.capture.view_files import _make_view, gl_c2w_to_cv_w2c
from structuregs.errors import CaptureError


def read_nerf(root: Path, split: str = "train") -> Capture:
    """``start/transforms_<split>.json`` and ``end/...``: ``camera_angle_x`` (or fl_x/fl_y/cx/cy,
    w/h) and ``frames[*].file_path`` + ``transform_matrix`` (OpenGL camera-to-world). RGBA images."""
    root = Path(root)
    states = []
    for s in STATE_NAMES:
        tf = root / s / f"transforms_{split}.json"
        if not (root / s).is_dir():
            raise CaptureError(
                f"NeRF capture {root} has no '{s}' folder (need both {list(STATE_NAMES)})"
            )
        d = _load_json(tf, "NeRF transforms file")
        frames = d.get("frames")
        if not frames:
            raise CaptureError(f"{tf}: no 'frames'")
        views = []
        for i, fr in enumerate(frames):
            where = f"{tf}: frames[{i}]"
            if "file_path" not in fr or "transform_matrix" not in fr:
                raise CaptureError(f"{where}: needs 'file_path' and 'transform_matrix'")
            img_path = (tf.parent / fr["file_path"]).resolve()
            if img_path.suffix.lower() not in (".png", ".jpg", ".jpeg"):
                img_path = img_path.with_name(img_path.name + ".png")
            img = _read_image(img_path)
            h, w = img.shape[:2]
            w = _pixels(fr.get("w", d.get("w", w)), f"{where} 'w'")
            h = _pixels(fr.get("h", d.get("h", h)), f"{where} 'h'")
            if "fl_x" in fr or "fl_x" in d:
                merged = {**d, **fr}  # per-frame intrinsics override the file's
                fx = _number(merged["fl_x"], f"{where} 'fl_x' (pixels)")
                fy = _number(merged.get("fl_y", fx), f"{where} 'fl_y' (pixels)")
                cx = _number(merged.get("cx", w / 2), f"{where} 'cx' (pixels)", -math.inf)
                cy = _number(merged.get("cy", h / 2), f"{where} 'cy' (pixels)", -math.inf)
            elif "camera_angle_x" in d or "camera_angle_x" in fr:
                ax = _number(
                    fr.get("camera_angle_x", d.get("camera_angle_x")),
                    f"{where} 'camera_angle_x' (horizontal field of view, radians)",
                    0.0,
                    math.pi,
                )
                fx = fy = 0.5 * w / np.tan(0.5 * ax)
                cx, cy = w / 2, h / 2
            else:
                raise CaptureError(f"{tf}: needs 'camera_angle_x' or 'fl_x'")
            K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
            c2w = _matrix(fr["transform_matrix"], (4, 4), where + " transform_matrix")
            views.append(_make_view(img_path.stem, img_path, K, gl_c2w_to_cv_w2c(c2w), w, h))
        states.append(StateCapture(s, views))
    return Capture(
        states=(states[0], states[1]),
        gt=None,
        root=root,
        meta={"format": "nerf-synthetic", "split": split, "reader": "nerf"},
    )
