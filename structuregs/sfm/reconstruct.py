"""Structure-from-motion with pycolmap: both states' photos in one reconstruction.

One model for both states is what ties them into one world frame: the static base and the room
are matched across the two photo sessions. Matching is exhaustive up to
``SfmConfig.exhaustive_max_images`` photos; beyond, each photo is matched to its
``sequential_overlap`` neighbours in shooting (name) order within its state, plus every
``cross_stride``-th photo of one state to every photo of the other (the cross-state pairs that
tie the sessions), which grows linearly instead of quadratically.

Tracks that mix the two states on the moving part are removed after mapping: a point of a
closed door can collect observations from the open-door photos, where the door is elsewhere,
and such a point reprojects several times worse in one state than in the other.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from structuregs.capture.types import STATE_NAMES
from structuregs.errors import CaptureError

log = logging.getLogger(__name__)

ADVICE = (
    "take more photos with more overlap (a step of 10-20 degrees between photos), keep a "
    "textured background (a patterned floor, a rug, newspapers) in view, and photograph "
    "both states from the same places"
)


@dataclass
class Reconstruction:
    """The mapper's result, reduced to what the capture needs (COLMAP's frame and units).

    cams: image name -> (K [3, 3], dist (k1, k2, p1, p2), world-to-camera [4, 4]);
    points: [P, 3]; colors: [P, 3] uint8; errors: [P] mean reprojection error (px);
    observers: per point, the image names that see it; keypoints: image name ->
    (pixel coords [M, 2], point index [M]) of the observations.
    """

    cams: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]
    size: tuple[int, int]
    points: np.ndarray
    colors: np.ndarray
    errors: np.ndarray
    observers: list[list[str]]
    keypoints: dict[str, tuple[np.ndarray, np.ndarray]]
    stats: dict = field(default_factory=dict)


def _colmap_names(names: list[str]) -> dict[str, str] | None:
    """{photo name: a name without white space} when some name holds white space, else None.
    The new names keep the state folder and the photos' order by name (which the photo ids
    follow), so COLMAP sees the same sequence of photos under either name."""
    if not any(any(c.isspace() for c in n) for n in names):
        return None
    out = {}
    for i, name in enumerate(sorted(names)):
        folder, _, base = name.rpartition("/")
        link = f"{i:05d}{Path(base).suffix.lower()}"
        out[name] = f"{folder}/{link}" if folder else link
    return out


def _renamed(rec: Reconstruction, names: dict[str, str]) -> Reconstruction:
    """``rec`` with its image names replaced through ``names`` (COLMAP's name -> the photo's)."""
    return replace(
        rec,
        cams={names[n]: v for n, v in rec.cams.items()},
        keypoints={names[n]: v for n, v in rec.keypoints.items()},
        observers=[sorted(names[n] for n in obs) for obs in rec.observers],
    )


def _pairs(names: list[str], overlap: int, cross_stride: int) -> list[tuple[str, str]]:
    by_state = {s: [n for n in names if n.startswith(s + "/")] for s in STATE_NAMES}
    pairs: set[tuple[str, str]] = set()
    for items in by_state.values():
        for i, a in enumerate(items):
            for b in items[i + 1 : i + 1 + overlap]:
                pairs.add((a, b))
            # a walk that closes its loop: the last photos meet the first ones
            for b in items[max(i + 1, len(items) - overlap // 2) :]:
                if i < overlap // 2:
                    pairs.add((a, b))
    s0, s1 = by_state[STATE_NAMES[0]], by_state[STATE_NAMES[1]]
    for a in s0[::cross_stride]:
        pairs.update((a, b) for b in s1)
    for b in s1[::cross_stride]:
        pairs.update((a, b) for a in s0)
    return sorted(pairs)


MATCH_CHUNK = 150  # pairs per pycolmap matching call
CAMERA_MODELS = ("SIMPLE_RADIAL", "RADIAL", "OPENCV", "PINHOLE", "SIMPLE_PINHOLE")
"""COLMAP camera models whose distortion the capture removes (OpenCV's k1, k2, p1, p2)"""


def progress_bar(total: int, desc: str, unit: str, show: bool):
    if not show:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit)


