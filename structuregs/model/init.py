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
- ``"auto"`` (default) = ``"hull+depth"`` when every view of both states has a depth map (a
  colour-only capture gets them first from plane-sweep stereo, ``InitConfig.stereo``), else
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
   best (:func:`split_cluster`), if they need at most 70% of its box's volume (76% for depth
   points; adjacent moving parts, e.g. a door under a drawer, touch and DBSCAN merges them);
   else FitError.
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

import time
from dataclasses import asdict, dataclass, replace

import numpy as np

from structuregs.capture.types import Capture
from structuregs.errors import FitError
from structuregs.model.box_fit import (
    UPRIGHT_RATIO,
    boxes_to_tensors,
    canonicalize_box,
    fit_box,
)
from structuregs.model.clusters import (
    SFM_EPS_FACTOR,
    SPLIT_MAX_VOLUME_RATIO,
    SPLIT_MAX_VOLUME_RATIO_DEPTH,
    _clusters_by_size,
    _dbscan,
    _split_until,
    split_cluster,
)
from structuregs.model.init_points import (
    StateClouds,
    _check_state,
    _default_tolerance,
    _resolve_source,
    grid_bounds,
    state_clouds,
    unexplained,
)
from structuregs.model.init_stereo import wants_stereo, with_stereo_depth
from structuregs.model.init_types import POINT_SOURCES, InitConfig, InitResult, PointSource
from structuregs.model.types import OrientedBox, RigidMotion

__all__ = [
    "POINT_SOURCES",
    "SFM_EPS_FACTOR",
    "SPLIT_MAX_VOLUME_RATIO",
    "UPRIGHT_RATIO",
    "InitConfig",
    "InitResult",
    "PointSource",
    "boxes_to_tensors",
    "canonicalize_box",
    "fit_box",
    "initialize_parts",
    "split_cluster",
]


def _check_capture(capture: Capture, config: InitConfig) -> None:
    if len(capture.states) != 2:
        raise FitError(f"a capture needs two states, got {len(capture.states)}")
    for s, st in enumerate(capture.states):
        _check_state(st, s)
    if config.num_parts is not None and config.num_parts < 2:
        raise FitError(f"num_parts counts the base and must be >= 2, got {config.num_parts}")


@dataclass
class _MotionCue:
    """Steps 1-2: each point's distance to the other state's reference points, and which move."""

    cue: tuple[np.ndarray, np.ndarray]  # ([N0], [N1]) meters
    spacing: float  # median nearest-neighbour spacing of the points (the coarser state's)
    unit: float  # max(voxel, spacing)
    tau: float  # the motion threshold (m)
    moving: list[np.ndarray]  # ([N0], [N1]) bool


def _motion_cue(pc: StateClouds, config: InitConfig) -> _MotionCue:
    from scipy.spatial import cKDTree

    clouds, refs = pc.clouds, pc.refs
    cue0, _ = cKDTree(refs[1]).query(clouds[0])
    cue1, _ = cKDTree(refs[0]).query(clouds[1])
    # the working resolution: the voxel, or the points' own spacing when coarser (depth or
    # visible-surface points from low-resolution images are sparser than the grid)
    spacing = max(
        float(np.median(cKDTree(c).query(c, k=2)[0][:, 1])) if len(c) > 1 else 0.0 for c in clouds
    )
    unit = max(pc.voxel, spacing)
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
    return _MotionCue((cue0, cue1), spacing, unit, tau, moving)


def _check_base(capture: Capture, pc: StateClouds, unit: float, config: InitConfig) -> dict | None:
    """Step 2b: the states must share an unmoved base (structuregs.model.same_base), judged
    within two working units (``_MotionCue.unit``)."""
    from structuregs.model.same_base import measure_base

    if not config.check_base or min(len(c) for c in pc.clouds) < 10:
        return None
    r = measure_base(pc.clouds, 2.0 * unit)
    where = f"{capture.root}: " if capture.root is not None else ""
    a, b = (st.name for st in capture.states)
    if r.moved:
        raise FitError(
            f"{where}the object itself moved between {a!r} and {b!r}: only "
            f"{100 * r.identity_share:.0f} % of its surface stays in place, while one rigid "
            f"motion of the whole object lands {100 * r.moved_share:.0f} % of it on the other "
            "state's; "
            "photograph both states without moving the object (hold its body while opening "
            "a part), or set init.check_base=false if its base did stay in place"
        )
    if r.unrelated:
        raise FitError(
            f"{where}{a!r} and {b!r} do not show one object: only "
            f"{100 * r.identity_share:.0f} % of the surface stays in place between them and no "
            f"rigid motion lands more than {100 * r.moved_share:.0f} %; check that both photo "
            "sessions are of the same object, or set init.check_base=false"
        )
    return r.to_dict()


