"""A folder of phone photos: ``PHOTOS/start/*.jpg`` and ``PHOTOS/end/*.jpg`` (JPEG or PNG).

``scan_photos`` validates the folder before any costly work (every file decodes, one camera,
enough photos per state) and reads each photo's EXIF focal length;
``prepare_images`` writes the copies that structure-from-motion and the capture use: upright
(EXIF orientation applied), RGB, at most ``max_size`` pixels on the long side.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from structuregs.capture.types import STATE_NAMES
from structuregs.errors import CaptureError

log = logging.getLogger(__name__)

PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png")
MIN_PHOTOS = 3  # fewer cannot be posed at all
ADVISED_PHOTOS = (10, 200)  # below: fragile poses; above: slow matching for little gain
FULL_FRAME_DIAGONAL_MM = float(np.hypot(36.0, 24.0))  # the 35 mm equivalent's reference


@dataclass(frozen=True)
class Photo:
    state: str  # "start" or "end"
    path: Path
    width: int  # upright size (after the EXIF orientation)
    height: int
    camera: str  # "make model" from EXIF, "" when absent
    focal_px: float | None  # EXIF focal length in pixels of the upright full-size photo

    @property
    def name(self) -> str:
        """Image name in the reconstruction: ``start/IMG_0001.jpg``."""
        return f"{self.state}/{self.path.name}"


def _exif_focal_px(exif, width: int, height: int) -> float | None:
    """Focal length in pixels from EXIF: the 35 mm equivalent (diagonal field of view), else the
    focal length in mm with the focal-plane resolution. None when neither is there."""
    ifd = exif.get_ifd(0x8769) if exif else {}
    f35 = ifd.get(0xA405)
    if f35:
        return float(f35) / FULL_FRAME_DIAGONAL_MM * float(np.hypot(width, height))
    f_mm, xres, unit = ifd.get(0x920A), ifd.get(0xA20E), ifd.get(0xA210, 2)
    if f_mm and xres:
        per_mm = {2: 1 / 25.4, 3: 0.1, 4: 1.0}.get(int(unit))
        if per_mm:
            return float(f_mm) * float(xres) * per_mm
    return None


def _read_photo(state: str, path: Path) -> Photo:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im.load()  # decode fully: a truncated JPEG fails here, not later in the mapper
            exif = im.getexif()
            w, h = im.size
    except Image.DecompressionBombError as e:  # over twice PIL's pixel limit (~179 MP)
        raise CaptureError(
            f"photo {path} is too large to decode safely ({e}); downscale it (e.g. to 24 MP)"
        ) from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as e:
        raise CaptureError(
            f"photo {path} cannot be read ({e}); remove it or export it again as JPEG/PNG"
        ) from e
    if exif.get(0x0112, 1) in (5, 6, 7, 8):  # rotated by 90 degrees
        w, h = h, w
    make, model = str(exif.get(0x010F, "")).strip(), str(exif.get(0x0110, "")).strip()
    return Photo(
        state, path, w, h, " ".join(x for x in (make, model) if x), _exif_focal_px(exif, w, h)
    )


def scan_photos(photos: Path | str) -> dict[str, list[Photo]]:
    """Validate a photo folder -> {state: photos in name order}.

    Errors name the folder or file and say what to do: a missing or empty state folder, fewer
    than MIN_PHOTOS photos, a file that does not decode, photos of different cameras or sizes.
    """
    root = Path(photos)
    if not root.is_dir():
        raise CaptureError(f"photo folder {root} not found")
    out: dict[str, list[Photo]] = {}
    for state in STATE_NAMES:
        sdir = root / state
        if not sdir.is_dir():
            raise CaptureError(
                f"{root} has no '{state}/' folder: put the photos of the closed "
                f"state in {root / 'start'} and of the open state in {root / 'end'}"
            )
        files = sorted(p for p in sdir.iterdir() if p.is_file() and not p.name.startswith("."))
        photos_ = [p for p in files if p.suffix.lower() in PHOTO_SUFFIXES]
        skipped = [p.name for p in files if p.suffix.lower() not in PHOTO_SUFFIXES]
        if skipped:
            log.warning(
                "%s: skipping %d file(s) that are not JPEG/PNG photos: %s",
                sdir,
                len(skipped),
                ", ".join(skipped[:5]),
            )
        if not photos_:
            raise CaptureError(
                f"{sdir} holds no JPEG/PNG photos; take {ADVISED_PHOTOS[0]}-"
                f"{ADVISED_PHOTOS[1]} photos of the object in this state"
            )
        if len(photos_) < MIN_PHOTOS:
            raise CaptureError(
                f"{sdir} holds {len(photos_)} photo(s); at least {MIN_PHOTOS} are "
                f"needed ({ADVISED_PHOTOS[0]}-{ADVISED_PHOTOS[1]} advised)"
            )
        if len(photos_) < ADVISED_PHOTOS[0]:
            log.warning(
                "%s: only %d photos; %d or more give reliable poses",
                sdir,
                len(photos_),
                ADVISED_PHOTOS[0],
            )
        out[state] = [_read_photo(state, p) for p in photos_]
    every = out[STATE_NAMES[0]] + out[STATE_NAMES[1]]
    first = every[0]
    for p in every[1:]:
        if p.camera != first.camera or (p.width, p.height) != (first.width, first.height):
            raise CaptureError(
                f"photos of different cameras are mixed: {first.path} ({first.width}x"
                f"{first.height}, {first.camera or 'no EXIF camera'}) and {p.path} ({p.width}x"
                f"{p.height}, {p.camera or 'no EXIF camera'}); take every photo with one camera, "
                "the same zoom and the same orientation"
            )
    return out


def prepare_images(photos: dict[str, list[Photo]], out_dir: Path, max_size: int) -> float:
    """Write upright RGB copies (long side at most ``max_size``) as ``out_dir/<state>/<name>``,
    JPEGs as JPEG (quality 95), PNGs as PNG. Returns the scale applied (<= 1)."""
    from PIL import Image, ImageOps

    from structuregs.capture.photo_checks import to_rgb8

    first = next(iter(photos.values()))[0]
    scale = min(1.0, float(max_size) / max(first.width, first.height))
    size = (max(1, round(first.width * scale)), max(1, round(first.height * scale)))
    for state, items in photos.items():
        (out_dir / state).mkdir(parents=True, exist_ok=True)
        for p in items:
            with Image.open(p.path) as src:
                im = to_rgb8(ImageOps.exif_transpose(src))  # 16-bit grey scaled, not clipped
                if im.size != size:
                    im = im.resize(size, Image.Resampling.LANCZOS)
                dst = out_dir / p.name
                if dst.suffix.lower() == ".png":
                    im.save(dst)
                else:
                    im.save(dst, quality=95)
    return scale
