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
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from structuregs.articulate.confidence import ConfidenceConfig, JointConfidence, joint_confidence
from structuregs.articulate.depth_clouds import depth_clouds, has_depth
from structuregs.articulate.refine import RefineConfig, Refinement, refine_joint_motion
from structuregs.errors import FitError
from structuregs.geometry import axis_angle_matrix, project_to_rotation, rotation_axis_angle
from structuregs.io_utils import read_json, write_json
from structuregs.model.types import FitResult, OrientedBox, RigidMotion
from structuregs.run_layout import FitLayout

JOINTS_FORMAT_VERSION = 1
EstimatedJointType = Literal["revolute", "prismatic", "fixed"]
_OVERRIDE_KEYS = ("lower", "upper", "effort", "velocity", "damping", "armature")


class JointEstimationError(FitError):
    """A part's motion cannot be turned into a joint (identity motion, non-finite numbers...)."""


class JointConfigError(JointEstimationError, ValueError):
    """An invalid ``JointConfig`` option or override (a ValueError, and an error the CLI reports)."""


@dataclass(frozen=True)
class JointDynamics:
    """Actuation and passive dynamics written to URDF/MJCF for one joint type.

    effort: N*m (revolute) or N (prismatic). velocity: rad/s or m/s. damping: N*m*s/rad or
    N*s/m. armature: kg*m^2 or kg (reflected rotor inertia; stabilises MuJoCo).
    """

    effort: float
    velocity: float
    damping: float
    armature: float


REVOLUTE_DYNAMICS = JointDynamics(effort=10.0, velocity=2.0, damping=0.05, armature=0.01)
PRISMATIC_DYNAMICS = JointDynamics(effort=100.0, velocity=0.5, damping=1.0, armature=0.01)


