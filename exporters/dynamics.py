"""Joint friction and damping for passive joints, sized so that a part left at rest stays there.

A fitted axis is never exactly horizontal or vertical: a drawer whose slide tilts 0.26 deg
slides open on its own (about 21 mm in 1 s) with no friction on it, in every simulator. A real
drawer or door has friction and stays where it is left. For each movable joint the gravity
load on everything it carries is taken at rest (q = 0), with the axis tilted by at least
``min_tilt_deg`` (so an axis that happens to fit level still gets the friction a slightly
tilted one needs), and the joint's dry friction is set to ``safety`` times it:

* prismatic: ``F = M g sin(max(elevation, min_tilt))``, the elevation being the axis's angle
  from horizontal;
* revolute/continuous: ``tau = |a . (r x M g)| + M g d sin(min_tilt)``, ``r`` from the axis to
  the center of mass, ``d`` the center of mass's distance from the axis line.

The damping is at least ``I / damping_time_s`` (``I`` the moving mass, or its moment of
inertia about the axis), so a part that is pushed slows down within about that time. Values
the asset already has are kept when larger. URDF writes both as ``<dynamics friction=
damping=>``, MJCF as ``frictionloss`` and ``damping``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exporters.asset import ArticulatedAsset, Joint
from exporters.poses import link_poses

GRAVITY = 9.81


@dataclass(frozen=True)
class HoldConfig:
    enabled: bool = True
    safety: float = 2.0
    min_tilt_deg: float = 1.0
    damping_time_s: float = 1.0


def _subtree(asset: ArticulatedAsset, link: str) -> list[str]:
    out, stack = [], [link]
    while stack:
        name = stack.pop()
        out.append(name)
        stack += [j.child for j in asset.child_joints(name)]
    return out


def gravity_load(asset: ArticulatedAsset, joint: Joint, min_tilt_deg: float = 1.0) -> dict:
    """Mass, gravity load (N or N m, with the tilt margin) and axis inertia of ``joint``'s
    subtree at rest, in the root frame (z up)."""
    poses = link_poses(asset)
    links = [asset.link(n) for n in _subtree(asset, joint.child)]
    T = poses[joint.child]
    a = T[:3, :3] @ np.asarray(joint.axis, float)
    a = a / np.linalg.norm(a)
    p = T[:3, 3]
    mass = sum(lk.mass for lk in links)
    if mass <= 0:
        return {"mass": 0.0, "load": 0.0, "inertia": 0.0}
    coms = [poses[lk.name][:3, :3] @ lk.com + poses[lk.name][:3, 3] for lk in links]
    c = sum(lk.mass * x for lk, x in zip(links, coms)) / mass
    tilt = np.radians(min_tilt_deg)
    if joint.type == "prismatic":
        elevation = np.arcsin(min(1.0, abs(float(a[2]))))
        load = mass * GRAVITY * np.sin(max(elevation, tilt))
        inertia = mass
    else:
        r = c - p
        force = np.array([0.0, 0.0, -mass * GRAVITY])
        perp = r - np.dot(r, a) * a
        load = abs(float(np.dot(a, np.cross(r, force)))) + mass * GRAVITY * float(
            np.linalg.norm(perp)
        ) * np.sin(tilt)
        inertia = 0.0
        for lk, x in zip(links, coms):
            R = poses[lk.name][:3, :3]
            d = x - p
            d_perp = d - np.dot(d, a) * a
            inertia += float(a @ (R @ lk.inertia @ R.T) @ a) + lk.mass * float(d_perp @ d_perp)
    return {"mass": float(mass), "load": float(load), "inertia": float(inertia)}


def apply_hold_dynamics(asset: ArticulatedAsset, cfg: HoldConfig = HoldConfig()) -> dict:
    """Raise each movable joint's friction and damping to what holds its part (module doc);
    returns {joint: {"friction", "damping", "load", "mass"}} for the report."""
    out: dict[str, dict] = {}
    if not cfg.enabled:
        return out
    for j in asset.movable_joints:
        info = gravity_load(asset, j, cfg.min_tilt_deg)
        if info["mass"] <= 0:
            continue
        d = j.dynamics
        d.friction = max(d.friction, cfg.safety * info["load"])
        if cfg.damping_time_s > 0:
            d.damping = max(d.damping, info["inertia"] / cfg.damping_time_s)
        out[j.name] = {"friction": d.friction, "damping": d.damping, **info}
    return out
