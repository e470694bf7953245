"""Joint refinement against silhouettes: a laptop-like object (a flat lid on a hinge at the
back edge of a base), its masks drawn from densely sampled surfaces, and the hinge's pivot slid
in the lid's own plane, which a point-to-surface distance barely sees."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from structuregs.articulate.refine_search import _JointParams
from structuregs.articulate.refine_types import RefineConfig, RefineConfigError
from structuregs.articulate.silhouette import (
    MaskViews,
    part_evidence,
    refine_joint_silhouette,
    silhouette_score,
    state_hulls,
)
from structuregs.capture.render_cameras import hemisphere_cameras
from structuregs.capture.types import View
from structuregs.geometry import axis_angle_matrix
from structuregs.model.types import OrientedBox, RigidMotion

W, D, TB, TS = 0.32, 0.22, 0.022, 0.012
HINGE = np.array([0.0, D / 2, TB])
AXIS = np.array([-1.0, 0.0, 0.0])
ANGLE = 1.6


def _solid(rng, lo, hi, n):
    return rng.uniform(lo, hi, size=(n, 3))


def _laptop(seed=0):
    rng = np.random.default_rng(seed)
    base = _solid(rng, (-W / 2, -D / 2, 0.0), (W / 2, D / 2, TB), 40000)
    lid = _solid(rng, (-W / 2, -D / 2, TB), (W / 2, D / 2, TB + TS), 25000)
    box = OrientedBox(
        np.array([0.0, 0.0, TB + TS / 2]), np.eye(3), np.array([W / 2, D / 2, TS / 2])
    )
    return base, lid, box


def _hinge(axis=AXIS, pivot=HINGE, angle=ANGLE) -> RigidMotion:
    R = axis_angle_matrix(axis, angle)
    return RigidMotion(R, pivot - R @ pivot)


def _views(points, cams):
    """Masks of ``points`` (a dense solid sampling) seen by ``cams``: the pixels they land in,
    closed over one pixel."""
    out = []
    for i, cam in enumerate(cams):
        pix, z = cam.project(points)
        u, v = np.floor(pix[z > 0]).astype(int).T
        ok = (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
        mask = np.zeros((cam.height, cam.width), bool)
        mask[v[ok], u[ok]] = True
        mask = ndimage.binary_closing(mask, iterations=1) | mask
        rgb = np.zeros((cam.height, cam.width, 3), np.uint8)
        out.append(View(name=f"v{i}", rgb=rgb, mask=mask, camera=cam))
    return out


@pytest.fixture(scope="module")
def laptop_capture():
    base, lid, box = _laptop()
    K = np.array([[150.0, 0, 80], [0, 150.0, 80], [0, 0, 1]])
    center = np.array([0.0, 0.05, 0.08])
    truth = _hinge()
    states = []
    for s, pts in enumerate(
        (np.concatenate([base, lid]), np.concatenate([base, truth.apply(lid)]))
    ):
        cams = hemisphere_cameras(16, center, 0.9, K, 160, 160, seed=s, max_polar_deg=100.0)
        states.append(_views(pts, cams))
    masks = MaskViews.from_masks(
        [[v.camera for v in views] for views in states],
        [[v.mask for v in views] for views in states],
    )
    hulls = state_hulls(states, np.array([-0.3, -0.25, -0.05]), np.array([0.3, 0.4, 0.4]), 80, 16)
    return states, masks, hulls, box, truth


def test_an_in_plane_slide_of_the_lid_leaves_the_silhouettes(laptop_capture):
    _, masks, hulls, box, truth = laptop_capture
    src = part_evidence(hulls, box, truth, None, 1500)
    assert min(len(s) for s in src) > 100
    right = silhouette_score(masks, src, truth, 4.0)
    # the pivot slid 15 mm along the closed lid (y), and 15 mm across it (z)
    for d in (np.array([0, 0.015, 0]), np.array([0, -0.015, 0]), np.array([0, 0, 0.015])):
        wrong = silhouette_score(masks, src, _hinge(pivot=HINGE + d), 4.0)
        assert wrong > 4.0 * right + 0.03, (d, right, wrong)


@pytest.mark.slow
def test_the_search_brings_a_slid_pivot_back(laptop_capture):
    _, masks, hulls, box, truth = laptop_capture
    off = HINGE + np.array([0.0, -0.02, 0.006])  # 21 mm off, mostly in the lid's plane
    fit = _hinge(axis=axis_angle_matrix([0, 0, 1], math.radians(0.6)) @ AXIS, pivot=off)
    cfg = RefineConfig(silhouette_points=800, silhouette_evals=250)
    motion, before, after, what = refine_joint_silhouette(
        masks, hulls, "revolute", fit, (AXIS, off, ANGLE), box, 0.45, cfg
    )
    assert motion is not None, what
    assert after < before
    start = _JointParams("revolute", AXIS, HINGE, ANGLE)
    R = motion.R
    # the refined axis line against the truth's, at the lid's center
    pivot = np.linalg.lstsq(R - np.eye(3), -motion.t, rcond=None)[0]
    u = start.u0
    c = box.center
    f0 = HINGE + u * (u @ (c - HINGE))
    f1 = pivot + u * (u @ (c - pivot))
    assert np.linalg.norm(f1 - f0) < 0.004, (np.linalg.norm(f1 - f0), what)


@pytest.mark.slow
def test_the_depth_joint_stands_when_the_silhouettes_agree(laptop_capture):
    _, masks, hulls, box, truth = laptop_capture
    cfg = RefineConfig(silhouette_points=800, silhouette_evals=150)
    motion, before, after, what = refine_joint_silhouette(
        masks,
        hulls,
        "revolute",
        truth,
        (AXIS, HINGE + np.array([0, 0.02, 0]), ANGLE),
        box,
        0.45,
        cfg,
        depth_joint=(AXIS, HINGE, ANGLE),
    )
    assert motion is None and "agrees" in what


def test_bad_silhouette_options_name_the_key():
    with pytest.raises(RefineConfigError, match="joints.refine.silhouette"):
        RefineConfig(silhouette="on")  # type: ignore[arg-type]
    with pytest.raises(RefineConfigError, match="silhouette_views"):
        RefineConfig(silhouette_views=0)
    with pytest.raises(RefineConfigError, match="silhouette_margin_px"):
        RefineConfig(silhouette_margin_px=-1.0)


def _at_part(motion: RigidMotion, point: np.ndarray) -> float:
    """Distance (m) of ``point`` (on the true hinge, at the lid's middle) from the axis line of
    the revolute ``motion``."""
    from structuregs.geometry import rotation_axis_angle

    u, _ = rotation_axis_angle(motion.R)
    p = np.linalg.lstsq(motion.R - np.eye(3), -motion.t, rcond=None)[0]
    w = point - p
    return float(np.linalg.norm(w - (w @ u) * u))


def test_the_silhouettes_decide_the_slide_the_depth_does_not_observe(laptop_capture):
    """A depth joint whose angle and axis are right but whose pivot slid 15 mm along the
    bisector of the lid's two planes (the direction the depth leaves free): searched along that
    direction only, it comes back to the hinge; the angle stays the depth's."""
    from structuregs.articulate.silhouette import _decide_unobserved

    _, masks, hulls, box, truth = laptop_capture
    n0, n1 = np.array([0.0, 0.0, 1.0]), truth.R @ np.array([0.0, 0.0, 1.0])
    slide = (n0 + n1) / np.linalg.norm(n0 + n1)
    depth = (AXIS, HINGE + 0.015 * slide, ANGLE)
    free = [{"axis": list(AXIS), "turn": [0.0] * 3, "pivot": list(0.002 * slide), "amount": 0.0}]
    cfg = RefineConfig(silhouette_points=800, silhouette_evals=80, silhouette_rounds=1)
    fitted = _JointParams("revolute", *depth)
    motion, before, after, what = _decide_unobserved(
        masks, hulls, fitted, depth, free, box, 0.45, cfg, None, 0
    )
    assert motion is not None, what
    assert after < 0.5 * before, (before, after)
    assert _at_part(_hinge(pivot=depth[1]), HINGE) > 0.014
    assert _at_part(motion, HINGE) < 0.003, what
    from structuregs.geometry import rotation_axis_angle

    assert rotation_axis_angle(motion.R)[1] == pytest.approx(ANGLE, abs=1e-9)
    # the truth itself: the silhouettes agree, nothing moves
    motion, *_, what = _decide_unobserved(
        masks, hulls, fitted, (AXIS, HINGE, ANGLE), free, box, 0.45, cfg, None, 0
    )
    assert motion is None and "agrees" in what, what
