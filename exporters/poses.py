"""Link poses of an ``ArticulatedAsset`` at joint values, and the poses its range covers.

The scene floor must lie under the object at every pose a user can put it in, not only at
rest: an oven door hinged at its inner bottom edge goes below the rest pose's lowest point
when it opens. ``range_poses`` lists the joint configurations the floor is placed under: the
rest pose, each joint at each limit (others at rest), every corner of the limit box (all
combinations of lower/upper; the checker's "all joints at their lower/upper limits" poses are
two of them; beyond ``MAX_CORNER_JOINTS`` joints only those two) and, for revolute joints,
intermediate angles (the lowest point of a swinging part can lie inside its range).
"""

from __future__ import annotations

import itertools

import numpy as np

from exporters.asset import ArticulatedAsset, Joint

# Beyond this many movable joints the 2^n limit corners are replaced by all-lower/all-upper.
MAX_CORNER_JOINTS = 8
# Angle step (rad) of the revolute sweeps between the limits.
SWEEP_STEP = np.pi / 24


def joint_motion(joint: Joint, q: float) -> np.ndarray:
    """[4, 4] motion of the child frame by joint value ``q`` (rotation about / shift along axis)."""
    T = np.eye(4)
    if joint.type in ("revolute", "continuous"):
        a = np.asarray(joint.axis, float)
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        T[:3, :3] = np.eye(3) + np.sin(q) * K + (1 - np.cos(q)) * (K @ K)
    elif joint.type == "prismatic":
        T[:3, 3] = np.asarray(joint.axis, float) * q
    return T


def link_poses(asset: ArticulatedAsset, q: dict[str, float] | None = None) -> dict[str, np.ndarray]:
    """Pose [4, 4] of every link frame in the root frame at joint values ``q`` (default 0)."""
    q = q or {}
    poses = {asset.root: np.eye(4)}
    for name in asset.ordered_links():
        for j in asset.child_joints(name):
            poses[j.child] = poses[name] @ j.origin @ joint_motion(j, q.get(j.name, 0.0))
    return poses


def _range(j: Joint) -> tuple[float, float]:
    if j.limits is not None and j.type in ("revolute", "prismatic"):
        return j.limits.lower, j.limits.upper
    return -np.pi, np.pi  # continuous: a whole turn


def _rest(lo: float, hi: float) -> float:
    return float(np.clip(0.0, lo, hi))


def range_poses(asset: ArticulatedAsset) -> list[dict[str, float]]:
    """Joint configurations covering the asset's range (see the module doc), rest first."""
    movable = [j for j in asset.joints if j.type in ("revolute", "prismatic", "continuous")]
    ranges = {j.name: _range(j) for j in movable}
    rest = {n: _rest(lo, hi) for n, (lo, hi) in ranges.items()}
    out = [dict(rest)]
    for j in movable:
        lo, hi = ranges[j.name]
        values = [lo, hi]
        if j.type != "prismatic":
            n = max(2, int(np.ceil((hi - lo) / SWEEP_STEP)))
            values = list(np.linspace(lo, hi, n + 1))
        out += [{**rest, j.name: float(v)} for v in values]
    if len(movable) > 1:
        if len(movable) <= MAX_CORNER_JOINTS:
            for corner in itertools.product((0, 1), repeat=len(movable)):
                out.append({j.name: ranges[j.name][k] for j, k in zip(movable, corner)})
        else:
            for k in (0, 1):
                out.append({j.name: ranges[j.name][k] for j in movable})
    return out


def _hull_vertices(v: np.ndarray) -> np.ndarray:
    """The points of ``v`` on its convex hull: the lowest point of a rigid motion of ``v`` is one."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        return v[ConvexHull(v).vertices]
    except (QhullError, ValueError):  # flat or too few points: keep them all
        return v


def lowest_point(asset: ArticulatedAsset, poses: list[dict[str, float]] | None = None) -> float:
    """Lowest z (root frame) of the collision hulls (visuals where a link has none) over ``poses``
    (default: ``range_poses``); 0 for an asset without geometry."""
    pts = {}
    for link in asset.links:
        meshes = link.collisions or link.visuals
        if meshes:
            pts[link.name] = _hull_vertices(
                np.concatenate([np.asarray(m.vertices, float) for m in meshes])
            )
    if not pts:
        return 0.0
    zs = []
    for q in poses if poses is not None else range_poses(asset):
        T = link_poses(asset, q)
        for name, v in pts.items():
            zs.append(float((v @ T[name][:3, :3].T + T[name][:3, 3])[:, 2].min()))
    return min(zs)
