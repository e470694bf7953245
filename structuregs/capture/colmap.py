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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from structuregs.capture.colmap_model import (
    CAMERA_MODELS,
    camera_matrix,
    find_sparse_dir,
    read_cameras_binary,
    read_cameras_text,
    read_images_binary,
    read_images_text,
    read_model,
    read_points3d_binary,
    read_points3d_text,
)
from structuregs.capture.types import STATE_NAMES, Camera, Capture, StateCapture, View
from structuregs.errors import CaptureError
from structuregs.geometry import quat_to_matrix, rotation_between

__all__ = [
    "CAMERA_MODELS",
    "CONFIG_FILE",
    "DEFAULT",
    "auto_up",
    "camera_matrix",
    "find_sparse_dir",
    "is_colmap_capture",
    "look_at_point",
    "read_cameras_binary",
    "read_cameras_text",
    "read_colmap",
    "read_images_binary",
    "read_images_text",
    "read_model",
    "read_points3d_binary",
    "read_points3d_text",
]

log = logging.getLogger(__name__)

CONFIG_FILE = "colmap.json"
_CONFIG_KEYS = ("scale", "up", "recenter")
DEFAULT = object()  # "not given": take the value from colmap.json, else the default


# ----------------------------------------------------------------------------------------------
# world frame and options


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


def _reader_options(root: Path, scale, up, recenter) -> tuple:
    """(scale, up, recenter): the arguments given, else ``colmap.json``'s, else the defaults."""
    cfg = _load_config(root)
    where = str(root / CONFIG_FILE) if cfg else f"COLMAP capture {root}"
    scale_v = cfg.get("scale") if scale is DEFAULT else scale
    up_v = cfg.get("up", "auto") if up is DEFAULT else up
    rec_v = cfg.get("recenter", True) if recenter is DEFAULT else recenter
    return _check_options(scale_v, up_v, rec_v, where)


def _read_sparse(root: Path) -> tuple[Path, dict]:
    sparse = find_sparse_dir(root)
    if (root / "sparse" / "1").is_dir():
        log.warning(
            "%s has more than one COLMAP model (sparse/1 ...); reading %s only. Both states must be "
            "registered in one model to share a world frame.",
            root / "sparse",
            sparse,
        )
    model = read_model(sparse)
    if not model["images"]:
        raise CaptureError(f"{model['files']['images']}: no registered images")
    return sparse, model


def _images_per_state(root: Path, model: dict) -> tuple[list[list], dict]:
    """Group images by state, checking names and cameras -> ([(name, image id)] per state,
    {camera id: K [3, 3]} of the cameras the images use)."""
    cams, imgs = model["cameras"], model["images"]
    images_txt = model["files"]["images"]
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
    return per_state, K_of


@dataclass
class _WorldFrame:
    """x_world = scale * rotation @ (x_colmap - center), and how each part was chosen."""

    viewmats: dict  # image id -> COLMAP world-to-camera [4, 4]
    rotation: np.ndarray  # Rw [3, 3]
    center: np.ndarray  # c [3], COLMAP coordinates
    scale: float
    up_colmap: np.ndarray | None
    up_method: str | None
    center_source: str
    warnings: list[str] = field(default_factory=list)

    @property
    def matrix(self) -> np.ndarray:  # [4, 4] COLMAP -> world
        M = np.eye(4)
        M[:3, :3] = self.scale * self.rotation
        M[:3, 3] = -self.scale * self.rotation @ self.center
        return M


def _world_frame(root: Path, imgs: dict, xyz: np.ndarray, scale_v, up_v, rec_v) -> _WorldFrame:
    viewmats = {}
    for image_id, (q, t, _, _) in imgs.items():
        V = np.eye(4)
        V[:3, :3], V[:3, 3] = quat_to_matrix(q), t
        viewmats[image_id] = V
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
    for w in warnings:
        log.warning(w)
    return _WorldFrame(viewmats, Rw, center, s_v, up_colmap, up_method, center_source, warnings)


def _read_views(
    root: Path, model: dict, per_state: list[list], K_of: dict, frame: _WorldFrame
) -> list[list[View]]:
    """Each state's views: image, mask (file or alpha) and the camera in our world frame."""
    from structuregs.capture.images import MASK_THRESHOLD, read_image, read_mask

    cams, imgs = model["cameras"], model["images"]
    Rw, center, s_v = frame.rotation, frame.center, frame.scale
    states = []
    for s in (0, 1):
        views = []
        for name, image_id in sorted(per_state[s]):
            q, t, cam_id, _ = imgs[image_id]
            model_name, width, height, _ = cams[cam_id]
            V = frame.viewmats[image_id]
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
    return states


def _points_seen(per_state: list[list], n_points: int, t_pt, t_img) -> np.ndarray:
    """[N, 2] bool: SfM point i has a track observation in an image of state s."""
    state_of_image = {image_id: s for s in (0, 1) for _, image_id in per_state[s]}
    known = np.isin(t_img, np.fromiter(state_of_image, dtype=np.int64))
    seen = np.zeros((n_points, 2), dtype=bool)
    if known.any():
        st = np.array([state_of_image[i] for i in t_img[known]], dtype=np.int64)
        seen[t_pt[known], st] = True
    return seen


def read_colmap(root: Path | str, scale=DEFAULT, up=DEFAULT, recenter=DEFAULT) -> Capture:
    """Read a COLMAP capture folder (layout and world frame: module doc) into a ``Capture``.

    ``scale`` (meters per COLMAP unit), ``up`` ("auto", [x, y, z] in COLMAP coordinates, or None)
    and ``recenter`` (bool) override ``colmap.json``; the defaults are 1.0 (warned), "auto", True.
    Raises CaptureError naming the file: no sparse model, an image outside ``start/``/``end/``,
    a missing image or mask, a distorted or unsupported camera model, a size mismatch.
    """
    root = Path(root)
    scale_v, up_v, rec_v = _reader_options(root, scale, up, recenter)
    sparse, model = _read_sparse(root)
    per_state, K_of = _images_per_state(root, model)
    xyz, rgb, t_pt, t_img = model["points"]
    frame = _world_frame(root, model["images"], xyz, scale_v, up_v, rec_v)
    M = frame.matrix
    states = _read_views(root, model, per_state, K_of, frame)
    # SfM points, per state by their tracks
    seen = _points_seen(per_state, len(xyz), t_pt, t_img)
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
            "scale": frame.scale,
            "scale_given": scale_v is not None,
            "up": up_v,
            "up_colmap": None if frame.up_colmap is None else frame.up_colmap.tolist(),
            "up_method": frame.up_method,
            "rotation": frame.rotation.tolist(),
            "recenter": rec_v,
            "center_colmap": frame.center.tolist(),
            "center_source": frame.center_source,
        },
        "n_points": {
            "start": int(seen[:, 0].sum()),
            "end": int(seen[:, 1].sum()),
            "both": int(seen.all(1).sum()),
            "total": int(len(xyz)),
        },
        "warnings": frame.warnings,
    }
    return Capture(states=(capture_states[0], capture_states[1]), gt=None, root=root, meta=meta)


def is_colmap_capture(root: Path) -> bool:
    """A folder that looks like a COLMAP capture (a sparse/ folder, colmap.json or images/start)."""
    return (
        (root / "sparse").is_dir()
        or (root / CONFIG_FILE).is_file()
        or (root / "images" / "start").is_dir()
    )
