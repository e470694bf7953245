"""One moving cluster, several rigid motions: the split of touching movable parts by motion.

Parts that touch in a state (two doors over two drawers, all opened) form one DBSCAN cluster of
moving points, and no geometric cut separates them reliably: two stacked drawers pulled out
together are nearly one box. What tells them apart is that each moved by its own rigid motion.
``split_by_motion`` finds those motions one after the other (sequential RANSAC over articulation
hypotheses):

1. The cluster's remaining points X, carried by each candidate motion of their box (the slides
   and hinges of :func:`structuregs.model.motion_candidates.candidate_motions`), land on the
   other state's surface Y or not; a point lands when it is within ``d`` of Y and not in space
   the other state's views saw empty.
2. The candidates that land the most points are refined by a trimmed ICP (correspondences within
   a radius shrinking from 4d to d), and the refined motion that lands the most points wins.
3. Its landed points, kept where they form one connected piece (DBSCAN), are a part's seed when
   they are at least ``min_points`` and ``min_share`` of the cluster; they leave X, the points of
   Y they landed on leave Y (each surface point of the other state is explained once: the side
   walls of a drawer turned by 90 deg land on that drawer's own front), and the search repeats
   on the rest, until no motion lands enough of it. Seeds whose motions agree (a door's panel
   landed in two patches) are one.
4. With two seeds or more, every point of the cluster joins the seed it reaches through the
   cluster's neighbour graph, whose radius grows in stages up to eps (the side walls of a
   pulled-out drawer, which land nowhere because they end up inside the cabinet, join the
   drawer front they are attached to, not the drawer above them). A piece whose motion puts
   more than ``max_free`` of it where the other state's views saw empty space is dropped and
   its points join the others.

A single part yields one seed (its motion lands most of it; what is left lands nowhere as a
whole), so the cluster stays as it is.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from structuregs.model.box_fit import fit_box
from structuregs.model.motion_init import PRISMATIC_MAX_DEG, _angle_deg, _Scorer
from structuregs.model.types import RigidMotion


@dataclass(frozen=True)
class MotionSplitConfig:
    """Options of the split of a moving cluster by motion (``init.motion_split.*``).

    mode: "auto" splits a cluster that several motions explain, "off" never.
    min_share: a piece needs at least this share of the cluster's points landed by its motion.
    top_k: candidates refined by ICP per search.
    icp_iters: ICP iterations per refined candidate.
    max_points: the cluster's points are subsampled to at most this many for the search.
    max_parts: at most this many pieces per cluster.
    max_views: the seen-empty test uses at most this many of the other state's views.
    refits: times the winning motion is refitted to its largest connected landed piece.
    min_relative: a seed needs at least this share of the largest seed's landed points.
    max_free: a piece whose motion puts more than this share of it in seen-empty space is no
        piece (its points join the others).
    merge_ratio: two pieces are one when one motion refitted to both lands at least this share
        of what each one's own motion lands of it.
    small_turn_deg / turn_advantage: a refined turn below ``small_turn_deg`` wins over the best
        slide only when it lands ``turn_advantage`` times as many points.
    """

    mode: str = "auto"
    min_share: float = 0.05
    top_k: int = 6
    icp_iters: int = 25
    max_points: int = 2500
    max_parts: int = 8
    max_views: int = 30
    refits: int = 5
    small_turn_deg: float = 15.0
    merge_ratio: float = 0.7
    min_relative: float = 0.35
    max_free: float = 0.1
    turn_advantage: float = 1.5

    def __post_init__(self) -> None:
        if self.mode not in ("auto", "off"):
            raise ValueError(f"init.motion_split.mode must be 'auto' or 'off', got {self.mode!r}")
        if not 0 < self.min_share < 1:
            raise ValueError(f"init.motion_split.min_share must be in (0, 1), got {self.min_share}")


@dataclass
class MotionPiece:
    """One rigid piece of a cluster: its point indices (into the cluster) and motion."""

    index: np.ndarray
    motion: RigidMotion
    landed: int


class _Lander:
    """Which points of X a motion lands on Y (near Y, not in seen-empty space)."""

    def __init__(
        self, Y: np.ndarray, d: float, free_space: Callable[[np.ndarray], np.ndarray] | None
    ) -> None:
        from scipy.spatial import cKDTree

        self.tree, self.Y, self.d, self.free = cKDTree(Y), Y, d, free_space

    def landed(self, X: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
        moved = X @ R.T + t
        ok = self.tree.query(moved, distance_upper_bound=self.d)[0] < self.d
        if self.free is not None and ok.any():
            ok[ok] = ~np.asarray(self.free(moved[ok]), bool)
        return ok

    def _scorer(self, X: np.ndarray) -> _Scorer:
        """The motion estimate's ICP on X against Y (no moved points of Y to explain)."""
        return _Scorer(X, self.Y, np.zeros((0, 3)), self.d, treeY=self.tree)

    def icp_translation(self, X: np.ndarray, t: np.ndarray, iters: int) -> np.ndarray:
        return self._scorer(X).icp_translation(t, iters)

    def refine(self, X: np.ndarray, R: np.ndarray, t: np.ndarray, iters: int):
        """ICP from (R, t): translation only from a slide; a turn that ends below the joint-type
        threshold (structuregs.articulate's 5 deg) is refitted as a slide."""
        if _angle_deg(R) < 1e-9:
            return np.eye(3), self.icp_translation(X, t, iters)
        R, t = self.icp(X, R, t, iters)
        if _angle_deg(R) < PRISMATIC_MAX_DEG:
            return np.eye(3), self.icp_translation(X, t, iters)
        return R, t

    def icp(self, X: np.ndarray, R: np.ndarray, t: np.ndarray, iters: int):
        return self._scorer(X).icp(R, t, iters)