def load_pycolmap() -> None:
    """Import pycolmap with its OpenMP pool at one thread (callers then import it as usual).

    The matcher's nearest-neighbour search runs on that pool, inside each of the matching
    threads; with more than one OpenMP thread the matches of a few pairs changed from run to
    run (and with them the model). The pool size is read once, when the library loads, so the
    variable is set for the import alone and put back after it.
    """
    if "pycolmap" not in sys.modules:
        before = os.environ.get("OMP_NUM_THREADS")
        os.environ["OMP_NUM_THREADS"] = "1"
        try:
            import pycolmap  # noqa: F401
        finally:
            if before is None:
                del os.environ["OMP_NUM_THREADS"]
            else:
                os.environ["OMP_NUM_THREADS"] = before


def run_colmap(
    image_dir: Path,
    names: list[str],
    work: Path,
    cfg,
    focal_px: float | None,
    timings: dict,
    progress: Callable[[str], None] = print,
) -> Reconstruction:
    """Features, matches and incremental mapping of ``names`` (relative to ``image_dir``).

    Names with white space (which COLMAP's pairs list cannot hold) are given to COLMAP as
    numbered links in ``work`` and mapped back in the result."""
    links = _colmap_names(names)
    if links is not None:
        link_dir = work / "photo_links"
        for name, link in links.items():
            (link_dir / link).parent.mkdir(parents=True, exist_ok=True)
            (link_dir / link).symlink_to((Path(image_dir) / name).resolve())
        linked = run_colmap(
            link_dir, [links[n] for n in names], work, cfg, focal_px, timings, progress
        )
        return _renamed(linked, {link: name for name, link in links.items()})
    load_pycolmap()
    import pycolmap

    if not getattr(cfg, "verbose", False):  # COLMAP's own log: warnings and errors only
        pycolmap.logging.minloglevel = 1

    db = work / "database.db"
    n = len(names)
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = cfg.camera_model
    from PIL import Image

    with Image.open(image_dir / names[0]) as im:
        W, H = im.size
    if cfg.camera_model not in CAMERA_MODELS:
        raise CaptureError(
            f"sfm.camera_model {cfg.camera_model!r} is not supported; choose one of "
            f"{', '.join(CAMERA_MODELS)}"
        )
    if focal_px is not None:  # the EXIF prior, as COLMAP's own reader would take it
        extra = {
            "SIMPLE_RADIAL": [0.0],
            "RADIAL": [0.0, 0.0],
            "SIMPLE_PINHOLE": [],
            "PINHOLE": None,
            "OPENCV": None,
        }[cfg.camera_model]
        if extra is None:
            params = [focal_px, focal_px, W / 2, H / 2] + (
                [0.0] * 4 if cfg.camera_model == "OPENCV" else []
            )
        else:
            params = [focal_px, W / 2, H / 2] + extra
        reader.camera_params = ",".join(f"{v:.6f}" for v in params)
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.sift.max_num_features = int(cfg.max_features)
    extraction.num_threads = int(cfg.num_threads)
    extraction.use_gpu = False
    t = time.perf_counter()
    progress(f"features: {n} photos (SIFT, up to {cfg.max_features} per photo)")
    pycolmap.extract_features(
        db,
        image_dir,
        image_names=names,
        camera_mode=pycolmap.CameraMode.SINGLE,
        reader_options=reader,
        extraction_options=extraction,
        device=pycolmap.Device.cpu,
    )
    _number_by_name(db)
    timings["features"] = time.perf_counter() - t

    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = int(cfg.num_threads)
    matching.use_gpu = False
    # the two-view RANSAC draws from its own seeded generator per pair, so the verified
    # matches do not depend on which thread took which pair
    verification = pycolmap.TwoViewGeometryOptions()
    verification.ransac.random_seed = int(cfg.seed)
    t = time.perf_counter()
    if n <= cfg.exhaustive_max_images:
        scheme = "exhaustive"
        pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]
    else:
        pairs = _pairs(names, cfg.sequential_overlap, cfg.cross_stride)
        scheme = (
            f"sequential (overlap {cfg.sequential_overlap}) + cross-state (every "
            f"{cfg.cross_stride}th photo)"
        )
    progress(f"matching: {scheme}, {len(pairs)} pairs")
    # in chunks, so that the progress bar shows a rate and an ETA (and Ctrl-C stops between them)
    bar = progress_bar(len(pairs), "match", "pair", cfg.progress)
    pairing = pycolmap.ImportedPairingOptions()
    pair_file = work / "pairs.txt"
    pairing.match_list_path = str(pair_file)
    for k in range(0, len(pairs), MATCH_CHUNK):
        chunk = pairs[k : k + MATCH_CHUNK]
        pair_file.write_text("".join(f"{a} {b}\n" for a, b in chunk))
        pycolmap.match_image_pairs(
            db,
            matching_options=matching,
            pairing_options=pairing,
            verification_options=verification,
            device=pycolmap.Device.cpu,
        )
        if bar is not None:
            bar.update(len(chunk))
    if bar is not None:
        bar.close()
    timings["matching"] = time.perf_counter() - t

    t = time.perf_counter()
    progress("mapping: incremental")
    opts = pycolmap.IncrementalPipelineOptions()
    # one thread: with two, Ceres' bundle adjustment changed the last bits of the model from
    # run to run on the same matches; mapping is a small share of the time
    opts.num_threads = 1
    opts.random_seed = int(cfg.seed)
    opts.mapper.random_seed = int(cfg.seed)
    opts.triangulation.random_seed = int(cfg.seed)
    opts.min_model_size = max(3, min(10, n // 4))
    (work / "sparse").mkdir(exist_ok=True)
    bar = progress_bar(n, "map", "photo", cfg.progress)
    models = pycolmap.incremental_mapping(
        db,
        image_dir,
        work / "sparse",
        options=opts,
        # pycolmap's stub omits the None (no callback) that the binding accepts
        next_image_callback=(lambda: bar.update(1)) if bar is not None else None,  # type: ignore[arg-type]
    )
    if bar is not None:
        bar.close()
    timings["mapping"] = time.perf_counter() - t
    if not models:
        raise CaptureError(
            f"structure-from-motion found no model in the {n} photos of "
            f"{image_dir}: too few matches; {ADVICE}"
        )
    ranked = sorted(models.values(), key=lambda r: -r.num_reg_images())
    rec = ranked[0]
    big = [r for r in ranked if r.num_reg_images() >= max(3, 0.15 * n)]
    if len(big) > 1:
        sizes = ", ".join(_describe(r) for r in big)
        raise CaptureError(
            f"the photos split into {len(big)} separate models ({sizes}) that share "
            f"no matches; {ADVICE}"
        )
    out = _from_pycolmap(rec, W, H)
    out.stats.update(matching=scheme, models=len(models), pairs=len(pairs))
    return out


def _number_by_name(db: Path) -> None:
    """Renumber the photos (and their frames) in name order.

    The extractor's threads write each photo when its features are done, so the ids that
    COLMAP gives them follow the threads' timing; the ids then order the matching and break the
    mapper's ties, and the same photos gave a different model from run to run. With one frame
    per photo (one camera, no rig) the ids are rewritten in place; anything else is left as it
    is, in the order the extractor gave.
    """
    import sqlite3

    con = sqlite3.connect(db)
    try:
        rows = con.execute("SELECT image_id, name FROM images").fetchall()
        frames = con.execute("SELECT frame_id, data_id, sensor_type FROM frame_data").fetchall()
        if sorted(frames) != sorted((i, i, 0) for i, _ in rows):
            log.info("photo ids kept in extraction order: frames are not one per photo")
            return
        order = {old: new for new, (old, _) in enumerate(sorted(rows, key=lambda r: r[1]), 1)}
        if all(old == new for old, new in order.items()):
            return
        shift = 1 << 30  # below COLMAP's id bound; moves every id out of the way first
        camera = " AND corr_sensor_type = 0"  # a pose prior (phone GPS) of a photo
        try:
            with con:  # one transaction: all ids move, or none
                for table, column, where in (
                    ("images", "image_id", ""),
                    ("keypoints", "image_id", ""),
                    ("descriptors", "image_id", ""),
                    ("frames", "frame_id", ""),
                    ("frame_data", "frame_id", ""),
                    ("frame_data", "data_id", ""),
                    ("pose_priors", "corr_data_id", camera),
                ):
                    con.execute(
                        f"UPDATE {table} SET {column} = {column} + ? WHERE 1{where}", (shift,)
                    )
                    con.executemany(
                        f"UPDATE {table} SET {column} = ? WHERE {column} = ?{where}",
                        [(new, old + shift) for old, new in order.items()],
                    )
        except sqlite3.OperationalError as e:  # a database layout other than COLMAP 4's
            log.info("photo ids kept in extraction order: %s", e)
    finally:
        con.close()


def _flag(x) -> bool:
    """pycolmap exposes some flags as methods in one release and properties in another."""
    return bool(x() if callable(x) else x)


def _describe(rec) -> str:
    names = [im.name for im in rec.images.values() if _flag(im.has_pose)]
    per = {s: sum(1 for x in names if x.startswith(s + "/")) for s in STATE_NAMES}
    return " + ".join(f"{v} {s}" for s, v in per.items())


def _intrinsics(cam) -> tuple[np.ndarray, np.ndarray]:
    """K and OpenCV distortion (k1, k2, p1, p2) of a pycolmap camera."""
    p = np.asarray(cam.params, float)
    model = cam.model.name
    if model in ("SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL"):
        f, cx, cy = p[:3]
        fx = fy = f
        k = list(p[3:5]) + [0.0] * (2 - len(p[3:5]))
        dist = np.array([k[0], k[1], 0.0, 0.0])
    elif model in ("PINHOLE", "OPENCV"):
        fx, fy, cx, cy = p[:4]
        dist = np.array(list(p[4:8]) + [0.0] * (4 - len(p[4:8])))
    else:
        raise CaptureError(
            f"camera model {model} is not supported here; use SIMPLE_RADIAL, "
            "RADIAL, OPENCV, PINHOLE or SIMPLE_PINHOLE"
        )
    return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]]), dist


