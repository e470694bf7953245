"""Build an ``ArticulatedAsset`` from reconstructed parts (the ``structuregs export`` glue).

Inputs are world-frame meshes at state 0 (which becomes q = 0) and one joint per movable part,
all children of the base. Frames chosen here:

* base link frame = world frame;
* revolute child frame: origin at the given pivot, axes parallel to the world's;
* prismatic child frame: origin at the part's centroid, axes parallel to the world's;

so each joint axis in its joint frame equals the world axis. Meshes are moved into their link
frames, decomposed with CoACD (per part) and given mass properties from the hulls.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import trimesh

from exporters.asset import (
    DEFAULT_SCALE_BOUNDS,
    ArticulatedAsset,
    Joint,
    JointDynamics,
    JointLimits,
    Link,
)
from exporters.clearance import collision_hulls
from exporters.collision import CollisionConfig, CollisionReport, check_solid
from exporters.dynamics import HoldConfig, apply_hold_dynamics
from exporters.inertia import mass_properties
from structuregs.errors import ExportError


@dataclass
class PartMeshes:
    """One rigid part: its mesh in the world frame at state 0 (vertex colors kept)."""

    name: str
    mesh: trimesh.Trimesh  # world frame, state 0
    mass: float | None = None  # kg; None: density from the config


@dataclass
class JointSpec:
    """Joint of a movable part, in the world frame at state 0.

    ``lower``/``upper`` are relative to state 0 (q = 0): rad for revolute, m for prismatic, with
    q measured as a right-handed rotation about / translation along ``axis``.
    """

    type: str  # "revolute" | "prismatic"
    axis: np.ndarray  # [3] world, unit
    pivot: np.ndarray  # [3] world point on the axis (ignored for prismatic)
    lower: float
    upper: float
    effort: float = 10.0
    velocity: float = 1.0
    damping: float = 0.1
    armature: float = 0.01
    friction: float = 0.0
    name: str | None = None  # default: "joint_<part name>"


@dataclass(frozen=True)
class BuildConfig:
    name: str = "object"
    """asset (robot/model) name"""
    density: float = 500.0
    """kg/m^3 for parts without a target mass"""
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    scale_bounds: tuple[float, float] = DEFAULT_SCALE_BOUNDS
    """allowed extent of a part, meters"""
    hold_friction: bool = True
    """size each joint's dry friction (and damping) so its part holds still under gravity"""
    friction_safety: float = 2.0
    """joint friction = this x the gravity load on the joint at rest"""
    min_tilt_deg: float = 1.0
    """the gravity load is taken with the axis tilted at least this much (fit error)"""
    damping_time_s: float = 1.0
    """joint damping >= moving inertia / this (s); 0: keep the joint's damping"""
    urdf_materials: bool = False
    """also give the URDF's visuals <material> colors (the MTL files always have them)"""

    def hold(self) -> HoldConfig:
        return HoldConfig(
            self.hold_friction, self.friction_safety, self.min_tilt_deg, self.damping_time_s
        )


def _to_frame(mesh: trimesh.Trimesh, origin: np.ndarray) -> trimesh.Trimesh:
    """``mesh`` (world) expressed in a frame whose pose in the world is ``origin`` [4, 4]."""
    out = mesh.copy()
    out.apply_transform(np.linalg.inv(origin))
    return out


def _check_scale(part: PartMeshes, bounds: tuple[float, float]) -> None:
    v = np.asarray(part.mesh.vertices, float)
    extent = float(np.max(v.max(0) - v.min(0)))
    lo, hi = bounds
    if not lo <= extent <= hi:
        raise ExportError(
            f"part {part.name!r}: absurd scale, the mesh spans {extent:.4g} m (allowed {lo:g} to "
            f"{hi:g} m); meshes must be in meters"
        )


