"""Joint estimation from a part's rigid motion T1 = (R, t) (state 0 -> state 1, world frame).

The maths (StructureGS supplementary, "joint estimation"):

- theta = rotation angle of R (``arccos((tr R - 1) / 2)``, computed robustly from the rotation
  vector so that angles near 0 and near 180 deg stay accurate).
- theta < ``threshold_deg`` -> prismatic: axis = t / |t|, travel (amount) = |t|.
  With the part's box and ``type_rule="share"`` (the default "auto" with a box), the type is
  decided by the rotational share of the part's own displacement instead
  (``structuregs.articulate.confidence.rotational_fraction``): a share below
  ``confidence.type_bound`` is a slide, whatever the angle (a drawer whose fitted motion carries
  a 7-deg turn about a line 2 m away), and the prismatic axis and travel are those of the
  displacement of the box center (the rotation it ignores moves the world origin, not the part).
- otherwise revolute: axis and angle from the axis-angle form of R; the pivot is the
  minimum-norm least-squares solution of (R - I) p = -t (the point of the axis line closest to
  the world origin). The component of t along the axis cannot be produced by a rotation about
  any line parallel to the axis: it is reported as ``screw_residual`` (meters, signed along
  +axis) and ignored by the joint.
- Joint range: state 0 is q = 0 and state 1 is q = q1 = amount, so lower = min(0, q1),
  upper = max(0, q1), then padded and/or overridden from ``JointConfig``.

A part whose motion is (close to) the identity has no joint to estimate: by default this raises
``JointEstimationError`` naming the part; ``JointConfig(on_static="fixed")`` returns a joint of
type "fixed" instead (axis +z, amount 0, lower = upper = 0).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from structuregs.articulate.confidence import joint_confidence
from structuregs.articulate.depth_clouds import depth_clouds, has_depth
from structuregs.articulate.joint_types import (
    JOINTS_FORMAT_VERSION,
    PRISMATIC_DYNAMICS,
    REVOLUTE_DYNAMICS,
    EstimatedJointType,
    JointConfig,
    JointConfigError,
    JointDynamics,
    JointEstimate,
    JointEstimationError,
    joint_motion,
)
from structuregs.articulate.refine import Refinement, refine_joint_motion, slide_alternative
from structuregs.articulate.silhouette import (
    SilhouetteContext,
    fit_bounds,
    has_masks,
    refine_joint_silhouette,
    silhouette_context,
)
from structuregs.geometry import axis_angle_matrix, project_to_rotation, rotation_axis_angle
from structuregs.io_utils import read_json, write_json
from structuregs.model.types import FitResult, OrientedBox, RigidMotion
from structuregs.run_layout import FitLayout

# ----------------------------------------------------------------------------- maths


def revolute_pivot(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Minimum-norm least-squares solution p of (R - I) p = -t (a point on the axis line)."""
    A = np.asarray(R, dtype=np.float64) - np.eye(3)
    # rcond: R - I has singular values 0 (along the axis) and 2 sin(theta/2) (twice); cutting
    # at 1e-8 relative keeps the two real ones for every theta >= the prismatic threshold.
    p, *_ = np.linalg.lstsq(A, -np.asarray(t, dtype=np.float64), rcond=1e-8)
    return p


# ----------------------------------------------------------------------------- estimation


def _canonical_sign(axis: np.ndarray) -> float:
    i = int(np.argmax(np.abs(axis)))
    return 1.0 if axis[i] >= 0 else -1.0


def _check_motion(motion: RigidMotion, child: str) -> tuple[np.ndarray, np.ndarray]:
    R = np.asarray(motion.R, dtype=np.float64)
    t = np.asarray(motion.t, dtype=np.float64).reshape(-1)
    if R.shape != (3, 3) or t.shape != (3,):
        raise JointEstimationError(
            f"part {child!r}: motion must have R [3, 3] and t [3], got {R.shape} and {t.shape}"
        )
    if not (np.isfinite(R).all() and np.isfinite(t).all()):
        raise JointEstimationError(
            f"part {child!r}: its motion T1 contains NaN/inf; the fit diverged, rerun `fit`"
        )
    ortho = np.abs(R.T @ R - np.eye(3)).max()
    if ortho > 1e-3 or np.linalg.det(R) <= 0:
        raise JointEstimationError(
            f"part {child!r}: T1's R is not a rotation (|R^T R - I| = {ortho:.2e}, "
            f"det = {np.linalg.det(R):.3f})"
        )
    return project_to_rotation(R), t


