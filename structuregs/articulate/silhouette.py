"""Joint refinement against the capture's silhouettes: what the masks of every view say about a
part's motion, with or without depth.

A part occupies, in each state, space that every view of that state sees as object: carried by
the right joint into the other state it must still project inside that state's masks. The
evidence of a part is two point sets:

- state 0: the part's points (its Gaussians' centers where the fit has them; else the state-0
  visual hull inside the part's box that the state-1 hull leaves empty: a hull is fat where
  few views carve it, and on the built-in laptop those points carried by the true hinge landed
  0.24 px outside the open state's masks on average, against 0.004 px for the Gaussians);
- state 1: the state-1 visual hull inside the part's box carried by the fit's joint, where the
  state-0 hull is empty (the open lid, the pulled-out drawer).

The score of a joint is the mean over both sets and over ``views`` views of the other state of
``max(0, d + margin)`` where d is the signed distance (pixels, bilinear on the mask's signed
distance transform: positive outside, negative inside, truncated at ``cap_px``) at each carried
point's projection: the points are asked to lie ``margin`` inside the masks, so that the score
has one minimum between the part's edges rather than a flat floor of zeros. A flat part sliding
in its own plane (a laptop lid about a hinge moved along the lid) pushes an edge out of the
silhouettes of the views that see that edge, in one state or the other, so the score sees the
slide that a point-to-surface distance forgives. The search is a Nelder-Mead on the joint's
pivot and amount (the parameters of :mod:`structuregs.articulate.refine_search`; the axis too
with ``silhouette_axis``) from the fit's joint (and the depth refinement's, when there is one);
a result is used when it lowers the score by ``min_gain`` (relative) and stays within the bounds
of ``RefineConfig``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.optimize import minimize

from structuregs.articulate.refine_search import _inverse, _JointParams, _moved_box
from structuregs.model.types import OrientedBox, RigidMotion


@dataclass
class MaskViews:
    """Per state: the views' projection matrices [V, 3, 4] (K [R | t]), image sizes [V, 2]
    (height, width) and the signed distance (pixels) of each pixel to the mask's edge (to the
    nearest mask pixel outside it, minus to the nearest background pixel inside it) [V, H, W],
    padded to the state's largest image. ``margin``: pixels added to the distance before it is
    clipped at 0 (a point counts unless it lies that far inside a mask)."""

    views: tuple[
        tuple[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]
    ]
    margin: float = 0.0

    @staticmethod
    def from_masks(
        cameras: Sequence[Sequence], masks: Sequence[Sequence], margin: float = 0.0
    ) -> MaskViews:
        """From per state, its cameras and their [H, W] bool masks; ``margin``: see the
        class."""
        per_state = []
        for cams, ms in zip(cameras, masks, strict=True):
            P = np.stack([np.asarray(c.K, float) @ np.asarray(c.viewmat, float)[:3] for c in cams])
            hw = np.array([np.asarray(m).shape[:2] for m in ms], dtype=np.int64)
            dist = np.full((len(ms), int(hw[:, 0].max()), int(hw[:, 1].max())), 1e6, np.float32)
            for i, m in enumerate(ms):
                h, w = hw[i]
                m = np.asarray(m, bool)
                # signed: pixels to the mask outside it, minus pixels to the background inside
                dist[i, :h, :w] = ndimage.distance_transform_edt(
                    ~m
                ) - ndimage.distance_transform_edt(m)
            per_state.append((P, hw, dist))
        return MaskViews((per_state[0], per_state[1]), margin)

    def outside(self, points: np.ndarray, state: int, cap: float) -> np.ndarray:
        """[V, N] ``max(0, signed distance + margin)`` (pixels, at most ``cap``) of each point's
        projection in each view of ``state``; ``cap`` behind the camera or outside the image."""
        P, hw, dist = self.views[state]
        n = len(points)
        if n == 0:
            return np.zeros((len(P), 0))
        nv = len(P)
        # one matrix product for all views: [N, 3] @ [3, 3V] -> [V, N, 3]
        uvw = np.asarray(points, float) @ P[:, :, :3].reshape(3 * nv, 3).T
        uvw = uvw.reshape(n, nv, 3).transpose(1, 0, 2) + P[:, None, :, 3]
        z = uvw[..., 2]
        front = z > 1e-9
        zs = np.where(front, z, 1.0)
        # pixel centers at +0.5: the distance map's sample (i, j) sits at (j + 0.5, i + 0.5)
        x = uvw[..., 0] / zs - 0.5
        y = uvw[..., 1] / zs - 0.5
        inside = (
            front & (x >= 0) & (y >= 0) & (x < (hw[:, 1, None] - 1)) & (y < (hw[:, 0, None] - 1))
        )
        vi, ni = np.nonzero(inside)
        xs, ys = x[vi, ni], y[vi, ni]
        x0, y0 = np.floor(xs).astype(np.int64), np.floor(ys).astype(np.int64)
        fx, fy = xs - x0, ys - y0
        h, w = dist.shape[1:]
        flat = dist.reshape(-1)
        base = vi * (h * w) + y0 * w + x0
        d = (flat[base] * (1 - fx) + flat[base + 1] * fx) * (1 - fy) + (
            flat[base + w] * (1 - fx) + flat[base + w + 1] * fx
        ) * fy
        out = np.full(x.shape, cap, dtype=np.float64)
        out[vi, ni] = np.clip(d + self.margin, 0.0, cap)
        return out


def mask_views(states: Sequence[Sequence], n_views: int, margin: float = 0.0) -> MaskViews | None:
    """``MaskViews`` of at most ``n_views`` views per state (evenly spread); None when a state
    has no view with an object pixel."""
    cams, masks = [], []
    for views in states:
        chosen = [v for v in _spread(list(views), n_views) if v.mask is not None and v.mask.any()]
        if not chosen:
            return None
        cams.append([v.camera for v in chosen])
        masks.append([v.mask for v in chosen])
    return MaskViews.from_masks(cams, masks, margin)


def _spread(items: list, n: int) -> list:
    if len(items) <= n:
        return items
    return [items[i] for i in np.linspace(0, len(items) - 1, n).round().astype(int)]


def silhouette_score(
    masks: MaskViews, src: Sequence[np.ndarray], m: RigidMotion, cap: float
) -> float:
    """Mean truncated distance (pixels) of the state-0 points ``src[0]`` carried by ``m`` to the
    state-1 masks and of the state-1 points ``src[1]`` carried back to the state-0 masks; each
    set that has points weighs the same."""
    parts = []
    for s, mm in ((0, m), (1, _inverse(m))):
        if len(src[s]) == 0:
            continue
        parts.append(float(masks.outside(mm.apply(src[s]), 1 - s, cap).mean()))
    return float(np.mean(parts)) if parts else math.nan


@dataclass
class StateHulls:
    """Both states' visual hulls on one grid: occupancy, the grid's origin and voxel size."""

    occupancy: tuple[np.ndarray, np.ndarray]
    origin: np.ndarray
    voxel: float

    def only_in(self, state: int, dilate: int = 1) -> np.ndarray:
        """[M, 3] centers of the voxels occupied in ``state`` and farther than ``dilate`` voxels
        from the other state's hull."""
        other = self.occupancy[1 - state]
        if dilate > 0:
            other = ndimage.binary_dilation(other, iterations=dilate)
        ijk = np.argwhere(self.occupancy[state] & ~other)
        return self.origin + self.voxel * ijk


