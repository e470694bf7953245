"""The two point clouds of the part initialization: one voxel grid for both states, each state's
visual hull on it, and the points that are classified (hull, depth or SfM points, see
:mod:`structuregs.model.init`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from structuregs.capture.types import STATE_NAMES, Capture, StateCapture
from structuregs.errors import FitError
from structuregs.model.init_types import POINT_SOURCES, InitConfig, PointSource
from structuregs.model.visual_hull import (
    VisualHull,
    _in_mask,
    backproject_depth,
    carve,
    estimate_bounds,
    visible_voxels,
)


def unexplained(points: np.ndarray, other, tol: float) -> np.ndarray:
    """[N] bool: the ``points`` farther than ``tol`` from every point of ``other`` (a state's
    cloud as a cKDTree or [M, 3] array). Applied to one state's surface points against the
    other state's, it gives the surfaces that moved between the states: the closed front of an
    opened door in state 0, its open position in state 1."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points, float).reshape(-1, 3)
    if len(pts) == 0:
        return np.zeros(0, dtype=bool)
    tree = other if isinstance(other, cKDTree) else cKDTree(np.asarray(other, float))
    return tree.query(pts, k=1)[0] > tol


def _check_state(state: StateCapture, s: int) -> None:
    name = STATE_NAMES[s]
    if state is None or len(state.views) == 0:
        raise FitError(f"state {s} ({name!r}) has no views: a capture needs images of both states")
    for view in state.views:
        mask = np.asarray(view.mask)
        if mask.ndim != 2:
            raise FitError(
                f"state {name!r}, view {view.name!r}: mask must be [H, W], got {mask.shape}"
            )
        if mask.shape != (view.camera.height, view.camera.width):
            raise FitError(
                f"state {name!r}, view {view.name!r}: mask is {mask.shape[1]}x{mask.shape[0]} but its "
                f"camera is {view.camera.width}x{view.camera.height}"
            )
        if not mask.any():
            raise FitError(
                f"state {name!r}, view {view.name!r}: the object mask is empty; fix or drop this view"
            )
    # masks that cover every pixel carve nothing: the hull would be the cameras' common frustum,
    # a box far larger than the object (images without an alpha channel or mask files)
    if all(bool((np.asarray(v.mask) > 0.5).all()) for v in state.views):
        raise FitError(
            f"state {name!r}: the object mask covers the whole image in all {len(state.views)} views, "
            "so there is no background to carve the object from; give the images an alpha channel "
            "(transparent background) or masks that separate the object"
        )


def _default_tolerance(n_views: int, tol: int | None) -> int:
    return int(0.05 * n_views) if tol is None else int(tol)


def _voxel_downsample(points: np.ndarray, origin: np.ndarray, voxel: float) -> np.ndarray:
    """One point (the mean) per occupied voxel of its first three columns, every column averaged
    (extra columns: e.g. colors); deterministic order (sorted voxel keys)."""
    if len(points) == 0:
        return points.reshape(0, points.shape[1] if points.ndim == 2 else 3)
    keys = np.floor((points[:, :3] - (origin - 0.5 * voxel)) / voxel).astype(np.int64)
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    n = inv.max() + 1
    counts = np.bincount(inv, minlength=n).astype(np.float64)
    out = np.stack(
        [np.bincount(inv, weights=points[:, d], minlength=n) for d in range(points.shape[1])], 1
    )
    return out / counts[:, None]


def _depth_points(
    state: StateCapture, origin: np.ndarray, voxel: float
) -> tuple[np.ndarray, np.ndarray]:
    """The state's depth points, one per voxel, and their mean colors ([M, 3] each)."""
    per_view = [np.concatenate(backproject_depth(v, with_colors=True), 1) for v in state.views]
    both = np.concatenate(per_view, 0) if per_view else np.zeros((0, 6))
    out = _voxel_downsample(both, origin, voxel)
    return out[:, :3], out[:, 3:6]


def _sfm_points(
    state: StateCapture, origin: np.ndarray, voxel: float, fraction: float
) -> tuple[np.ndarray, np.ndarray | None, int]:
    """The state's 3D points that project inside the object mask in at least ``fraction`` of its
    views, one per voxel -> (points [M, 3], colors [M, 3] in [0, 1] or None, number in the masks)."""
    pts = np.asarray(state.points, dtype=np.float64)
    hits = np.zeros(len(pts), dtype=np.int64)
    for view in state.views:
        hits += _in_mask(view, pts)
    keep = hits >= int(np.ceil(fraction * len(state.views) - 1e-9))
    if state.point_colors is None:
        return _voxel_downsample(pts[keep], origin, voxel), None, int(keep.sum())
    both = np.concatenate(
        [pts[keep], np.asarray(state.point_colors, dtype=np.float64)[keep] / 255.0], 1
    )
    out = _voxel_downsample(both, origin, voxel)
    return out[:, :3], out[:, 3:6], int(keep.sum())


def _has_points(state: StateCapture) -> bool:
    return state.points is not None and len(state.points) > 0


