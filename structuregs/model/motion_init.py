"""Initial part motions T1 from the initialization's two point clouds (our addition to the paper).

The paper starts every T1 at the identity. A part whose motion is large (a door opened 45 deg,
a drawer pulled out 30 cm) then has to find it by gradient descent on renders, which fails when
the part is thin or its renders are still poor (see structuregs.train.motion_search). When the
initialization has surface points of both states (depth maps), the motion can instead be
measured on the points: part k's cluster X (in the state its box was fitted in) must, moved by
T, land on the other state's surface Y and explain the points of Y that moved (U: the other
state's points with a motion cue above the threshold).

    score(T) = 1 - 1/2 [ mean min(|T X - Y|, d) + mean min(|U - T X|, d) ] / d

(1: every point lands on the other surface and every moved point of it is explained; 0: none
within d; nearest-neighbour distances, truncated at d so that outliers do not dominate).

Candidates: the fixed set of slides and hinges of ``candidate_motions`` (box axes, box edges and
lines beyond them, 15-degree steps), each scored; the best ``top_k`` of each part are refined by
ICP (point-to-point, correspondences both ways: T X -> Y and U -> T X, within a radius that
shrinks from 4d to d). Then one refined motion per part is chosen *jointly*: the combination
maximizing the mean of the parts' landing terms plus how well the moved parts together explain
U (each point of U by its nearest moved part), so that two doors do not both claim the same
closed door (a double-door cabinet). d = 2 x the point spacing.

A part's estimate is kept only where it lands on the other surface (its landing term >=
``min_score``) and the combination explains the motion (joint score >= ``min_score``), or,
where the other state has no moving points to explain, its landing term is at least
``min_landing_alone``;
otherwise T1 stays the identity and the trainer's render-based search (when on) handles that
part.

Joint type: where only the landing term is scored, a turn (at least ``PRISMATIC_MAX_DEG``) is
accepted only when it beats the best slide's landing by ``turn_margin``. The slide is searched
apart from the candidates (along the box axes up to ``slide_reach`` box lengths, then ICP with
the rotation held at the identity) and joins the part's options: hinge candidates outnumber
slides among the best scored, and a drawer may be pulled out further than its box is long.
gensim2 drawer 20453 (100 views at 96 px, depth; a slide of 0.288 m) lands 0.746 turned by
94 deg onto the cabinet's side and 0.588 slid: refused (it was accepted as a revolute joint).

Free space: with the other state's views at hand (``free_space``, from
structuregs.model.visual_hull.FreeSpace), a moved point that at least two of them see past
(it projects onto background, or in front of the surface they saw) is in seen-empty space. A
motion that puts more than ``max_free`` of the part there is inconsistent: it ranks after every
consistent one, among the candidates and in the joint choice, and is never accepted. On
the five PartNet objects of the benchmark the right motions put at most 1 % there (own
surface points of a state: 0.5 %); it refused, for example, 40147 door turns of 120 deg onto the
cabinet's top (13-14 %). It does not catch a part turned flat onto a surface that is there in
both states (gensim2 drawer 20453's 83-deg turn onto the cabinet's side: 0.3 %).

Colour: with the depth points' colours, each refined option also gets the mean RGB difference
between its landed points and their neighbours in the other state, and the joint choice takes
the landing term less ``color_weight`` times it. A flat door turned by 180 deg minus its opening
lands where the closed door is as well as the closing turn does, but with its inner face out:
PartNet 40147 with 10 views, 134 deg (landing 0.798, colour 0.16) against 44 deg (0.792, 0.027).
Acceptance is judged on the geometric score alone.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from structuregs.model.types import OrientedBox, RigidMotion


@dataclass(frozen=True)
class MotionInitConfig:
    top_k: int = 8
    icp_iters: int = 30
    inlier_units: float = 2.0
    """d = inlier_units x the point spacing"""
    min_score: float = 0.5
    min_moving_points: int = 30
    min_landing_alone: float = 0.7
    """When the other state has fewer than ``min_moving_points`` moving points (a part that ends
    inside the other state's hull: a drawer pushed flush, a door closed into the wedge its open
    state's hull fills), only the landing term can be scored, and a motion needs a landing term
    of at least this: the right door and drawer motions of PartNet 40147 landed at 0.77 and 0.84.
    It is not enough for gensim2 drawer 20453, whose drawer turned about 90 deg onto the
    cabinet landed at 0.60 on one set of training views and at 0.76 on another (open)."""
    color_weight: float = 1.0
    """With point colours (depth points), the joint choice takes each option's landing term
    less this times the mean colour difference (RGB in [0, 1]) between its landed points and
    their neighbours. A flat door flipped over lands as well as the door closed, but shows its
    inner face where the outer one was: on 40147 with 10 views 134 deg at landing 0.798 and
    colour 0.16 against 44 deg at 0.792 and 0.027."""
    free_space_pixels: int = 2
    """Slack of the seen-empty test in pixels (silhouette edges, grazing surfaces): the least."""
    free_space_slack_units: float = 1.0
    """The seen-empty test's slack is also at least this many point spacings, in pixels at the
    object's distance from each camera, so that it asks the same accuracy of a moved point at
    every image size (0: pixels only). At 160 px a point spacing is about 1.5 px, so the slack
    stays at ``free_space_pixels``; at 800 px it is about 5.5 px, and with two pixels the
    built-in two door's doors, measured 1 deg from their true axes, were refused with 15-19 %
    of them on seen-empty pixels."""
    free_space_views: int = 2
    """A moved point is in seen-empty space when at least this many views of the other state see
    past it (background, or a surface more than d behind it)."""
    max_free: float = 0.1
    """A motion is refused when more than this fraction of the moved points is in seen-empty
    space: the moved part must land where the other state's views allow matter."""
    turn_margin: float = 0.25
    """Where only the landing term can be scored (the other state has fewer than
    ``min_moving_points`` moving points), a turn (rotation of at least ``PRISMATIC_MAX_DEG``) is
    refused unless its landing term beats the best slide's by at least this. A turn has twice a
    slide's freedom and finds some surface to land on more easily: gensim2 drawer 20453's drawer
    (slid out 0.288 m) lands 0.746 turned by 94 deg onto the cabinet's side, 0.158 above the
    best slide; the right turn judged this way on the benchmark objects (microwave 7304) lands
    0.79 with no consistent slide. Where moving points are explained too, the joint score
    decides (the built-in two door's accepted turn beats the best slide by 0.50 there)."""
    turn_margin_sfm: float = 0.0
    """``turn_margin`` for scattered SfM points (``structuregs.model.init`` passes it for the
    "sfm" sources): every landing is lower on them, and the built-in two door's right turns beat
    the best slide by only 0.14-0.17 (3000 points per state), as little as 20453's wrong turn on
    depth points; so no margin is asked there."""
    slide_reach: float = 2.0
    """The slides tried as the prismatic alternative reach this many times the box's longest
    extent along each box axis (a drawer pulled out further than its box is long)."""
    max_points: int = 4000
    """Subsample X, Y and U to at most this many points (seeded)."""
    seed: int = 0


def _kabsch(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R, t minimizing sum |R a + t - b|^2 (a, b [N, 3] paired)."""
    ca, cb = a.mean(0), b.mean(0)
    H = (a - ca).T @ (b - cb)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, cb - R @ ca


def _inconsistency(free: float, cfg: MotionInitConfig) -> float:
    return 0.0 if free <= cfg.max_free else 1.0 + free


def _landing(opt: dict, cfg: MotionInitConfig, with_color: bool = True) -> float:
    """An option's landing term in the joint choice: less its colour mismatch (``with_color``)
    and its seen-empty inconsistency."""
    color = (opt.get("color") or 0.0) if with_color else 0.0
    return opt["inlier"] - cfg.color_weight * color - _inconsistency(opt["free"], cfg)


PRISMATIC_MAX_DEG = 5.0  # the joint-type rule of structuregs.articulate: a smaller turn is a slide
SLIDE_STEPS = 16  # slides per direction for the prismatic alternative
SLIDE_REFINED = 4  # of which the best this many are refined (translation-only ICP)


def _slides(box: OrientedBox, reach: float) -> list[np.ndarray]:
    """Translations along the box axes, both signs, up to ``reach`` x the longest extent."""
    longest = 2.0 * float(np.max(box.half_extents))
    steps = np.arange(1, SLIDE_STEPS + 1) / SLIDE_STEPS * reach * longest
    return [sign * box.rotation[:, i] * f for i in range(3) for sign in (1.0, -1.0) for f in steps]


def _angle_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


def _subsample_index(n: int, k: int, rng: np.random.Generator) -> np.ndarray:
    return np.arange(n) if n <= k else rng.choice(n, k, replace=False)


def _subsample(p: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    return p if len(p) <= n else p[rng.choice(len(p), n, replace=False)]


def _truncated(dist: np.ndarray, d: float) -> np.ndarray:
    return np.minimum(dist, d) / d


class _Scorer:
    def __init__(self, X: np.ndarray, Y: np.ndarray, U: np.ndarray, d: float, treeY=None) -> None:
        """``treeY``: a cKDTree of Y already built (else one is built)."""
        from scipy.spatial import cKDTree

        self.X, self.Y, self.U, self.d = X, Y, U, d
        self.treeY = treeY if treeY is not None else cKDTree(Y)

    def score(self, R: np.ndarray, t: np.ndarray) -> float:
        from scipy.spatial import cKDTree

        moved = self.X @ R.T + t
        a = 1.0 - float(
            _truncated(self.treeY.query(moved, distance_upper_bound=self.d)[0], self.d).mean()
        )
        if len(self.U) == 0:
            return a
        b = 1.0 - float(
            _truncated(cKDTree(moved).query(self.U, distance_upper_bound=self.d)[0], self.d).mean()
        )
        return 0.5 * (a + b)

    def icp(self, R: np.ndarray, t: np.ndarray, iters: int) -> tuple[np.ndarray, np.ndarray]:
        from scipy.spatial import cKDTree

        for it in range(iters):
            r = self.d * (4.0 - 3.0 * it / max(1, iters - 1))
            moved = self.X @ R.T + t
            dist, j = self.treeY.query(moved, distance_upper_bound=r)
            ok = dist < r
            src, dst = [self.X[ok]], [self.Y[j[ok]]]
            if len(self.U):
                dist2, i2 = cKDTree(moved).query(self.U, distance_upper_bound=r)
                ok2 = dist2 < r
                src.append(self.X[i2[ok2]])
                dst.append(self.U[ok2])
            a, b = np.concatenate(src), np.concatenate(dst)
            if len(a) < 6:
                break
            R, t = _kabsch(a, b)
        return R, t

    def icp_translation(self, t: np.ndarray, iters: int) -> np.ndarray:
        """ICP with the rotation held at the identity (the best slide near ``t``)."""
        from scipy.spatial import cKDTree

        for it in range(iters):
            r = self.d * (4.0 - 3.0 * it / max(1, iters - 1))
            moved = self.X + t
            dist, j = self.treeY.query(moved, distance_upper_bound=r)
            ok = dist < r
            steps = [self.Y[j[ok]] - self.X[ok]]
            if len(self.U):
                dist2, i2 = cKDTree(moved).query(self.U, distance_upper_bound=r)
                ok2 = dist2 < r
                steps.append(self.U[ok2] - self.X[i2[ok2]])
            step = np.concatenate(steps)
            if len(step) < 3:
                break
            t = step.mean(0)
        return t


def _option(
    sc: _Scorer, colors: tuple, free_space, R: np.ndarray, t: np.ndarray, n: int, s0: float
) -> dict:
    """A refined motion of a part (the scorer's X) with its landing, moving-point, seen-empty and
    colour terms; ``colors`` = (colours of X, colours of Y) or (None, None)."""
    from scipy.spatial import cKDTree

    CX, CY = colors
    d = sc.d
    moved = sc.X @ R.T + t
    dist, j = sc.treeY.query(moved, distance_upper_bound=d)
    du = (
        _truncated(cKDTree(moved).query(sc.U, distance_upper_bound=d)[0], d)
        if len(sc.U)
        else np.zeros(0)
    )
    ok = dist < d
    return {
        "R": R,
        "t": t,
        "inlier": 1.0 - float(_truncated(dist, d).mean()),
        "du": du,
        "candidate": n,
        "candidate_score": s0,
        "free": float(np.mean(free_space(moved))) if free_space is not None else 0.0,
        "color": float(np.abs(CX[ok] - CY[j[ok]]).mean()) if CX is not None and ok.any() else None,
    }


def estimate_motions(
    clouds: tuple[np.ndarray, np.ndarray],
    labels: tuple[np.ndarray, np.ndarray],
    boxes: list[OrientedBox],
    moving_state: int,
    spacing: float,
    cfg: MotionInitConfig = MotionInitConfig(),
    free_space: Callable[[np.ndarray], np.ndarray] | None = None,
    colors: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[list[RigidMotion], list[dict]]:
    """One motion per box (identity for the base): from the state the boxes were fitted in
    (``moving_state``) to the other state. Returns (motions, per-part report)."""
    import itertools

    import torch

    from structuregs.model.motion_candidates import candidate_motions

    rng = np.random.default_rng(cfg.seed)
    m, o = int(moving_state), 1 - int(moving_state)
    d = cfg.inlier_units * spacing
    iy = _subsample_index(len(clouds[o]), cfg.max_points * 4, rng)
    Y = clouds[o][iy]
    CY = colors[o][iy] if colors is not None else None
    U = _subsample(clouds[o][labels[o] != 0], cfg.max_points, rng)
    # 1. per part: score every candidate, refine the best by ICP
    options: dict[int, list[dict]] = {}
    report: dict[int, dict] = {}
    for k, box in enumerate(boxes[1:], start=1):
        ix = np.nonzero(labels[m] == k)[0]
        ix = ix[_subsample_index(len(ix), cfg.max_points, rng)]
        X = clouds[m][ix]
        CX = colors[m][ix] if colors is not None else None
        if len(X) < 10:
            report[k] = {"part": k, "accepted": False, "reason": f"{len(X)} points"}
            continue
        sc = _Scorer(X, Y, U, d)
        cands = candidate_motions(
            torch.tensor(box.center), torch.tensor(box.rotation), torch.tensor(box.half_extents)
        )

        def ranked(R: np.ndarray, t: np.ndarray, sc: _Scorer = sc, X: np.ndarray = X) -> float:
            # consistent motions (the moved part is not where the other state saw empty space)
            # first, by their score; the others after them
            if free_space is None:
                return sc.score(R, t)
            return sc.score(R, t) - _inconsistency(float(np.mean(free_space(X @ R.T + t))), cfg)

        scored = sorted(
            ((ranked(R.numpy(), t.numpy()), -n) for n, (R, t) in enumerate(cands)), reverse=True
        )

        opts = []
        for s0, neg_n in scored[: cfg.top_k]:  # best first; ties: the earlier (simpler) candidate
            n = -neg_n
            opts.append(
                _option(
                    sc,
                    (CX, CY),
                    free_space,
                    *sc.icp(cands[n][0].numpy(), cands[n][1].numpy(), cfg.icp_iters),
                    n,
                    s0,
                )
            )
        # the best slide, searched further than the candidates go (a drawer pulled out further
        # than its box is long) and refined without rotation: one more option, and the one a
        # turn is judged against (hinge candidates outnumber slides among the best scored)
        slides = _slides(box, cfg.slide_reach)
        ranked_slides = sorted((-ranked(np.eye(3), t), n) for n, t in enumerate(slides))[
            :SLIDE_REFINED
        ]
        refined = [
            _option(
                sc,
                (CX, CY),
                free_space,
                np.eye(3),
                sc.icp_translation(slides[n], cfg.icp_iters),
                -1,
                -s0,
            )
            for s0, n in ranked_slides
        ]
        consistent = [o for o in refined if o["free"] <= cfg.max_free]
        if consistent:
            opts.append(max(consistent, key=lambda o: o["inlier"]))
        options[k] = opts
        report[k] = {
            "part": k,
            "points": len(X),
            "identity_score": round(sc.score(np.eye(3), np.zeros(3)), 4),
            "options": [
                {
                    "rotation_deg": round(_angle_deg(o["R"]), 2),
                    "translation": np.round(o["t"], 4).tolist(),
                    "inlier": round(o["inlier"], 4),
                    "free": round(o["free"], 4),
                    "color": None if o["color"] is None else round(o["color"], 4),
                }
                for o in opts
            ],
        }

    # 2. jointly: the combination whose moved parts land on the other state's surface and
    # together explain its moving points (two doors must not both explain one of them)
    parts = sorted(options)

    def joint(sel: Sequence[int], with_color: bool = True) -> float:
        a = np.mean([_landing(options[k][i], cfg, with_color) for k, i in zip(parts, sel)])
        if not len(U):
            return float(a)
        b = 1.0 - float(np.min([options[k][i]["du"] for k, i in zip(parts, sel)], axis=0).mean())
        return 0.5 * (float(a) + b)

    best_sel: tuple[int, ...] = ()
    if parts:
        sizes = [len(options[k]) for k in parts]
        if int(np.prod(sizes)) <= 4096:
            best_sel = max(itertools.product(*[range(n) for n in sizes]), key=joint)
        else:  # coordinate ascent from each part's best
            sel = [0] * len(parts)
            for _ in range(3):
                for pi in range(len(parts)):
                    sel[pi] = max(
                        range(sizes[pi]), key=lambda i: joint(sel[:pi] + [i] + sel[pi + 1 :])
                    )
            best_sel = tuple(sel)
    # acceptance is judged on the geometry alone (colours only choose among the options)
    total = joint(best_sel, with_color=False) if parts else 0.0

    motions = [RigidMotion.identity()]
    out = []
    chosen = dict(zip(parts, best_sel))
    for k in range(1, len(boxes)):
        r = report[k]
        if k in chosen:
            opt = options[k][chosen[k]]
            R, t = opt["R"], opt["t"]
            if len(U) >= cfg.min_moving_points:
                accepted = opt["inlier"] >= cfg.min_score and total >= cfg.min_score
            else:  # nothing moved into view in the other state: landing alone must be close
                accepted = opt["inlier"] >= cfg.min_landing_alone
            accepted = accepted and opt["free"] <= cfg.max_free
            angle = _angle_deg(R)
            # judged on its landing alone, a turn must land clearly better than the best slide
            other = max(
                [0.0]
                + [
                    o["inlier"]
                    for o in options[k]
                    if _angle_deg(o["R"]) < PRISMATIC_MAX_DEG and o["free"] <= cfg.max_free
                ]
            )
            if angle >= PRISMATIC_MAX_DEG and len(U) < cfg.min_moving_points:
                accepted = accepted and opt["inlier"] >= other + cfg.turn_margin
            r.update(
                {
                    "accepted": bool(accepted),
                    "score": round(total, 4),
                    "inlier": round(opt["inlier"], 4),
                    "free": round(opt["free"], 4),
                    "slide_inlier": round(other, 4),
                    "color": None if opt["color"] is None else round(opt["color"], 4),
                    "candidate": int(opt["candidate"]),
                    "candidate_score": round(opt["candidate_score"], 4),
                    "rotation_deg": round(angle, 2),
                    "translation": np.round(t, 4).tolist(),
                }
            )
            motions.append(RigidMotion(R=R, t=t) if accepted else RigidMotion.identity())
        else:
            motions.append(RigidMotion.identity())
        out.append(r)
    return motions, out


__all__ = ["MotionInitConfig", "estimate_motions"]