def _candidates(points: np.ndarray) -> tuple[list[tuple[np.ndarray, np.ndarray]], int]:
    import torch

    from structuregs.model.motion_candidates import candidate_motions
    from structuregs.model.motion_init import _slides

    box = fit_box(points, 0.0)
    cands = [
        (R.numpy(), t.numpy())
        for R, t in candidate_motions(
            torch.tensor(box.center), torch.tensor(box.rotation), torch.tensor(box.half_extents)
        )
    ]
    slides = [(np.eye(3), t) for t in _slides(box, 2.0)]
    hinged = [c for c in cands if _angle_deg(c[0]) > 1e-9]
    return hinged + [c for c in cands if _angle_deg(c[0]) <= 1e-9] + slides, len(hinged)


def _largest_component(points: np.ndarray, eps: float, min_samples: int) -> np.ndarray:
    from structuregs.model.clusters import _clusters_by_size, _dbscan

    groups = _clusters_by_size(_dbscan(points, eps, min_samples))
    return groups[0] if groups else np.zeros(0, dtype=np.int64)


def _surroundings_free(
    P: np.ndarray, scored: tuple, eps: float, min_samples: int, free_space: Callable
) -> float:
    """Share of the points within eps of a motion's largest landed piece (that piece
    included) that the motion puts in seen-empty space."""
    from scipy.spatial import cKDTree

    R, t, ok = scored
    if not ok.any():
        return 1.0
    comp = np.nonzero(ok)[0][_largest_component(P[ok], eps, min_samples)]
    if len(comp) == 0:
        return 1.0
    near = cKDTree(P[comp]).query(P, distance_upper_bound=eps)[0] < eps
    return float(np.mean(free_space(P[near] @ R.T + t)))


def _grow(
    points: np.ndarray,
    seeds: list[np.ndarray],
    eps: float,
    stages: tuple[float, ...] = (0.4, 0.6, 0.8, 1.0),
) -> np.ndarray:
    """Label of every point: the seed it reaches through the neighbour graph, the graph's radius
    growing by ``stages`` (shares of eps) so that a point joins the piece it touches most
    closely (two stacked drawers' side walls 2 cm apart: each wall joins its own front through
    itself before the other drawer's wall reaches it across the gap); ties by seed order.
    Points no seed reaches take the nearest seed point's label."""
    from collections import deque

    from scipy.spatial import cKDTree

    n = len(points)
    label = np.full(n, -1, dtype=np.int64)
    for k, s in enumerate(seeds):
        free = s[label[s] < 0]
        label[free] = k
    tree = cKDTree(points)
    for share in stages:
        queue: deque = deque(int(i) for i in np.nonzero(label >= 0)[0])
        neighbours = tree.query_ball_point(points, share * eps)
        while queue:
            i = queue.popleft()
            for j in neighbours[i]:
                if label[j] < 0:
                    label[j] = label[i]
                    queue.append(j)
    if (label < 0).any():
        seeded = np.nonzero(label >= 0)[0]
        _, near = cKDTree(points[seeded]).query(points[label < 0])
        label[label < 0] = label[seeded[near]]
    return label


