"""A posed photo set -> a capture: the steps of ``structuregs sfm`` after the reconstruction.

``build_capture`` runs them in order: drop the tracks that mix the two states, undistort the
photos and keypoints (pinhole cameras from there on), fix the world frame (marker, or support
plane and object height), find the object's SfM points per state, make the masks (the user's,
else automatic), assemble the views and points per state, add depth maps, and write the report
that ``sfm.json`` holds.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import numpy as np

from structuregs.capture.types import STATE_NAMES, Camera, Capture, StateCapture, View
from structuregs.errors import CaptureError
from structuregs.sfm.config import SfmConfig
from structuregs.sfm.masks import SHEET_FILE, user_mask
from structuregs.sfm.reconstruct import progress_bar

log = logging.getLogger(__name__)

MIN_DEPTH_COVERAGE = 0.02
"""Depth maps are kept only if every state's cover at least this share of its mask pixels."""

Say = Callable[[str], None]


def _quiet(msg: str) -> None:
    del msg


def _load(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def add_depth(
    states: list[StateCapture],
    regions: dict,
    points: np.ndarray,
    cfg: SfmConfig,
    say: Say = _quiet,
) -> dict:
    """Plane-sweep depth maps (``structuregs.sfm.mvs``) into every view, in place -> a summary."""
    from structuregs.sfm.mvs import depth_maps

    bar = progress_bar(sum(len(st.views) for st in states), "depth", "photo", cfg.progress)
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
    say(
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
        say("depth maps too sparse: not used (the visual hull alone starts the fit)")
    return {"method": "plane-sweep NCC", "mask_coverage": cover, "used": used}


def _undistort(rec, img_dir: Path) -> tuple[dict, dict, dict]:
    """Working photos and keypoints undistorted -> (images, keypoints, pinhole (K, viewmat))."""
    import cv2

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
    return images, keypoints, pinhole


def _world_frame(rec, images: dict, pinhole: dict, cfg: SfmConfig, marker, say: Say):
    """-> (world frame, look-at point (SfM units), scene scale (SfM units)): from the marker
    when there is one, else from the support plane and the object's height."""
    from structuregs.capture.colmap import look_at_point
    from structuregs.sfm import frame as fr
    from structuregs.sfm.masks import object_region

    Vs = [V for _, V in pinhole.values()]
    centers = np.array([-V[:3, :3].T @ V[:3, 3] for V in Vs])
    look = look_at_point(Vs)
    if look is None:
        look = np.median(rec.points, axis=0)
    scene_scale = float(np.median(np.linalg.norm(centers - look, axis=1)))
    up = fr.camera_up(Vs)
    try:
        n_plane, d_plane, on_plane = fr.support_plane(
            rec.points, up, centers, 0.01 * scene_scale, cfg.seed
        )
    except CaptureError:
        if marker is None:
            raise
        # a built-in unit photographed close: little floor in view; the marker gives gravity
        say("no floor plane among the SfM points: the frame comes from the marker alone")
        det = fr.detect_marker(images, marker)
        return fr.marker_frame(det, pinhole, marker, len(pinhole)), look, scene_scale
    plane_details = {
        "plane_inliers": int(on_plane.sum()),
        "plane_angle_to_camera_up_deg": float(np.degrees(np.arccos(np.clip(n_plane @ up, -1, 1)))),
    }
    if marker is not None:
        det = fr.detect_marker(images, marker)
        world = fr.marker_frame(det, pinhole, marker, len(pinhole), plane=(n_plane, d_plane))
        world.details.update(plane_details)
        return world, look, scene_scale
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
        say("WARNING: no marker and no --object-height: the asset is NOT in meters")
    return world, look, scene_scale


def _object_regions(rec, pts_w: np.ndarray, look_w: np.ndarray, scale: float, seed: int, wall=None):
    """The object per state (its shape changes between them: an open drawer sticks out) ->
    (regions by state, seen_in: [N] bool per state, the points some photo of it observes).
    ``wall`` (``structuregs.sfm.frame.Wall``): a built-in object's wall; its points are not
    the object's, and each region ends at it."""
    from structuregs.sfm.frame import clip_to_wall, in_front_of_wall
    from structuregs.sfm.masks import object_region

    seen_in = {
        s: np.array([any(o.startswith(s + "/") for o in ob) for ob in rec.observers], bool)
        for s in STATE_NAMES
    }
    front = in_front_of_wall(pts_w, wall, 0.01 * scale)
    regions = {}
    for s in STATE_NAMES:
        sub = np.flatnonzero(seen_in[s] & front)
        r = object_region(pts_w[sub], look_w, scale, seed)
        r.point_index = sub[r.point_index]
        regions[s] = clip_to_wall(r, wall)
    return regions, seen_in


def _wall(pts_w: np.ndarray, cams_w: dict, look_w: np.ndarray, scale: float, seed: int):
    """The wall behind a built-in object photographed from its front, or None (a free-standing
    object, photographed all round)."""
    from structuregs.sfm.frame import FRONT_GAP_DEG, azimuth_gap, wall_plane

    centers = np.array([-V[:3, :3].T @ V[:3, 3] for _, V in cams_w.values()])
    wall = wall_plane(pts_w, centers, look_w, 0.01 * scale, scale, seed)
    if wall is None and azimuth_gap(centers, look_w) >= FRONT_GAP_DEG:
        log.warning(
            "the photos cover the object's front only, but no wall was found behind it: the "
            "object's region is not bounded behind; keep the wall or counter around a "
            "built-in unit in view, or walk around a free-standing object"
        )
    return wall


def _masks(images, cams_w, regions, pts_w, keypoints, masks_dir: Path, cfg: SfmConfig):
    """The user's mask where one is given, else GrabCut + visual hull -> (masks, MaskReport)."""
    from structuregs.sfm.masks import UNRELIABLE_SHARE, MaskReport, auto_masks, disagreeing

    masks: dict[str, np.ndarray] = {}
    user = 0
    for n in images:
        st, fname = n.split("/", 1)
        m = user_mask(masks_dir, st, fname, images[n].shape[1::-1])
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
    if not missing:
        return masks, report_masks
    bar = progress_bar(2 * len(missing), "masks", "step", cfg.progress)  # two GrabCut passes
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
        report_masks.agreement.update(scores)
        report_masks.unreliable += disagreeing(scores)
    if bar is not None:
        bar.close()
    low = report_masks.unreliable
    report_masks.reliable = len(low) <= UNRELIABLE_SHARE * max(1, len(missing))
    if not report_masks.reliable:
        log.warning(
            "%d of %d automatic masks disagree with the other photos' visual hull: check "
            "%s, or give masks for those photos",
            len(low),
            len(missing),
            SHEET_FILE,
        )
    return masks, report_masks


def _states(registered, cams_w, images, masks, regions, seen_in, pts_w, colors, photos_dir):
    """Views (photo, mask, camera) and the object's SfM points of each state."""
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
        states.append(StateCapture(s, views, points=pts_w[sel], point_colors=colors[sel]))
    return states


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
    say: Say = _quiet,
) -> tuple[Capture, dict, dict, dict, set]:
    """A reconstruction -> (capture, report, images, masks, unreliable photo names): mixed
    tracks dropped, photos undistorted, world frame fixed, masks made."""
    from structuregs.sfm.reconstruct import filter_mixed_tracks

    masks_dir = photos_dir / "masks"
    registered = {s: sorted(n for n in rec.cams if n.startswith(s + "/")) for s in STATE_NAMES}
    dropped = filter_mixed_tracks(rec)
    errs = rec.errors
    say(
        f"registered start {len(registered['start'])}/{len(photos['start'])}, end "
        f"{len(registered['end'])}/{len(photos['end'])}; {len(rec.points)} points, mean "
        f"reprojection error {float(np.mean(errs)) if len(errs) else float('nan'):.2f} px; "
        f"{dropped} mixed-state tracks dropped"
    )

    t = time.perf_counter()
    images, keypoints, pinhole = _undistort(rec, img_dir)
    timings["undistort"] = time.perf_counter() - t

    t = time.perf_counter()
    world, look, scene_scale = _world_frame(rec, images, pinhole, cfg, marker, say)
    pts_w = world.apply(rec.points)
    cams_w = {n: (K, world.camera(V)) for n, (K, V) in pinhole.items()}
    look_w = world.apply(look[None])[0]
    wall = _wall(pts_w, cams_w, look_w, world.scale * scene_scale, cfg.seed)
    regions, seen_in = _object_regions(
        rec, pts_w, look_w, world.scale * scene_scale, cfg.seed, wall
    )
    timings["frame"] = time.perf_counter() - t
    if wall is not None:
        say(
            f"built-in: photos from the front only, a wall {wall.distance(look_w[None])[0]:.3g} "
            "behind the object's centre bounds it"
        )
    say(
        f"world frame from the {world.source}"
        + (f" (scale {world.scale:.4g} m per SfM unit)" if world.metric else " (SfM units)")
        + "; object: "
        + ", ".join(f"{len(regions[s].point_index)} points in {s}" for s in STATE_NAMES)
    )

    t = time.perf_counter()
    masks, report_masks = _masks(images, cams_w, regions, pts_w, keypoints, masks_dir, cfg)
    empty = [n for n, m in masks.items() if not m.any()]
    if empty:
        raise CaptureError(
            f"the object could not be segmented in {len(empty)} photos (e.g. "
            f"{photos_dir / empty[0]}); give masks in {masks_dir}/<state>/NAME.png"
        )
    timings["masks"] = time.perf_counter() - t

    t = time.perf_counter()
    states = _states(
        registered, cams_w, images, masks, regions, seen_in, pts_w, rec.colors, photos_dir
    )
    timings["capture"] = time.perf_counter() - t

    # depth maps of the object's surfaces (plane-sweep stereo): the initialization's points
    depth_report = None
    if cfg.depth:
        t = time.perf_counter()
        depth_report = add_depth(states, regions, pts_w, cfg, say)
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
            # OpenCV's (k1, k2, p1, p2) of the lens, estimated with the poses and removed
            # from the photos before the masks, depth and the fit
            "distortion": [float(x) for x in next(iter(rec.cams.values()))[1]],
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
        "setting": "built-in" if wall is not None else "free-standing",
        "wall": None
        if wall is None
        else {"plane": wall.to_list(), "inliers": wall.inliers, "frame": "world"},
        "object_box": {
            s: {"center": regions[s].center, "half_extents": regions[s].half, "axes": regions[s].R}
            for s in STATE_NAMES
        },
        "masks": report_masks.to_dict(),
        "depth": depth_report,
        "config": asdict(cfg),
    }
    meta: dict = {"source": "photos"}
    if wall is not None:  # the visual hull ends at it (n.x + d >= 0 in front)
        meta["wall"] = wall.to_list()
    capture = Capture(states=(states[0], states[1]), meta=meta)
    return capture, report, images, masks, set(report_masks.unreliable)