def _dbscan_eps(clouds: list[np.ndarray], unit: float, source: str, config: InitConfig) -> float:
    from scipy.spatial import cKDTree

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
    return eps


def _moving_clusters(
    clouds: list[np.ndarray], moving: list[np.ndarray], eps: float, config: InitConfig
) -> dict:
    """Step 3, per state (or both together): key -> (moving points [M, 3], their (state, index)
    [M, 2], cluster index arrays largest first)."""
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
            src_idx = np.stack([np.full(moving[s].sum(), s), np.nonzero(moving[s])[0]], 1)
            lab = _dbscan(pts, eps, config.dbscan_min_samples)
            cand[s] = (pts, src_idx, _clusters_by_size(lab))
    return cand


def _split_by_motion(
    capture: Capture,
    pc: StateClouds,
    mc: _MotionCue,
    cand: dict,
    source: str,
    eps: float,
    config: InitConfig,
) -> dict:
    """Step 3b: each state's clusters that several rigid motions explain, cut into one cluster
    per motion (:mod:`structuregs.model.motion_split`; depth points only) -> per state, the
    pieces' motions and the searches' reports."""
    from structuregs.model.motion_split import split_by_motion
    from structuregs.model.visual_hull import FreeSpace

    split_cfg = config.motion_split
    report: dict = {}
    if split_cfg.mode == "off" or "depth" not in source or config.moving_state == "both":
        return report
    clouds = pc.clouds
    d = config.motion.inlier_units * mc.unit
    for s in (0, 1):
        pts, src, groups = cand[s]
        o = 1 - s
        if len(clouds[s]) == 0 or len(clouds[o]) == 0:
            continue
        # what a moving part can land on: the other state's surface points that this state's
        # surface does not explain (the closed fronts of opened doors and drawers)
        targets = clouds[o][unexplained(clouds[o], clouds[s], mc.tau)]
        min_piece = max(config.min_cluster_points, 10)
        if len(targets) < min_piece:
            continue
        views = capture.states[o].views
        if len(views) > split_cfg.max_views:  # evenly spread: the test projects every point
            pick = np.linspace(0, len(views) - 1, split_cfg.max_views).round().astype(int)
            views = [views[i] for i in pick]
        free = FreeSpace(views, d, config.motion.free_space_pixels)

        def seen_empty(points: np.ndarray, free=free) -> np.ndarray:
            return free(points) >= config.motion.free_space_views

        out_groups, entries = [], []
        for g in groups:
            if len(g) < 2 * min_piece:
                out_groups.append(g)
                continue
            pieces, searches = split_by_motion(
                pts[g], targets, d, eps, min_piece, split_cfg, seen_empty,
                min_samples=config.dbscan_min_samples, seed=config.motion.seed,
            )  # fmt: skip
            entries.append(
                {"points": int(len(g)), "pieces": [int(len(p.index)) for p in pieces],
                 "searches": searches}
            )  # fmt: skip
            if len(pieces) >= 2:
                out_groups += [g[p.index] for p in pieces]
            else:
                out_groups.append(g)
        out_groups.sort(key=lambda x: (-len(x), int(x.min())))
        cand[s] = (pts, src, out_groups)
        report[str(s)] = entries
    return report


def _kept_clusters(
    cand: dict,
    clouds: list[np.ndarray],
    moving: list[np.ndarray],
    config: InitConfig,
    source: str = "hull",
):
    """Step 4: the moving state and its kept clusters -> (chosen state, clusters, sizes found
    per state, volume ratios of the cuts made per state)."""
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
                SPLIT_MAX_VOLUME_RATIO_DEPTH if "depth" in source else SPLIT_MAX_VOLUME_RATIO,
            )
            return groups[: config.num_parts - 1] if len(groups) >= config.num_parts - 1 else []
        n_state = len(clouds[0]) + len(clouds[1]) if key == "both" else len(clouds[key])
        min_size = max(config.min_cluster_points, config.min_cluster_fraction * n_state)
        return [g for g in groups if len(g) >= min_size]

    found = {str(k): [len(g) for g in v[2]] for k, v in cand.items()}
    chosen: int | str | None  # a state, or "both"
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
    return chosen, kept(chosen), found, splits


def _part_boxes(
    clouds: list[np.ndarray],
    moving: list[np.ndarray],
    pts: np.ndarray,
    src: np.ndarray,
    groups: list[np.ndarray],
    voxel: float,
    config: InitConfig,
):
    """Step 5: the base box from the static points of state 0, then one per kept cluster ->
    (boxes, per-state point labels, the state(s) each movable box was fitted in)."""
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
    return boxes, labels, part_states