def _merge_alike(
    X: np.ndarray,
    seeds: list[np.ndarray],
    motions: list[RigidMotion],
    lander: _Lander,
    ratio: float,
    iters: int,
) -> tuple[list[np.ndarray], list[RigidMotion]]:
    """Seeds that one motion lands together about as well as each one's own motion lands it (at
    least ``ratio`` as many points of each, at half the landing distance) are one part that
    landed in two unconnected patches (a tall door's panel cut by its handle): merged. A flat
    patch leaves its motion free in its own plane, so the two patches' own motions need not
    agree; the test refits one motion to both. Two drawers pulled out 3 cm apart do not pass:
    one slide between them misses both fronts by half of it."""
    seeds, motions = list(seeds), list(motions)
    tight = _Lander(lander.Y, 0.5 * lander.d, lander.free)

    def landed(k: int, R: np.ndarray, t: np.ndarray) -> int:
        return int(tight.landed(X[seeds[k]], R, t).sum())

    merged = True
    while merged and len(seeds) > 1:
        merged = False
        for a, b in itertools.combinations(range(len(seeds)), 2):
            slide = [_angle_deg(motions[k].R) < 1e-9 for k in (a, b)]
            if slide[0] != slide[1]:  # a slide and a turn are two joints
                continue
            own = [landed(a, motions[a].R, motions[a].t), landed(b, motions[b].R, motions[b].t)]
            union = X[np.concatenate([seeds[a], seeds[b]])]
            for m in (motions[a], motions[b]):
                R, t = lander.refine(union, m.R, m.t, iters)
                if (_angle_deg(R) < 1e-9) != slide[0]:
                    continue
                if landed(a, R, t) >= ratio * own[0] and landed(b, R, t) >= ratio * own[1]:
                    seeds[a] = np.concatenate([seeds[a], seeds[b]])
                    motions[a] = RigidMotion(R=R, t=t)
                    del seeds[b], motions[b]
                    merged = True
                    break
            if merged:
                break
    return seeds, motions


