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

Nothing is written to CAPTURE unless every step succeeds.
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from structuregs.capture.types import STATE_NAMES, Camera, Capture, StateCapture, View
from structuregs.errors import CaptureError
from structuregs.io_utils import atomic_output_dir, write_json
from structuregs.run_layout import CAPTURE_DIR, SFM_REPORT_FILE

log = logging.getLogger(__name__)

REPORT_FILE = SFM_REPORT_FILE
MIN_DEPTH_COVERAGE = 0.02
"""Depth maps are kept only if every state's cover at least this share of its mask pixels."""
SHEET_FILE = "sfm/masks.jpg"


@dataclass(frozen=True)
class SfmConfig:
    """Options of ``structuregs sfm`` (each is a CLI option)."""

    marker: str | None = None
    """ArUco marker DICT:ID:SIZE_M seen in the photos: scale and world frame from it"""
    object_height: float | None = None
    """without a marker: the object's height in meters (its top above the floor) sets the scale"""
    max_image_size: int = 1600
    """long side of the working photos (pixels); larger photos are downscaled"""
    max_features: int = 4096
    """SIFT features per photo"""
    exhaustive_max_images: int = 80
    """exhaustive matching up to this many photos in all; beyond, sequential + cross-state"""
    sequential_overlap: int = 8
    """beyond exhaustive: neighbours matched in shooting order within a state"""
    cross_stride: int = 3
    """beyond exhaustive: every n-th photo of a state is matched to all photos of the other"""
    camera_model: str = "SIMPLE_RADIAL"
    """COLMAP camera model shared by all photos (distortion is removed before the fit)"""
    auto_masks: bool = True
    """segment the object automatically where no mask is given (else every photo needs one)"""
    depth: bool = True
    """depth maps of the object by plane-sweep stereo (the initialization's surface points)"""
    num_threads: int = 2
    seed: int = 0
    progress: bool = True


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


def _user_mask(
    masks_dir: Path, state: str, photo_name: str, size: tuple[int, int]
) -> np.ndarray | None:
    from PIL import Image

    stem = Path(photo_name).stem
    for cand in (masks_dir / state / f"{stem}.png", masks_dir / state / f"{photo_name}.png"):
        if cand.is_file():
            try:
                with Image.open(cand) as im:
                    m = im.convert("L").resize(size, Image.Resampling.NEAREST)
            except OSError as e:
                raise CaptureError(f"mask {cand} cannot be read ({e})") from e
            arr = np.asarray(m) > 127
            if not arr.any():
                raise CaptureError(
                    f"mask {cand} is empty: every photo needs the object marked "
                    "white (> 127); remove the file to segment it automatically"
                )
            return arr
    return None