def state_hulls(
    states: Sequence[Sequence], lo: np.ndarray, hi: np.ndarray, resolution: int, n_views: int
) -> StateHulls:
    """The visual hull of each state (at most ``n_views`` views, evenly spread) on the grid of
    ``resolution`` voxels along the longest side of [lo, hi]."""
    from structuregs.model.visual_hull import carve

    hulls = [carve(_spread(list(v), n_views), lo, hi, resolution) for v in states]
    return StateHulls(
        occupancy=(hulls[0].occupancy, hulls[1].occupancy),
        origin=hulls[0].origin,
        voxel=hulls[0].voxel_size,
    )


def part_evidence(
    hulls: StateHulls | None,
    box: OrientedBox,
    motion: RigidMotion,
    part_points: np.ndarray | None,
    max_points: int,
    seed: int = 0,
    pad_m: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The state-0 and state-1 point sets of the part whose state-0 box is ``box`` and whose
    fitted motion is ``motion`` (see the module's docstring), each at most ``max_points``; the
    boxes that select the hulls' points are padded by ``pad_m`` (the fit's motion may be a
    centimetre or two off: a tight carried box would cut the part's far edge away)."""
    rng = np.random.default_rng(seed)
    sets: list[list[np.ndarray]] = [[], []]
    if part_points is not None and len(part_points):
        sets[0].append(np.asarray(part_points, float).reshape(-1, 3))
    if hulls is not None:
        pad = max(hulls.voxel, pad_m)
        for s, b in ((0, box), (1, _moved_box(box, motion))):
            if s == 0 and sets[0]:
                continue  # the part's own points say where it is in state 0
            pts = hulls.only_in(s)
            sets[s].append(pts[b.contains(pts, pad=pad)])
    out = []
    for chunks in sets:
        p = np.concatenate(chunks) if chunks else np.zeros((0, 3))
        if len(p) > max_points:
            p = p[rng.choice(len(p), max_points, replace=False)]
        out.append(p)
    return out[0], out[1]


@dataclass
class SilhouetteResult:
    """The search's outcome: the joint's parameters (``x`` of ``start``), the score at the start
    and at the result (pixels)."""

    x: np.ndarray
    before: float
    after: float


def silhouette_search(
    masks: MaskViews,
    src: Sequence[np.ndarray],
    start: _JointParams,
    starts: Sequence[np.ndarray],
    steps: np.ndarray,
    cap: float,
    evals: int,
    free: Sequence[int] | None = None,
    basis: np.ndarray | None = None,
) -> SilhouetteResult:
    """The parameters among Nelder-Mead searches from each of ``starts`` (parameter vectors of
    ``start``; the first is the reference whose score is ``before``) that give the lowest
    silhouette score. ``steps``: the initial simplex's size per parameter; ``free``: the indices
    of the parameters searched (all by default), the others stay at each start's. ``basis``
    [k, size]: the search runs along its rows only; ``starts``, ``steps`` and the result's
    ``x`` are then coefficients t of the rows (the parameters ``t @ basis``)."""

    idx = np.arange(start.size if basis is None else len(basis))
    if free is not None and basis is None:
        idx = np.asarray(free, dtype=np.int64)

    def full(x: np.ndarray, xv: np.ndarray) -> np.ndarray:
        out = np.array(x, float)
        out[idx] = xv
        return out

    def params(x: np.ndarray) -> np.ndarray:
        return x if basis is None else x @ basis

    x0 = np.asarray(starts[0], float)
    before = silhouette_score(masks, src, start.motion(params(x0)), cap)
    best_x, best = x0, before
    for x in starts:
        x = np.asarray(x, float)

        def score(xv: np.ndarray, x=x) -> float:
            return silhouette_score(masks, src, start.motion(params(full(x, xv))), cap)

        sub = x[idx]
        sol = minimize(
            score,
            sub,
            method="Nelder-Mead",
            options={
                "initial_simplex": np.vstack([sub, sub + np.diag(steps[idx])]),
                "maxfev": evals,
                "xatol": 1e-3 * float(steps[idx].min()),
                "fatol": 1e-4 * cap,
            },
        )
        if sol.fun < best:
            best_x, best = full(x, sol.x), float(sol.fun)
    return SilhouetteResult(x=best_x, before=before, after=best)


@dataclass
class SilhouetteContext:
    """What every joint's silhouette step shares: the masks' distance maps, both states' hulls
    and the object's size (the diagonal of the fit's boxes in both states, m)."""

    masks: MaskViews
    hulls: StateHulls | None
    size: float


def has_masks(states: Sequence[Sequence]) -> bool:
    """Whether every state has a view with an object pixel."""
    return all(any(v.mask is not None and v.mask.any() for v in views) for views in states)


def fit_bounds(fit, pad: float = 0.1) -> tuple[np.ndarray, np.ndarray, float]:
    """The box around ``fit``'s part boxes (a ``FitResult``) in both states, padded by ``pad``
    of its diagonal on each side: its corners and the unpadded diagonal (m)."""
    corners = []
    for p in fit.parts:
        c = p.box.corners()
        corners += [c, p.motion.apply(c)]
    pts = np.concatenate(corners)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    size = float(np.linalg.norm(hi - lo))
    return lo - pad * size, hi + pad * size, size


def silhouette_context(fit, states: Sequence[Sequence], cfg) -> SilhouetteContext | None:
    """The ``SilhouetteContext`` of ``fit`` (a ``FitResult``) and the capture's ``states`` (per
    state, its views) under the ``RefineConfig`` ``cfg``; None without masks."""
    masks = mask_views(states, cfg.silhouette_views, cfg.silhouette_margin_px)
    if masks is None:
        return None
    lo, hi, size = fit_bounds(fit)
    hulls = state_hulls(states, lo, hi, cfg.silhouette_hull_resolution, 2 * cfg.silhouette_views)
    if not (hulls.occupancy[0].any() and hulls.occupancy[1].any()):
        hulls = None  # type: ignore[assignment]
    return SilhouetteContext(masks=masks, hulls=hulls, size=size)


def refine_joint_silhouette(
    masks: MaskViews,
    hulls: StateHulls | None,
    jtype: str,
    fit_motion: RigidMotion,
    joint: tuple[np.ndarray, np.ndarray, float],
    box: OrientedBox,
    object_size: float,
    cfg,
    part_points: np.ndarray | None = None,
    depth_joint: tuple[np.ndarray, np.ndarray, float] | None = None,
    seed: int = 0,
    depth_free: Sequence[dict] | None = None,
) -> tuple[RigidMotion | None, float, float, str]:
    """The joint of type ``jtype`` (``joint`` = (axis, pivot, amount), the fit's) of the part
    whose state-0 box is ``box`` and fitted motion ``fit_motion``, refined against the masks.
    ``depth_joint``: the depth refinement's joint, when it was used; ``depth_free``: the
    directions of it that the depth does not observe (``Refinement.unobserved``), which the
    silhouettes then decide (:func:`_decide_unobserved`). ``cfg``: the ``RefineConfig``.
    Returns (the motion to use, None to keep the joint as it stands; the score before, the
    score after, what happened)."""
    start = _JointParams(jtype, *joint)
    starts = [np.zeros(start.size)]
    if depth_joint is not None:
        starts.append(_params_of(start, depth_joint))
    ext = max(float(np.linalg.norm(box.half_extents)), 1e-6)
    pos = 0.005 * object_size
    steps = np.array(
        [pos / ext, pos / ext, pos, pos, pos / ext]
        if jtype == "revolute"
        else [pos / ext, pos / ext, pos]
    )
    cap = cfg.silhouette_cap_px
    pad = cfg.silhouette_pad_fraction * object_size
    # the axis stays: the masks' edges place a part, but a hull a voxel fat tilts it; so does a
    # hinge's angle where the depth measured it (the depth leaves a plate's slide free, not its
    # turn)
    free = None if cfg.silhouette_axis else ([2, 3, 4] if jtype == "revolute" else [2])
    if free is not None and jtype == "revolute" and depth_joint is not None:
        free = [2, 3]
    # the evidence is taken where the fit's motion puts the part, then again where the first
    # search put it; each start's search goes on from its own result
    rounds = _rounds(
        hulls,
        box,
        fit_motion,
        part_points,
        cfg,
        seed,
        pad,
        [np.asarray(x, float) for x in starts],
        lambda src, x: silhouette_search(
            masks, src, start, [x], steps, cap, cfg.silhouette_evals, free
        ),
        start.motion,
    )
    if rounds is None:
        return None, math.nan, math.nan, "no points of the part to carry"
    src, results = rounds
    # the scores of the starts on the last evidence
    for r, x in zip(results, starts, strict=True):
        r.before = silhouette_score(masks, src, start.motion(np.asarray(x, float)), cap)
    best = min(results, key=lambda r: r.after)
    chosen = best
    reference = results[-1]  # the depth's joint when there is one, else the fit's
    if depth_joint is not None:
        bar = best.after * (1 + cfg.silhouette_depth_tolerance) + cfg.silhouette_min_px
        if depth_free:
            # the silhouettes decide the directions the depth does not observe first; the
            # depth's joint so moved stands unless they contradict it still
            moved = _decide_unobserved(
                masks,
                hulls,
                start,
                depth_joint,
                depth_free,
                box,
                object_size,
                cfg,
                part_points,
                seed,
            )
            if (moved[2] if moved[0] is not None else moved[1]) <= bar:
                return moved
        if reference.before <= bar:
            return (
                None,
                reference.before,
                reference.before,
                "the depth's joint agrees with the silhouettes",
            )
    before = reference.before
    gain = before - chosen.after
    if not (gain >= cfg.silhouette_min_gain * before and gain >= cfg.silhouette_min_px):
        return None, before, chosen.after, "no better fit to the silhouettes"
    fitted, found = start.unpack(np.zeros(start.size)), start.unpack(chosen.x)
    refused = _beyond_bounds(jtype, fitted, found, box, object_size, cfg)
    if refused:
        return None, before, chosen.after, refused
    what = (
        "the silhouettes contradict the depth's joint"
        if depth_joint is not None
        else f"refined: axis {_angle_deg(fitted[0], found[0]):.2f} deg, shift "
        f"{_shift(jtype, fitted, found, box) * 1000:.1f} mm"
    )
    return start.motion(chosen.x), before, chosen.after, what


def _rounds(
    hulls: StateHulls | None,
    box: OrientedBox,
    motion: RigidMotion,
    part_points: np.ndarray | None,
    cfg,
    seed: int,
    pad: float,
    xs: list[np.ndarray],
    search: Callable[[tuple[np.ndarray, np.ndarray], np.ndarray], SilhouetteResult],
    motion_of: Callable[[np.ndarray], RigidMotion],
) -> tuple[tuple[np.ndarray, np.ndarray], list[SilhouetteResult]] | None:
    """``silhouette_rounds`` rounds of ``search`` (evidence, start -> result) from each of
    ``xs``: the evidence is taken where ``motion`` puts the part, then again where the last
    round's best result (``motion_of`` its ``x``) put it, and each start's search goes on from
    its own result. Returns the last evidence and results; None without points to carry."""
    src: tuple[np.ndarray, np.ndarray] = (np.zeros((0, 3)), np.zeros((0, 3)))
    results: list[SilhouetteResult] = []
    for _ in range(max(cfg.silhouette_rounds, 1)):
        src = part_evidence(hulls, box, motion, part_points, cfg.silhouette_points, seed, pad)
        if min(len(src[0]), len(src[1])) < 10 and len(src[0]) + len(src[1]) < 20:
            return None
        results = [search(src, x) for x in xs]
        xs = [r.x for r in results]
        motion = motion_of(min(results, key=lambda r: r.after).x)
    return src, results


def _angle_deg(u0: np.ndarray, u1: np.ndarray) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(u1 @ u0)))))