def _is_slide(
    R: np.ndarray,
    t: np.ndarray,
    rotation_deg: float,
    box: OrientedBox | None,
    cfg: JointConfig,
    name: str,
) -> bool:
    """The type rule of ``cfg`` (see the module doc): True for prismatic."""
    rule = cfg.type_rule
    if rule == "auto":
        rule = "share" if box is not None else "angle"
    if rule == "angle":
        return rotation_deg < cfg.threshold_deg
    if box is None:
        raise JointConfigError(f"joint {name!r}: type_rule='share' needs the part's box")
    from structuregs.articulate.confidence import box_grid, rotational_fraction

    share = rotational_fraction(box_grid(box, cfg.confidence.grid), RigidMotion(R, t))
    return share < cfg.confidence.type_bound


def estimate_joint(
    motion: RigidMotion,
    cfg: JointConfig = JointConfig(),
    *,
    name: str | None = None,
    parent: str = "base",
    child: str = "part",
    box: OrientedBox | None = None,
    base_box: OrientedBox | None = None,
    views: Sequence | None = None,
    kind_scores: dict | None = None,
    depth_margin: float | None = None,
) -> JointEstimate:
    """Classify and parameterise the joint of one part from its motion T1 (state 0 -> 1).

    ``box`` (the part's state-0 box) places the pivot of prismatic joints and, with
    ``cfg.pivot_at == "box"``, the pivot of revolute ones along their axis line; with it the
    joint gets a confidence (``base_box``, the base part's box, and ``views``, per state
    (cameras, masks), add the checks that need them; ``depth_margin``, that the depth
    confirmed the motion, see :func:`joint_confidence`).
    """
    name = name or f"joint_{child}"
    R, t = _check_motion(motion, child)
    axis, theta = rotation_axis_angle(R)
    rotation_deg = math.degrees(theta)
    travel = float(np.linalg.norm(t))
    center = np.asarray(box.center, dtype=np.float64) if box is not None else np.zeros(3)

    if rotation_deg < cfg.static_rotation_deg and travel < cfg.static_travel_m:
        if cfg.on_static == "error":
            raise JointEstimationError(
                f"part {child!r} does not move between the two states (rotation "
                f"{rotation_deg:.3g} deg, translation {travel:.3g} m): no joint can be estimated. "
                "Check that the two states differ for this part, merge it into the base, or "
                "pass on_static='fixed' to export it with a fixed joint"
            )
        jtype: EstimatedJointType = "fixed"
        axis, pivot, amount, screw = np.array([0.0, 0.0, 1.0]), center, 0.0, 0.0
    elif _is_slide(R, t, rotation_deg, box, cfg, name):
        jtype = "prismatic"
        # the box center's displacement: t alone also holds the ignored rotation's swing of the
        # world origin, which can be far from the part
        slide = RigidMotion(R, t).displacement(center) if box is not None else t
        amount = float(np.linalg.norm(slide))
        axis = slide / amount if amount > 0 else t / travel
        pivot = center
        screw = 0.0
    else:
        jtype = "revolute"
        amount = theta
        screw = float(axis @ t)
        pivot = revolute_pivot(R, t)
        if cfg.pivot_at == "box" and box is not None:
            pivot = pivot + axis * float(axis @ (center - pivot))

    if cfg.canonical_axis and jtype != "fixed" and _canonical_sign(axis) < 0:
        axis, amount, screw = -axis, -amount, -screw

    lower, upper = min(0.0, amount), max(0.0, amount)
    if jtype != "fixed":
        pad = cfg.pad_fraction * abs(amount) + (cfg.pad_rad if jtype == "revolute" else cfg.pad_m)
        lower, upper = lower - pad, upper + pad
    dyn = cfg.prismatic if jtype == "prismatic" else cfg.revolute
    values = {
        "lower": lower,
        "upper": upper,
        "effort": dyn.effort,
        "velocity": dyn.velocity,
        "damping": dyn.damping,
        "armature": dyn.armature,
    }
    for key in (child, name):
        for k, v in cfg.overrides.get(key, {}).items():
            values[k] = float(v)
    if jtype != "fixed" and not values["lower"] < values["upper"]:
        raise JointEstimationError(
            f"joint {name!r} (part {child!r}): lower {values['lower']:.6g} >= upper "
            f"{values['upper']:.6g} after overrides; fix the override limits"
        )
    confidence = None
    if box is not None and jtype != "fixed":
        confidence = joint_confidence(
            jtype,
            RigidMotion(R, t),
            box,
            base_box,
            cfg.confidence,
            views=views,
            kind_scores=kind_scores,
            depth_margin=depth_margin,
        )
    # keyword arguments of JointEstimate (override keys included)
    limits_and_dynamics: dict[str, Any] = {k: float(v) for k, v in values.items()}
    return JointEstimate(
        name=name,
        type=jtype,
        parent=parent,
        child=child,
        axis=np.asarray(axis, dtype=np.float64),
        pivot=np.asarray(pivot, dtype=np.float64),
        amount=float(amount),
        screw_residual=float(screw),
        rotation_deg=float(rotation_deg),
        **limits_and_dynamics,
        confidence=confidence,
    )