def split_by_motion(
    X: np.ndarray,
    Y: np.ndarray,
    d: float,
    eps: float,
    min_points: int,
    cfg: MotionSplitConfig = MotionSplitConfig(),
    free_space: Callable[[np.ndarray], np.ndarray] | None = None,
    min_samples: int = 5,
    seed: int = 0,
) -> tuple[list[MotionPiece], list[dict]]:
    """The rigid pieces of the moving cluster X (one state's points) against the other state's
    surface Y: ``d`` the landing distance, ``eps`` the cluster's neighbour radius. Returns the
    pieces (one covering all of X when a single motion explains it, none when no motion lands
    enough) and a report of each search."""
    rng = np.random.default_rng(seed)
    n = len(X)
    sub = np.arange(n) if n <= cfg.max_points else np.sort(rng.choice(n, cfg.max_points, False))
    Xs = X[sub]
    lander = all_targets = _Lander(Y, d, free_space)
    need = max(min_points, int(np.ceil(cfg.min_share * len(Xs))))
    remaining = np.ones(len(Xs), dtype=bool)
    seeds: list[np.ndarray] = []
    motions: list[RigidMotion] = []
    report: list[dict] = []
    while remaining.sum() >= need and len(seeds) < cfg.max_parts:
        idx = np.nonzero(remaining)[0]
        P = Xs[idx]
        cands, n_hinged = _candidates(P)
        counts = np.array([int(lander.landed(P, R, t).sum()) for R, t in cands])
        order = np.argsort(-counts, kind="stable")[: cfg.top_k]
        slide_ids = [i for i in np.argsort(-counts, kind="stable") if i >= n_hinged][: cfg.top_k]
        refined = [lander.refine(P, cands[c][0], cands[c][1], cfg.icp_iters) for c in order]
        refined += [
            (np.eye(3), lander.icp_translation(P, cands[c][1], cfg.icp_iters)) for c in slide_ids
        ]
        scored = [(R, t, lander.landed(P, R, t)) for R, t in refined]
        if free_space is not None:
            # the motion must also carry the landed points' surroundings where the other
            # state's views allow matter (a drawer turned by 70 deg onto the cabinet's front
            # lands as many points as its slide, but swings its sides into the open room)
            scored = [
                x
                for x in scored
                if _surroundings_free(P, x, eps, min_samples, free_space) <= cfg.max_free
            ]
        if not scored:
            break
        # a small turn that beats every slide only a little is two slides averaged (two drawers
        # pulled out by different amounts): a slide is taken unless the turn is clearly better
        slides = [x for x in scored if _angle_deg(x[0]) < 1e-9]
        best_slide = max(slides, key=lambda x: x[2].sum()) if slides else None
        best = max(scored, key=lambda x: x[2].sum())
        if (
            best_slide is not None
            and _angle_deg(best[0]) < cfg.small_turn_deg
            and best[2].sum() < cfg.turn_advantage * best_slide[2].sum()
        ):
            best = best_slide
        R, t, ok = best
        # the landed points may mix parts that moved alike (two drawers pulled out by 15 and
        # 12 cm both land half-way under a 13-cm slide): refit the motion to the largest
        # connected piece of them alone, and repeat while that piece grows
        comp = _largest_component(P[ok], eps, min_samples) if ok.any() else np.zeros(0, int)
        for _ in range(cfg.refits):
            if len(comp) < 6:
                break
            sel = np.nonzero(ok)[0][comp]
            R2, t2 = lander.refine(P[sel], R, t, cfg.icp_iters)
            ok2 = lander.landed(P, R2, t2)
            comp2 = _largest_component(P[ok2], eps, min_samples) if ok2.any() else comp[:0]
            if len(comp2) <= len(comp):
                break
            R, t, ok, comp = R2, t2, ok2, comp2
        piece = idx[np.nonzero(ok)[0][comp]]
        angle = float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))
        entry = {
            "landed": int(len(piece)),
            "remaining": int(len(idx)),
            "rotation_deg": round(angle, 2),
            "translation": np.round(t, 4).tolist(),
        }
        report.append(entry)
        if len(piece) < need:
            entry["accepted"] = False
            break
        entry["accepted"] = True
        seeds.append(piece)
        motions.append(RigidMotion(R=R, t=t))
        remaining[piece] = False
        # each target point is explained once: what this piece landed on is no longer there
        # for the next (a drawer's side wall turned by 90 deg lands on the drawer's own front)
        from scipy.spatial import cKDTree

        near = cKDTree(Xs[piece] @ R.T + t).query(lander.Y, distance_upper_bound=d)[0] < d
        if near.all():
            break
        lander = _Lander(lander.Y[~near], d, free_space)
    if not seeds:
        return [], report
    # a seed far smaller than the largest is a patch of a part whose own motion missed it
    # (small faces of a box turned onto another front), not a part
    landed = [len(x) for x in seeds]
    keep = [k for k in range(len(seeds)) if landed[k] >= cfg.min_relative * max(landed)]
    if len(keep) < len(seeds):
        report.append({"dropped_small": [k for k in range(len(seeds)) if k not in keep]})
        seeds, motions = [seeds[k] for k in keep], [motions[k] for k in keep]
    seeds, motions = _merge_alike(Xs, seeds, motions, all_targets, cfg.merge_ratio, cfg.icp_iters)
    label_sub = _grow(Xs, seeds, eps)
    # a piece's motion must carry the whole grown piece where the other state's views allow
    # matter: a seed whose motion puts more than max_free of its piece in seen-empty space
    # landed by chance (a stapler lever's far end, turned by 104 deg), and its points join
    # the other pieces
    while free_space is not None and len(seeds) > 1:
        share = [
            float(np.mean(free_space(motions[k].apply(Xs[label_sub == k]))))
            if (label_sub == k).any()
            else 1.0
            for k in range(len(seeds))
        ]
        worst = int(np.argmax(share))
        if share[worst] <= cfg.max_free:
            break
        report.append({"dropped": worst, "free": round(share[worst], 4)})
        del seeds[worst], motions[worst]
        label_sub = _grow(Xs, seeds, eps)
    if len(sub) < n:  # the points left out of the search take their nearest searched point's
        from scipy.spatial import cKDTree

        label = label_sub[cKDTree(Xs).query(X)[1]]
    else:
        label = label_sub
    pieces = [
        MotionPiece(index=np.nonzero(label == k)[0], motion=m, landed=len(s))
        for k, (s, m) in enumerate(zip(seeds, motions, strict=True))
    ]
    return [p for p in pieces if len(p.index) >= min_points], report


__all__ = ["MotionPiece", "MotionSplitConfig", "split_by_motion"]
