"""Our capture format, read and written (docs/capture_format.md)::

    capture.json                 {"format": "structuregs-capture", "version": 1, ...}
    start/ end/
      cameras.json               {"views": [{"file", "K", "world_to_camera", "width", "height",
                                             "mask"?, "depth"?, "parts"?}]}
      images/NNNN.png            RGBA (alpha = object mask) or RGB plus masks/NNNN.png
      masks/NNNN.png             optional, 8-bit, > 127 = object
      depth/NNNN.npy             optional float32 z-depth in meters, 0 = background
      parts/NNNN.png             optional, 8-bit part label (0 background, 1 base, k+1 part k)
      points.ply                 optional 3D points of this state (x y z, optional red green blue)
    gt.json                      optional ground truth (joints, parts; world frame at state 0)
    gt_meshes/*.obj              optional per-part ground-truth meshes

Cameras are stored as the in-memory ``Capture`` holds them: OpenCV, world-to-camera.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from structuregs.capture.fields import _load_json, _matrix
from structuregs.capture.ply import read_points_ply, write_points_ply
from structuregs.capture.types import (
    STATE_NAMES,
    Camera,
    Capture,
    GroundTruth,
    GTJoint,
    GTPart,
    StateCapture,
)
from structuregs.capture.view_files import _make_view
from structuregs.errors import CaptureError
from structuregs.io_utils import atomic_output_dir, write_json

FORMAT_NAME = "structuregs-capture"
FORMAT_VERSION = 1
GT_FORMAT_NAME = "structuregs-gt"
POINTS_FILE = "points.ply"  # optional per-state 3D points (x y z [red green blue]), e.g. SfM points


# ----------------------------------------------------------------------------------------------
# ground truth


def gt_to_json(gt: GroundTruth, root: Path | None = None) -> dict:
    def rel(p: Path | None) -> str | None:
        if p is None:
            return None
        p = Path(p)
        if root is not None:
            try:
                return str(p.resolve().relative_to(Path(root).resolve()))
            except ValueError:
                pass
        return str(p)

    return {
        "format": GT_FORMAT_NAME,
        "version": FORMAT_VERSION,
        "frame": "capture world frame, state 0 (start)",
        "source": gt.source,
        "joints": [
            {
                "name": j.name,
                "type": j.type,
                "axis": np.asarray(j.axis, float).tolist(),
                "pivot": np.asarray(j.pivot, float).tolist(),
                "amount": float(j.amount),
                "child": j.child,
                "lower": None if j.lower is None else float(j.lower),
                "upper": None if j.upper is None else float(j.upper),
            }
            for j in gt.joints
        ],
        "parts": [
            {"name": p.name, "mesh": rel(p.mesh), "movable": bool(p.movable), "joint": p.joint}
            for p in gt.parts
        ],
    }


def read_gt(path: Path) -> GroundTruth:
    """Read our gt.json; mesh paths become absolute (relative to the file's folder)."""
    path = Path(path)
    d = _load_json(path, "ground-truth file")
    if not isinstance(d, dict):
        raise CaptureError(
            f"{path}: a ground-truth file is a JSON object with 'joints' and 'parts'"
        )
    joints = []
    for i, j in enumerate(d.get("joints", [])):
        where = f"{path}: joints[{i}]"
        try:
            if not isinstance(j, dict):
                raise CaptureError(f"{where}: expected an object with name, type, axis, pivot")
            jt = j["type"]
            if jt not in ("revolute", "prismatic"):
                raise CaptureError(f"{where}: type must be 'revolute' or 'prismatic', got {jt!r}")
            axis = _matrix([j["axis"]], (1, 3), where + " axis")[0]
            pivot = _matrix([j["pivot"]], (1, 3), where + " pivot")[0]
            if not (np.all(np.isfinite(axis)) and np.linalg.norm(axis) > 1e-9):
                raise CaptureError(
                    f"{where} axis {axis.tolist()}: must be a finite, non-zero vector"
                )
            joints.append(
                GTJoint(
                    j["name"],
                    jt,
                    axis,
                    pivot,
                    float(j["amount"]),
                    j["child"],
                    j.get("lower"),
                    j.get("upper"),
                )
            )
        except KeyError as e:
            raise CaptureError(f"{where}: missing key {e}") from e
    parts = []
    for i, p in enumerate(d.get("parts", [])):
        if not isinstance(p, dict) or "name" not in p:
            raise CaptureError(f"{path}: parts[{i}]: expected an object with a name (and mesh)")
        mesh = p.get("mesh")
        mp = None
        if mesh:
            mp = (path.parent / mesh).resolve()
            if not mp.is_file():
                raise CaptureError(f"{path}: parts[{i}] mesh {mp} not found")
        parts.append(GTPart(p["name"], mp, bool(p.get("movable", False)), p.get("joint")))
    return GroundTruth(joints=joints, parts=parts, source=d.get("source"))


# ----------------------------------------------------------------------------------------------
# the capture folder


def view_record(
    view_file: str,
    camera: Camera,
    depth_file: str | None = None,
    parts_file: str | None = None,
    mask_file: str | None = None,
) -> dict:
    rec = {
        "file": view_file,
        "K": camera.K.tolist(),
        "world_to_camera": camera.viewmat.tolist(),
        "width": int(camera.width),
        "height": int(camera.height),
    }
    if depth_file:
        rec["depth"] = depth_file
    if parts_file:
        rec["parts"] = parts_file
    if mask_file:
        rec["mask"] = mask_file
    return rec


def save_rgba(path: Path, rgb: np.ndarray, mask: np.ndarray) -> None:
    """rgb [H, W, 3] uint8, mask [H, W] bool -> RGBA PNG (alpha 255 on the object, 0 elsewhere)."""
    from PIL import Image

    rgba = np.concatenate([rgb, (mask.astype(np.uint8) * 255)[..., None]], axis=-1)
    Image.fromarray(rgba, "RGBA").save(path, compress_level=3)


def _read_ours(root: Path) -> Capture:
    meta = {}
    if (root / "capture.json").is_file():
        meta = _load_json(root / "capture.json", "capture file")
        if meta.get("format") != FORMAT_NAME:
            raise CaptureError(
                f"{root / 'capture.json'}: format is {meta.get('format')!r}, expected {FORMAT_NAME!r}"
            )
        if int(meta.get("version", 0)) > FORMAT_VERSION:
            raise CaptureError(
                f"{root / 'capture.json'}: version {meta.get('version')} is newer than this reader ({FORMAT_VERSION})"
            )
    states = []
    for s in STATE_NAMES:
        cam_path = root / s / "cameras.json"
        if not (root / s).is_dir():
            raise CaptureError(
                f"capture {root} has no '{s}' state folder (need both {list(STATE_NAMES)})"
            )
        d = _load_json(cam_path, "camera file")
        recs = d["views"] if isinstance(d, dict) and "views" in d else d
        if not isinstance(recs, list):
            raise CaptureError(f"{cam_path}: expected {{'views': [...]}}")
        views = []
        for i, r in enumerate(recs):
            where = f"{cam_path}: views[{i}]"
            if "file" not in r:
                raise CaptureError(f"{where}: missing 'file'")
            K = _matrix(r.get("K"), (3, 3), where + " K")
            if not (K[0, 0] > 0 and K[1, 1] > 0):
                raise CaptureError(
                    f"{where} K: focal lengths fx={K[0, 0]:g}, fy={K[1, 1]:g} must be above 0 "
                    "(pixels)"
                )
            V = _matrix(r.get("world_to_camera"), (4, 4), where + " world_to_camera")
            img_path = root / s / r["file"]
            mask_path = root / s / r["mask"] if r.get("mask") else None
            if mask_path is None and (root / s / "masks" / f"{Path(r['file']).stem}.png").is_file():
                mask_path = root / s / "masks" / f"{Path(r['file']).stem}.png"
            views.append(
                _make_view(
                    Path(r["file"]).stem,
                    img_path,
                    K,
                    V,
                    r.get("width"),
                    r.get("height"),
                    mask_path,
                    root / s / r["depth"] if r.get("depth") else None,
                    root / s / r["parts"] if r.get("parts") else None,
                )
            )
        if not views:
            raise CaptureError(f"{cam_path}: no views")
        points = colors = None
        if (root / s / POINTS_FILE).is_file():
            points, colors = read_points_ply(root / s / POINTS_FILE)
        states.append(StateCapture(s, views, points=points, point_colors=colors))
    gt = read_gt(root / "gt.json") if (root / "gt.json").is_file() else None
    meta = dict(meta)
    meta.setdefault("format", FORMAT_NAME)
    meta["reader"] = "structuregs"
    return Capture(states=(states[0], states[1]), gt=gt, root=root, meta=meta)


def write_capture(capture: Capture, out_dir: Path | str, overwrite: bool = True) -> Path:
    """Write ``capture`` in our format (RGBA PNGs, cameras.json, optional depth/parts/gt).

    Ground-truth meshes are copied into ``gt_meshes/``. Atomic: nothing is left on failure.
    """
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir, overwrite=overwrite, kind="capture") as tmp:
        for state in capture.states:
            sdir = tmp / state.name
            (sdir / "images").mkdir(parents=True)
            recs = []
            for i, v in enumerate(state.views):
                stem = f"{i:04d}"
                save_rgba(sdir / "images" / f"{stem}.png", v.rgb, v.mask)
                depth_file = parts_file = None
                if v.depth is not None:
                    (sdir / "depth").mkdir(exist_ok=True)
                    depth_file = f"depth/{stem}.npy"
                    np.save(sdir / depth_file, np.asarray(v.depth, dtype=np.float32))
                if getattr(v, "part_labels", None) is not None:
                    from PIL import Image

                    (sdir / "parts").mkdir(exist_ok=True)
                    parts_file = f"parts/{stem}.png"
                    Image.fromarray(np.asarray(v.part_labels, dtype=np.uint8), "L").save(
                        sdir / parts_file
                    )
                recs.append(view_record(f"images/{stem}.png", v.camera, depth_file, parts_file))
            write_json(sdir / "cameras.json", {"views": recs})
            if state.points is not None:
                write_points_ply(sdir / POINTS_FILE, state.points, state.point_colors)
        meta = {k: v for k, v in capture.meta.items() if k not in ("reader",)}
        meta.update({"format": FORMAT_NAME, "version": FORMAT_VERSION, "states": list(STATE_NAMES)})
        write_json(tmp / "capture.json", meta)
        if capture.gt is not None:
            gt = capture.gt
            parts = []
            for p in gt.parts:
                mesh = None
                if p.mesh is not None:
                    (tmp / "gt_meshes").mkdir(exist_ok=True)
                    mesh = tmp / "gt_meshes" / f"{p.name}{Path(p.mesh).suffix or '.obj'}"
                    shutil.copyfile(p.mesh, mesh)
                parts.append(GTPart(p.name, mesh, p.movable, p.joint))
            write_json(
                tmp / "gt.json", gt_to_json(GroundTruth(gt.joints, parts, gt.source), root=tmp)
            )
    return out_dir