def _part_motions(
    capture: Capture,
    pc: StateClouds,
    labels: list[np.ndarray],
    boxes: list[OrientedBox],
    chosen,
    source: str,
    unit: float,
    eps: float,
    config: InitConfig,
    free_from_depth: bool = True,
    noisy_depth: bool = False,
    center: np.ndarray | None = None,
) -> tuple[list[RigidMotion], list]:
    """Step 6: T1 per part, measured on the point clouds where the source allows it (else the
    identity) -> (motions, the motion estimate's report per part). ``free_from_depth``: the
    free-space test also counts points in front of the views' depth; off, it uses the masks
    alone; ``noisy_depth``: the depth's votes as for stereo depth (``InitConfig.stereo_free_space``,
    ``FreeSpace``); ``center``: the object's centre, where the test's slack in metres is taken
    to pixels."""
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

        other = capture.states[1 - chosen].views
        free = FreeSpace(
            other if free_from_depth else [replace(v, depth=None) for v in other],
            config.motion.inlier_units * unit,
            config.motion.free_space_pixels,
            noisy_depth=noisy_depth,
            slack_m=config.motion.free_space_slack_units * unit,
            center=center,
        )

        def seen_empty(points: np.ndarray) -> np.ndarray:
            return free(points) >= config.motion.free_space_views

        # scattered SfM points: a moved point's nearest neighbour in the other state is a few
        # spacings away even for the right motion; their unit is the clustering radius's
        motion_unit = eps / config.dbscan_eps_voxels if "sfm" in source else unit
        motion_cfg = config.motion
        if "sfm" in source:
            motion_cfg = replace(motion_cfg, turn_margin=motion_cfg.turn_margin_sfm)
        clouds, colors = pc.clouds, pc.colors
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
    return motions, motion_report


_DEFAULT_CONFIG = InitConfig()


def initialize_parts(capture: Capture, config: InitConfig = _DEFAULT_CONFIG) -> InitResult:
    """Initial boxes (base first) and identity motions for a two-state capture (see module doc).

    Raises FitError on empty masks (naming state and view), an empty hull, no moving points, or
    ``num_parts`` larger than the moving clusters found (saying how many were found).
    """
    t_start = time.perf_counter()
    _check_capture(capture, config)
    lo, hi = grid_bounds(capture, config)
    stereo = None
    if wants_stereo(capture, config):  # colour only: seen surfaces keep opened parts apart
        capture, stereo = with_stereo_depth(capture, lo, hi, config)
    source = _resolve_source(capture, config.point_source)
    pc = state_clouds(capture, source, lo, hi, config)
    clouds = pc.clouds
    mc = _motion_cue(pc, config)  # 1-2
    base = _check_base(capture, pc, mc.unit, config)  # 2b
    eps = _dbscan_eps(clouds, mc.unit, source, config)
    cand = _moving_clusters(clouds, mc.moving, eps, config)  # 3
    motion_splits = _split_by_motion(capture, pc, mc, cand, source, eps, config)  # 3b
    chosen, groups, found, splits = _kept_clusters(cand, clouds, mc.moving, config, source)  # 4
    pts, src, _ = cand[chosen]
    boxes, labels, part_states = _part_boxes(
        clouds, mc.moving, pts, src, groups, pc.voxel, config
    )  # 5
    from_stereo = bool(stereo and stereo["used"])
    motions, motion_report = _part_motions(
        capture, pc, labels, boxes, chosen, source, mc.unit, eps, config,
        free_from_depth=not (from_stereo and config.stereo_free_space == "masks"),
        noisy_depth=from_stereo and config.stereo_free_space == "votes",
        center=(lo + hi) / 2,
    )  # 6  # fmt: skip
    diagnostics = {
        "motion_estimate": motion_report,
        "same_base": base,
        "point_source": source,
        "stereo": stereo,
        "bounds": [lo.tolist(), hi.tolist()],
        "voxel_size": pc.voxel,
        "point_spacing": mc.spacing,
        "dbscan_eps": eps,
        "grid": list(pc.hulls[0].occupancy.shape),
        "hull_tolerance": [
            _default_tolerance(len(st.views), config.hull_tolerance) for st in capture.states
        ],
        "n_points": [len(c) for c in clouds],
        "n_reference_points": [len(c) for c in pc.refs],
        "n_hull_voxels": [len(h.points) for h in pc.hulls],
        "n_sfm_points": pc.sfm_counts,
        "motion_threshold": mc.tau,
        "n_moving": [int(m.sum()) for m in mc.moving],
        "clusters_found": found,
        "cluster_splits": splits,
        "motion_splits": motion_splits,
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
        motion_cue=mc.cue,
        diagnostics=diagnostics,
    )
