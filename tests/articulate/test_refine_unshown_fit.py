"""A fit from few photos can put a drawer's slide several degrees off; where the depth does not
show the fit's own motion but shows the refined one, the refinement may move the axis further
than where the fit's motion is confirmed (``RefineConfig.unshown_axis_factor``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from helpers.surface_points import box_surface
from structuregs.articulate.refine import (
    RefineConfig,
    RefineConfigError,
    _axis_bound,
    clouds_from_points,
    refine_joint_motion,
)
from structuregs.geometry import axis_angle_matrix
from structuregs.model.types import OrientedBox, RigidMotion


def _pulled_drawer(seed: int, travel: float):
    """Depth clouds of a counter (back, sides, top, floor of a 0.6 x 0.4 x 0.8 m shell) whose
    drawer (a front with a handle) is pulled out by ``travel`` along -y; the drawer's box."""
    rng = np.random.default_rng(seed)
    body = np.concatenate(
        [
            box_surface(rng, c, h, 8000)
            for c, h in (
                ((0, 0.19, 0.4), (0.3, 0.01, 0.4)),
                ((-0.29, 0, 0.4), (0.01, 0.2, 0.4)),
                ((0.29, 0, 0.4), (0.01, 0.2, 0.4)),
                ((0, 0, 0.79), (0.3, 0.2, 0.01)),
                ((0, 0, 0.01), (0.3, 0.2, 0.01)),
            )
        ]
    )
    front = np.concatenate(
        [
            box_surface(rng, (0, -0.21, 0.6), (0.28, 0.01, 0.1), 12000),
            box_surface(rng, (0.0, -0.24, 0.62), (0.08, 0.02, 0.01), 1500),  # handle
        ]
    )
    box = OrientedBox(np.array([0, -0.215, 0.6]), np.eye(3), np.array([0.285, 0.035, 0.105]))
    moved = front + np.array([0.0, -travel, 0.0])
    s0, s1 = np.concatenate([body, front]), np.concatenate([body, moved])
    keep0, keep1 = rng.random(len(s0)) > 0.3, rng.random(len(s1)) > 0.3
    noise = rng.normal(0, 5e-4, (int(keep0.sum()), 3))
    return clouds_from_points(s0[keep0] + noise, s1[keep1]), box


def _axis_error_deg(motion: RigidMotion, axis: np.ndarray) -> float:
    t = motion.t / np.linalg.norm(motion.t)
    return math.degrees(math.acos(min(1.0, float(t @ axis))))


def test_a_slide_fitted_7_deg_off_is_refined_where_the_depth_shows_it_elsewhere():
    true_axis, travel = np.array([0.0, -1.0, 0.0]), 0.18
    clouds, box = _pulled_drawer(0, travel)
    tilted = axis_angle_matrix(np.array([1.0, 0.0, 0.0]), math.radians(-7.0)) @ true_axis
    args = (clouds, "prismatic", tilted, box.center, 0.16, box)
    motion, rec = refine_joint_motion(*args, RefineConfig())
    assert rec.used, rec.reason
    assert rec.inliers_before < 0.5 <= rec.inliers  # the depth shows the refined slide only
    assert rec.axis_change_deg > 5.0  # beyond the bound for a fit the depth confirms
    assert _axis_error_deg(motion, true_axis) < 1.0
    assert abs(float(np.linalg.norm(motion.t)) - travel) < 0.004
    # with the factor off, the 5-deg bound refuses it, and the record says the depth showed it
    motion, rec = refine_joint_motion(*args, RefineConfig(unshown_axis_factor=1.0))
    assert motion is None and rec.reason.startswith("axis moved") and rec.beyond_bound


def test_the_axis_bound_widens_only_where_the_fit_is_not_shown():
    cfg = RefineConfig(max_axis_change_deg=5.0, unshown_axis_factor=2.0, min_inliers=0.5)
    assert _axis_bound(0.49, cfg) == 10.0
    assert _axis_bound(0.5, cfg) == 5.0
    assert _axis_bound(0.9, cfg) == 5.0
    with pytest.raises(RefineConfigError, match="joints.refine.unshown_axis_factor"):
        RefineConfig(unshown_axis_factor=0.5)
