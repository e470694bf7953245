"""Initial part boxes from a two-state capture, without learned models.

The paper initializes its boxes from VGGT point clouds; VGGT weights are not available here, so
each state's point cloud comes from what a capture has (``InitConfig.point_source``):

- ``"hull"``: a visual hull carved from that state's masks (:mod:`structuregs.model.visual_hull`)
  on one voxel grid shared by both states; the voxels some camera sees first along a ray
  (``hull_points="visible"``, default) are classified, against the other state's full hull.
  The rest of a hull's surface is "phantom" volume no camera observes (under an object filmed
  from above, behind a pulled-out drawer); it differs between the states (the drawer hides more
  of the space under the cabinet) and would otherwise become a moving cluster glued to the part;
- ``"depth"``: the views' depth maps back-projected inside the masks and fused (one point per
  voxel of the same grid);
- ``"hull+depth"``: the depth points are the ones classified and clustered, and the motion cue of
  a point is its distance to the other state's hull *and* depth points;
- ``"sfm"`` / ``"hull+sfm"``: the same with the states' 3D points (``StateCapture.points``: a
  COLMAP capture's SfM points, or ``points.ply`` in our format) in place of the depth points,
  kept where they project inside the object mask in ``sfm_mask_fraction`` (80%) of their
  state's views (the rest is background) and one per voxel. SfM points are scattered, not one
  per seen voxel: DBSCAN's radius is at least 1.5 x the median distance to the
  ``dbscan_min_samples``-th neighbour, and the motion estimate's unit is that radius / 2;
- ``"auto"`` (default) = ``"hull+depth"`` when every view of both states has a depth map, else
  ``"hull+sfm"`` when both states have 3D points, else ``"hull"``; a capture made from phone
  photos by ``structuregs sfm`` (``capture.json`` source "photos") has plane-sweep depth maps
  (``structuregs.sfm.mvs``) and takes ``"hull+depth"``; made with ``--no-depth`` it takes
  ``"hull"``: its real SfM points are too sparse on moving parts (``"hull+sfm"`` stays
  available by name).

Why this split: a hull fills concavities, so the space between two opened doors (or under a
pulled-out drawer) becomes one connected "new" blob in the state-1 hull, merging parts; depth
points are surfaces that were actually seen and keep the two doors apart. Depth alone, though,
reveals interiors (the inside of a cabinet seen through an opened door) that look "new" in
state 1; measured against the state-0 hull, which is solid there, they are static.

Then (paper, supplementary "OBB initialization"):

1. Motion cue, in both directions: d0_i = min_j |p0_i - p1_j| for the state-0 points and
   d1_j = min_i |p1_j - p0_i| for the state-1 points (scipy cKDTree).
2. Threshold: a point "moves" when its cue exceeds
   tau = max(motion_threshold_voxels * unit, motion_threshold_rel * object diagonal)
   (or ``motion_threshold`` in meters when given), where unit = max(voxel, median spacing of the
   points): hull quantization errors scale with the voxel, and points from coarse images are
   sparser than the grid.
3. DBSCAN (scikit-learn; eps = dbscan_eps_voxels * unit) on the moving points.
4. Keep the largest clusters: the ``num_parts - 1`` largest with at least ``min_cluster_points``
   points (``num_parts`` counts the base), or, when ``num_parts`` is None, every cluster with at
   least max(min_cluster_points, min_cluster_fraction * points of that state) points. With
   ``num_parts`` and too few clusters, the largest cluster is cut in two where two boxes fit it
   best (:func:`split_cluster`), if they need at most 70% of its box's volume (adjacent moving
   parts, e.g. a door under a drawer, touch and DBSCAN merges them); else FitError.
5. Fit an oriented box to each kept cluster (trimesh's minimum-volume ``oriented_bounds``, kept
   gravity-aligned unless a tilted box is much tighter, see :func:`fit_box`), and one to the
   static (not moving) points of state 0: the base, part 0.
6. T1 = identity for every part.

Which state's moving points define a movable part's box. The state-0 box of part k must cover
where the part *was* at state 0. But silhouettes cannot see a part that moves inside the
object's own outline: a drawer pushed in (state 0) lies inside the cabinet's hull, so the state-0
hull has (almost) no moving points and the cue comes from state 1's *new* occupancy (the drawer
sticking out); an opening door or a lifted lid are the same. Vacated space shows up in the
state-0 cue only when nothing else fills it (e.g. a lid lifted from a slab leaves just its
thickness). Depth maps add revealed interiors (the inside of a cabinet seen through an open
door), which look like state-1 "new" points too, but are inside the state-0 hull, hence not
moving with ``"hull+depth"``.

So clusters are formed per state, and ``moving_state="auto"`` (default) takes the state whose
kept clusters hold more points (normally state 1 for opening motions). When it is state 1, part
k's initial box sits at the part's *state-1* pose with T1 = identity: the state-1 structure
image then fits, the state-0 one sticks out of (or hides inside) the object, and the trainer's
coverage/margin losses on both states move T0 and T1 apart until both fit. ``moving_state=0|1``
forces a state; ``"both"`` clusters the moving points of both states together (one box spans
the part's two positions: a coarser box but one that overlaps both). The chosen state is in
``InitResult.diagnostics["moving_state"]``.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Literal

import numpy as np

from structuregs.capture.types import STATE_NAMES, Capture, StateCapture
from structuregs.errors import FitError
from structuregs.model.motion_init import MotionInitConfig
from structuregs.model.types import OrientedBox, RigidMotion
from structuregs.model.visual_hull import (
    _in_mask,
    backproject_depth,
    carve,
    estimate_bounds,
    visible_voxels,
)

PointSource = Literal["auto", "hull", "depth", "hull+depth", "sfm", "hull+sfm"]
POINT_SOURCES = ("auto", "hull", "depth", "hull+depth", "sfm", "hull+sfm")


@dataclass(frozen=True)
class InitConfig:
    """Options of :func:`initialize_parts` (all lengths in meters unless named *_voxels)."""

    num_parts: int | None = None
    """Total number of parts including the base (a one-drawer cabinet has 2); None: from the clusters."""
    resolution: int = 64
    """Voxels along the longest side of the object's bounds (the grid is cubic)."""
    hull_tolerance: int | None = None
    """Views a voxel may fall outside the mask in and still be kept; None: 5% of the views (rounded down)."""
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    """(min xyz, max xyz) of the working volume; None: estimated from cameras and masks."""
    point_source: PointSource = "auto"
    """"hull", "depth", "hull+depth", "sfm", "hull+sfm" or "auto" (hull+depth when all views have
    depth, else hull+sfm when both states have 3D points, else hull)."""
    sfm_mask_fraction: float = 0.8
    """SfM points are kept when they project inside the object mask in at least this fraction of
    their state's views (the rest is background: table, walls)."""
    hull_points: Literal["visible", "all"] = "visible"
    """With the hull source, which voxels are classified: the ones a camera sees first ("visible",
    drops the hull's unobservable phantom volume) or all occupied voxels."""
    motion_threshold: float | None = None
    """Absolute motion-cue threshold (m); None: max(voxels, rel) below."""
    motion_threshold_voxels: float = 3.0
    motion_threshold_rel: float = 0.02
    """Fraction of the state-0 object's bounding-box diagonal."""
    dbscan_eps_voxels: float = 2.0
    dbscan_min_samples: int = 8
    min_cluster_points: int = 30
    min_cluster_fraction: float = 0.01
    """Clusters below max(min_cluster_points, fraction * state points) are noise when num_parts is None."""
    moving_state: Literal["auto", "both"] | int = "auto"
    """Which state's moving points define the movable boxes: "auto", 0, 1 or "both" (see module doc)."""
    box_fit: Literal["auto", "obb", "upright", "pca"] = "auto"
    """Box fit per cluster, see :func:`fit_box` ("auto": gravity-aligned unless a tilted box is much tighter)."""
    motion: MotionInitConfig = field(default_factory=MotionInitConfig)
    """Settings of the motion estimate (structuregs.model.motion_init)."""
    motion_estimate: Literal["auto", "on", "off"] = "auto"
    """Estimate each part's motion T1 from the two point clouds (structuregs.model.motion_init):
    "auto" = when the points are depth surfaces or "hull+sfm" (hull points fill concavities and
    blur it; "sfm" alone accepted flipped doors and turned drawers, see docs/losses_and_init.md)."""