def _load(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def contact_sheet(
    images: dict[str, np.ndarray],
    masks: dict[str, np.ndarray],
    scores: dict[str, float],
    unreliable: set[str],
    path: Path,
    thumb: int = 160,
    cols: int = 8,
) -> None:
    """Thumbnails with the background darkened and tinted blue; unreliable masks framed red."""
    import cv2
    from PIL import Image, ImageDraw

    names = sorted(images)
    H, W = next(iter(images.values())).shape[:2]
    tw, th = thumb, max(1, round(thumb * H / W))
    rows = (len(names) + cols - 1) // cols
    sheet = Image.new("RGB", (cols * tw, rows * (th + 14)), (30, 30, 30))
    draw = ImageDraw.Draw(sheet)
    for k, n in enumerate(names):
        img = cv2.resize(images[n], (tw, th), interpolation=cv2.INTER_AREA).astype(np.float32)
        m = cv2.resize(masks[n].astype(np.uint8), (tw, th), interpolation=cv2.INTER_NEAREST) > 0
        img[~m] = img[~m] * 0.3 + np.array([20, 40, 120]) * 0.7
        x, y = (k % cols) * tw, (k // cols) * (th + 14)
        sheet.paste(Image.fromarray(img.clip(0, 255).astype(np.uint8)), (x, y))
        col = (255, 80, 80) if n in unreliable else (200, 200, 200)
        if n in unreliable:
            draw.rectangle([x, y, x + tw - 1, y + th - 1], outline=col, width=3)
        label = n if n not in scores else f"{n} {scores[n]:.2f}"
        draw.text((x + 2, y + th + 1), label[-26:], fill=col)
    path.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(path, quality=88)


def run_sfm(
    photos_dir: Path | str,
    out: Path | str,
    cfg: SfmConfig = SfmConfig(),
    overwrite: bool = False,
    photos: dict | None = None,
) -> SfmResult:
    """Photos of two states -> a capture folder in our format (see the module docstring).

    photos: the folder's ``scan_photos`` result when the caller has it already (each photo is
    decoded once to check it)."""
    from structuregs.capture.io import write_capture
    from structuregs.sfm.photos import prepare_images, scan_photos
    from structuregs.sfm.reconstruct import run_colmap

    photos_dir, out = Path(photos_dir), Path(out)
    marker = None
    if cfg.marker:
        from structuregs.capture.room import MarkerSpec

        marker = MarkerSpec.parse(cfg.marker)
    if cfg.object_height is not None and not (
        np.isfinite(cfg.object_height) and cfg.object_height > 0
    ):
        raise CaptureError(
            f"--object-height must be a positive length in meters, got {cfg.object_height}"
        )
    if out.exists() and not overwrite:
        raise CaptureError(f"output folder {out} exists; pass --overwrite or choose another")
    t_all = time.perf_counter()
    timings: dict[str, float] = {}
    photos = photos if photos is not None else scan_photos(photos_dir)
    masks_dir = photos_dir / "masks"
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
        capture, report, images, masks, unreliable = build_capture(
            rec, img_dir, photos_dir, photos, cfg, marker, focal, fingerprint, timings, first
        )
        t = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="structuregs-sfm-cap-") as tmpcap:
            cap_dir = write_capture(capture, Path(tmpcap) / CAPTURE_DIR)
            with atomic_output_dir(out, overwrite=overwrite) as tmp:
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


def _add_depth(
    states: list[StateCapture], regions: dict, points: np.ndarray, cfg: SfmConfig
) -> dict:
    """Plane-sweep depth maps (``structuregs.sfm.mvs``) into every view, in place -> a summary."""
    from structuregs.sfm.mvs import depth_maps

    bar = None
    total = sum(len(st.views) for st in states)
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="depth", unit="photo")
    cover = {}
    for st in states:
        # the object's own SfM points set each photo's depth range
        D = depth_maps(
            st.views,
            points[regions[st.name].point_index],
            tick=(lambda k, n: bar.update(1)) if bar else None,
        )
        for v, d in zip(st.views, D):
            v.depth = d
        cover[st.name] = float(
            np.mean([(d > 0).sum() / max(int(v.mask.sum()), 1) for v, d in zip(st.views, D)])
        )
    if bar is not None:
        bar.close()
    _say(
        "depth maps: "
        + ", ".join(f"{100 * c:.0f}% of the object's pixels in {s}" for s, c in cover.items())
    )
    used = min(cover.values()) >= MIN_DEPTH_COVERAGE
    if not used:
        # too little texture for stereo: the initialization falls back to the visual hull
        for st in states:
            for v in st.views:
                v.depth = None
        log.warning(
            "depth maps cover under %.0f%% of the object in a state (%s): not written; the "
            "initialization uses the visual hull alone (a textured object or background helps)",
            100 * MIN_DEPTH_COVERAGE,
            ", ".join(f"{s} {100 * c:.1f}%" for s, c in cover.items()),
        )
        _say("depth maps too sparse: not used (the visual hull alone starts the fit)")
    return {"method": "plane-sweep NCC", "mask_coverage": cover, "used": used}


