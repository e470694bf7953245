"""Joint refinement against the capture's depth maps: millimetre pivots from a low-resolution fit.

The fit trains at a reduced image size (80-160 px on a CPU), where one pixel spans about a
centimetre of the object, so its part motions carry errors of that order: the axes come out
well (a direction is averaged over the whole part) but pivots and travels are often 5-10 mm
off. The capture's depth maps (rendered, or from multi-view stereo on photos) are at full
resolution and measure both states directly. This module re-estimates each joint from them,
keeping the fit's joint type:

1. Each state's depth maps are back-projected (a bounded number of pixels per view), merged
   into one cloud, thinned on a voxel grid (``voxel_fraction`` of the object's diagonal) and
   given PCA normals.
2. The part's evidence is what moved: the state-0 points inside the part's box that are no
   longer there in state 1 (farther than ``moved_voxels`` from the state-1 cloud), and the
   state-1 points inside the box carried by the fit's motion that were not there in state 0.
   Static surfaces inside a box (a frame around a door) drop out by construction.
3. The joint's own parameters are solved by ICP in both directions at once: the moved state-0
   points carried by the joint onto the state-1 moved surface (the state-1 points that state 0
   does not explain), and the moved state-1 points carried back onto the state-0 moved surface.
   A static surface is no target: a drawer's side wall pushed back into the cabinet would
   otherwise stick to the cabinet's own wall a few millimetres away. The residual is
   point-to-plane plus a small point-to-point term under a soft-L1 loss, with correspondences
   gated at a distance that shrinks over the iterations. Revolute joints solve
   axis (2), pivot (2, across the axis) and angle; prismatic ones axis (2) and travel. A weak
   prior towards the fit's joint pins the directions the surfaces leave free (a flat door
   panel sliding in its own plane).
4. A derivative-free search (Nelder-Mead) from the ICP's solution then lowers the truncated
   mean distance itself (``polish_evals``). Point-to-plane residuals leave a surface free to
   slide in its own plane; the truncated distance also sees the part's edges, and takes the
   axes from tenths to hundredths of a degree. A slide's travel is then searched again on a
   grid (the score is bumpy along it), and a slide close to square with its flat closed front
   is squared to it when the depth agrees (``front_snap_*``).
5. The result is used only when it explains the evidence better (the truncated mean distance
   of the moved points to the other state's moved surface drops) and stays near the fit's joint
   (``max_axis_change_deg``, ``max_shift_fraction``, ``max_amount_change``); otherwise the fit's
   joint is kept and the reason recorded. Each joint's ``refinement`` record in joints.json says
   what happened.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
from scipy.optimize import least_squares, minimize, minimize_scalar
from scipy.spatial.transform import Rotation

from structuregs.articulate.depth_clouds import (
    VOXEL_FRACTION,
    DepthClouds,
    clouds_from_points,
    depth_clouds,
    has_depth,
)
from structuregs.errors import FitError
from structuregs.geometry import axis_angle_matrix
from structuregs.model.init_points import unexplained
from structuregs.model.types import OrientedBox, RigidMotion


class RefineConfigError(FitError, ValueError):
    """An invalid ``joints.refine`` option."""


@dataclass(frozen=True)
class RefineConfig:
    """Options of the depth refinement of joints (``joints.refine.*``).

    mode: "auto" refines when every view of both states has a depth map, "off" never.
    voxel_fraction: the clouds' voxel size as a fraction of the object's diagonal.
    points_per_view: at most this many depth pixels per view are back-projected.
    moved_voxels: a point counts as moved when it is farther than this many voxels from the
        other state's cloud.
    gate_voxels: the correspondence gate of the first ICP iteration (voxels); it shrinks to a
        third of it by the last one.
    iterations: ICP iterations (correspondences recomputed each time).
    point_weight: weight of the point-to-point residual next to the point-to-plane one.
    prior_deg / prior_fraction: the weak prior's scale for angles (deg) and positions (fraction
        of the object's diagonal).
    min_points: fewer moved points than this in either state: the joint is not refined.
    visibility_views: views per state (evenly spread) of the visibility test: a point carried
        into the other state is matched only where that state's depth maps could see it.
    min_inliers: the refined joint must carry at least this share of the moved points onto the
        other state's surface (else the depth does not show the motion and the fit's joint stays).
    polish_evals: after the ICP, at most this many evaluations of a derivative-free search
        (Nelder-Mead) that lowers the truncated distance itself; 0 skips it. The ICP's
        point-to-plane residual is flat along a surface's own plane (a door panel turned a
        little about its normal, a drawer's front slid sideways), while the truncated distance
        also sees the part's edges.
    front_snap_deg / front_snap_tolerance: a slide whose closed-state moved points form one flat
        face (a drawer's front) and whose axis is within ``front_snap_deg`` of that face's
        normal takes the normal as its axis when the depth is explained about as well (truncated
        distance at most ``front_snap_tolerance`` relatively worse): drawers slide square to
        their fronts, and the depth of a front alone leaves a tilt of a few degrees free.
        0 disables it. An axis already within ``front_snap_min_deg`` of the normal is left as
        the depth put it (the normal of a sampled face is itself a tenth of a degree off).
    max_axis_change_deg / max_shift_fraction / max_amount_change: a result that moves the axis,
        the axis line (or a slide's travel, as a fraction of the diagonal) or the amount
        (relative) by more than this is refused.
    """

    mode: Literal["auto", "off"] = "auto"
    voxel_fraction: float = VOXEL_FRACTION
    points_per_view: int = 6000
    moved_voxels: float = 2.0
    gate_voxels: float = 6.0
    iterations: int = 20
    point_weight: float = 0.3
    prior_deg: float = 3.0
    prior_fraction: float = 0.1
    min_points: int = 150
    min_inliers: float = 0.5
    visibility_views: int = 40
    polish_evals: int = 400
    front_snap_deg: float = 8.0
    front_snap_tolerance: float = 0.1
    front_snap_min_deg: float = 1.0
    max_axis_change_deg: float = 5.0
    max_shift_fraction: float = 0.05
    max_amount_change: float = 0.25

    def __post_init__(self) -> None:
        if self.mode not in ("auto", "off"):
            raise RefineConfigError(
                f"joints.refine.mode must be 'auto' or 'off', got {self.mode!r}"
            )
        for name in ("voxel_fraction", "moved_voxels", "gate_voxels", "prior_deg"):
            if not getattr(self, name) > 0:
                raise RefineConfigError(
                    f"joints.refine.{name} must be > 0, got {getattr(self, name)}"
                )
        if self.iterations < 1 or self.points_per_view < 10 or self.min_points < 3:
            raise RefineConfigError(
                "joints.refine: iterations >= 1, points_per_view >= 10 and min_points >= 3 "
                f"are needed (got {self.iterations}, {self.points_per_view}, {self.min_points})"
            )
        if min(self.front_snap_deg, self.front_snap_tolerance, self.front_snap_min_deg) < 0:
            raise RefineConfigError(
                "joints.refine.front_snap_deg, front_snap_tolerance and front_snap_min_deg must "
                f"be >= 0, got {self.front_snap_deg}, {self.front_snap_tolerance} and "
                f"{self.front_snap_min_deg}"
            )
        if self.polish_evals < 0:
            raise RefineConfigError(
                f"joints.refine.polish_evals must be >= 0, got {self.polish_evals}"
            )


@dataclass
class Refinement:
    """What the refinement did to one joint (joints.json's ``refinement`` entry).

    used: the refined joint replaced the fit's. reason: why not, when not used.
    points: moved points of state 0 and state 1 that carried the evidence.
    score_before / score_after: truncated mean distance (m) of the moved points to the other
        state's cloud under the fit's joint and under the refined one.
    inliers / inliers_before: the share of moved points within two voxels of the other state's
        cloud under the refined joint / the fit's.

    ``contradicts`` says whether the depth maps speak against the joint altogether.
    axis_change_deg / shift_m / amount_change: how far the refined joint is from the fit's
        (shift: distance between the axis lines at the part, or the change of a slide's
        travel vector; amount_change in rad or m).
    snapped_deg: a slide's axis was turned by this much onto its front's normal (0: not).
    """

    used: bool
    reason: str
    points: tuple[int, int] = (0, 0)
    voxel_m: float = 0.0
    score_before: float = math.nan
    score_after: float = math.nan
    inliers: float = 0.0
    inliers_before: float = 0.0
    axis_change_deg: float = 0.0
    shift_m: float = 0.0
    amount_change: float = 0.0
    snapped_deg: float = 0.0

    def summary(self) -> str:
        """One line for the CLI."""
        if not self.used:
            return f"kept the fit's values: {self.reason}"
        return (
            f"refined against depth: axis {self.axis_change_deg:.2f} deg, shift "
            f"{self.shift_m * 1000:.1f} mm, residual {self.score_before * 1000:.2f} -> "
            f"{self.score_after * 1000:.2f} mm over {sum(self.points)} points"
            + (f", squared to its front ({self.snapped_deg:.2f} deg)" if self.snapped_deg else "")
        )

    def contradicts(self, cfg: RefineConfig) -> bool:
        """The moved points were found but neither the fit's joint nor the refined one carries
        enough of them onto the other state's surface."""
        return math.isfinite(self.score_before) and (
            max(self.inliers, self.inliers_before) < cfg.min_inliers
        )

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["points"] = [int(x) for x in self.points]
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()
        }

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Refinement:
        kw = {k: d[k] for k in Refinement.__dataclass_fields__ if k in d}
        for k in ("score_before", "score_after"):
            if kw.get(k) is None:
                kw[k] = math.nan
        kw["points"] = tuple(int(x) for x in kw.get("points", (0, 0)))
        return Refinement(**kw)


# ----------------------------------------------------------------------------- joint maths


def _tangent_basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(u, a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(u, e1)


class _JointParams:
    """A joint of fixed type as a small parameter vector around a starting joint.

    revolute: [a, b, c, d, dq] -> axis = exp(a e1 + b e2) u0, pivot = p0 + c e1 + d e2,
    angle = q0 + dq. prismatic: [a, b, ds] -> axis as above, travel = s0 + ds."""

    def __init__(self, jtype: str, axis: np.ndarray, pivot: np.ndarray, amount: float) -> None:
        self.jtype = jtype
        self.u0 = np.asarray(axis, float) / np.linalg.norm(axis)
        self.p0 = np.asarray(pivot, float)
        self.q0 = float(amount)
        self.e1, self.e2 = _tangent_basis(self.u0)
        self.size = 5 if jtype == "revolute" else 3

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        u = Rotation.from_rotvec(x[0] * self.e1 + x[1] * self.e2).apply(self.u0)
        if self.jtype == "revolute":
            return u, self.p0 + x[2] * self.e1 + x[3] * self.e2, self.q0 + x[4]
        return u, self.p0, self.q0 + x[2]

    def motion(self, x: np.ndarray) -> RigidMotion:
        u, p, q = self.unpack(x)
        if self.jtype == "revolute":
            R = axis_angle_matrix(u, q)
            return RigidMotion(R, p - R @ p)
        return RigidMotion(np.eye(3), q * u)


def _inverse(m: RigidMotion) -> RigidMotion:
    return RigidMotion(m.R.T, -m.R.T @ m.t)


def _moved_points(
    clouds: DepthClouds, state: int, box: OrientedBox, pad: float, cfg: RefineConfig
) -> np.ndarray:
    """Points of ``state`` inside ``box`` that the other state's cloud does not explain."""
    pts = clouds.points[state]
    inside = pts[box.contains(pts, pad=pad)]
    if len(inside) == 0:
        return inside
    return inside[unexplained(inside, clouds.trees[1 - state], cfg.moved_voxels * clouds.voxel)]


def _moved_box(box: OrientedBox, m: RigidMotion) -> OrientedBox:
    return OrientedBox(
        center=m.apply(box.center[None])[0],
        rotation=m.R @ box.rotation,
        half_extents=np.asarray(box.half_extents, float),
    )


def _score(
    clouds: DepthClouds,
    src: Sequence[np.ndarray],
    m: RigidMotion,
    cap: float,
    cfg: RefineConfig,
) -> tuple[float, float]:
    """Truncated mean distance of the moved points carried by ``m`` (forward for state 0's,
    backward for state 1's) to the other state's moved surface, and the share of them within
    ``cap``; points that the other state's cameras could not have seen (hidden behind its
    surfaces in every view) do not count."""
    dist = []
    for s, mm in ((0, m), (1, _inverse(m))):
        carried = mm.apply(src[s])
        carried = carried[clouds.exposed(carried, 1 - s, cap)]
        tree = clouds.moved_surface(1 - s, cfg.moved_voxels)[2]
        dist.append(tree.query(carried, k=1)[0])
    d = np.concatenate(dist)
    if len(d) == 0:
        return math.inf, 0.0
    return float(np.mean(np.minimum(d, cap))), float(np.mean(d < cap))


def _polish(
    clouds: DepthClouds,
    src: Sequence[np.ndarray],
    start: _JointParams,
    x: np.ndarray,
    steps: np.ndarray,
    cap: float,
    cfg: RefineConfig,
    seed: int = 0,
) -> np.ndarray:
    """``x`` moved by a Nelder-Mead search that lowers the truncated mean distance of the
    moved points (at most 4000 per state) to the other state's moved surface, with the points'
    visibility fixed at ``x``. ``steps``: the initial simplex's size per parameter."""
    rng = np.random.default_rng(seed)
    m = start.motion(x)
    pts, trees = [], []
    for s, mm in ((0, m), (1, _inverse(m))):
        p = src[s][clouds.exposed(mm.apply(src[s]), 1 - s, cap)]
        if len(p) > 4000:
            p = p[rng.choice(len(p), 4000, replace=False)]
        pts.append(p)
        trees.append(clouds.moved_surface(1 - s, cfg.moved_voxels)[2])
    if min(len(p) for p in pts) < 3:
        return x

    def score(xv: np.ndarray) -> float:
        mv = start.motion(xv)
        d0 = trees[0].query(mv.apply(pts[0]), k=1, distance_upper_bound=cap)[0]
        d1 = trees[1].query(_inverse(mv).apply(pts[1]), k=1, distance_upper_bound=cap)[0]
        return float(np.mean(np.minimum(np.concatenate([d0, d1]), cap)))

    sol = minimize(
        score,
        x,
        method="Nelder-Mead",
        options={
            "initial_simplex": np.vstack([x, x + np.diag(steps)]),
            "maxfev": cfg.polish_evals,
            "xatol": 1e-3 * float(steps.min()),
            "fatol": 1e-3 * cap,
        },
    )
    return sol.x if sol.fun < score(x) else x


def _face_normal(points: np.ndarray, flatness: float = 0.02) -> np.ndarray | None:
    """The unit normal of ``points`` when they form one flat face (smallest principal variance
    below ``flatness`` of the middle one), else None."""
    if len(points) < 10:
        return None
    c = points - points.mean(axis=0)
    w, v = np.linalg.eigh(c.T @ c / len(c))
    if not w[0] < flatness * w[1]:
        return None
    return v[:, 0]


def _snap_to_front(
    clouds: DepthClouds,
    src: Sequence[np.ndarray],
    start: _JointParams,
    x: np.ndarray,
    cap: float,
    cfg: RefineConfig,
) -> tuple[np.ndarray, float]:
    """A slide's parameters ``x`` with the axis turned onto the normal of its closed-state
    front (``src[0]``, when flat) and the travel searched again, when that explains the depth
    about as well; returns the parameters and the angle turned (0 when not snapped)."""
    n = _face_normal(src[0])
    u, _, _ = start.unpack(x)
    if n is None:
        return x, 0.0
    n = n if n @ u > 0 else -n
    turn = math.degrees(math.acos(min(1.0, float(n @ u))))
    if turn > cfg.front_snap_deg or turn < cfg.front_snap_min_deg:
        return x, 0.0
    # the rotation taking the start axis to n, as the parameters' tangent rotation vector
    cross = np.cross(start.u0, n)
    angle = math.atan2(float(np.linalg.norm(cross)), float(start.u0 @ n))
    rv = cross / max(float(np.linalg.norm(cross)), 1e-12) * angle
    xs = _search_travel(
        clouds, src, start, np.array([rv @ start.e1, rv @ start.e2, x[2]]), cap, cfg
    )
    current = _score(clouds, src, start.motion(x), cap, cfg)[0]
    if _score(clouds, src, start.motion(xs), cap, cfg)[0] <= current * (
        1.0 + cfg.front_snap_tolerance
    ):
        return xs, turn
    return x, 0.0


def _search_travel(
    clouds: DepthClouds,
    src: Sequence[np.ndarray],
    start: _JointParams,
    x: np.ndarray,
    cap: float,
    cfg: RefineConfig,
) -> np.ndarray:
    """A slide's parameters ``x`` with the travel (along the axis ``x`` gives) searched again:
    a grid over +-4 caps, then a bounded search around the grid's best. The score is bumpy
    along the travel (a drawer's front lands on the edge of its own frame a centimetre short),
    which the ICP and the simplex search do not leave."""

    def score(ds: float) -> float:
        return _score(clouds, src, start.motion(x + np.array([0.0, 0.0, ds])), cap, cfg)[0]

    grid = np.linspace(-4.0 * cap, 4.0 * cap, 33)
    best = float(grid[int(np.argmin([score(float(g)) for g in grid]))])
    h = float(grid[1] - grid[0])
    sol = minimize_scalar(
        score, bounds=(best - h, best + h), method="bounded", options={"xatol": 1e-4}
    )
    return x + np.array([0.0, 0.0, float(sol.x)])


def refine_joint_motion(
    clouds: DepthClouds,
    jtype: str,
    axis: np.ndarray,
    pivot: np.ndarray,
    amount: float,
    box: OrientedBox,
    cfg: RefineConfig = RefineConfig(),
) -> tuple[RigidMotion | None, Refinement]:
    """The joint (of type ``jtype``, starting at ``axis``/``pivot``/``amount``) of the part
    whose state-0 box is ``box``, refined against ``clouds``. Returns the refined motion (None
    when refused) and the record of what happened."""
    voxel = clouds.voxel
    start = _JointParams(jtype, axis, pivot, amount)
    m0 = start.motion(np.zeros(start.size))
    pad = 3.0 * voxel
    src = (
        _moved_points(clouds, 0, box, pad, cfg),
        _moved_points(clouds, 1, _moved_box(box, m0), pad, cfg),
    )
    counts = (len(src[0]), len(src[1]))
    if min(counts) < cfg.min_points:
        return None, Refinement(
            used=False,
            reason=f"too few moved depth points ({counts[0]} and {counts[1]}, "
            f"{cfg.min_points} needed)",
            points=counts,
            voxel_m=voxel,
        )
    diag = float(np.linalg.norm(box.half_extents)) * 2.0
    obj = voxel / cfg.voxel_fraction
    sig_a = math.radians(cfg.prior_deg)
    sig_p = cfg.prior_fraction * obj
    prior_scale = np.array(
        [sig_a, sig_a, sig_p, sig_p, sig_a] if jtype == "revolute" else [sig_a, sig_a, sig_p]
    )
    x = np.zeros(start.size)
    n_tot = float(sum(counts))
    w_pt = cfg.point_weight
    for it in range(cfg.iterations):
        frac = it / max(cfg.iterations - 1, 1)
        gate = voxel * cfg.gate_voxels * (1.0 - frac * 2.0 / 3.0)
        m = start.motion(x)
        inv = _inverse(m)
        pairs = []
        for s, (pts, mm) in enumerate(((src[0], m), (src[1], inv))):
            moved = mm.apply(pts)
            tgt_pts, tgt_nrm, tgt_tree = clouds.moved_surface(1 - s, cfg.moved_voxels)
            d, idx = tgt_tree.query(moved, k=1, distance_upper_bound=gate)
            ok = np.isfinite(d)
            ok[ok] = clouds.seen(moved[ok], 1 - s, gate)
            pairs.append((pts[ok], tgt_pts[idx[ok]], tgt_nrm[idx[ok]]))
        if sum(len(p[0]) for p in pairs) < cfg.min_points:
            break

        def residuals(xv: np.ndarray, pairs=pairs) -> np.ndarray:
            mv = start.motion(xv)
            out = []
            for s, (pts, tgt, nrm) in enumerate(pairs):
                mm = mv if s == 0 else _inverse(mv)
                diff = mm.apply(pts) - tgt
                plane = np.einsum("ij,ij->i", diff, nrm)
                out.append(plane / voxel)
                out.append((w_pt / voxel) * diff.reshape(-1))
            data = np.concatenate(out) / math.sqrt(n_tot)
            return np.concatenate([data, xv / prior_scale])

        sol = least_squares(
            residuals,
            x,
            loss="soft_l1",
            f_scale=1.0 / math.sqrt(n_tot),
            x_scale=prior_scale,
            max_nfev=50,
        )
        step = np.abs(sol.x - x) / prior_scale
        x = sol.x
        if it > 3 and step.max() < 1e-4:
            break
    cap = 2.0 * voxel
    if cfg.polish_evals > 0:
        # simplex steps of about a voxel at the part's extent
        ext = max(float(np.linalg.norm(box.half_extents)), voxel)
        steps = np.array(
            [voxel / ext, voxel / ext, voxel, voxel, voxel / ext]
            if jtype == "revolute"
            else [voxel / ext, voxel / ext, voxel]
        )
        x = _polish(clouds, src, start, x, steps, cap, cfg)
    snapped = 0.0
    # the search's own move from the fit's axis: what max_axis_change_deg bounds (a snap onto
    # the front's normal is bounded by front_snap_deg on top of it)
    own_change = math.degrees(math.acos(min(1.0, abs(float(start.unpack(x)[0] @ start.u0)))))
    if jtype == "prismatic":
        xt = _search_travel(clouds, src, start, x, cap, cfg)
        if (
            _score(clouds, src, start.motion(xt), cap, cfg)[0]
            < _score(clouds, src, start.motion(x), cap, cfg)[0]
        ):
            x = xt
        if cfg.front_snap_deg > 0:
            x, snapped = _snap_to_front(clouds, src, start, x, cap, cfg)
    m1 = start.motion(x)
    (before, inliers_before), (after, inliers) = (
        _score(clouds, src, m0, cap, cfg),
        _score(clouds, src, m1, cap, cfg),
    )
    u1, p1, q1 = start.unpack(x)
    axis_change = math.degrees(math.acos(min(1.0, abs(float(u1 @ start.u0)))))
    if jtype == "revolute":
        c = np.asarray(box.center, float)
        # distance between the two axis lines at the part's box center
        f0 = start.p0 + start.u0 * float(start.u0 @ (c - start.p0))
        f1 = p1 + u1 * float(u1 @ (c - p1))
        shift = float(np.linalg.norm(f1 - f0))
        amount_change = q1 - start.q0
        amount_bound = cfg.max_amount_change * abs(start.q0) + math.radians(2.0)
    else:
        shift = float(np.linalg.norm(q1 * u1 - start.q0 * start.u0))
        amount_change = q1 - start.q0
        amount_bound = cfg.max_amount_change * abs(start.q0) + 0.01 * diag
    rec = Refinement(
        used=False,
        reason="",
        points=counts,
        voxel_m=voxel,
        score_before=before,
        score_after=after,
        inliers=inliers,
        inliers_before=inliers_before,
        axis_change_deg=axis_change,
        shift_m=shift,
        amount_change=float(amount_change),
        snapped_deg=snapped,
    )
    if not after < before:
        rec.reason = f"no better fit to the depth ({after * 1000:.2f} mm vs {before * 1000:.2f} mm)"
    elif inliers < cfg.min_inliers:
        rec.reason = (
            f"only {inliers:.0%} of the moved depth points land on the other state's surface "
            f"(at least {cfg.min_inliers:.0%} needed): the depth does not show this motion"
        )
    elif own_change > cfg.max_axis_change_deg:
        rec.reason = f"axis moved {own_change:.2f} deg (bound {cfg.max_axis_change_deg:g})"
    elif shift > cfg.max_shift_fraction * obj:
        rec.reason = (
            f"moved {shift * 1000:.1f} mm (bound {cfg.max_shift_fraction * obj * 1000:.1f})"
        )
    elif abs(amount_change) > amount_bound:
        rec.reason = f"amount changed by {amount_change:.4g} (bound {amount_bound:.4g})"
    else:
        rec.used = True
        return m1, rec
    return None, rec


__all__ = [
    "DepthClouds",
    "RefineConfig",
    "RefineConfigError",
    "Refinement",
    "clouds_from_points",
    "depth_clouds",
    "has_depth",
    "refine_joint_motion",
]
