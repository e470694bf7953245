"""A built-in object (``structuregs.capture.builtins``) as an ``ArticulatedAsset`` in seconds.

The built-ins are made of box panels, so each panel is already a convex hull: no CoACD run is
needed. The result is what ``structuregs export`` writes for the object, minus the
reconstruction: a cheap, real export for tests, benchmarks and examples. ``axis_tilt_deg``
tilts every joint axis downward by that angle (about the horizontal perpendicular to it), as a
fitted axis is never exactly level: the demo drawer's fit tilts by about 0.26 deg.

    from exporters.demo_assets import builtin_asset
    from exporters.writer import write_asset
    write_asset(builtin_asset("drawer", axis_tilt_deg=0.26), "out/drawer")
"""

from __future__ import annotations

from typing import cast

import numpy as np
import trimesh

from exporters.asset import ArticulatedAsset, Joint, JointDynamics, JointLimits, Link
from exporters.dynamics import HoldConfig, apply_hold_dynamics
from exporters.inertia import mass_properties


def _rotate(a: np.ndarray, k: np.ndarray, t: float) -> np.ndarray:
    """``a`` rotated by ``t`` rad about the unit axis ``k`` (Rodrigues)."""
    return a * np.cos(t) + np.cross(k, a) * np.sin(t) + k * np.dot(k, a) * (1 - np.cos(t))


def _tilted(axis: np.ndarray, deg: float) -> np.ndarray:
    """``axis`` tilted by ``deg`` so that its z component goes down."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    side = np.cross(a, [0.0, 0.0, 1.0])
    if np.linalg.norm(side) < 1e-9:  # a vertical axis tilts toward +x
        side = np.array([0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    t = np.radians(deg)
    b = min(_rotate(a, side, t), _rotate(a, side, -t), key=lambda v: v[2])
    return b / np.linalg.norm(b)


def builtin_asset(
    name: str,
    axis_tilt_deg: float = 0.0,
    density: float = 500.0,
    hold: HoldConfig | None = None,
    effort: float = 10.0,
    velocity: float = 1.0,
) -> ArticulatedAsset:
    """The built-in object ``name`` with box-panel hulls, masses from ``density`` and the
    friction/damping of ``hold`` (``exporters.dynamics``)."""
    from structuregs.capture.builtins import get_builtin

    obj = get_builtin(name)
    links = []
    for spec in obj.links:
        hulls, visuals = [], []
        for part in spec.parts:
            color = np.round(np.append(np.asarray(part.hue, float), 1.0) * 255)
            for panel in part.panels:
                lo, hi = np.asarray(panel.lo), np.asarray(panel.hi)
                box = trimesh.creation.box(extents=hi - lo)
                box.apply_translation((lo + hi) / 2)
                hulls.append(box)
                vis = box.copy()
                vis.visual = trimesh.visual.ColorVisuals(
                    vis, vertex_colors=np.tile(color.astype(np.uint8), (len(vis.vertices), 1))
                )
                visuals.append(vis)
        mp = mass_properties(hulls, spec.name, density=density)
        visual = cast(trimesh.Trimesh, trimesh.util.concatenate(visuals))
        links.append(Link(spec.name, [visual], hulls, mp.mass, mp.com, mp.inertia))
    joints = []
    for j in obj.joints:
        origin = np.eye(4)
        origin[:3, 3] = j.origin
        joints.append(
            Joint(
                j.name,
                j.type,
                j.parent,
                j.child,
                origin,
                _tilted(np.asarray(j.axis, float), axis_tilt_deg),
                JointLimits(j.lower, j.upper, effort, velocity),
                JointDynamics(0.1, 0.0, 0.01),
            )
        )
    asset = ArticulatedAsset(
        obj.name, links, joints, metadata={"info": {"source": f"builtin:{name}"}}
    )
    asset.metadata["hold"] = apply_hold_dynamics(asset, hold or HoldConfig())
    return asset