def _resolve_source(capture: Capture, source: PointSource) -> str:
    has_depth = all(v.depth is not None for st in capture.states for v in st.views)
    has_points = all(_has_points(st) for st in capture.states)
    if source == "auto":
        if not has_depth and capture.meta.get("source") == "photos":
            # phone photos posed by `structuregs sfm`: their SfM points on a moving part are
            # few (41-46 on the room test bed's open drawer), and boxes and motions measured on
            # them were off (axis 5.4-5.8 deg, against 0.5 deg from the hull alone)
            return "hull"
        return "hull+depth" if has_depth else "hull+sfm" if has_points else "hull"
    if source not in POINT_SOURCES:
        raise ValueError(f"point_source must be one of {', '.join(POINT_SOURCES)}, got {source!r}")
    if "depth" in source and not has_depth:
        missing = [
            f"{st.name}/{v.name}" for st in capture.states for v in st.views if v.depth is None
        ]
        raise FitError(f"point_source={source!r} but views have no depth maps: {missing[:5]}")
    if "sfm" in source and not has_points:
        missing = [st.name for st in capture.states if not _has_points(st)]
        raise FitError(
            f"point_source={source!r} but state(s) {missing} have no 3D points; they come from a COLMAP "
            "capture's points3D or from <state>/points.ply in our format (or use point_source='hull')"
        )
    return source


def grid_bounds(capture: Capture, config: InitConfig) -> tuple[np.ndarray, np.ndarray]:
    """(min xyz, max xyz) of the voxel grid shared by both states."""
    if config.bounds is not None:
        lo, hi = (np.asarray(b, dtype=np.float64) for b in config.bounds)
    else:
        b = [
            estimate_bounds(
                st.views,
                tolerance=_default_tolerance(len(st.views), config.hull_tolerance),
                halfspace=capture.meta.get("wall"),
            )
            for st in capture.states
        ]
        lo, hi = np.minimum(b[0][0], b[1][0]), np.maximum(b[0][1], b[1][1])
        # a capture that knows its floor (photos: the support plane is z = 0): cameras above it
        # cannot carve the space below, so the hull would grow a shadow under the object
        floor = capture.meta.get("floor_z")
        if floor is not None and float(floor) < hi[2]:
            lo[2] = max(lo[2], float(floor) - 0.01 * float(np.max(hi - lo)))
    return lo, hi


@dataclass
class StateClouds:
    """Per state: the "query" points (classified static/moving and clustered), the "reference"
    points (where the object is: the other state's cue is measured against them), the hull, and
    the query points' colours where the source has them."""

    clouds: list[np.ndarray]  # per state [N_s, 3]
    refs: list[np.ndarray]  # per state [M_s, 3]
    hulls: list[VisualHull]
    colors: list[np.ndarray]  # [N_s, 3] in [0, 1] per state whose points have colours
    sfm_counts: list[list[int]]  # per state [3D points, of them inside the masks] with SfM

    @property
    def voxel(self) -> float:
        return self.hulls[0].voxel_size


def state_clouds(
    capture: Capture, source: str, lo: np.ndarray, hi: np.ndarray, config: InitConfig
) -> StateClouds:
    """Carve each state's hull on the grid [lo, hi] and build its query and reference points."""
    clouds, refs, hulls, colors, sfm_counts = [], [], [], [], []
    for s, st in enumerate(capture.states):
        tol = _default_tolerance(len(st.views), config.hull_tolerance)
        # a built-in object's wall (photos from its front): nothing behind it
        hull = carve(st.views, lo, hi, config.resolution, tol, halfspace=capture.meta.get("wall"))
        hulls.append(hull)
        if "hull" in source and len(hull.points) == 0:
            raise FitError(
                f"state {STATE_NAMES[s]!r}: the visual hull is empty (no voxel inside the masks of "
                f"all but {tol} of {len(st.views)} views); check masks/cameras or raise hull_tolerance"
            )
        surface_pts: np.ndarray | None = None
        if "sfm" in source:
            surface_pts, sfm_rgb, n_in = _sfm_points(
                st, hull.origin, hull.voxel_size, config.sfm_mask_fraction
            )
            assert st.points is not None  # _sfm_points read them
            sfm_counts.append([len(st.points), n_in])
            if sfm_rgb is not None:
                colors.append(sfm_rgb)
            if len(surface_pts) == 0:
                raise FitError(
                    f"state {STATE_NAMES[s]!r}: none of its {len(st.points)} 3D points projects inside the object "
                    f"mask in {config.sfm_mask_fraction:.0%} of its {len(st.views)} views; check that the masks "
                    "and the COLMAP model belong together, or lower sfm_mask_fraction"
                )
        if "depth" in source:
            surface_pts, depth_rgb = _depth_points(st, hull.origin, hull.voxel_size)
            colors.append(depth_rgb)
            if len(surface_pts) == 0:
                raise FitError(
                    f"state {STATE_NAMES[s]!r}: depth maps hold no valid pixel inside the masks"
                )
        if source == "hull":
            if config.hull_points == "visible":
                clouds.append(hull.points[visible_voxels(hull, st.views)])
            elif config.hull_points == "all":
                clouds.append(hull.points)
            else:
                raise ValueError(
                    f"hull_points must be 'visible' or 'all', got {config.hull_points!r}"
                )
            refs.append(hull.points)
        elif source in ("depth", "sfm"):
            assert surface_pts is not None  # read above
            clouds.append(surface_pts)
            refs.append(surface_pts)
        else:  # hull+depth / hull+sfm: observed surfaces are classified, against hull-filled occupancy
            assert surface_pts is not None  # read above
            clouds.append(surface_pts)
            refs.append(np.concatenate([hull.points, surface_pts], 0))
    return StateClouds(clouds, refs, hulls, colors, sfm_counts)
