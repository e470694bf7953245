"""The joint hand-off types and settings: what joint estimation produces and reads.

``JointEstimate`` (one joint of ``joints.json``), ``JointConfig`` (the ``joints.*`` settings)
with its ``JointDynamics`` defaults, the errors of joint estimation, and ``joint_motion``, the
rigid motion a joint produces at a given position.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np

from structuregs.articulate.confidence import ConfidenceConfig, JointConfidence
from structuregs.articulate.refine_types import RefineConfig, Refinement
from structuregs.errors import FitError
from structuregs.geometry import axis_angle_matrix
from structuregs.model.types import RigidMotion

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
