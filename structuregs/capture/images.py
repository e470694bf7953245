"""Reading the image and mask files of a capture (shared by every capture reader)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from structuregs.errors import CaptureError

MASK_THRESHOLD = 127  # alpha / mask value above which a pixel is object


def read_image(path: Path) -> np.ndarray:
    """An image file -> uint8 [H, W, 3] (RGB) or [H, W, 4] (RGBA when it has transparency)."""
    from PIL import Image

    from structuregs.capture.photo_checks import to_rgb8

    if not path.is_file():
        raise CaptureError(f"image not found: {path}")
    try:
        with Image.open(path) as im:
            im.load()
            if im.mode in ("RGBA", "LA", "PA") or (im.mode == "P" and "transparency" in im.info):
                return np.asarray(im.convert("RGBA"))
            return np.asarray(to_rgb8(im))  # 16-bit grey scaled to 8 bits, not clipped
    except Image.DecompressionBombError as e:
        raise CaptureError(
            f"image {path} is too large to decode safely ({e}); downscale it"
        ) from None
    except OSError as e:
        raise CaptureError(f"cannot read image {path}: {e}") from e


def read_mask(path: Path, shape: tuple[int, int], image: Path) -> np.ndarray:
    """An 8-bit mask file of ``image`` -> bool [H, W] (> ``MASK_THRESHOLD`` is object); its size
    must be ``shape``."""
    from PIL import Image

    if not path.is_file():
        raise CaptureError(f"mask not found: {path} (for image {image})")
    with Image.open(path) as im:
        m = np.asarray(im.convert("L"))
    if m.shape != shape:
        raise CaptureError(
            f"mask {path} is {m.shape[1]}x{m.shape[0]} but its image {image} is {shape[1]}x{shape[0]}"
        )
    return m > MASK_THRESHOLD