@dataclass
class InitResult:
    """Initial boxes (state 0 frame, part 0 = base) and what they came from.

    points[s]: [N_s, 3] the point cloud of state s; labels[s]: [N_s] int, 0 = static (base),
    k >= 1 = in the cluster that made part k's box, -1 = moving but in no kept cluster;
    motion_cue[s]: [N_s] nearest-neighbour distance to the other state's cloud (m).
    motions[k]: part k's rigid motion from the boxes' state (``diagnostics["moving_state"]``) to
    the other one, measured on the point clouds (structuregs.model.motion_init) where
    ``diagnostics["motion_estimate"]`` marks it accepted; the identity otherwise.
    """

    boxes: list[OrientedBox]
    motions: list[RigidMotion]
    points: tuple[np.ndarray, np.ndarray]
    labels: tuple[np.ndarray, np.ndarray]
    motion_cue: tuple[np.ndarray, np.ndarray]
    diagnostics: dict = field(default_factory=dict)

    @property
    def num_parts(self) -> int:
        return len(self.boxes)

    @property
    def estimated_parts(self) -> list[int]:
        """Movable parts (1-based) whose motion was measured on the point clouds."""
        return [
            int(r["part"]) for r in self.diagnostics.get("motion_estimate", []) if r.get("accepted")
        ]