def _from_pycolmap(rec, W: int, H: int) -> Reconstruction:
    cams, keypoints = {}, {}
    pid_index = {pid: i for i, pid in enumerate(sorted(rec.points3D))}
    for im in rec.images.values():
        if not _flag(im.has_pose):
            continue
        K, dist = _intrinsics(rec.cameras[im.camera_id])
        V = np.eye(4)
        V[:3, :] = np.asarray(im.cam_from_world().matrix(), float)
        cams[im.name] = (K, dist, V)
        xy, idx = [], []
        for p2d in im.points2D:
            if _flag(p2d.has_point3D):
                xy.append(np.asarray(p2d.xy, float))
                idx.append(pid_index[p2d.point3D_id])
        keypoints[im.name] = (np.asarray(xy).reshape(-1, 2), np.asarray(idx, dtype=np.int64))
    id_name = {im.image_id: im.name for im in rec.images.values()}
    pts, cols, errs, obs = [], [], [], []
    for pid in sorted(rec.points3D):
        p = rec.points3D[pid]
        pts.append(np.asarray(p.xyz, float))
        cols.append(np.asarray(p.color, np.uint8))
        errs.append(float(p.error))
        obs.append(sorted({id_name[el.image_id] for el in p.track.elements}))
    return Reconstruction(
        cams=cams,
        size=(W, H),
        points=np.asarray(pts).reshape(-1, 3),
        colors=np.asarray(cols, np.uint8).reshape(-1, 3),
        errors=np.asarray(errs, float),
        observers=obs,
        keypoints=keypoints,
    )


