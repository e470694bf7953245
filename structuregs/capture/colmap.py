"""COLMAP captures: one joint sparse model of both states' photos (docs/capture_format.md).

Layout::

    capture/
      images/start/0001.jpg ...   photos of state 0 (RGBA: alpha = object mask), any sub-folders
      images/end/0001.jpg ...     photos of state 1
      masks/start/0001.png        optional, 8-bit, > 127 = object (or masks/start/0001.jpg.png,
                                  COLMAP's own mask naming); needed when the image has no alpha
      sparse/0/ (or sparse/)      cameras, images, points3D as .bin (preferred) or .txt
      colmap.json                 optional {"scale": m per COLMAP unit, "up": "auto" | [x, y, z] | null,
                                            "recenter": true}

One model for both states is what puts them in one world frame: the static base is matched
across the two photo sessions. Image names (relative to ``images/``) must begin with ``start/``
or ``end/``; that prefix assigns each image to a state.

COLMAP's poses are world-to-camera (quaternion wxyz, Hamilton, and a translation) with OpenCV
camera axes, and its image coordinates put the center of the upper-left pixel at (0.5, 0.5)
(doc/database.rst, "Keypoints"), as ours do: K is taken as is. Only undistorted pinhole models
are read (PINHOLE, SIMPLE_PINHOLE; SIMPLE_RADIAL, RADIAL, OPENCV, FULL_OPENCV with all
distortion parameters zero); anything else asks for ``colmap image_undistorter`` first.

World frame. COLMAP's is arbitrary in scale, orientation and origin. The reader maps it to ours
with one similarity x_world = s Rw (x_colmap - c), recorded in ``Capture.meta["colmap_to_world"]``
(4x4) and ``meta["world_transform"]``:

- ``up="auto"`` (default): Rw is the smallest rotation taking the estimated up direction to +z:
  the normal of the plane the cameras' right vectors (x) span, signed by the mean of their up
  vectors (-y of OpenCV cameras); or that mean itself when the right vectors do not span a plane
  (:func:`auto_up`). Both assume photos taken upright (little roll), the usual heuristic for
  hand-held captures; ``[x, y, z]``: that COLMAP direction is up; ``None``: no rotation;
- ``recenter=True`` (default): c is the point closest to all optical axes (the cameras' look-at
  point; the median of the SfM points when the axes are nearly parallel), so the object sits near
  the origin; ``False``: c = 0;
- ``scale``: meters per COLMAP unit (default 1.0, with a logged warning: the reconstruction's
  unit is unknown, so joint travels and the asset's size are in COLMAP units until you measure
  one distance and set it).

Cameras follow: R' = R Rw^T, t' = s (R c + t); SfM points are moved by the same transform.

SfM points: a point whose track has images of only one state belongs to that state, a point
seen in both states to both (``StateCapture.points`` / ``point_colors``).
"""

from __future__ import annotations

import json
import logging
import struct
from pathlib import Path

import numpy as np

from structuregs.capture.types import STATE_NAMES, Camera, Capture, StateCapture, View
from structuregs.errors import CaptureError
from structuregs.geometry import quat_to_matrix, rotation_between

log = logging.getLogger(__name__)

CONFIG_FILE = "colmap.json"
_CONFIG_KEYS = ("scale", "up", "recenter")
DEFAULT = object()  # "not given": take the value from colmap.json, else the default

# model id -> (name, number of parameters); COLMAP's numbering (src/colmap/sensor/models.h)
CAMERA_MODELS = {
    0: ("SIMPLE_PINHOLE", 3),
    1: ("PINHOLE", 4),
    2: ("SIMPLE_RADIAL", 4),
    3: ("RADIAL", 5),
    4: ("OPENCV", 8),
    5: ("OPENCV_FISHEYE", 8),
    6: ("FULL_OPENCV", 12),
    7: ("FOV", 5),
    8: ("SIMPLE_RADIAL_FISHEYE", 4),
    9: ("RADIAL_FISHEYE", 5),
    10: ("THIN_PRISM_FISHEYE", 12),
    11: ("RAD_TAN_THIN_PRISM_FISHEYE", 16),
}
_MODEL_NPARAMS = {name: n for name, n in CAMERA_MODELS.values()}
# models read when their distortion is zero: name -> (fx, fy, cx, cy) parameter indices
_PINHOLE_LIKE = {
    "SIMPLE_PINHOLE": (0, 0, 1, 2),
    "PINHOLE": (0, 1, 2, 3),
    "SIMPLE_RADIAL": (0, 0, 1, 2),
    "RADIAL": (0, 0, 1, 2),
    "OPENCV": (0, 1, 2, 3),
    "FULL_OPENCV": (0, 1, 2, 3),
}
_N_PINHOLE_PARAMS = {
    "SIMPLE_PINHOLE": 3,
    "PINHOLE": 4,
    "SIMPLE_RADIAL": 3,
    "RADIAL": 3,
    "OPENCV": 4,
    "FULL_OPENCV": 4,
}