# --------------------------------------------------------------------------------------------
# point clouds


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
    both = [np.concatenate(backproject_depth(v, with_colors=True), 1) for v in state.views]
    both = np.concatenate(both, 0) if both else np.zeros((0, 6))
    out = _voxel_downsample(both, origin, voxel)
    return out[:, :3], out[:, 3:6]


def _sfm_points(state: StateCapture, origin: np.ndarray, voxel: float, fraction: float):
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


# --------------------------------------------------------------------------------------------
# box fitting


def _signed_permutations() -> list[np.ndarray]:
    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((-1.0, 1.0), repeat=3):
            P = np.zeros((3, 3))
            P[list(perm), range(3)] = signs
            if np.linalg.det(P) > 0:
                mats.append(P)
    return mats


_PROPER_PERMS = _signed_permutations()  # the 24 rotations of the cube


def canonicalize_box(box: OrientedBox) -> OrientedBox:
    """Same box, axes relabelled/flipped (one of the cube's 24 rotations) to be closest to the
    world axes (max trace of the rotation); makes fitted boxes deterministic and readable."""
    best = max(_PROPER_PERMS, key=lambda P: np.trace(box.rotation @ P))
    R = box.rotation @ best
    h = np.abs(best.T) @ box.half_extents
    return OrientedBox(center=box.center.copy(), rotation=R, half_extents=h)


def _trimesh_rotation(points: np.ndarray, normal=None) -> np.ndarray | None:
    """Axes of trimesh's minimum-volume oriented box ([3, 3], columns), None on degenerate input."""
    if len(points) < 4:
        return None
    try:
        import trimesh

        to_origin, _ = trimesh.bounds.oriented_bounds(points, normal=normal)
    except Exception:  # noqa: BLE001 - qhull on coplanar/collinear input
        return None
    return np.linalg.inv(to_origin)[:3, :3]


def _pca_rotation(points: np.ndarray) -> np.ndarray:
    if len(points) < 2:
        return np.eye(3)
    _, _, Vt = np.linalg.svd(points - points.mean(0), full_matrices=False)
    R = np.eye(3)
    R[:, : Vt.shape[0]] = Vt.T
    return R


def _box_with_axes(points: np.ndarray, R: np.ndarray, pad: float) -> OrientedBox:
    U, _, Vt = np.linalg.svd(R)
    R = U @ Vt
    if np.linalg.det(R) < 0:
        R[:, 2] *= -1
    local = points @ R
    lo, hi = local.min(0), local.max(0)
    return OrientedBox(
        center=R @ (0.5 * (lo + hi)),
        rotation=R,
        half_extents=np.maximum(0.5 * (hi - lo) + pad, 1e-6),
    )


def _volume(box: OrientedBox) -> float:
    return float(np.prod(2 * box.half_extents))


SFM_EPS_FACTOR = 1.5
"""With SfM points, DBSCAN's eps is at least this times the median distance of a point to its
``dbscan_min_samples``-th neighbour (builtin drawer/two_door and PartNet 40147 with 3000 points
per state: 1.0 split a drawer's sides into two clusters; 1.5, 2 and 3 gave the same boxes)."""
UPRIGHT_RATIO = (
    1.25  # "auto" prefers a gravity-aligned box unless a tilted one is this much tighter
)


