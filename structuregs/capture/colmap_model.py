"""COLMAP sparse model files, text and binary: cameras, images and points3D as COLMAP writes them
(its "Output Format" documentation), and the pinhole matrix of a camera model.

Poses are read as stored: world-to-camera quaternion (wxyz, Hamilton) and translation, OpenCV
camera axes; the conversion to our world frame is :mod:`structuregs.capture.colmap`'s.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from structuregs.errors import CaptureError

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