def asset_from_parts(
    base: PartMeshes,
    movable: Sequence[tuple[PartMeshes, JointSpec]],
    cfg: BuildConfig = BuildConfig(),
) -> ArticulatedAsset:
    """Links (base + one per movable part), joints, CoACD hulls and mass properties.

    The collision report (hull counts, CoACD seconds per link) is in
    ``asset.metadata["collision"]`` (a :class:`exporters.collision.CollisionReport`).
    """
    parts = [base] + [p for p, _ in movable]
    for p in parts:
        check_solid(p.mesh, p.name)
        _check_scale(p, cfg.scale_bounds)

    origins: dict[int, np.ndarray] = {0: np.eye(4)}
    joints: list[Joint] = []
    for k, (part, spec) in enumerate(movable, start=1):
        jname = spec.name or f"joint_{part.name}"
        where = f"joint {jname!r} (part {part.name!r})"
        axis = np.asarray(spec.axis, float).reshape(-1)
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-9:
            raise ExportError(f"{where}: axis {axis.tolist()} is zero or not finite")
        axis = axis / np.linalg.norm(axis)
        if spec.type == "revolute":
            pivot = np.asarray(spec.pivot, float).reshape(-1)
            if pivot.shape != (3,) or not np.all(np.isfinite(pivot)):
                raise ExportError(f"{where}: pivot {pivot.tolist()} is not a finite 3-vector")
            t = pivot
        elif spec.type == "prismatic":
            t = np.asarray(part.mesh.vertices, float).mean(0)  # vertex mean: the "part centroid"
        else:
            raise ExportError(f"{where}: type must be 'revolute' or 'prismatic', got {spec.type!r}")
        origin = np.eye(4)
        origin[:3, 3] = t
        origins[k] = origin
        joints.append(
            Joint(
                name=jname,
                type=spec.type,
                parent=base.name,
                child=part.name,
                origin=origin,
                axis=axis,
                limits=JointLimits(
                    float(spec.lower), float(spec.upper), float(spec.effort), float(spec.velocity)
                ),
                dynamics=JointDynamics(
                    float(spec.damping), float(spec.friction), float(spec.armature)
                ),
            )
        )
    # Joint checks (limits, names) before spending time in CoACD.
    for j in joints:
        lim = j.limits
        assert lim is not None  # every joint above is made with limits
        if not (np.isfinite(lim.lower) and np.isfinite(lim.upper) and lim.lower < lim.upper):
            raise ExportError(
                f"joint {j.name!r} (part {j.child!r}): lower limit {lim.lower} must be below "
                f"upper limit {lim.upper}"
            )

    local = {p.name: _to_frame(p.mesh, origins[k]) for k, p in enumerate(parts)}
    if len(local) != len(parts):
        # Duplicate part names: decompose under positional keys, the asset slugifies names.
        local = {f"{k}:{p.name}": _to_frame(p.mesh, origins[k]) for k, p in enumerate(parts)}
    keys = list(local)
    unique = len(keys) == len({p.name for p in parts})  # carving needs the links by name
    hulls, report, clearance_report = collision_hulls(local, joints, cfg.collision, unique)

    links = []
    for key, part in zip(keys, parts):
        mp = mass_properties(hulls[key], part.name, density=cfg.density, mass=part.mass)
        links.append(
            Link(
                name=part.name,
                visuals=[local[key]],
                collisions=hulls[key],
                mass=mp.mass,
                com=mp.com,
                inertia=mp.inertia,
            )
        )
    asset = ArticulatedAsset(
        name=cfg.name,
        links=links,
        joints=joints,
        scale_bounds=cfg.scale_bounds,
        metadata={"collision": report, "clearance": clearance_report},
    )
    asset.metadata["hold"] = apply_hold_dynamics(asset, cfg.hold())
    asset.metadata["urdf_materials"] = cfg.urdf_materials
    return asset


def collision_report(asset: ArticulatedAsset) -> CollisionReport | None:
    return asset.metadata.get("collision")