def fit_box(points: np.ndarray, pad: float = 0.0, method: str = "auto") -> OrientedBox:
    """Oriented box enclosing points [N, 3], half-extents grown by ``pad`` (e.g. half a voxel, since
    hull points are voxel centers).

    ``method``: "obb" (trimesh's minimum-volume oriented bounds, PCA on degenerate input);
    "upright" (one box axis along world z, minimum-area rectangle in x-y); "pca" (principal axes);
    "auto" (default): the upright box unless the free one has less than 1 / UPRIGHT_RATIO of its
    volume. Visual hulls from upper-hemisphere cameras grow skewed "shadow" volume under
    overhangs (e.g. below a pulled-out drawer), which tilts a free minimum-volume box; world z-up
    objects have mostly gravity-aligned parts, while a genuinely tilted part (an opened lid) is
    much tighter in its own frame and still gets a tilted box.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise FitError(f"cannot fit a box to points of shape {points.shape}")
    if method not in ("auto", "obb", "upright", "pca"):
        raise ValueError(
            f"box fit method must be 'auto', 'obb', 'upright' or 'pca', got {method!r}"
        )
    candidates = []
    if method in ("auto", "obb"):
        R = _trimesh_rotation(points)
        candidates.append(_box_with_axes(points, _pca_rotation(points) if R is None else R, pad))
    if method in ("auto", "upright"):
        R = _trimesh_rotation(points, normal=[0.0, 0.0, 1.0])
        if R is None:
            R = np.eye(3)
        up = _box_with_axes(points, R, pad)
        if method == "upright" or _volume(up) <= UPRIGHT_RATIO * _volume(candidates[0]):
            candidates = [up]
    if method == "pca":
        candidates.append(_box_with_axes(points, _pca_rotation(points), pad))
    return canonicalize_box(candidates[0])


# --------------------------------------------------------------------------------------------
# clustering


def _dbscan(points: np.ndarray, eps: float, min_samples: int) -> np.ndarray:
    from sklearn.cluster import DBSCAN

    if len(points) == 0:
        return np.zeros(0, dtype=int)
    return DBSCAN(eps=eps, min_samples=min_samples).fit_predict(points)


def _clusters_by_size(labels: np.ndarray) -> list[np.ndarray]:
    """Index arrays of DBSCAN clusters, largest first (ties by label for determinism)."""
    ids = [l for l in np.unique(labels) if l >= 0]
    groups = [np.nonzero(labels == l)[0] for l in ids]
    order = sorted(range(len(groups)), key=lambda i: (-len(groups[i]), ids[i]))
    return [groups[i] for i in order]


SPLIT_MAX_VOLUME_RATIO = 0.7  # a cluster is split only if two boxes need <= 70% of its box's volume


def split_cluster(
    points: np.ndarray, min_points: int
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Best cut of a cluster into two box-shaped pieces -> (index A, index B, volume ratio).

    In the frame of the cluster's own box, every axis-aligned cutting plane between sorted
    points is tried (prefix/suffix bounding boxes, O(n log n)); the cut minimizing the summed
    volume of the two pieces' boxes wins (the surface-area-heuristic idea of BVH builders, with
    volume). Returns None when no cut leaves ``min_points`` on both sides. The ratio is the two
    boxes' volume over the cluster box's volume: adjacent parts that DBSCAN merged (a door
    under a drawer, two drawers) give a clear drop, a single box-like part does not.
    """
    n = len(points)
    if n < 2 * min_points:
        return None
    R = fit_box(points, 0.0).rotation
    local = points @ R
    parent = float(np.prod(np.ptp(local, axis=0))) or 1e-12
    best = None
    for a in range(3):
        order = np.argsort(local[:, a], kind="stable")
        q = local[order]
        pre_lo, pre_hi = np.minimum.accumulate(q, 0), np.maximum.accumulate(q, 0)
        suf_lo = np.minimum.accumulate(q[::-1], 0)[::-1]
        suf_hi = np.maximum.accumulate(q[::-1], 0)[::-1]
        i = np.arange(min_points, n - min_points + 1)  # left = order[:i], right = order[i:]
        if len(i) == 0:
            continue
        vol = np.prod(pre_hi[i - 1] - pre_lo[i - 1], 1) + np.prod(suf_hi[i] - suf_lo[i], 1)
        k = int(np.argmin(vol))
        if best is None or vol[k] < best[0]:
            best = (float(vol[k]), order[: i[k]], order[i[k] :])
    if best is None:
        return None
    return best[1], best[2], best[0] / parent