def filter_mixed_tracks(rec: Reconstruction, ratio: float = 2.5) -> int:
    """Drop points whose track mixes the two states and reprojects badly (a moving part's point
    that collected the other state's observations). Returns how many were dropped.

    A point seen in both states is legitimate on the static base and the room; there its error
    stays near the model's median. Bad ones are ``ratio`` x the median of the single-state
    points and above 1 px.
    """
    if len(rec.points) == 0:
        return 0
    both = np.array([len({o.split("/", 1)[0] for o in ob}) > 1 for ob in rec.observers])
    single = rec.errors[~both]
    ref = float(np.median(single)) if len(single) else float(np.median(rec.errors))
    bad = both & (rec.errors > max(ratio * ref, 1.0))
    if bad.any():
        keep = ~bad
        remap = -np.ones(len(keep), dtype=np.int64)
        remap[keep] = np.arange(int(keep.sum()))
        rec.points, rec.colors, rec.errors = rec.points[keep], rec.colors[keep], rec.errors[keep]
        rec.observers = [o for o, k in zip(rec.observers, keep) if k]
        for name, (xy, idx) in list(rec.keypoints.items()):
            new = remap[idx]
            rec.keypoints[name] = (xy[new >= 0], new[new >= 0])
    rec.stats.update(
        mixed_tracks_dropped=int(bad.sum()), mixed_tracks_total=int(both.sum()), median_error_px=ref
    )
    return int(bad.sum())