def estimate_joints(
    fit: FitResult,
    cfg: JointConfig = JointConfig(),
    views: Sequence | None = None,
    kind_scores: Mapping[str, dict] | None = None,
) -> list[JointEstimate]:
    """One joint per movable part of ``fit``, each with the base part as its parent.

    views: per capture state (0, 1), (cameras, masks) for the confidence's "seen" check.
    kind_scores: {part name: {"prismatic": score, "revolute": score}} from the fit's motion
    search (``search_kind_scores``), for its "photometric" check."""
    bases = [p for p in fit.parts if p.is_base]
    if len(bases) != 1:
        raise JointEstimationError(
            f"a fit must have exactly one base part, got {len(bases)} "
            f"({[p.name for p in bases]}); check parts.json"
        )
    base = bases[0]
    if not fit.movable:
        raise JointEstimationError(
            "the fit has no movable part: nothing articulates between the two states"
        )
    known = [n for p in fit.movable for n in (p.name, f"joint_{p.name}")]
    unknown = sorted(set(cfg.overrides) - set(known))
    if unknown:
        raise JointEstimationError(
            f"overrides name {unknown}, which are neither a movable part nor a joint of this fit; "
            f"valid names: {known}"
        )
    return [
        estimate_joint(
            p.motion,
            cfg,
            parent=base.name,
            child=p.name,
            box=p.box,
            base_box=base.box,
            views=views,
            kind_scores=(kind_scores or {}).get(p.name),
        )
        for p in fit.movable
    ]


def _doubt(joint: JointEstimate, reason: str, **margins: float) -> JointEstimate:
    """``joint`` with its confidence marked doubtful for ``reason`` (and ``margins`` added)."""
    assert joint.confidence is not None
    return replace(joint, confidence=joint.confidence.doubted(reason, **margins))