def _split_until(
    points: np.ndarray, groups: list[np.ndarray], needed: int, min_points: int, log: list
) -> list[np.ndarray]:
    """Split the largest clusters (see :func:`split_cluster`) until ``needed`` exist, as long as
    each cut is a clear two-box one; ``log`` receives the volume ratio of each accepted cut."""
    groups = list(groups)
    log.clear()
    tried: set = set()
    while len(groups) < needed:
        candidates = [i for i in range(len(groups)) if i not in tried]
        if not candidates:
            break
        i = max(candidates, key=lambda j: len(groups[j]))
        cut = split_cluster(points[groups[i]], min_points)
        if cut is None or cut[2] > SPLIT_MAX_VOLUME_RATIO:
            tried.add(i)
            continue
        a, b, ratio = cut
        g = groups.pop(i)
        groups += [g[a], g[b]]
        groups.sort(key=lambda x: (-len(x), int(x.min())))
        tried = set()
        log.append(round(ratio, 4))
    return groups


# --------------------------------------------------------------------------------------------
# main entry point


def initialize_parts(capture: Capture, config: InitConfig = InitConfig()) -> InitResult:
    """Initial boxes (base first) and identity motions for a two-state capture (see module doc).

    Raises FitError on empty masks (naming state and view), an empty hull, no moving points, or
    ``num_parts`` larger than the moving clusters found (saying how many were found).
    """
    t_start = time.perf_counter()
    if len(capture.states) != 2:
        raise FitError(f"a capture needs two states, got {len(capture.states)}")
    for s, st in enumerate(capture.states):
        _check_state(st, s)
    if config.num_parts is not None and config.num_parts < 2:
        raise FitError(f"num_parts counts the base and must be >= 2, got {config.num_parts}")
    source = _resolve_source(capture, config.point_source)

    # one grid for both states
    if config.bounds is not None:
        lo, hi = (np.asarray(b, dtype=np.float64) for b in config.bounds)
    else:
        b = [
            estimate_bounds(
                st.views, tolerance=_default_tolerance(len(st.views), config.hull_tolerance)
            )
            for st in capture.states
        ]
        lo, hi = np.minimum(b[0][0], b[1][0]), np.maximum(b[0][1], b[1][1])
        # a capture that knows its floor (photos: the support plane is z = 0): cameras above it
        # cannot carve the space below, so the hull would grow a shadow under the object
        floor = capture.meta.get("floor_z")
        if floor is not None and float(floor) < hi[2]:
            lo[2] = max(lo[2], float(floor) - 0.01 * float(np.max(hi - lo)))

    # per state: "reference" points (where the object is: the other state's cue is measured
    # against them) and "query" points (the ones classified static/moving and clustered)
    clouds, refs, hulls, colors, sfm_counts = [], [], [], [], []
    for s, st in enumerate(capture.states):
        tol = _default_tolerance(len(st.views), config.hull_tolerance)
        hull = carve(st.views, lo, hi, config.resolution, tol)
        hulls.append(hull)
        if "hull" in source and len(hull.points) == 0:
            raise FitError(
                f"state {STATE_NAMES[s]!r}: the visual hull is empty (no voxel inside the masks of "
                f"all but {tol} of {len(st.views)} views); check masks/cameras or raise hull_tolerance"
            )
        surface_pts = None
        if "sfm" in source:
            surface_pts, sfm_rgb, n_in = _sfm_points(
                st, hull.origin, hull.voxel_size, config.sfm_mask_fraction
            )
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
            clouds.append(surface_pts)
            refs.append(surface_pts)
        else:  # hull+depth / hull+sfm: observed surfaces are classified, against hull-filled occupancy
            clouds.append(surface_pts)
            refs.append(np.concatenate([hull.points, surface_pts], 0))
    voxel = hulls[0].voxel_size

    # 1-2. motion cue and threshold
    from scipy.spatial import cKDTree

    cue0, _ = cKDTree(refs[1]).query(clouds[0])
    cue1, _ = cKDTree(refs[0]).query(clouds[1])
    # the working resolution: the voxel, or the points' own spacing when coarser (depth or
    # visible-surface points from low-resolution images are sparser than the grid)
    spacing = max(
        float(np.median(cKDTree(c).query(c, k=2)[0][:, 1])) if len(c) > 1 else 0.0 for c in clouds
    )
    unit = max(voxel, spacing)
    diag = float(np.linalg.norm(clouds[0].max(0) - clouds[0].min(0)))
    tau = (
        float(config.motion_threshold)
        if config.motion_threshold is not None
        else max(config.motion_threshold_voxels * unit, config.motion_threshold_rel * diag)
    )
    moving = [cue0 > tau, cue1 > tau]
    if not (moving[0].any() or moving[1].any()):
        raise FitError(
            f"no moving points found: the largest motion cue is {max(cue0.max(), cue1.max()):.4f} m, "
            f"below the threshold {tau:.4f} m; the two states look the same (check that the object "
            f"was articulated between them) or lower motion_threshold"
        )

    # 3. clustering, per state (or both together)
    eps = config.dbscan_eps_voxels * unit
    if "sfm" in source:
        # SfM points are scattered, not one per voxel of a seen surface: a radius of a few
        # spacings holds fewer than min_samples of them and DBSCAN would call most of a part
        # noise. The radius that holds min_samples neighbours for the median point is used
        # when larger (for grid-like depth points it is ~1.4 voxels, below the default).
        k = config.dbscan_min_samples
        r_k = [
            float(np.median(cKDTree(c).query(c, k=k + 1)[0][:, k])) for c in clouds if len(c) > k
        ]
        eps = max([eps] + [SFM_EPS_FACTOR * r for r in r_k])
    cand: dict = {}
    if config.moving_state == "both":
        pts = np.concatenate([clouds[0][moving[0]], clouds[1][moving[1]]], 0)
        src = [(0, i) for i in np.nonzero(moving[0])[0]] + [
            (1, i) for i in np.nonzero(moving[1])[0]
        ]
        lab = _dbscan(pts, eps, config.dbscan_min_samples)
        cand["both"] = (pts, np.array(src, dtype=np.int64).reshape(-1, 2), _clusters_by_size(lab))
    else:
        for s in (0, 1):
            pts = clouds[s][moving[s]]
            src = np.stack([np.full(moving[s].sum(), s), np.nonzero(moving[s])[0]], 1)
            lab = _dbscan(pts, eps, config.dbscan_min_samples)
            cand[s] = (pts, src, _clusters_by_size(lab))

    # 4. keep the largest clusters
    splits: dict = {}

    def kept(key) -> list[np.ndarray]:
        groups = cand[key][2]
        if config.num_parts is not None:  # the largest, above the absolute minimum size only
            groups = [g for g in groups if len(g) >= config.min_cluster_points]
            groups = _split_until(
                cand[key][0],
                groups,
                config.num_parts - 1,
                config.min_cluster_points,
                splits.setdefault(str(key), []),
            )
            return groups[: config.num_parts - 1] if len(groups) >= config.num_parts - 1 else []
        n_state = len(clouds[0]) + len(clouds[1]) if key == "both" else len(clouds[key])
        min_size = max(config.min_cluster_points, config.min_cluster_fraction * n_state)
        return [g for g in groups if len(g) >= min_size]

    found = {str(k): [len(g) for g in v[2]] for k, v in cand.items()}
    if config.moving_state == "auto":
        options = [s for s in (0, 1) if kept(s)]
        chosen = max(options, key=lambda s: (sum(len(g) for g in kept(s)), s)) if options else None
    elif config.moving_state == "both":
        chosen = "both" if kept("both") else None
    elif config.moving_state in (0, 1):
        chosen = int(config.moving_state) if kept(int(config.moving_state)) else None
    else:
        raise ValueError(
            f"moving_state must be 'auto', 'both', 0 or 1, got {config.moving_state!r}"
        )
    if chosen is None:
        if config.num_parts is not None:
            raise FitError(
                f"num_parts={config.num_parts} asks for {config.num_parts - 1} movable part(s), but only "
                + ", ".join(f"{len(v)} moving cluster(s) in state {k}" for k, v in found.items())
                + f" of at least {config.min_cluster_points} points were found (cluster sizes {found}); "
                "lower num_parts, min_cluster_points or the motion threshold"
            )
        raise FitError(
            f"no moving part found: moving points {int(moving[0].sum())} (state 0) and "
            f"{int(moving[1].sum())} (state 1) form no cluster of at least "
            f"{config.min_cluster_points} points (clusters: {found}); lower the motion threshold "
            f"or min_cluster_points, or raise the resolution"
        )
    pts, src, _ = cand[chosen]
    groups = kept(chosen)

    # 5. boxes: base from the static points of state 0, then one per kept cluster
    static0 = clouds[0][~moving[0]]
    if len(static0) < 4:
        raise FitError("no static region found: every point moves; raise the motion threshold")
    pad = 0.5 * voxel
    boxes = [fit_box(static0, pad, config.box_fit)]
    labels = [np.where(moving[0], -1, 0), np.where(moving[1], -1, 0)]
    part_states = []
    for k, g in enumerate(groups, start=1):
        boxes.append(fit_box(pts[g], pad, config.box_fit))
        for s, i in src[g]:
            labels[s][i] = k
        states_in = sorted({int(s) for s in src[g][:, 0]})
        part_states.append(states_in[0] if len(states_in) == 1 else "both")

    motions = [RigidMotion.identity() for _ in boxes]
    motion_report: list = []
    use_motion = config.motion_estimate == "on" or (
        config.motion_estimate == "auto" and ("depth" in source or source == "hull+sfm")
    )
    if config.motion_estimate not in ("auto", "on", "off"):
        raise ValueError(f"motion_estimate must be auto, on or off, got {config.motion_estimate!r}")
    if use_motion and chosen in (0, 1):
        from structuregs.model.motion_init import estimate_motions
        from structuregs.model.visual_hull import FreeSpace

        free = FreeSpace(
            capture.states[1 - chosen].views,
            config.motion.inlier_units * unit,
            config.motion.free_space_pixels,
        )

        def seen_empty(points: np.ndarray) -> np.ndarray:
            return free(points) >= config.motion.free_space_views

        # scattered SfM points: a moved point's nearest neighbour in the other state is a few
        # spacings away even for the right motion; their unit is the clustering radius's
        motion_unit = eps / config.dbscan_eps_voxels if "sfm" in source else unit
        motion_cfg = config.motion
        if "sfm" in source:
            motion_cfg = replace(motion_cfg, turn_margin=motion_cfg.turn_margin_sfm)
        motions, motion_report = estimate_motions(
            (clouds[0], clouds[1]),
            (labels[0], labels[1]),
            boxes,
            chosen,
            motion_unit,
            motion_cfg,
            seen_empty,
            colors=(colors[0], colors[1]) if len(colors) == 2 else None,
        )

    diagnostics = {
        "motion_estimate": motion_report,
        "point_source": source,
        "bounds": [lo.tolist(), hi.tolist()],
        "voxel_size": voxel,
        "point_spacing": spacing,
        "dbscan_eps": eps,
        "grid": list(hulls[0].occupancy.shape),
        "hull_tolerance": [
            _default_tolerance(len(st.views), config.hull_tolerance) for st in capture.states
        ],
        "n_points": [len(c) for c in clouds],
        "n_reference_points": [len(c) for c in refs],
        "n_hull_voxels": [len(h.points) for h in hulls],
        "n_sfm_points": sfm_counts,
        "motion_threshold": tau,
        "n_moving": [int(m.sum()) for m in moving],
        "clusters_found": found,
        "cluster_splits": splits,
        "moving_state": chosen,
        "part_init_state": part_states,
        "cluster_sizes": [len(g) for g in groups],
        "config": asdict(config),
        "seconds": time.perf_counter() - t_start,
    }
    return InitResult(
        boxes=boxes,
        motions=motions,
        points=(clouds[0], clouds[1]),
        labels=(labels[0], labels[1]),
        motion_cue=(cue0, cue1),
        diagnostics=diagnostics,
    )


def boxes_to_tensors(boxes: list[OrientedBox], dtype=None, device=None):
    """Boxes -> (scale [K, 3] half-extents, R0 [K, 3, 3], t0 [K, 3]) torch tensors (T0 of each part)."""
    import torch

    dtype = dtype or torch.float32
    s = torch.tensor(np.stack([b.half_extents for b in boxes]), dtype=dtype, device=device)
    R = torch.tensor(np.stack([b.rotation for b in boxes]), dtype=dtype, device=device)
    t = torch.tensor(np.stack([b.center for b in boxes]), dtype=dtype, device=device)
    return s, R, t
