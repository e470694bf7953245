"""Joint refinement against the capture's depth maps: millimetre pivots from a low-resolution fit.

The fit trains at a reduced image size (80-160 px on a CPU), where one pixel spans about a
centimetre of the object, so its part motions carry errors of that order: the axes come out
well (a direction is averaged over the whole part) but pivots and travels are often 5-10 mm
off. The capture's depth maps (rendered, or from multi-view stereo on photos) are at full
resolution and measure both states directly. This module re-estimates each joint from them,
keeping the fit's joint type:

1. Each state's depth maps are back-projected (a bounded number of pixels per view), merged
   into one cloud, thinned on a voxel grid (``voxel_fraction`` of the object's diagonal) and
   given PCA normals that face the cameras the points were seen from. A carried point matches
   a surface point only where their normals face the same side: a plate's face carried onto
   the plate's other face (a hinge pivot off by a lid's thickness) fits no better than any
   other miss.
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
   (``max_axis_change_deg``, ``max_shift_fraction``, ``max_amount_change``; the axis bound is
   ``unshown_axis_factor`` times wider where the depth does not show the fit's own motion);
   otherwise the fit's joint is kept and the reason recorded. Each joint's ``refinement``
   record in joints.json says what happened.
6. A revolute joint refused there, whose part turns about a line far from it, is tried as a
   slide (``slide_alternative``, ``retype_share``); ``refine_joints`` makes it prismatic when the
   slide is accepted and explains the depth better.
7. The directions of the result that the point-to-plane residual barely observes
   (``unobserved_share``: a flat lid's slide along itself and its spin in its own plane) are
   recorded with how far the refinement moved along them; the silhouette step
   (:mod:`structuregs.articulate.silhouette`) decides them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from scipy.optimize import least_squares

from structuregs.articulate.depth_clouds import (
    DepthClouds,
    clouds_from_points,
    depth_clouds,
    has_depth,
)
from structuregs.articulate.refine_search import (
    _inverse,
    _JointParams,
    _moved_box,
    _moved_points,
    _param_steps,
    _polish,
    _score,
    _search_travel,
    _snap_to_front,
    _unobserved,
)
from structuregs.articulate.refine_types import RefineConfig, RefineConfigError, Refinement
from structuregs.model.types import OrientedBox, RigidMotion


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
        pairs = _pairs(clouds, src, start.motion(x), gate, cfg)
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
    ext = float(np.linalg.norm(box.half_extents))
    if cfg.polish_evals > 0:
        # simplex steps of about a voxel at the part's extent
        x = _polish(clouds, src, start, x, _param_steps(start, voxel, ext), cap, cfg)
    snapped = 0.0
    # the search's own move from the fit's axis: what max_axis_change_deg bounds (a snap onto
    # the front's normal is bounded by front_snap_deg on top of it)
    own_change = math.degrees(math.acos(min(1.0, abs(float(start.unpack(x)[0] @ start.u0)))))
    if jtype == "prismatic":
        xt, searched = _search_travel(clouds, src, start, x, cap, cfg)
        if searched < _score(clouds, src, start.motion(x), cap, cfg)[0]:
            x = xt
        if cfg.front_snap_deg > 0:
            x, snapped = _snap_to_front(clouds, src, start, x, cap, cfg, box=box)
    m1 = start.motion(x)
    # what the point-to-plane residual leaves free at the result (a flat part's in-plane
    # slide): the silhouettes decide those directions where the capture has masks
    final = _pairs(clouds, src, m1, voxel * cfg.gate_voxels / 3.0, cfg)
    dirs, seen, along = _unobserved(start, x, final, voxel, ext, cfg.unobserved_share, move=x)
    u1, p1, q1 = start.unpack(x)
    unobserved = [
        {
            "axis": [float(v) for v in u1],
            "turn": [float(v) for v in d[0] * start.e1 + d[1] * start.e2],
            "pivot": [float(v) for v in d[2] * start.e1 + d[3] * start.e2]
            if jtype == "revolute"
            else [0.0, 0.0, 0.0],
            "amount": float(d[-1]),
            "seen": float(sh),
        }
        for d, sh in zip(dirs, seen, strict=True)
    ]
    (before, inliers_before), (after, inliers) = (
        _score(clouds, src, m0, cap, cfg),
        _score(clouds, src, m1, cap, cfg),
    )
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
        unobserved=unobserved,
        unobserved_move_m=along,
    )
    if not after < before:
        rec.reason = f"no better fit to the depth ({after * 1000:.2f} mm vs {before * 1000:.2f} mm)"
    elif inliers < cfg.min_inliers:
        rec.reason = (
            f"only {inliers:.0%} of the moved depth points land on the other state's surface "
            f"(at least {cfg.min_inliers:.0%} needed): the depth does not show this motion"
        )
    elif own_change > (axis_bound := _axis_bound(inliers_before, cfg)):
        rec.reason = f"axis moved {own_change:.2f} deg (bound {axis_bound:g})"
    elif shift > cfg.max_shift_fraction * obj:
        rec.reason = (
            f"moved {shift * 1000:.1f} mm (bound {cfg.max_shift_fraction * obj * 1000:.1f})"
        )
    elif abs(amount_change) > amount_bound:
        rec.reason = f"amount changed by {amount_change:.4g} (bound {amount_bound:.4g})"
    else:
        rec.used = True
        return m1, rec
    rec.beyond_bound = after < before and inliers >= cfg.min_inliers
    return None, rec


def _pairs(
    clouds: DepthClouds, src: Sequence[np.ndarray], m: RigidMotion, gate: float, cfg: RefineConfig
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The ICP's correspondences under ``m``: per state, the moved points carried into the
    other state (forward for state 0's, backward for state 1's) that land within ``gate`` of its
    moved surface where its cameras see them, their nearest points there and those normals.
    With oriented normals, a point whose carried normal faces away from its match's is no
    match: a plate's face carried onto the plate's other face (a hinge pivot off by the lid's
    thickness) would otherwise fit as well as the right one."""
    pairs = []
    for s, (pts, mm) in enumerate(((src[0], m), (src[1], _inverse(m)))):
        moved = mm.apply(pts)
        tgt_pts, tgt_nrm, tgt_tree = clouds.moved_surface(1 - s, cfg.moved_voxels)
        d, idx = tgt_tree.query(moved, k=1, distance_upper_bound=gate)
        ok = np.isfinite(d)
        if clouds.oriented and ok.any():
            carried = clouds.normals_of(pts[ok], s) @ mm.R.T
            ok[ok] = np.einsum("ij,ij->i", carried, tgt_nrm[idx[ok]]) > 0
        ok[ok] = clouds.seen(moved[ok], 1 - s, gate)
        pairs.append((pts[ok], tgt_pts[idx[ok]], tgt_nrm[idx[ok]]))
    return pairs