def _aligned(fitted: tuple, found: tuple) -> tuple:
    """``found`` (axis, pivot, amount) with its axis on the side of ``fitted``'s."""
    u1, p1, q1 = found
    return (-u1, p1, -q1) if u1 @ fitted[0] < 0 else found


def _shift(jtype: str, fitted: tuple, found: tuple, box: OrientedBox) -> float:
    """How far the joint ``found`` (axis, pivot, amount) is from ``fitted``: the distance
    between the axis lines at the part's box center, or the change of a slide's travel vector."""
    (u0, p0, q0), (u1, p1, q1) = fitted, _aligned(fitted, found)
    if jtype != "revolute":
        return float(np.linalg.norm(q1 * u1 - q0 * u0))
    c = np.asarray(box.center, float)
    return float(np.linalg.norm(p1 + u1 * float(u1 @ (c - p1)) - p0 - u0 * float(u0 @ (c - p0))))


def _beyond_bounds(
    jtype: str, fitted: tuple, found: tuple, box: OrientedBox, object_size: float, cfg
) -> str:
    """Why the joint ``found`` (axis, pivot, amount) of type ``jtype`` is too far from the fit's
    ``fitted`` for the silhouettes to take it (``RefineConfig``'s bounds); empty when within
    them."""
    q0, q1 = fitted[2], _aligned(fitted, found)[2]
    pad = math.radians(2.0) if jtype == "revolute" else 0.01 * object_size
    amount_bound = cfg.max_amount_change * abs(q0) + pad
    axis_change = _angle_deg(fitted[0], found[0])
    shift = _shift(jtype, fitted, found, box)
    if axis_change > cfg.max_axis_change_deg:
        return f"axis moved {axis_change:.2f} deg (bound {cfg.max_axis_change_deg:g})"
    if shift > cfg.max_shift_fraction * object_size:
        return (
            f"moved {shift * 1000:.1f} mm (bound {cfg.max_shift_fraction * object_size * 1000:.1f})"
        )
    if abs(q1 - q0) > amount_bound:
        return f"amount changed by {q1 - q0:.4g} (bound {amount_bound:.4g})"
    return ""