@dataclass(frozen=True)
class JointConfig:
    """Options of joint estimation.

    threshold_deg: rotation angles below this make a prismatic joint, above a revolute one
        (``type_rule="angle"``, the paper's rule).
    type_rule: "angle" (the paper), "share" (rotational share of the part's displacement against
        ``confidence.type_bound``; needs the part's box) or "auto" (share with a box, else angle).
    static_rotation_deg / static_travel_m: a motion with both rotation and translation below
        these is "no motion" (see ``on_static``).
    on_static: "error" raises ``JointEstimationError`` naming the part; "fixed" returns a fixed
        joint.
    pad_fraction: widen the range [lower, upper] on both ends by this fraction of |q1|.
    pad_rad / pad_m: widen the range on both ends by this absolute amount (revolute / prismatic).
        Padding is applied on both sides, so the range still contains 0 (state 0) and q1.
    pivot_at: "min_norm" keeps the paper's minimum-norm pivot (closest point of the axis to the
        world origin); "box" moves it along the axis to the point closest to the part's box
        center (the same line, a nicer joint origin for URDF); ignored for prismatic joints,
        whose pivot is the box center (or the origin without a box), informative only.
    canonical_axis: flip the axis (and negate amount, lower, upper) so that its largest
        component is positive: stable axes across runs regardless of the sign axis-angle picks.
    revolute / prismatic: default dynamics (effort, velocity, damping, armature).
    overrides: per part name or joint name, a mapping of any of
        lower, upper, effort, velocity, damping, armature -> value; applied last.
    confidence: bounds of the per-joint confidence checks (``structuregs.articulate.confidence``).
    refine: the refinement of each joint against the capture's depth maps
        (``structuregs.articulate.refine``; ``refine_joints``).
    """

    threshold_deg: float = 5.0
    type_rule: Literal["auto", "angle", "share"] = "auto"
    static_rotation_deg: float = 0.05
    static_travel_m: float = 1e-4
    on_static: Literal["error", "fixed"] = "error"
    pad_fraction: float = 0.0
    pad_rad: float = 0.0
    pad_m: float = 0.0
    pivot_at: Literal["min_norm", "box"] = "min_norm"
    canonical_axis: bool = False
    revolute: JointDynamics = REVOLUTE_DYNAMICS
    prismatic: JointDynamics = PRISMATIC_DYNAMICS
    overrides: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    confidence: ConfidenceConfig = field(default_factory=ConfidenceConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)

    def __post_init__(self) -> None:
        if not (0.0 < self.threshold_deg < 180.0):
            raise JointConfigError(f"threshold_deg must be in (0, 180), got {self.threshold_deg}")
        for name in ("pad_fraction", "pad_rad", "pad_m", "static_rotation_deg", "static_travel_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise JointConfigError(f"JointConfig.{name} must be finite and >= 0, got {v}")
        if self.on_static not in ("error", "fixed"):
            raise JointConfigError(f"on_static must be 'error' or 'fixed', got {self.on_static!r}")
        if self.type_rule not in ("auto", "angle", "share"):
            raise JointConfigError(
                f"type_rule must be 'auto', 'angle' or 'share', got {self.type_rule!r}"
            )
        if self.pivot_at not in ("min_norm", "box"):
            raise JointConfigError(f"pivot_at must be 'min_norm' or 'box', got {self.pivot_at!r}")
        if not isinstance(self.overrides, Mapping):
            raise JointConfigError(
                f"overrides must map part or joint names to {{key: value}}, got {type(self.overrides).__name__}"
            )
        for key, ov in self.overrides.items():
            if not isinstance(ov, Mapping):
                raise JointConfigError(
                    f'override for {key!r} must be an object such as {{"upper": 1.2}}, got {ov!r}'
                )
            bad = sorted(set(ov) - set(_OVERRIDE_KEYS))
            if bad:
                raise JointConfigError(
                    f"override for {key!r} has unknown keys {bad}; valid: {list(_OVERRIDE_KEYS)}"
                )
            for k, v in ov.items():
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise JointConfigError(
                        f"override {key!r}: {k} must be a finite number, got {v!r}"
                    )

    def to_dict(self) -> dict:
        d = asdict(self)
        d["overrides"] = {k: dict(v) for k, v in self.overrides.items()}
        return d

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> JointConfig:
        d = dict(d)
        for k in ("revolute", "prismatic"):
            if k in d and isinstance(d[k], Mapping):
                d[k] = JointDynamics(**d[k])
        if isinstance(d.get("confidence"), Mapping):
            d["confidence"] = ConfidenceConfig(**d["confidence"])
        if isinstance(d.get("refine"), Mapping):
            d["refine"] = RefineConfig(**d["refine"])
        return JointConfig(**d)


@dataclass
class JointEstimate:
    """One estimated joint, world frame at state 0.

    type: "revolute" | "prismatic" | "fixed". axis: unit [3]. pivot: [3], a point of the axis
    line (revolute); for prismatic the part's box center (informative). amount: q1, the motion
    from state 0 to state 1 about/along +axis (rad or m). lower/upper: joint limits (q = 0 is
    state 0). screw_residual: translation along the axis that a revolute joint cannot explain
    (m, signed along +axis; 0 for prismatic and fixed joints). rotation_deg: the rotation
    angle of R in degrees (for a prismatic joint, the rotation it ignores). confidence: the
    evidence behind the joint and its doubt flag (None for fixed joints and joints made without
    the part's box).
    """

    name: str
    type: EstimatedJointType
    parent: str
    child: str
    axis: np.ndarray  # [3]
    pivot: np.ndarray  # [3]
    amount: float
    lower: float
    upper: float
    screw_residual: float
    rotation_deg: float
    effort: float
    velocity: float
    damping: float
    armature: float
    confidence: JointConfidence | None = None
    refinement: Refinement | None = None

    @property
    def doubtful(self) -> bool:
        return self.confidence is not None and self.confidence.doubtful

    def to_dict(self) -> dict:
        d = asdict(self)
        d["confidence"] = self.confidence.to_dict() if self.confidence is not None else None
        d["refinement"] = self.refinement.to_dict() if self.refinement is not None else None
        d["axis"] = [float(x) for x in self.axis]
        d["pivot"] = [float(x) for x in self.pivot]
        for k in (
            "amount",
            "lower",
            "upper",
            "screw_residual",
            "rotation_deg",
            "effort",
            "velocity",
            "damping",
            "armature",
        ):
            d[k] = float(d[k])
        return d

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> JointEstimate:
        optional = ("confidence", "refinement")  # absent in files written before they existed
        missing = [
            f for f in JointEstimate.__dataclass_fields__ if f not in d and f not in optional
        ]
        if missing:
            raise JointEstimationError(f"joint entry {d.get('name', '?')!r} lacks fields {missing}")
        kw = {f: d[f] for f in JointEstimate.__dataclass_fields__ if f in d}
        if isinstance(kw.get("confidence"), Mapping):
            kw["confidence"] = JointConfidence.from_dict(kw["confidence"])
        if isinstance(kw.get("refinement"), Mapping):
            kw["refinement"] = Refinement.from_dict(dict(kw["refinement"]))
        kw["axis"] = np.asarray(kw["axis"], dtype=np.float64).reshape(3)
        kw["pivot"] = np.asarray(kw["pivot"], dtype=np.float64).reshape(3)
        return JointEstimate(**kw)

    def motion(self) -> RigidMotion:
        """The rigid motion of the joint at q = amount (no screw residual)."""
        return joint_motion(self.type, self.axis, self.pivot, self.amount)


# ----------------------------------------------------------------------------- maths


def joint_motion(jtype: str, axis: np.ndarray, pivot: np.ndarray, amount: float) -> RigidMotion:
    """Rigid motion x1 = R x0 + t produced by a joint at position ``amount``."""
    axis = np.asarray(axis, dtype=np.float64)
    pivot = np.asarray(pivot, dtype=np.float64)
    if jtype == "revolute":
        R = axis_angle_matrix(axis, amount)
        return RigidMotion(R, pivot - R @ pivot)
    if jtype == "prismatic":
        return RigidMotion(np.eye(3), axis / np.linalg.norm(axis) * amount)
    return RigidMotion.identity()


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
) -> JointEstimate:
    """Classify and parameterise the joint of one part from its motion T1 (state 0 -> 1).

    ``box`` (the part's state-0 box) places the pivot of prismatic joints and, with
    ``cfg.pivot_at == "box"``, the pivot of revolute ones along their axis line; with it the
    joint gets a confidence (``base_box``, the base part's box, and ``views``, per state
    (cameras, masks), add the checks that need them).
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
        slide = (R @ center + t - center) if box is not None else t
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
        )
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
        **{k: float(v) for k, v in values.items()},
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
    if cfg.refine.mode == "off" or not has_depth(states):
        return list(joints)
    clouds = depth_clouds(
        states,
        points_per_view=cfg.refine.points_per_view,
        voxel_fraction=cfg.refine.voxel_fraction,
        visibility_views=cfg.refine.visibility_views,
        seed=seed,
    )
    parts = {p.name: p for p in fit.parts}
    base = fit.base
    out = []
    for j in joints:
        part = parts.get(j.child)
        if j.type == "fixed" or part is None:
            out.append(j)
            continue
        if clouds is None:
            out.append(replace(j, refinement=Refinement(used=False, reason="no depth pixels")))
            continue
        motion, rec = refine_joint_motion(
            clouds, j.type, j.axis, j.pivot, j.amount, part.box, cfg.refine
        )
        new = j
        if motion is not None:
            new = estimate_joint(
                motion,
                cfg,
                name=j.name,
                parent=j.parent,
                child=j.child,
                box=part.box,
                base_box=base.box,
                views=views,
                kind_scores=(kind_scores or {}).get(part.name),
            )
            if new.type != j.type:
                rec.used, rec.reason = False, f"the refined motion reads as {new.type}"
                new = j
        if rec.contradicts(cfg.refine) and new.confidence is not None:
            conf = replace(
                new.confidence,
                doubtful=True,
                reasons=[
                    *new.confidence.reasons,
                    f"the depth maps do not show this motion (at most "
                    f"{max(rec.inliers, rec.inliers_before):.0%} of the part's moved depth points "
                    "land on the other state's surface)",
                ],
                margins={
                    **new.confidence.margins,
                    "depth": max(rec.inliers, rec.inliers_before) / cfg.refine.min_inliers,
                },
            )
            new = replace(new, confidence=conf)
        out.append(replace(new, refinement=rec))
    return out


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