def build_capture(
    rec,
    img_dir: Path,
    photos_dir: Path,
    photos: dict,
    cfg: SfmConfig,
    marker,
    focal: float | None,
    fingerprint: str,
    timings: dict,
    first,
) -> tuple[Capture, dict, dict, dict, set]:
    """A reconstruction -> (capture, report, images, masks, unreliable photo names): mixed
    tracks dropped, photos undistorted, world frame fixed, masks made."""
    from structuregs.capture.colmap import look_at_point
    from structuregs.sfm import frame as fr
    from structuregs.sfm.masks import (
        RELIABLE_IOU,
        UNRELIABLE_SHARE,
        MaskReport,
        auto_masks,
        object_region,
    )
    from structuregs.sfm.reconstruct import filter_mixed_tracks

    masks_dir = photos_dir / "masks"
    registered = {s: sorted(n for n in rec.cams if n.startswith(s + "/")) for s in STATE_NAMES}
    dropped = filter_mixed_tracks(rec)
    errs = rec.errors
    _say(
        f"registered start {len(registered['start'])}/{len(photos['start'])}, end "
        f"{len(registered['end'])}/{len(photos['end'])}; {len(rec.points)} points, mean "
        f"reprojection error {float(np.mean(errs)) if len(errs) else float('nan'):.2f} px; "
        f"{dropped} mixed-state tracks dropped"
    )

    # undistort the working photos and keypoints (pinhole cameras from here on)
    import cv2

    t = time.perf_counter()
    images: dict[str, np.ndarray] = {}
    keypoints: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    pinhole: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for n, (K, dist, V) in rec.cams.items():
        img = _load(img_dir / n)
        xy, idx = rec.keypoints[n]
        if np.abs(dist).max() > 1e-6:
            img = cv2.undistort(img, K, dist, None, K)
            if len(xy):
                xy = cv2.undistortPoints(xy.reshape(-1, 1, 2), K, dist, P=K).reshape(-1, 2)
        images[n], keypoints[n], pinhole[n] = img, (xy, idx), (K, V)
    timings["undistort"] = time.perf_counter() - t

    # world frame
    t = time.perf_counter()
    Vs = [V for _, V in pinhole.values()]
    centers = np.array([-V[:3, :3].T @ V[:3, 3] for V in Vs])
    look = look_at_point(Vs)
    if look is None:
        look = np.median(rec.points, axis=0)
    scene_scale = float(np.median(np.linalg.norm(centers - look, axis=1)))
    up = fr.camera_up(Vs)
    n_plane, d_plane, on_plane = fr.support_plane(
        rec.points, up, centers, 0.01 * scene_scale, cfg.seed
    )
    plane_details = {
        "plane_inliers": int(on_plane.sum()),
        "plane_angle_to_camera_up_deg": float(np.degrees(np.arccos(np.clip(n_plane @ up, -1, 1)))),
    }
    if marker is not None:
        det = fr.detect_marker(images, marker)
        world = fr.marker_frame(det, pinhole, marker, len(pinhole), plane=(n_plane, d_plane))
        world.details.update(plane_details)
    else:
        # a first, plane-based frame (SfM units) to find the object's points
        pre = fr.plane_frame(
            n_plane, d_plane, rec.points[~on_plane] if (~on_plane).any() else rec.points, None, {}
        )
        pre_look = pre.apply(look[None])[0]
        pre_region = object_region(pre.apply(rec.points), pre_look, scene_scale, cfg.seed)
        world = fr.plane_frame(
            n_plane, d_plane, rec.points[pre_region.point_index], cfg.object_height, plane_details
        )
        if not world.metric:
            log.warning(
                "no --marker and no --object-height: the asset is in SfM units, not "
                "meters (masses and joint travels are off by an unknown factor)"
            )
            _say("WARNING: no marker and no --object-height: the asset is NOT in meters")
    pts_w = world.apply(rec.points)
    cams_w = {n: (K, world.camera(V)) for n, (K, V) in pinhole.items()}
    look_w = world.apply(look[None])[0]
    # the object per state: its shape changes between them (an open drawer sticks out)
    seen_in = {
        s: np.array([any(o.startswith(s + "/") for o in ob) for ob in rec.observers], bool)
        for s in STATE_NAMES
    }
    regions = {}
    for s in STATE_NAMES:
        sub = np.flatnonzero(seen_in[s])
        r = object_region(pts_w[sub], look_w, world.scale * scene_scale, cfg.seed)
        r.point_index = sub[r.point_index]
        regions[s] = r
    timings["frame"] = time.perf_counter() - t
    _say(
        f"world frame from the {world.source}"
        + (f" (scale {world.scale:.4g} m per SfM unit)" if world.metric else " (SfM units)")
        + "; object: "
        + ", ".join(f"{len(regions[s].point_index)} points in {s}" for s in STATE_NAMES)
    )

    # masks
    t = time.perf_counter()
    masks: dict[str, np.ndarray] = {}
    user = 0
    for n in images:
        st, fname = n.split("/", 1)
        m = _user_mask(masks_dir, st, fname, images[n].shape[1::-1])
        if m is not None:
            masks[n] = m
            user += 1
    report_masks = MaskReport("user" if user == len(images) else "grabcut+hull", user_masks=user)
    missing = [n for n in images if n not in masks]
    if missing and not cfg.auto_masks:
        raise CaptureError(
            f"{len(missing)} photos have no mask in {masks_dir} (e.g. "
            f"{missing[0]}) and automatic masks are off"
        )
    if missing:
        bar = None
        if cfg.progress:
            from tqdm import tqdm

            bar = tqdm(total=2 * len(missing), desc="masks", unit="step")  # two GrabCut passes
        for s in STATE_NAMES:
            todo = [n for n in missing if n.startswith(s + "/")]
            if not todo:
                continue
            done = [0]

            def tick(k: int, total: int, done=done) -> None:
                if bar is not None:
                    bar.update(k - done[0])
                done[0] = k

            got, scores = auto_masks(
                {n: images[n] for n in todo},
                cams_w,
                regions[s],
                pts_w,
                keypoints,
                cfg.seed,
                progress=tick,
            )
            for n in todo:
                masks[n] = got[n]
            report_masks.iou_with_hull.update(scores)
        if bar is not None:
            bar.close()
        low = sorted(n for n, v in report_masks.iou_with_hull.items() if v < RELIABLE_IOU)
        report_masks.unreliable = low
        report_masks.reliable = len(low) <= UNRELIABLE_SHARE * max(1, len(missing))
        if not report_masks.reliable:
            log.warning(
                "%d of %d automatic masks disagree with the other photos (IoU with the "
                "visual hull < %.2f): check %s, or give masks for those photos",
                len(low),
                len(missing),
                RELIABLE_IOU,
                SHEET_FILE,
            )
    empty = [n for n, m in masks.items() if not m.any()]
    if empty:
        raise CaptureError(
            f"the object could not be segmented in {len(empty)} photos (e.g. "
            f"{photos_dir / empty[0]}); give masks in {masks_dir}/<state>/NAME.png"
        )
    timings["masks"] = time.perf_counter() - t

    # the capture
    t = time.perf_counter()
    states: list[StateCapture] = []
    for s in STATE_NAMES:
        views = []
        seen_stems = set()
        for n in registered[s]:
            K, V = cams_w[n]
            stem = Path(n).stem
            if stem in seen_stems:
                raise CaptureError(
                    f"two photos of '{s}' share the name {stem!r} ({photos_dir / s}); rename one"
                )
            seen_stems.add(stem)
            H, W = images[n].shape[:2]
            views.append(View(stem, images[n], masks[n], Camera(K=K, viewmat=V, width=W, height=H)))
        top = 2 * regions[s].center[2]
        # the object's points only: inside its box, and not the floor around its foot
        sel = seen_in[s] & regions[s].contains(pts_w, pad=0.1) & (pts_w[:, 2] > 0.01 * top)
        states.append(StateCapture(s, views, points=pts_w[sel], point_colors=rec.colors[sel]))
    timings["capture"] = time.perf_counter() - t

    # depth maps of the object's surfaces (plane-sweep stereo): the initialization's points
    depth_report = None
    if cfg.depth:
        t = time.perf_counter()
        depth_report = _add_depth(states, regions, pts_w, cfg)
        timings["depth"] = time.perf_counter() - t
    n_reg = {s: len(registered[s]) for s in STATE_NAMES}
    report = {
        "photos": str(photos_dir.resolve()),
        "fingerprint": fingerprint,
        "registered": {s: [n_reg[s], len(photos[s])] for s in STATE_NAMES},
        "unregistered": sorted(
            p.name for s in STATE_NAMES for p in photos[s] if p.name not in rec.cams
        ),
        "points": len(rec.points),
        "object_points": {s: len(regions[s].point_index) for s in STATE_NAMES},
        "reprojection_error_px": {
            "mean": float(np.mean(errs)) if len(errs) else None,
            "median": float(np.median(errs)) if len(errs) else None,
        },
        "matching": rec.stats.get("matching"),
        "pairs": rec.stats.get("pairs"),
        "models": rec.stats.get("models"),
        "mixed_tracks": {
            "dropped": rec.stats.get("mixed_tracks_dropped", 0),
            "seen_in_both_states": rec.stats.get("mixed_tracks_total", 0),
        },
        "camera": {
            "model": cfg.camera_model,
            "exif_focal_px": focal,
            "focal_px": float(next(iter(rec.cams.values()))[0][0, 0]),
            "size": list(rec.size),
            "exif_camera": first.camera,
        },
        "frame": {
            "source": world.source,
            "metric": world.metric,
            "scale": world.scale,
            "sfm_to_world": world.matrix(),
            **world.details,
        },
        "object_box": {
            s: {"center": regions[s].center, "half_extents": regions[s].half, "axes": regions[s].R}
            for s in STATE_NAMES
        },
        "masks": report_masks.to_dict(),
        "depth": depth_report,
        "config": asdict(cfg),
    }
    capture = Capture(states=(states[0], states[1]), meta={"source": "photos"})
    return capture, report, images, masks, set(report_masks.unreliable)