# ----------------------------------------------------------------------------------------------
# model files


def find_sparse_dir(root: Path) -> Path:
    """The folder holding the COLMAP model: ``sparse/0`` or ``sparse`` (CaptureError if none)."""
    for d in (root / "sparse" / "0", root / "sparse"):
        if any((d / f"cameras{ext}").is_file() for ext in (".bin", ".txt")):
            return d
    raise CaptureError(
        f"COLMAP capture {root}: no sparse model found (looked for cameras.bin / cameras.txt in "
        f"{root / 'sparse' / '0'} and {root / 'sparse'}); run COLMAP's mapper on images/ (both states "
        "in one model) and put its output there"
    )


def _model_files(sparse: Path) -> tuple[str, dict[str, Path]]:
    for ext, kind in ((".bin", "binary"), (".txt", "text")):  # COLMAP prefers binary too
        files = {n: sparse / f"{n}{ext}" for n in ("cameras", "images", "points3D")}
        if files["cameras"].is_file():
            missing = [str(p) for p in files.values() if not p.is_file()]
            if missing:
                raise CaptureError(
                    f"COLMAP model {sparse}: missing {', '.join(missing)} (a model is cameras, "
                    f"images and points3D{ext})"
                )
            return kind, files
    raise CaptureError(f"COLMAP model {sparse}: no cameras.bin or cameras.txt")


def _data_lines(path: Path):
    """Lines of a COLMAP text file, comments dropped (blank lines kept: an image's empty
    POINTS2D line is blank)."""
    with open(path, encoding="utf-8") as f:
        for line in f:
            if not line.startswith("#"):
                yield line.rstrip("\n")


def read_cameras_text(path: Path) -> dict[int, tuple[str, int, int, np.ndarray]]:
    """cameras.txt -> {camera_id: (model name, width, height, params)}."""
    cams = {}
    for line in _data_lines(path):
        w = line.split()
        if not w:
            continue
        try:
            cams[int(w[0])] = (w[1], int(w[2]), int(w[3]), np.array([float(x) for x in w[4:]]))
        except (IndexError, ValueError) as e:
            raise CaptureError(
                f"{path}: bad camera line {line[:80]!r} ({e}); expected "
                "CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]"
            ) from e
    return cams


def read_images_text(path: Path) -> dict[int, tuple[np.ndarray, np.ndarray, int, str]]:
    """images.txt -> {image_id: (qvec wxyz [4], tvec [3], camera_id, name)}; POINTS2D lines skipped."""
    imgs = {}
    lines = _data_lines(path)
    for line in lines:
        w = line.split()
        if not w:
            continue
        try:
            qt = np.array([float(x) for x in w[1:8]])
            imgs[int(w[0])] = (qt[:4], qt[4:7], int(w[8]), " ".join(w[9:]))
            if not imgs[int(w[0])][3]:
                raise ValueError("no NAME")
        except (IndexError, ValueError) as e:
            raise CaptureError(
                f"{path}: bad image line {line[:80]!r} ({e}); expected "
                "IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME"
            ) from e
        next(lines, None)  # POINTS2D[] of that image
    return imgs


