"""Fits whose joints carry the errors of a low-resolution fit (test helper)."""

from __future__ import annotations

import math

import numpy as np

from structuregs.articulate import joint_motion
from structuregs.geometry import axis_angle_matrix
from structuregs.model.types import RigidMotion


def perturbed(fit, gt):
    """The oracle fit ``fit`` with each movable part's joint moved off the truth ``gt``: the axis
    1.5 deg, a pivot by (6, -7, 4) mm and the angle by 2 deg, or the travel by 1 cm."""
    for p in fit.movable:
        part = next(g for g in gt.parts if g.name == p.name)
        j = gt.joint(part.joint)
        axis = np.asarray(j.axis, float)
        across = np.cross(axis, [0.3, 0.5, 0.8])
        axis = axis_angle_matrix(across / np.linalg.norm(across), math.radians(1.5)) @ axis
        if j.type == "revolute":
            pivot = np.asarray(j.pivot, float) + [0.006, -0.007, 0.004]
            m = joint_motion("revolute", axis, pivot, j.amount + math.radians(2))
        else:
            m = joint_motion("prismatic", axis, np.asarray(j.pivot, float), j.amount + 0.01)
        p.motion = RigidMotion(m.R, m.t)
    return fit