def _axis_bound(inliers_before: float, cfg: RefineConfig) -> float:
    """How far (deg) the refinement may move the axis: ``max_axis_change_deg``, or
    ``unshown_axis_factor`` times it where the depth does not show the fit's own motion (the
    refined one, checked before this, does land ``min_inliers`` of the moved points)."""
    if inliers_before < cfg.min_inliers:
        return cfg.unshown_axis_factor * cfg.max_axis_change_deg
    return cfg.max_axis_change_deg


def slide_alternative(
    clouds: DepthClouds, motion: RigidMotion, box: OrientedBox, cfg: RefineConfig = RefineConfig()
) -> tuple[RigidMotion | None, Refinement]:
    """The part (state-0 box ``box``, fitted ``motion``) refined as a slide, starting from the
    displacement of its box center; the axis may move twice ``max_axis_change_deg`` from that
    rough start. Returns what ``refine_joint_motion`` returns."""
    c = np.asarray(box.center, float)
    t = motion.displacement(c)
    travel = float(np.linalg.norm(t))
    if travel < 1e-9:
        return None, Refinement(used=False, reason="the part's center does not move")
    loose = replace(cfg, max_axis_change_deg=2.0 * cfg.max_axis_change_deg, unshown_axis_factor=1.0)
    return refine_joint_motion(clouds, "prismatic", t / travel, c, travel, box, loose)


__all__ = [
    "DepthClouds",
    "RefineConfig",
    "RefineConfigError",
    "Refinement",
    "clouds_from_points",
    "depth_clouds",
    "has_depth",
    "refine_joint_motion",
    "slide_alternative",
]
