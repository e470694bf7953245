"""One view from its files (image, mask or alpha, depth map, part labels), and the camera
conversion of Blender/OpenGL layouts: their camera-to-world matrices (x right, y up, z backward)
become OpenCV world-to-camera with ``c2w_cv = c2w_gl @ diag(1, -1, -1, 1)``, inverted."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from structuregs.capture.fields import _pixels
from structuregs.capture.images import MASK_THRESHOLD
from structuregs.capture.images import read_image as _read_image
from structuregs.capture.images import read_mask as _read_mask
from structuregs.capture.types import Camera, View
from structuregs.errors import CaptureError

GL_TO_CV = np.diag([1.0, -1.0, -1.0, 1.0])  # flips camera y and z: OpenGL <-> OpenCV camera axes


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
