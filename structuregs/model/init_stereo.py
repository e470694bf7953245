"""Depth maps for the initialization of a colour-only capture, by plane-sweep stereo.

Without depth the initialization has only the visual hull, and a hull fills concavities: in the
open state the wedge between an opened door and the cabinet, or the space above a pulled-out
drawer, is never carved, so neighbouring moving parts become one blob (PartNet 40147's door and
drawer, a cabinet's two doors). Seen surfaces keep them apart. A rendered or converted capture
without depth maps still has exact cameras, so each state's views are matched to each other by
the plane sweep the photo path uses (:mod:`structuregs.sfm.mvs`), within each view's depth range
over that state's visual hull. The depth maps stay in memory: they feed the initialization's
``"hull+depth"`` point source only, and the capture on disk is left as it is.

Where the object has too little texture for stereo (under ``min_coverage`` of its pixels get a
depth in a state), the initialization keeps the visual hull alone.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from structuregs.capture.types import Camera, Capture, View
from structuregs.model.init_points import _default_tolerance
from structuregs.model.init_types import InitConfig
from structuregs.model.visual_hull import carve

log = logging.getLogger(__name__)

# the photo path's bar too (structuregs.sfm.capture_build.MIN_DEPTH_COVERAGE)
MIN_COVERAGE = 0.02


def wants_stereo(capture: Capture, config: InitConfig) -> bool:
    """``init.stereo``: "on", "off", or "auto" = every view lacks a depth map, the point source
    may use depth ("auto" or one with "depth"), the images are at least ``stereo_min_size`` on
    their shorter side and the capture is not from photos (``structuregs sfm`` already ran the
    same stereo on those and kept its depth maps where they were usable)."""
    if config.stereo not in ("auto", "on", "off"):
        raise ValueError(f'init.stereo must be "auto", "on" or "off", got {config.stereo!r}')
    if config.stereo_free_space not in ("votes", "depth", "masks"):
        raise ValueError(
            'init.stereo_free_space must be "votes", "depth" or "masks", '
            f"got {config.stereo_free_space!r}"
        )
    if config.stereo == "off":
        return False
    if config.stereo_max_size < 32:
        raise ValueError(
            f"init.stereo_max_size must be at least 32 pixels, got {config.stereo_max_size}"
        )
    no_depth = all(v.depth is None for st in capture.states for v in st.views)
    if config.stereo == "on":
        return no_depth
    source_ok = config.point_source == "auto" or "depth" in config.point_source
    small = min(min(v.rgb.shape[:2]) for st in capture.states for v in st.views)
    large_enough = small >= config.stereo_min_size
    return no_depth and source_ok and large_enough and capture.meta.get("source") != "photos"


def downscaled_view(view: View, max_size: int) -> View:
    """``view`` with its longest side at most ``max_size`` pixels: colour by area averaging,
    the mask where most of a pixel's area was object, K mapped so that pixel centres stay on the
    same rays (x' = (x + 0.5) s - 0.5). Depth and part labels are dropped (the stereo makes its
    own). The view itself when it is small enough."""
    import cv2

    s = max_size / max(view.width, view.height)
    if s >= 1.0:
        return view
    w, h = max(1, round(view.width * s)), max(1, round(view.height * s))
    sx, sy = w / view.width, h / view.height
    K = view.camera.K.copy()
    K[0, 0], K[0, 1], K[0, 2] = K[0, 0] * sx, K[0, 1] * sx, (K[0, 2] + 0.5) * sx - 0.5
    K[1, 1], K[1, 2] = K[1, 1] * sy, (K[1, 2] + 0.5) * sy - 0.5
    rgb = cv2.resize(np.ascontiguousarray(view.rgb), (w, h), interpolation=cv2.INTER_AREA)
    mask = cv2.resize(view.mask.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA) > 0.5
    cam = Camera(K=K, viewmat=view.camera.viewmat, width=w, height=h)
    return replace(view, rgb=rgb, mask=mask, camera=cam, depth=None, part_labels=None)


def stereo_views(
    views: Sequence[View],
    lo: np.ndarray,
    hi: np.ndarray,
    config: InitConfig,
    wall=None,
    tick: Callable[[int, int], None] | None = None,
) -> tuple[list[View], float]:
    """The views of one state, downscaled to ``config.stereo_max_size``, holding plane-sweep
    depth maps within each view's depth range over the state's visual hull in [lo, hi] (``wall``:
    the capture's wall half-space, if any), and the mean share of their object pixels that got a
    depth. ``tick(done, total)``: called after each view (progress)."""
    from structuregs.sfm.mvs import depth_maps

    small = [downscaled_view(v, config.stereo_max_size) for v in views]
    tol = _default_tolerance(len(small), config.hull_tolerance)
    hull = carve(small, lo, hi, config.resolution, tol, halfspace=wall)
    points = hull.points if len(hull.points) else np.array([lo, hi])
    maps = depth_maps(small, points, tick=tick)
    cover = float(np.mean([(d > 0).sum() / max(int(v.mask.sum()), 1) for v, d in zip(small, maps)]))
    return [replace(v, depth=d) for v, d in zip(small, maps)], cover


def with_stereo_depth(
    capture: Capture, lo: np.ndarray, hi: np.ndarray, config: InitConfig
) -> tuple[Capture, dict]:
    """A copy of ``capture`` whose views hold plane-sweep depth maps (or ``capture`` itself when
    too few pixels get one) and a summary: the coverage per state, the image size swept and
    whether it was used. Views larger than ``config.stereo_max_size`` are downscaled first, and
    the copy keeps them so (the initialization then runs at that size)."""
    from tqdm import tqdm

    states, cover = [], {}
    # rate and ETA on a terminal (disable=None: silent where stderr is not one, as in logs)
    bar = tqdm(
        total=sum(len(st.views) for st in capture.states),
        desc="stereo depth",
        unit="view",
        disable=None,
    )
    for st in capture.states:
        views, cover[st.name] = stereo_views(
            st.views,
            lo,
            hi,
            config,
            wall=capture.meta.get("wall"),
            tick=lambda done, total: bar.update(1),
        )
        states.append(replace(st, views=views))
    bar.close()
    used = min(cover.values()) >= MIN_COVERAGE
    size = max(max(v.width, v.height) for st in states for v in st.views)
    summary = {"coverage": {k: round(c, 4) for k, c in cover.items()}, "size": size, "used": used}
    log.info(
        "stereo depth for the initialization: %s%s",
        ", ".join(f"{100 * c:.0f}% of the object's pixels in {s}" for s, c in cover.items()),
        "" if used else f" (under {100 * MIN_COVERAGE:.0f}%: the visual hull alone)",
    )
    if not used:
        return capture, summary
    return replace(capture, states=(states[0], states[1])), summary
