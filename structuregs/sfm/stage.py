"""``structuregs sfm PHOTOS --out CAPTURE``: phone photos of two states -> a capture.

PHOTOS holds ``start/`` and ``end/`` with JPEG/PNG photos (and optionally ``masks/start/NAME.png``
and ``masks/end/NAME.png``, which win over the automatic masks). The stage:

1. checks the photos (``structuregs.sfm.photos``) and writes upright working copies;
2. poses both states in one pycolmap reconstruction, drops tracks that mix the states
   (``structuregs.sfm.reconstruct``);
3. fixes metric scale and a z-up world frame from a marker, or the support plane and the
   object's height (``structuregs.sfm.frame``);
4. undistorts the photos, segments the object in every one (``structuregs.sfm.masks``);
5. writes the capture in our format (RGBA photos, alpha = mask; cameras; per-state SfM points
   inside the object's region), ``sfm.json`` (what was registered, errors, frame, masks,
   timings), ``sfm/masks.jpg`` (a contact sheet) and ``sfm/sparse`` (the COLMAP model).

Steps 2 (after the reconstruction) to 5 are ``structuregs.sfm.capture_build``; this module
checks the options, runs them in a scratch folder and writes CAPTURE. Nothing is written to
CAPTURE unless every step succeeds.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from structuregs.capture.types import STATE_NAMES
from structuregs.errors import CaptureError
from structuregs.io_utils import atomic_output_dir, check_replaceable, check_separate, write_json
from structuregs.run_layout import CAPTURE_DIR, SFM_REPORT_FILE
from structuregs.safety import locks_output
from structuregs.sfm.config import SfmConfig
from structuregs.sfm.reconstruct import ADVICE

__all__ = [
    "REPORT_FILE",
    "SfmConfig",
    "SfmResult",
    "check_registered",
    "input_fingerprint",
    "is_photo_folder",
    "run_sfm",
]

REPORT_FILE = SFM_REPORT_FILE


@dataclass
class SfmResult:
    capture_dir: Path
    report: dict


def _say(msg: str) -> None:
    print(f"[structuregs] sfm: {msg}", flush=True)


def input_fingerprint(photos: dict, cfg: SfmConfig, masks_dir: Path) -> str:
    """Hash of the photo files (names, sizes, modification times), the user masks and the
    options: ``run`` reuses a capture whose fingerprint matches."""
    h = hashlib.sha256()
    files = [p.path for items in photos.values() for p in items]
    if masks_dir.is_dir():
        files += sorted(q for q in masks_dir.rglob("*") if q.is_file())
    for f in files:
        st = f.stat()
        h.update(f"{f.name}:{st.st_size}:{st.st_mtime_ns};".encode())
    opts = {k: v for k, v in asdict(cfg).items() if k not in ("progress", "num_threads")}
    h.update(json.dumps(opts, sort_keys=True).encode())
    return h.hexdigest()[:16]


MIN_REGISTERED_FRACTION = 0.5
"""Share of each state's photos that structure-from-motion must pose. Below it the model holds
a fragment of the walk (ten photos around a room-scene object, 36 deg apart: 3 of 10 posed per
state): the marker, the masks' hull and the stereo would each fail on it for a reason that
hides the real one."""


def check_registered(registered: dict[str, list[str]], photos: dict[str, list[str]]) -> None:
    """Refuse a model that posed fewer than ``MIN_REGISTERED_FRACTION`` of a state's photos.
    registered / photos: per state, the names posed / given ("start/0001.jpg")."""
    short = [
        s
        for s in STATE_NAMES
        if photos[s] and len(registered[s]) < MIN_REGISTERED_FRACTION * len(photos[s])
    ]
    if not short:
        return
    counts = ", ".join(f"{len(registered[s])} of {len(photos[s])} '{s}' photos" for s in short)
    given = {n for s in short for n in photos[s]}
    missed = sorted(given - {n for s in short for n in registered[s]})
    shown = ", ".join(missed[:4]) + (f" and {len(missed) - 4} more" if len(missed) > 4 else "")
    raise CaptureError(
        f"structure-from-motion posed only {counts} (at least "
        f"{MIN_REGISTERED_FRACTION:.0%} of each state needed; not posed: {shown}): the photos "
        f"overlap too little; {ADVICE}"
    )


# one writer at a time, from the start: a second command into the folder stops before any work
@locks_output("out")
def run_sfm(
    photos_dir: Path | str,
    out: Path | str,
    cfg: SfmConfig | None = None,
    overwrite: bool = False,
    photos: dict | None = None,
) -> SfmResult:
    """Photos of two states -> a capture folder in our format (see the module docstring).

    photos: the folder's ``scan_photos`` result when the caller has it already (each photo is
    decoded once to check it)."""
    from structuregs.capture.io import write_capture
    from structuregs.capture.photo_checks import check_photos
    from structuregs.sfm.capture_build import build_capture
    from structuregs.sfm.masks import SHEET_FILE, contact_sheet
    from structuregs.sfm.photos import prepare_images, scan_photos
    from structuregs.sfm.reconstruct import run_colmap

    photos_dir, out = Path(photos_dir), Path(out)
    cfg = cfg if cfg is not None else SfmConfig()
    marker = None
    if cfg.marker:
        from structuregs.capture.markers import MarkerSpec

        marker = MarkerSpec.parse(cfg.marker)
    if cfg.object_height is not None and not (
        np.isfinite(cfg.object_height) and cfg.object_height > 0
    ):
        raise CaptureError(
            f"--object-height must be a positive length in meters, got {cfg.object_height}"
        )
    check_separate(out, [photos_dir], what="capture folder", error=CaptureError)
    check_replaceable(out, overwrite, error=CaptureError, kind="capture")  # before SfM
    t_all = time.perf_counter()
    timings: dict[str, float] = {}
    photos = photos if photos is not None else scan_photos(photos_dir)
    masks_dir = photos_dir / "masks"
    check_photos(photos, masks_dir)  # names, masks of no photo or of another shape
    fingerprint = input_fingerprint(photos, cfg, masks_dir)
    _say(f"{len(photos['start'])} + {len(photos['end'])} photos in {photos_dir}")
    work = Path(tempfile.mkdtemp(prefix="structuregs-sfm-"))
    try:
        t = time.perf_counter()
        img_dir = work / "images"
        scale_px = prepare_images(photos, img_dir, cfg.max_image_size)
        timings["prepare"] = time.perf_counter() - t
        first = photos["start"][0]
        focal = first.focal_px * scale_px if first.focal_px else None
        names = [p.name for s in STATE_NAMES for p in photos[s]]
        rec = run_colmap(img_dir, names, work, cfg, focal, timings, progress=_say)
        registered = {s: sorted(n for n in rec.cams if n.startswith(s + "/")) for s in STATE_NAMES}
        for s in STATE_NAMES:
            if not registered[s]:
                raise CaptureError(
                    f"no photo of '{s}' ({photos_dir / s}) could be posed together with the other "
                    f"state's photos: photograph both states from the same places, keep the "
                    f"static parts and a textured background in view"
                )
        check_registered(registered, {s: [p.name for p in photos[s]] for s in STATE_NAMES})
        capture, report, images, masks, unreliable = build_capture(
            rec, img_dir, photos_dir, photos, cfg, marker, focal, fingerprint, timings, first, _say
        )
        t = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="structuregs-sfm-cap-") as tmpcap:
            cap_dir = write_capture(capture, Path(tmpcap) / CAPTURE_DIR)
            with atomic_output_dir(
                out, overwrite=overwrite, kind="capture", inputs=[photos_dir]
            ) as tmp:
                for item in cap_dir.iterdir():
                    shutil.move(str(item), tmp / item.name)
                meta_path = tmp / "capture.json"
                meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
                meta.update(
                    source="photos",
                    sfm=REPORT_FILE,
                    frame=report["frame"]["source"],
                    metric=report["frame"]["metric"],
                    floor_z=0.0,
                )
                write_json(meta_path, meta)
                (tmp / "sfm").mkdir()
                shutil.copytree(work / "sparse", tmp / "sfm" / "sparse")
                contact_sheet(
                    images,
                    masks,
                    report["masks"].get("iou_with_hull", {}),
                    unreliable,
                    tmp / SHEET_FILE,
                )
                timings["write"] = time.perf_counter() - t
                timings["total"] = time.perf_counter() - t_all
                report["timings"] = timings
                write_json(tmp / REPORT_FILE, report)
        _say(f"wrote {out} in {timings['total']:.0f} s")
        return SfmResult(out, report)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def is_photo_folder(path: Path | str) -> bool:
    """A folder with start/ and end/ holding photos and no capture files (cameras.json, a
    COLMAP model, transforms): what ``structuregs run`` sends through ``sfm`` first."""
    from structuregs.sfm.photos import PHOTO_SUFFIXES

    p = Path(path)
    if not p.is_dir() or (p / "capture.json").exists() or (p / "sparse").exists():
        return False
    for s in STATE_NAMES:
        d = p / s
        if not d.is_dir() or (d / "cameras.json").exists() or (d / "images").is_dir():
            return False
        if not any(q.suffix.lower() in PHOTO_SUFFIXES for q in d.iterdir() if q.is_file()):
            return False
    return True
