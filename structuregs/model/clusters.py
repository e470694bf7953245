"""Clusters of moving points: DBSCAN, largest first, and the cut of a merged cluster in two."""

from __future__ import annotations

import numpy as np

from structuregs.model.box_fit import fit_box

SFM_EPS_FACTOR = 1.5
"""With SfM points, DBSCAN's eps is at least this times the median distance of a point to its
``dbscan_min_samples``-th neighbour (builtin drawer/two_door and PartNet 40147 with 3000 points
per state: 1.0 split a drawer's sides into two clusters; 1.5, 2 and 3 gave the same boxes)."""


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
# the same for clusters of depth points (surfaces seen, not a hull's volume): PartNet 40147's
# opened door beside its pulled-out drawer, seen by stereo from colour alone, needs 74%; builtin
# cabinet4's two stacked drawers pulled out together (one part to a box cut) need 80%
SPLIT_MAX_VOLUME_RATIO_DEPTH = 0.76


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
    points: np.ndarray,
    groups: list[np.ndarray],
    needed: int,
    min_points: int,
    log: list,
    max_ratio: float = SPLIT_MAX_VOLUME_RATIO,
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
        if cut is None or cut[2] > max_ratio:
            tried.add(i)
            continue
        a, b, ratio = cut
        g = groups.pop(i)
        groups += [g[a], g[b]]
        groups.sort(key=lambda x: (-len(x), int(x.min())))
        tried = set()
        log.append(round(ratio, 4))
    return groups
