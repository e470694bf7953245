"""The cameras of a rendered capture: on the upper hemisphere around the object (the PARIS
protocol), from a camera file, or hand-held walks in the room scene."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from structuregs.capture.render_config import PARIS_FOCAL, PARIS_WIDTH, RenderConfig
from structuregs.capture.types import Camera
from structuregs.errors import CaptureError
from structuregs.geometry import look_at


def hemisphere_cameras(
    n: int,
    center: np.ndarray,
    distance: float,
    K: np.ndarray,
    width: int,
    height: int,
    seed: int,
    min_polar_deg: float = 0.0,
    max_polar_deg: float = 85.0,
) -> list[Camera]:
    """n cameras on the upper cap around ``center`` (area-uniform in the polar band), seeded."""
    rng = np.random.default_rng(seed)
    cmin, cmax = np.cos(np.deg2rad(max_polar_deg)), np.cos(np.deg2rad(min_polar_deg))
    cams = []
    for _ in range(n):
        cz = rng.uniform(cmin, cmax)
        az = rng.uniform(0, 2 * np.pi)
        s = np.sqrt(max(0.0, 1 - cz * cz))
        eye = np.asarray(center) + distance * np.array([s * np.cos(az), s * np.sin(az), cz])
        cams.append(Camera(K=K, viewmat=look_at(eye, center), width=width, height=height))
    return cams


def cameras_from_file(path: Path) -> list[Camera]:
    """Cameras from a PARIS camera_<split>.json or our cameras.json."""
    import json

    from structuregs.capture.fields import _matrix
    from structuregs.capture.paris import read_paris_cameras

    path = Path(path)
    if not path.is_file():
        raise CaptureError(f"camera file {path} not found")
    try:
        d = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise CaptureError(f"camera file {path} is not valid JSON: {e}") from e
    if isinstance(d, dict) and "K" in d:
        K, frames = read_paris_cameras(path)
        w, h = int(round(2 * K[0, 2])), int(round(2 * K[1, 2]))
        return [Camera(K=K, viewmat=V, width=w, height=h) for _, V in frames]
    recs = d.get("views") if isinstance(d, dict) else d
    if not isinstance(recs, list) or not recs:
        raise CaptureError(f"{path}: expected a PARIS camera file or {{'views': [...]}}")
    cams = []
    for i, r in enumerate(recs):
        where = f"{path}: views[{i}]"
        K = _matrix(r.get("K"), (3, 3), where + " K")
        V = _matrix(r.get("world_to_camera"), (4, 4), where + " world_to_camera")
        cams.append(Camera(K=K, viewmat=V, width=int(r["width"]), height=int(r["height"])))
    return cams


def state_cameras(
    cfg: RenderConfig, file_cams: list[Camera] | None, layout, center: np.ndarray, bradius: float
) -> tuple[list[Camera], list[Camera]]:
    """The cameras of each state: from the file, hand-held in the room (``layout``, a
    ``structuregs.capture.room.RoomLayout``), or on the hemisphere around ``center`` at
    ``cfg.radius`` times the bounding radius ``bradius``."""
    if file_cams is not None:
        cams = (file_cams, file_cams)
    elif layout is not None:
        from structuregs.capture.room import handheld_cameras

        fx = cfg.fx if cfg.fx is not None else 0.85 * cfg.width  # a phone's ~60 deg field of view
        fy = cfg.fy if cfg.fy is not None else fx
        K = np.array([[fx, 0, cfg.width / 2], [0, fy, cfg.height / 2], [0, 0, 1.0]])
        cams = (
            handheld_cameras(cfg.views, layout, K, cfg.width, cfg.height, cfg.seed),
            handheld_cameras(cfg.views, layout, K, cfg.width, cfg.height, cfg.seed + 1),
        )
    else:
        fx = cfg.fx if cfg.fx is not None else PARIS_FOCAL * cfg.width / PARIS_WIDTH
        fy = cfg.fy if cfg.fy is not None else fx
        K = np.array([[fx, 0, cfg.width / 2], [0, fy, cfg.height / 2], [0, 0, 1.0]])
        dist = cfg.radius * bradius
        c0 = hemisphere_cameras(
            cfg.views,
            center,
            dist,
            K,
            cfg.width,
            cfg.height,
            cfg.seed,
            cfg.min_polar_deg,
            cfg.max_polar_deg,
        )
        c1 = (
            c0
            if cfg.same_cameras
            else hemisphere_cameras(
                cfg.views,
                center,
                dist,
                K,
                cfg.width,
                cfg.height,
                cfg.seed + 1,
                cfg.min_polar_deg,
                cfg.max_polar_deg,
            )
        )
        cams = (c0, c1)
    return cams