def _decide_unobserved(
    masks: MaskViews,
    hulls: StateHulls | None,
    fitted: _JointParams,
    depth_joint: tuple[np.ndarray, np.ndarray, float],
    free: Sequence[dict],
    box: OrientedBox,
    object_size: float,
    cfg,
    part_points: np.ndarray | None,
    seed: int,
) -> tuple[RigidMotion | None, float, float, str]:
    """The depth's joint ``depth_joint``, which the silhouettes do not contradict as a whole,
    moved along the directions ``free`` that the depth does not observe
    (``Refinement.unobserved``), and only along them, to where the silhouettes put it, when that
    lowers their score by ``silhouette_min_gain`` (and ``silhouette_min_px``). The directions
    the depth measures stay as it measured them: a flat lid's angle and its pivot across the
    lid come from the depth, its slide along the lid from the silhouettes where the depth's
    view of the lid's edges leaves it loose. ``fitted``: the fit's joint (the bounds). Returns
    what :func:`refine_joint_silhouette` returns."""
    jtype = fitted.jtype
    depth = _JointParams(jtype, *depth_joint)
    basis = np.array([_direction_params(depth, d) for d in free])  # [k, size]
    if not cfg.silhouette_axis:
        # the axis stays where the depth put it (see refine_joint_silhouette): of each direction
        # its pivot and amount, and none that is mostly a turn of the axis (a lid's spin in its
        # own plane)
        ext = float(np.linalg.norm(box.half_extents))
        turned = np.array([np.linalg.norm(d["turn"]) * ext for d in free])  # m at the part
        if jtype == "revolute":
            lever = 2.0 * abs(math.sin(depth.q0 / 2.0))
            rest = np.linalg.norm(basis[:, 2:4], axis=1) * lever + np.abs(basis[:, 4]) * ext
        else:
            rest = np.abs(basis[:, 2])
        basis = basis[rest >= turned]
        basis[:, :2] = 0.0
        if len(basis) == 0:
            return None, math.nan, math.nan, "the depth leaves only turns of the axis free"
    cap = cfg.silhouette_cap_px
    pad = cfg.silhouette_pad_fraction * object_size
    # from the depth's joint, and from it put back where the fit had it along those directions
    back = np.linalg.lstsq(basis.T, _params_of(depth, fitted.unpack(np.zeros(fitted.size))))[0]
    ts = [np.zeros(len(basis)), back]
    step = 3.0  # voxels of motion (each basis row moves the part by one)
    rounds = _rounds(
        hulls,
        box,
        depth.motion(np.zeros(depth.size)),
        part_points,
        cfg,
        seed,
        pad,
        ts,
        lambda src, t: silhouette_search(
            masks,
            src,
            depth,
            [t],
            np.full(len(basis), step),
            cap,
            cfg.silhouette_evals,
            basis=basis,
        ),
        lambda t: depth.motion(t @ basis),
    )
    if rounds is None:
        return None, math.nan, math.nan, "no points of the part to carry"
    src, results = rounds
    before = silhouette_score(masks, src, depth.motion(np.zeros(depth.size)), cap)
    best = min(results, key=lambda r: r.after)
    n = len(basis)
    gain = before - best.after
    if not (gain >= cfg.silhouette_min_gain * before and gain >= cfg.silhouette_min_px):
        return (
            None,
            before,
            before,
            "the depth's joint agrees with the silhouettes, also along the "
            f"{n} direction(s) the depth does not observe",
        )
    found = depth.unpack(best.x @ basis)
    refused = _beyond_bounds(
        jtype, fitted.unpack(np.zeros(fitted.size)), found, box, object_size, cfg
    )
    if refused:
        return None, before, best.after, refused
    moved = _shift(jtype, depth.unpack(np.zeros(depth.size)), found, box)
    return (
        depth.motion(best.x @ basis),
        before,
        best.after,
        f"the silhouettes move the depth's joint along the {n} direction(s) the depth does not "
        f"observe, by {moved * 1000:.1f} mm at the part",
    )