def refine_joints(
    joints: Sequence[JointEstimate],
    fit: FitResult,
    states: Sequence[Sequence],
    cfg: JointConfig = JointConfig(),
    views: Sequence | None = None,
    kind_scores: Mapping[str, dict] | None = None,
    seed: int = 0,
) -> list[JointEstimate]:
    """``joints`` (from ``estimate_joints(fit, cfg)``) refined against the depth maps of
    ``states`` (per capture state, its views), each keeping its type; a joint whose refinement
    is refused keeps the fit's parameters. Each returned joint carries its ``refinement``
    record. Without depth in every view, or with ``cfg.refine.mode == "off"``, ``joints`` are
    returned unchanged."""
    depth = cfg.refine.mode != "off" and has_depth(states)
    sil = cfg.refine.mode != "off" and cfg.refine.silhouette != "off" and has_masks(states)
    depth_states = _stereo_states(fit, states, cfg.refine) if not depth else None
    if depth_states is not None:
        depth = True
    if not (depth or sil):
        return list(joints)
    clouds = (
        depth_clouds(
            depth_states or states,
            points_per_view=cfg.refine.points_per_view,
            voxel_fraction=cfg.refine.voxel_fraction,
            visibility_views=cfg.refine.visibility_views,
            seed=seed,
        )
        if depth
        else None
    )
    ctx = silhouette_context(fit, states, cfg.refine) if sil else None
    parts = {p.name: p for p in fit.parts}
    base = fit.base
    out = []
    for j in joints:
        part = parts.get(j.child)
        if j.type == "fixed" or part is None:
            out.append(j)
            continue
        if clouds is None:
            reason = "no depth pixels" if depth else "no depth maps"
            new, rec = j, Refinement(used=False, reason=reason)
            if ctx is not None:
                new = _silhouette_step(j, new, rec, part, base, ctx, cfg, views, kind_scores, seed)
            out.append(replace(new, refinement=rec))
            continue
        motion, rec = refine_joint_motion(
            clouds, j.type, j.axis, j.pivot, j.amount, part.box, cfg.refine
        )
        retyped = False
        if (
            motion is None
            and j.type == "revolute"
            and j.confidence is not None
            and j.confidence.rotational_fraction < cfg.refine.retype_share
            and math.isfinite(rec.score_before)
        ):
            # a turn about a far line that the depth does not confirm: maybe a slide
            slide, srec = slide_alternative(clouds, part.motion, part.box, cfg.refine)
            fit_score = min(rec.score_before, rec.score_after)
            if slide is not None and srec.score_after < fit_score:
                motion, rec, retyped = slide, srec, True
                rec.retyped_from = j.type
        new = j
        if motion is not None:
            margin = rec.inliers / max(cfg.refine.min_inliers, 1e-9)
            new = _rejoint(motion, j, part, base, cfg, views, kind_scores, margin)
            if new.type != j.type and not retyped:
                rec.used, rec.reason = False, f"the refined motion reads as {new.type}"
                new = j
        if ctx is not None:
            new = _silhouette_step(j, new, rec, part, base, ctx, cfg, views, kind_scores, seed)
        if new.confidence is not None:
            landed = max(rec.inliers, rec.inliers_before)
            if rec.contradicts(cfg.refine):
                new = _doubt(
                    new,
                    f"the depth maps do not show this motion (at most {landed:.0%} of the "
                    "part's moved depth points land on the other state's surface)",
                    depth=landed / cfg.refine.min_inliers,
                )
            elif _silhouettes_elsewhere(rec, cfg):
                new = _doubt(
                    new,
                    f"the silhouettes show this joint elsewhere ({rec.silhouette_reason}; "
                    f"{rec.silhouette_before:.2f} -> {rec.silhouette_after:.2f} px there): "
                    "photograph the part from more sides, or raise joints.refine.max_shift_fraction, "
                    "max_axis_change_deg or max_amount_change",
                )
            elif rec.beyond_bound and not rec.used:
                new = _doubt(
                    new,
                    f"the depth maps show this joint farther from the fit's than the "
                    f"refinement may move it ({rec.reason}): fit again with another seed, or "
                    "raise joints.refine.max_axis_change_deg, max_shift_fraction or "
                    "max_amount_change",
                )
        rec.depth_from = "stereo" if depth_states is not None else ""
        out.append(replace(new, refinement=rec))
    return out


def _stereo_states(fit: FitResult, states: Sequence[Sequence], cfg) -> list[list] | None:
    """Per state, the views with plane-sweep stereo depth maps for the refinement
    (``RefineConfig.stereo``), or None: stereo off, a view with a depth map of its own, images
    under ``stereo_min_size``, or too few object pixels with a stereo depth."""
    from structuregs.model.init_stereo import MIN_COVERAGE, stereo_views
    from structuregs.model.init_types import InitConfig

    views = [v for st in states for v in st]
    if cfg.mode == "off" or cfg.stereo != "auto" or not views:
        return None
    if any(v.depth is not None for v in views):
        return None
    if min(min(v.rgb.shape[:2]) for v in views) < cfg.stereo_min_size:
        return None
    lo, hi, _ = fit_bounds(fit)
    out = []
    for st in states:
        sv, cover = stereo_views(list(st), lo, hi, InitConfig())
        if cover < MIN_COVERAGE:
            return None
        out.append(sv)
    return out


def _silhouettes_elsewhere(rec: Refinement, cfg: JointConfig) -> bool:
    """The silhouette step found a joint that fits the masks clearly better (its own gain
    bounds) but did not take it (beyond its bounds, or of the other type)."""
    if rec.silhouette_used or not math.isfinite(rec.silhouette_before):
        return False
    gain = rec.silhouette_before - rec.silhouette_after
    r = cfg.refine
    return gain >= r.silhouette_min_gain * rec.silhouette_before and gain >= r.silhouette_min_px


def _rejoint(
    motion: RigidMotion,
    joint: JointEstimate,
    part,
    base,
    cfg: JointConfig,
    views: Sequence | None,
    kind_scores: Mapping[str, dict] | None,
    depth_margin: float | None,
) -> JointEstimate:
    """The joint of ``part`` estimated again from a refined ``motion``, named as ``joint``."""
    return estimate_joint(
        motion,
        cfg,
        name=joint.name,
        parent=joint.parent,
        child=joint.child,
        box=part.box,
        base_box=base.box,
        views=views,
        kind_scores=(kind_scores or {}).get(part.name),
        depth_margin=depth_margin,
    )


