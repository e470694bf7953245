"""The PARIS capture layout (github.com/3dlg-hcvc/paris, datasets/blender_paris.py): per state
``camera_<split>.json`` (K and Blender camera-to-world matrices) and ``<split>/NNNN.png`` RGBA
images, with the ground truth in ``trans.json``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from structuregs.capture.fields import _load_json, _matrix
from structuregs.capture.types import (
    STATE_NAMES,
    Capture,
    GroundTruth,
    GTJoint,
    GTPart,
    StateCapture,
)
from structuregs.capture.view_files import _make_view, gl_c2w_to_cv_w2c
from structuregs.errors import CaptureError


def _paris_camera_file(root: Path, state: str, split: str) -> Path:
    for p in (root / state / f"camera_{split}.json", root / f"camera_{split}.json"):
        if p.is_file():
            return p
    raise CaptureError(f"PARIS capture {root}: no camera_{split}.json in {root / state} or {root}")


def read_paris_cameras(path: Path) -> tuple[np.ndarray, list[tuple[str, np.ndarray]]]:
    """A PARIS ``camera_<split>.json`` -> (K [3, 3], [(frame name, OpenCV world-to-camera [4, 4])]).

    The file maps "K" to the 3x3 intrinsics and each frame name ("0000", ...) to a Blender
    camera-to-world 4x4 (OpenGL camera axes).
    """
    d = _load_json(Path(path), "PARIS camera file")
    if not isinstance(d, dict) or "K" not in d:
        raise CaptureError(f"{path}: a PARIS camera file needs a 'K' entry and one 4x4 per frame")
    K = _matrix(d["K"], (3, 3), f"{path}: K")
    frames = []
    for name in sorted(k for k in d if k != "K"):
        c2w = _matrix(d[name], (4, 4), f"{path}: frame {name!r}")
        frames.append((name, gl_c2w_to_cv_w2c(c2w)))
    if not frames:
        raise CaptureError(f"{path}: no camera frames")
    return K, frames


def _find_paris_trans(root: Path, trans: Path | None) -> Path | None:
    if trans is not None:
        if not Path(trans).is_file():
            raise CaptureError(f"PARIS ground truth {trans} not found")
        return Path(trans)
    for p in (
        root / "trans.json",
        root / "textured_objs" / "trans.json",
        root / "gt" / "trans.json",
    ):
        if p.is_file():
            return p
    return None


def read_paris_gt(path: Path) -> GroundTruth:
    """PARIS ``trans.json``: {"input": {"motion": {"type": "rotate"|"translate"}},
    "trans_info": {"axis": {"o", "d"}, "rotate": {"l", "r"} (degrees) | "translate": {"l", "r"}}}.

    PARIS renders its start state at the ``l`` end of the range, so the amount is ``r - l``.
    Meshes ``start/start_static_rotate.ply`` and ``start/start_dynamic_rotate.ply`` beside the
    file are used as the base/movable GT meshes when present.
    """
    d = _load_json(path, "PARIS ground-truth file")
    try:
        mtype = d["input"]["motion"]["type"]
        ti = d["trans_info"]
        o = _matrix([ti["axis"]["o"]], (1, 3), f"{path}: axis.o")[0]
        a = _matrix([ti["axis"]["d"]], (1, 3), f"{path}: axis.d")[0]
    except KeyError as e:
        raise CaptureError(f"{path}: missing key {e} (expected PARIS trans.json layout)") from e
    n = np.linalg.norm(a)
    if n < 1e-12:
        raise CaptureError(f"{path}: zero axis direction")
    a = a / n
    if mtype == "rotate":
        lo, hi = float(ti["rotate"]["l"]), float(ti["rotate"]["r"])
        joint = GTJoint(
            "joint_0",
            "revolute",
            a,
            o,
            float(np.deg2rad(hi - lo)),
            "dynamic",
            0.0,
            float(np.deg2rad(hi - lo)),
        )
    elif mtype == "translate":
        lo, hi = float(ti["translate"]["l"]), float(ti["translate"]["r"])
        joint = GTJoint("joint_0", "prismatic", a, o, hi - lo, "dynamic", 0.0, hi - lo)
    else:
        raise CaptureError(f"{path}: motion type {mtype!r} is not 'rotate' or 'translate'")
    static = path.parent / "start" / "start_static_rotate.ply"
    dynamic = path.parent / "start" / "start_dynamic_rotate.ply"
    parts = [
        GTPart("static", static if static.is_file() else None, False, None),
        GTPart("dynamic", dynamic if dynamic.is_file() else None, True, "joint_0"),
    ]
    return GroundTruth(joints=[joint], parts=parts, source=str(path))


def read_paris(root: Path, split: str = "train", trans: Path | None = None) -> Capture:
    root = Path(root)
    states = []
    for s in STATE_NAMES:
        if not (root / s).is_dir():
            raise CaptureError(
                f"PARIS capture {root} has no '{s}' folder (need both {list(STATE_NAMES)})"
            )
        cam_file = _paris_camera_file(root, s, split)
        K, frames = read_paris_cameras(cam_file)
        views = [
            _make_view(name, root / s / split / f"{name}.png", K, w2c, None, None)
            for name, w2c in frames
        ]
        states.append(StateCapture(s, views))
    tp = _find_paris_trans(root, trans)
    gt = read_paris_gt(tp) if tp is not None else None
    meta = {
        "format": "paris",
        "split": split,
        "reader": "paris",
        "frame": "PARIS world (cameras converted from Blender/OpenGL c2w to OpenCV w2c)",
    }
    return Capture(states=(states[0], states[1]), gt=gt, root=root, meta=meta)