def _direction_params(start: _JointParams, d: dict) -> np.ndarray:
    """A direction of ``Refinement.unobserved`` (turn, pivot, amount along its axis) as a change
    of the parameters of ``start``."""
    w = np.asarray(d["turn"], float)
    dq = float(d["amount"]) * (1.0 if np.asarray(d["axis"], float) @ start.u0 >= 0 else -1.0)
    if start.jtype == "revolute":
        p = np.asarray(d["pivot"], float)
        return np.array([w @ start.e1, w @ start.e2, p @ start.e1, p @ start.e2, dq])
    return np.array([w @ start.e1, w @ start.e2, dq])


def _params_of(start: _JointParams, joint: tuple[np.ndarray, np.ndarray, float]) -> np.ndarray:
    """``start``'s parameter vector of the joint (axis, pivot, amount) of the same type."""
    u, p, q = (np.asarray(joint[0], float), np.asarray(joint[1], float), float(joint[2]))
    u = u / np.linalg.norm(u)
    if u @ start.u0 < 0:
        u, q = -u, -q
    cross = np.cross(start.u0, u)
    angle = math.atan2(float(np.linalg.norm(cross)), float(start.u0 @ u))
    rv = cross / max(float(np.linalg.norm(cross)), 1e-12) * angle
    if start.jtype == "revolute":
        p = p + u * float(u @ (start.p0 - p))  # the point of its axis line nearest p0
        d = p - start.p0
        return np.array([rv @ start.e1, rv @ start.e2, d @ start.e1, d @ start.e2, q - start.q0])
    return np.array([rv @ start.e1, rv @ start.e2, q - start.q0])


__all__ = [
    "SilhouetteContext",
    "fit_bounds",
    "has_masks",
    "refine_joint_silhouette",
    "silhouette_context",
    "MaskViews",
    "SilhouetteResult",
    "StateHulls",
    "mask_views",
    "part_evidence",
    "silhouette_score",
    "silhouette_search",
    "state_hulls",
]
