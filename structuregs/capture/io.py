"""Capture folders on disk: our format (read + write), the PARIS layout and NeRF-synthetic files;
COLMAP models are read by structuregs.capture.colmap (dispatched from ``read_capture``).

Every reader returns the one in-memory ``Capture`` (OpenCV cameras, world-to-camera). Frame
conversions happen here, once: PARIS and NeRF store Blender/OpenGL camera-to-world matrices
(x right, y up, z backward), converted with ``c2w_cv = c2w_gl @ diag(1, -1, -1, 1)`` and inverted.

Our format (docs/capture_format.md)::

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
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np

from structuregs.capture.images import MASK_THRESHOLD
from structuregs.capture.images import read_image as _read_image
from structuregs.capture.images import read_mask as _read_mask
from structuregs.capture.ply import read_points_ply, write_points_ply
from structuregs.capture.types import (
    STATE_NAMES,
    Camera,
    Capture,
    GroundTruth,
    GTJoint,
    GTPart,
    StateCapture,
    View,
)
from structuregs.errors import CaptureError
from structuregs.io_utils import atomic_output_dir, write_json

FORMAT_NAME = "structuregs-capture"
FORMAT_VERSION = 1
GT_FORMAT_NAME = "structuregs-gt"
POINTS_FILE = "points.ply"  # optional per-state 3D points (x y z [red green blue]), e.g. SfM points
GL_TO_CV = np.diag([1.0, -1.0, -1.0, 1.0])  # flips camera y and z: OpenGL <-> OpenCV camera axes


# ----------------------------------------------------------------------------------------------
# small helpers


def _load_json(path: Path, what: str):
    if not path.is_file():
        raise CaptureError(f"{what} not found: {path}")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise CaptureError(f"{what} {path} is not valid JSON: {e}") from e


def _matrix(value, shape: tuple[int, int], where: str) -> np.ndarray:
    try:
        M = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise CaptureError(f"{where}: not a numeric matrix ({e})") from e
    if M.shape != shape:
        if shape == (4, 4) and M.shape == (3, 4):
            M = np.vstack([M, [0.0, 0.0, 0.0, 1.0]])
        else:
            raise CaptureError(
                f"{where}: expected a {shape[0]}x{shape[1]} matrix, got shape {M.shape}"
            )
    if not np.isfinite(M).all():
        raise CaptureError(f"{where}: matrix has non-finite entries")
    return M


def _number(value, where: str, low: float = 0.0, high: float = math.inf) -> float:
    """A JSON number strictly between ``low`` and ``high``; CaptureError naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CaptureError(f"{where} must be a number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and low < v < high):
        raise CaptureError(f"{where} must be a finite number in ({low:g}, {high:g}), got {value!r}")
    return v


def _pixels(value, where: str) -> int:
    """A positive whole number of pixels (a JSON int, or a float such as 800.0)."""
    v = _number(value, where)
    if v != int(v):
        raise CaptureError(f"{where} must be a whole number of pixels, got {value!r}")
    return int(v)


def _read_depth(path: Path) -> np.ndarray:
    """A depth map .npy of numbers (never unpickled: an object array is refused)."""
    if not path.is_file():
        raise CaptureError(f"depth map not found: {path}")
    try:
        depth = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise CaptureError(
            f"depth map {path} is not a plain numeric .npy array ({e}); save it with "
            "np.save(path, depth.astype(np.float32))"
        ) from e
    if not isinstance(depth, np.ndarray) or not (
        np.issubdtype(depth.dtype, np.number) or depth.dtype == bool
    ):
        raise CaptureError(
            f"depth map {path} holds {getattr(depth, 'dtype', type(depth).__name__)}, not numbers; "
            "save it with np.save(path, depth.astype(np.float32))"
        )
    return depth.astype(np.float32)


def gl_c2w_to_cv_w2c(c2w_gl: np.ndarray) -> np.ndarray:  # [4, 4] -> [4, 4]
    """Blender/OpenGL camera-to-world -> OpenCV world-to-camera."""
    return np.linalg.inv(np.asarray(c2w_gl, dtype=np.float64) @ GL_TO_CV)


def cv_w2c_to_gl_c2w(w2c_cv: np.ndarray) -> np.ndarray:  # [4, 4] -> [4, 4]
    return np.linalg.inv(np.asarray(w2c_cv, dtype=np.float64)) @ GL_TO_CV


def _split_rgba(
    img: np.ndarray, path: Path, mask_path: Path | None
) -> tuple[np.ndarray, np.ndarray]:
    rgb = np.ascontiguousarray(img[..., :3])
    if mask_path is not None:
        return rgb, _read_mask(mask_path, rgb.shape[:2], path)
    if img.shape[-1] == 4:
        return rgb, img[..., 3] > MASK_THRESHOLD
    raise CaptureError(
        f"image {path} has no alpha channel and no mask file; add masks/{path.stem}.png or use RGBA"
    )


def _make_view(
    name: str,
    img_path: Path,
    K,
    w2c,
    width: int | None,
    height: int | None,
    mask_path: Path | None = None,
    depth_path: Path | None = None,
    parts_path: Path | None = None,
) -> View:
    img = _read_image(img_path)
    rgb, mask = _split_rgba(img, img_path, mask_path)
    h, w = rgb.shape[:2]
    if width is not None:
        width = _pixels(width, f"the camera width of {img_path.name}")
    if height is not None:
        height = _pixels(height, f"the camera height of {img_path.name}")
    if width is not None and height is not None and (width, height) != (w, h):
        raise CaptureError(f"image {img_path} is {w}x{h} but its camera says {width}x{height}")
    depth = None
    if depth_path is not None:
        depth = _read_depth(depth_path)
        if depth.shape != (h, w):
            raise CaptureError(
                f"depth {depth_path} has shape {depth.shape}, image {img_path} is {h}x{w}"
            )
    view = View(
        name=name,
        rgb=rgb,
        mask=mask,
        camera=Camera(K=K, viewmat=w2c, width=w, height=h),
        depth=depth,
    )
    if parts_path is not None and parts_path.is_file():
        from PIL import Image

        with Image.open(parts_path) as im:
            labels = np.asarray(im.convert("L"))
        if labels.shape != (h, w):
            raise CaptureError(f"part labels {parts_path} do not match image {img_path} size")
        view.part_labels = labels
    return view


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
    joints = []
    for i, j in enumerate(d.get("joints", [])):
        where = f"{path}: joints[{i}]"
        try:
            jt = j["type"]
            if jt not in ("revolute", "prismatic"):
                raise CaptureError(f"{where}: type must be 'revolute' or 'prismatic', got {jt!r}")
            axis = _matrix([j["axis"]], (1, 3), where + " axis")[0]
            pivot = _matrix([j["pivot"]], (1, 3), where + " pivot")[0]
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
        mesh = p.get("mesh")
        mp = None
        if mesh:
            mp = (path.parent / mesh).resolve()
            if not mp.is_file():
                raise CaptureError(f"{path}: parts[{i}] mesh {mp} not found")
        parts.append(GTPart(p["name"], mp, bool(p.get("movable", False)), p.get("joint")))
    return GroundTruth(joints=joints, parts=parts, source=d.get("source"))


# ----------------------------------------------------------------------------------------------
# our format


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
    with atomic_output_dir(out_dir, overwrite=overwrite) as tmp:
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


# ----------------------------------------------------------------------------------------------
# PARIS layout (github.com/3dlg-hcvc/paris, datasets/blender_paris.py)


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


# ----------------------------------------------------------------------------------------------
# NeRF-synthetic transforms_<split>.json per state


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


# ----------------------------------------------------------------------------------------------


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
