"""Photos and masks refused or read right before any reconstruction work: names the matcher
cannot hold, masks of no photo or of another shape, 16-bit images (which an 8-bit conversion
clips to white) and images too large to decode."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from structuregs.errors import CaptureError

MASK_SUFFIX = ".png"
ASPECT_TOLERANCE = 0.01
"""A mask may be its photo's size or a scaled copy of it; a relative difference of the two
aspect ratios above this is another shape (it would be stretched)."""


def check_photos(photos: Mapping[str, Sequence[Any]], masks_dir: Path) -> None:
    """Raise CaptureError for a mask in ``masks_dir/<state>/`` that belongs to no photo, or a
    mask whose shape is not its photo's. ``photos``: ``scan_photos``'s {state: [Photo]}
    (``path``, ``width``, ``height``). (Photo names may hold any characters: the SfM gives
    names with white space to COLMAP as numbered links.)"""
    from PIL import Image

    for state, items in photos.items():
        sdir = masks_dir / state
        if not sdir.is_dir():
            continue
        by_stem = {p.path.stem: p for p in items}
        by_name = {p.path.name: p for p in items}
        for m in sorted(sdir.iterdir()):
            if m.name.startswith(".") or m.suffix.lower() != MASK_SUFFIX or not m.is_file():
                continue
            photo = by_stem.get(m.stem) or by_name.get(m.stem)
            if photo is None:
                raise CaptureError(
                    f"mask {m} belongs to no photo of '{state}' (none is named {m.stem}.*); "
                    "rename it to its photo's name or remove it"
                )
            try:
                with Image.open(m) as im:
                    mw, mh = im.size
            except OSError as e:
                raise CaptureError(f"mask {m} cannot be read ({e}); export it again as PNG") from e
            a, b = mw / mh, photo.width / photo.height
            if abs(a - b) > ASPECT_TOLERANCE * b:
                raise CaptureError(
                    f"mask {m} is {mw}x{mh} but its photo {photo.path.name} is "
                    f"{photo.width}x{photo.height} (upright); a mask must have its photo's size"
                )


def to_rgb8(im: Any) -> Any:
    """A PIL image -> 8-bit RGB, scaling 16- and 32-bit grey levels (``I;16``, ``I``) to 0-255
    instead of clipping them (PIL's own conversion turns a 16-bit photo white)."""
    from PIL import Image

    if im.mode.startswith("I;16") or im.mode in ("I", "F"):
        a = np.asarray(im, dtype=np.float64)
        top = 65535.0 if im.mode.startswith("I;16") or a.max(initial=0) > 255 else 255.0
        grey = np.clip(np.rint(a * (255.0 / top)), 0, 255).astype(np.uint8)
        return Image.fromarray(grey, "L").convert("RGB")
    return im.convert("RGB")