def read_points3d_text(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """points3D.txt -> (xyz [N, 3], rgb [N, 3] uint8, track point index [T], track image id [T])."""
    xyz, rgb, t_pt, t_img = [], [], [], []
    for line in _data_lines(path):
        w = line.split()
        if not w:
            continue
        try:
            xyz.append([float(x) for x in w[1:4]])
            rgb.append([int(x) for x in w[4:7]])
            ids = [int(x) for x in w[8::2]]
        except (IndexError, ValueError) as e:
            raise CaptureError(
                f"{path}: bad point line {line[:80]!r} ({e}); expected "
                "POINT3D_ID X Y Z R G B ERROR TRACK[]"
            ) from e
        t_img += ids
        t_pt += [len(xyz) - 1] * len(ids)
    return (
        np.array(xyz, dtype=np.float64).reshape(-1, 3),
        np.array(rgb, dtype=np.uint8).reshape(-1, 3),
        np.array(t_pt, dtype=np.int64),
        np.array(t_img, dtype=np.int64),
    )


class _Reader:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.data = path.read_bytes()
        self.pos = 0

    def take(self, fmt: str):
        n = struct.calcsize("<" + fmt)
        if self.pos + n > len(self.data):
            raise CaptureError(
                f"{self.path}: file is truncated (needed {n} bytes at offset {self.pos})"
            )
        out = struct.unpack_from("<" + fmt, self.data, self.pos)
        self.pos += n
        return out

    def skip(self, n: int) -> None:
        if self.pos + n > len(self.data):
            raise CaptureError(f"{self.path}: file is truncated")
        self.pos += n

    def cstring(self) -> str:
        end = self.data.find(b"\x00", self.pos)
        if end < 0:
            raise CaptureError(f"{self.path}: unterminated image name")
        s = self.data[self.pos : end].decode("utf-8")
        self.pos = end + 1
        return s


def read_cameras_binary(path: Path) -> dict[int, tuple[str, int, int, np.ndarray]]:
    r = _Reader(path)
    cams = {}
    for _ in range(r.take("Q")[0]):
        cam_id, model_id, width, height = r.take("iiQQ")
        if model_id not in CAMERA_MODELS:
            raise CaptureError(f"{path}: camera {cam_id} has unknown model id {model_id}")
        name, n = CAMERA_MODELS[model_id]
        cams[cam_id] = (name, int(width), int(height), np.array(r.take("d" * n)))
    return cams


def read_images_binary(path: Path) -> dict[int, tuple[np.ndarray, np.ndarray, int, str]]:
    r = _Reader(path)
    imgs = {}
    for _ in range(r.take("Q")[0]):
        vals = r.take("idddddddi")
        name = r.cstring()
        r.skip(24 * r.take("Q")[0])  # POINTS2D: x, y (double), point3D_id (int64)
        imgs[vals[0]] = (np.array(vals[1:5]), np.array(vals[5:8]), vals[8], name)
    return imgs


def read_points3d_binary(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r = _Reader(path)
    n = r.take("Q")[0]
    xyz = np.zeros((n, 3))
    rgb = np.zeros((n, 3), dtype=np.uint8)
    t_pt, t_img = [], []
    for i in range(n):
        vals = r.take("QdddBBBd")
        xyz[i], rgb[i] = vals[1:4], vals[4:7]
        k = r.take("Q")[0]
        track = (
            np.frombuffer(r.data, dtype="<i4", count=2 * k, offset=r.pos)
            if k
            else np.zeros(0, "<i4")
        )
        r.skip(8 * k)
        t_img.append(track[0::2].astype(np.int64))
        t_pt.append(np.full(k, i, dtype=np.int64))
    empty = np.zeros(0, dtype=np.int64)
    return (
        xyz,
        rgb,
        (np.concatenate(t_pt) if t_pt else empty),
        (np.concatenate(t_img) if t_img else empty),
    )


def read_model(sparse: Path) -> dict:
    """A COLMAP sparse model folder -> {"format", "files", "cameras", "images", "points"}
    (points = (xyz, rgb, track point index, track image id), see the readers above)."""
    kind, files = _model_files(sparse)
    if kind == "binary":
        return {
            "format": kind,
            "files": files,
            "cameras": read_cameras_binary(files["cameras"]),
            "images": read_images_binary(files["images"]),
            "points": read_points3d_binary(files["points3D"]),
        }
    return {
        "format": kind,
        "files": files,
        "cameras": read_cameras_text(files["cameras"]),
        "images": read_images_text(files["images"]),
        "points": read_points3d_text(files["points3D"]),
    }


# ----------------------------------------------------------------------------------------------
# cameras and world frame


def camera_matrix(model: str, params: np.ndarray, where: str) -> np.ndarray:
    """K [3, 3] of a pinhole-like COLMAP camera; CaptureError for distortion or other models."""
    if model not in _PINHOLE_LIKE:
        raise CaptureError(
            f"{where}: camera model {model} is not supported; undistort the images first "
            "(colmap image_undistorter --image_path images --input_path sparse/0 --output_path undistorted) "
            "and use its images/ and sparse/ (PINHOLE)"
        )
    n = _MODEL_NPARAMS[model]
    if len(params) != n:
        raise CaptureError(f"{where}: camera model {model} has {n} parameters, got {len(params)}")
    dist = params[_N_PINHOLE_PARAMS[model] :]
    if np.any(dist != 0):
        raise CaptureError(
            f"{where}: camera model {model} has nonzero distortion {dist.tolist()}; undistort the images "
            "first (colmap image_undistorter --image_path images --input_path sparse/0 --output_path "
            "undistorted) and use its images/ and sparse/ (PINHOLE)"
        )
    fx, fy, cx, cy = (float(params[i]) for i in _PINHOLE_LIKE[model])
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def auto_up(viewmats: list[np.ndarray]) -> tuple[np.ndarray | None, str | None]:
    """The world's up direction from cameras held upright -> (unit [3] or None, method).

    The mean of the cameras' up vectors (-y of OpenCV cameras) gives the side up. Its
    direction is biased when the cameras are not spread evenly around the object (they tilt
    towards the centre they look at), so when the cameras' right vectors (x) span a plane, the
    normal of that plane is used instead (exact for cameras without roll, whatever their
    layout), with the sign of the mean up vector; else the mean up vector itself.
    """
    ups = np.array([-V[1, :3] for V in viewmats])
    mean_up = ups.mean(0)
    if np.linalg.norm(mean_up) < 1e-6:
        return None, None
    mean_up = mean_up / np.linalg.norm(mean_up)
    rights = np.array([V[0, :3] for V in viewmats])
    w, E = np.linalg.eigh(rights.T @ rights / len(rights))
    if w[1] > 0.05 and w[0] < 0.2 * w[1]:  # right vectors span a plane: its normal is up
        n = E[:, 0] * np.sign(E[:, 0] @ mean_up)
        if n @ mean_up > 0.5:  # within 60 deg of the mean up vector
            return n, "normal of the cameras' right vectors"
    return mean_up, "mean of the cameras' up vectors"


def look_at_point(viewmats: list[np.ndarray]) -> np.ndarray | None:
    """The point closest (least squares) to all optical axes; None when they are nearly parallel."""
    A, b = np.zeros((3, 3)), np.zeros(3)
    for V in viewmats:
        R, t = V[:3, :3], V[:3, 3]
        o, d = -R.T @ t, R[2]
        P = np.eye(3) - np.outer(d, d)
        A += P
        b += P @ o
    if np.linalg.eigvalsh(A)[0] < 1e-3 * len(viewmats):  # mean sin^2 of the axes' spread
        return None
    return np.linalg.solve(A, b)


def _load_config(root: Path) -> dict:
    path = root / CONFIG_FILE
    if not path.is_file():
        return {}
    try:
        cfg = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise CaptureError(f"{path} is not valid JSON: {e}") from e
    if not isinstance(cfg, dict):
        raise CaptureError(f'{path}: expected an object like {{"scale": 0.01, "up": "auto"}}')
    unknown = sorted(set(cfg) - set(_CONFIG_KEYS))
    if unknown:
        raise CaptureError(f"{path}: unknown key(s) {unknown}; allowed: {list(_CONFIG_KEYS)}")
    return cfg


def _check_options(scale, up, recenter, where: str):
    if scale is not None:
        bad = CaptureError(
            f"{where}: scale must be a positive number (meters per COLMAP unit), got {scale!r}"
        )
        try:
            scale = float(scale)
        except (TypeError, ValueError) as e:
            raise bad from e
        if not (np.isfinite(scale) and scale > 0):
            raise bad
    if isinstance(up, str):
        if up.lower() in ("none", "null"):
            up = None
        elif up != "auto":
            raise CaptureError(f'{where}: up must be "auto", [x, y, z] or null, got {up!r}')
    elif up is not None:
        try:
            u = np.asarray(up, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise CaptureError(f'{where}: up must be "auto", [x, y, z] or null, got {up!r}') from e
        if u.shape != (3,) or not np.isfinite(u).all() or np.linalg.norm(u) < 1e-12:
            raise CaptureError(
                f'{where}: up must be "auto", a nonzero [x, y, z] or null, got {up!r}'
            )
        up = u.tolist()
    if not isinstance(recenter, (bool, np.bool_)):
        raise CaptureError(f"{where}: recenter must be true or false, got {recenter!r}")
    return scale, up, bool(recenter)


# ----------------------------------------------------------------------------------------------
# the reader


def _state_of(name: str) -> int | None:
    head = name.replace("\\", "/").split("/", 1)[0]
    return (
        STATE_NAMES.index(head) if head in STATE_NAMES and "/" in name.replace("\\", "/") else None
    )


def _mask_for(root: Path, name: str) -> Path | None:
    rel = Path(name.replace("\\", "/"))
    for p in (root / "masks" / rel.with_suffix(".png"), root / "masks" / (str(rel) + ".png")):
        if p.is_file():
            return p
    return None


def read_colmap(root: Path | str, scale=DEFAULT, up=DEFAULT, recenter=DEFAULT) -> Capture:
    """Read a COLMAP capture folder (layout and world frame: module doc) into a ``Capture``.

    ``scale`` (meters per COLMAP unit), ``up`` ("auto", [x, y, z] in COLMAP coordinates, or None)
    and ``recenter`` (bool) override ``colmap.json``; the defaults are 1.0 (warned), "auto", True.
    Raises CaptureError naming the file: no sparse model, an image outside ``start/``/``end/``,
    a missing image or mask, a distorted or unsupported camera model, a size mismatch.
    """
    from structuregs.capture.images import MASK_THRESHOLD, read_image, read_mask

    root = Path(root)
    cfg = _load_config(root)
    where = str(root / CONFIG_FILE) if cfg else f"COLMAP capture {root}"
    scale_v = cfg.get("scale") if scale is DEFAULT else scale
    up_v = cfg.get("up", "auto") if up is DEFAULT else up
    rec_v = cfg.get("recenter", True) if recenter is DEFAULT else recenter
    scale_v, up_v, rec_v = _check_options(scale_v, up_v, rec_v, where)

    sparse = find_sparse_dir(root)
    if (root / "sparse" / "1").is_dir():
        log.warning(
            "%s has more than one COLMAP model (sparse/1 ...); reading %s only. Both states must be "
            "registered in one model to share a world frame.",
            root / "sparse",
            sparse,
        )
    model = read_model(sparse)
    cams, imgs = model["cameras"], model["images"]
    images_txt = model["files"]["images"]
    if not imgs:
        raise CaptureError(f"{images_txt}: no registered images")

    # group images by state, check names and cameras
    per_state: list[list] = [[], []]
    for image_id, (_q, _t, cam_id, name) in imgs.items():
        s = _state_of(name)
        if s is None:
            raise CaptureError(
                f"{images_txt}: image {name!r} is not under start/ or end/; put the photos of state 0 in "
                f"{root / 'images' / 'start'} and of state 1 in {root / 'images' / 'end'} before running COLMAP"
            )
        if cam_id not in cams:
            raise CaptureError(
                f"{images_txt}: image {name!r} refers to camera {cam_id}, not in "
                f"{model['files']['cameras']}"
            )
        per_state[s].append((name, image_id))
    for s in (0, 1):
        if not per_state[s]:
            raise CaptureError(
                f"{images_txt}: no registered image of state {STATE_NAMES[s]!r} (names beginning with "
                f"{STATE_NAMES[s]}/); both states must be in one COLMAP model"
            )
    used = {c for _, _, c, _ in imgs.values()}  # COLMAP ignores cameras no image refers to
    K_of = {
        cid: camera_matrix(m, p, f"{model['files']['cameras']}: camera {cid}")
        for cid, (m, _, _, p) in cams.items()
        if cid in used
    }

    # world transform
    viewmats = {}
    for image_id, (q, t, _, _) in imgs.items():
        V = np.eye(4)
        V[:3, :3], V[:3, 3] = quat_to_matrix(q), t
        viewmats[image_id] = V
    xyz, rgb, t_pt, t_img = model["points"]
    warnings = []
    Rw = np.eye(3)
    up_colmap = None
    up_method = None
    if up_v == "auto":
        up_colmap, up_method = auto_up(list(viewmats.values()))
        if up_colmap is None:
            warnings.append(
                "up='auto': the cameras' up vectors cancel out; the COLMAP orientation is kept"
            )
    elif up_v is not None:
        up_colmap = np.asarray(up_v, dtype=np.float64) / np.linalg.norm(up_v)
    if up_colmap is not None:
        Rw = rotation_between(up_colmap, [0.0, 0.0, 1.0])
    center = np.zeros(3)
    center_source = "none"
    if rec_v:
        c = look_at_point(list(viewmats.values()))
        if c is not None:
            center, center_source = c, "cameras' look-at point"
        elif len(xyz):
            center, center_source = np.median(xyz, 0), "median of the SfM points"
        else:
            center = np.mean([-V[:3, :3].T @ V[:3, 3] for V in viewmats.values()], 0)
            center_source = "mean camera center"
    if scale_v is None:
        warnings.append(
            f'{root}: metric scale unknown, using 1 m per COLMAP unit; set "scale" (meters per '
            f"COLMAP unit) in {root / CONFIG_FILE} to get lengths in meters"
        )
        s_v = 1.0
    else:
        s_v = scale_v
    M = np.eye(4)
    M[:3, :3] = s_v * Rw
    M[:3, 3] = -s_v * Rw @ center
    for w in warnings:
        log.warning(w)

    # views
    states = []
    for s in (0, 1):
        views = []
        for name, image_id in sorted(per_state[s]):
            q, t, cam_id, _ = imgs[image_id]
            model_name, width, height, _ = cams[cam_id]
            V = viewmats[image_id]
            Vw = np.eye(4)
            Vw[:3, :3] = V[:3, :3] @ Rw.T
            Vw[:3, 3] = s_v * (V[:3, :3] @ center + V[:3, 3])
            img_path = root / "images" / name.replace("\\", "/")
            img = read_image(img_path)
            rgb_img = np.ascontiguousarray(img[..., :3])
            h, w = rgb_img.shape[:2]
            if (w, h) != (width, height):
                raise CaptureError(
                    f"image {img_path} is {w}x{h} but COLMAP camera {cam_id} ({model['files']['cameras']}) is "
                    f"{width}x{height}; use the images the model was made from (after image_undistorter, its "
                    "output images)"
                )
            mask_path = _mask_for(root, name)
            if mask_path is not None:
                mask = read_mask(mask_path, (h, w), img_path)
            elif img.shape[-1] == 4:
                mask = img[..., 3] > MASK_THRESHOLD
            else:
                rel = Path(name.replace("\\", "/")).with_suffix(".png")
                raise CaptureError(
                    f"image {img_path} has no alpha channel and no mask; add {root / 'masks' / rel} "
                    "(8-bit, > 127 = object) or save the image as RGBA with the object mask as alpha"
                )
            view_name = str(Path(name.replace("\\", "/").split("/", 1)[1]).with_suffix(""))
            views.append(
                View(
                    name=view_name,
                    rgb=rgb_img,
                    mask=mask,
                    camera=Camera(K=K_of[cam_id], viewmat=Vw, width=w, height=h),
                )
            )
        states.append(views)

    # SfM points, per state by their tracks
    state_of_image = {image_id: s for s in (0, 1) for _, image_id in per_state[s]}
    known = np.isin(t_img, np.fromiter(state_of_image, dtype=np.int64))
    seen = np.zeros((len(xyz), 2), dtype=bool)
    if known.any():
        st = np.array([state_of_image[i] for i in t_img[known]], dtype=np.int64)
        seen[t_pt[known], st] = True
    world_xyz = xyz @ M[:3, :3].T + M[:3, 3]
    capture_states = []
    for s in (0, 1):
        sel = seen[:, s]
        capture_states.append(
            StateCapture(STATE_NAMES[s], states[s], points=world_xyz[sel], point_colors=rgb[sel])
        )
    meta = {
        "format": "colmap",
        "reader": "colmap",
        "sparse": str(sparse),
        "model_format": model["format"],
        "colmap_to_world": M.tolist(),
        "world_transform": {
            "x_world": "scale * rotation @ (x_colmap - center)",
            "scale": s_v,
            "scale_given": scale_v is not None,
            "up": up_v,
            "up_colmap": None if up_colmap is None else up_colmap.tolist(),
            "up_method": up_method,
            "rotation": Rw.tolist(),
            "recenter": rec_v,
            "center_colmap": center.tolist(),
            "center_source": center_source,
        },
        "n_points": {
            "start": int(seen[:, 0].sum()),
            "end": int(seen[:, 1].sum()),
            "both": int(seen.all(1).sum()),
            "total": int(len(xyz)),
        },
        "warnings": warnings,
    }
    return Capture(states=(capture_states[0], capture_states[1]), gt=None, root=root, meta=meta)


def is_colmap_capture(root: Path) -> bool:
    """A folder that looks like a COLMAP capture (a sparse/ folder, colmap.json or images/start)."""
    return (
        (root / "sparse").is_dir()
        or (root / CONFIG_FILE).is_file()
        or (root / "images" / "start").is_dir()
    )