def _silhouette_step(
    fitted: JointEstimate,
    joint: JointEstimate,
    rec: Refinement,
    part,
    base,
    ctx: SilhouetteContext,
    cfg: JointConfig,
    views: Sequence | None,
    kind_scores: Mapping[str, dict] | None,
    seed: int,
) -> JointEstimate:
    """``joint`` (the fit's ``fitted``, or the depth's when ``rec.used``) refined against the
    silhouettes of ``ctx``; ``rec`` gets the step's record."""
    depth_used = rec.used and joint.type == fitted.type
    start = fitted if joint.type == fitted.type else joint
    g = part.gaussians
    points = None if g is None else g.means[g.opacities > 0.5]
    motion, before, after, what = refine_joint_silhouette(
        ctx.masks,
        ctx.hulls,
        start.type,
        part.motion,
        (start.axis, start.pivot, start.amount),
        part.box,
        ctx.size,
        cfg.refine,
        part_points=points,
        depth_joint=(joint.axis, joint.pivot, joint.amount) if depth_used else None,
        seed=seed,
        depth_free=rec.unobserved if depth_used else None,
    )
    rec.silhouette_before, rec.silhouette_after, rec.silhouette_reason = before, after, what
    if motion is None:
        return joint
    margin = (rec.inliers / max(cfg.refine.min_inliers, 1e-9)) if rec.used else None
    new = _rejoint(motion, joint, part, base, cfg, views, kind_scores, margin)
    if new.type != joint.type:
        rec.silhouette_reason = f"the silhouettes' motion reads as {new.type}; kept"
        return joint
    rec.silhouette_used = True
    return new


# ----------------------------------------------------------------------------- files


def search_kind_scores(fit_dir: Path | str, fit: FitResult) -> dict[str, dict]:
    """{part name: best render score per joint type} from ``train_info.json`` of a fit folder
    (the motion search's ``best_score_per_kind``; parts it did not search are absent)."""
    info = FitLayout(Path(fit_dir)).train_info
    if not info.is_file():
        return {}
    by_id = {p.id: p.name for p in fit.parts}
    out = {}
    for rep in read_json(info, what="fit info file").get("motion_search") or []:
        if rep.get("best_score_per_kind") and rep.get("part") in by_id:
            out[by_id[rep["part"]]] = dict(rep["best_score_per_kind"])
    return out


def write_joints(
    path: Path | str, joints: list[JointEstimate], cfg: JointConfig | None = None
) -> None:
    """Write ``joints.json``: {"version", "config", "joints": [JointEstimate fields]}."""
    write_json(
        path,
        {
            "version": JOINTS_FORMAT_VERSION,
            "config": cfg.to_dict() if cfg is not None else None,
            "joints": [j.to_dict() for j in joints],
        },
    )


def read_joints(path: Path | str) -> list[JointEstimate]:
    data = read_json(path, what="joints file")
    if not isinstance(data, dict) or "joints" not in data:
        raise JointEstimationError(f"{path}: expected an object with a 'joints' list")
    if data.get("version", JOINTS_FORMAT_VERSION) > JOINTS_FORMAT_VERSION:
        raise JointEstimationError(
            f"{path}: joints format version {data['version']} is newer than this reader "
            f"({JOINTS_FORMAT_VERSION}); update structuregs"
        )
    return [JointEstimate.from_dict(j) for j in data["joints"]]


def read_joint_config(path: Path | str) -> JointConfig | None:
    data = read_json(path, what="joints file")
    cfg = data.get("config") if isinstance(data, dict) else None
    return JointConfig.from_dict(cfg) if cfg else None


__all__ = [
    "PRISMATIC_DYNAMICS",
    "REVOLUTE_DYNAMICS",
    "JointConfig",
    "JointConfigError",
    "JointDynamics",
    "JointEstimate",
    "JointEstimationError",
    "axis_angle_matrix",
    "estimate_joint",
    "estimate_joints",
    "joint_motion",
    "project_to_rotation",
    "read_joint_config",
    "read_joints",
    "refine_joints",
    "revolute_pivot",
    "rotation_axis_angle",
    "search_kind_scores",
    "write_joints",
]
